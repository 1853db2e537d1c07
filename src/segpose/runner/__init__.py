"""The experiment runner: comparison matrices from one TOML file.

An experiment file names datasets, prefilters and estimators; the runner crosses
them into *cells* (trial, cluster, prefilter, estimator), computes each cell's
measures with :mod:`segpose.analysis`, stores every finished cell atomically
(so that an interrupted run resumes where it stopped), and writes the tables,
figures and report of the output directory (see ``docs/runner.md``).

Typical use::

    from segpose.runner import load_experiment, run_experiment
    exp = load_experiment("experiments/demo.toml")
    result = run_experiment(exp, "results/demo", executor="local", workers=2)
"""

from __future__ import annotations

from .cells import Cell, cell_seed, derive_seed, plan_cells
from .experiment import (
    CompareSpec,
    Comparison,
    Experiment,
    PluginSpec,
    expand_grid,
    load_experiment,
)
from .run import RunResult, run_experiment

__all__ = [
    "Cell",
    "CompareSpec",
    "Comparison",
    "Experiment",
    "PluginSpec",
    "RunResult",
    "cell_seed",
    "derive_seed",
    "expand_grid",
    "load_experiment",
    "plan_cells",
    "run_experiment",
]
