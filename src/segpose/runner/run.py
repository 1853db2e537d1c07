"""Running an experiment: load trials, plan cells, compute what is missing, write outputs."""

from __future__ import annotations

import datetime as dt
import json
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from .. import __version__
from ..data import Trial
from ..registry import get_registry
from .cells import Cell, plan_cells, spec_fingerprint, trial_ids
from .executors import Executor, make_executor
from .experiment import Experiment, PluginSpec, _label
from .pipeline import (
    CellJob,
    CellOutcome,
    GroupTask,
    LoadResult,
    LoadTask,
    Settings,
    group_seed,
    load_and_analyse,
    run_group,
)
from .signals import TrialStore, trial_key, trial_key_base
from .store import CellStore, atomic_write_text

PLAN_FILE = "plan.json"
MANIFEST_FILE = "manifest.json"

#: Called after each stored cell with (outcome, cells done, cells total).
Progress = Callable[[CellOutcome, int, int], None]


@dataclass
class RunResult:
    """What a run did: the planned cells, how many were computed or skipped, the failures.

    Parameters
    ----------
    out : Path
        The output directory.
    cells : list of Cell
        Every planned cell, in plan order.
    computed : int, default 0
        Cells computed by this run (including those that failed).
    skipped : int, default 0
        Cells already stored with status ``ok`` and the same key, not recomputed.
    failed : list of tuple of str, default []
        ``(cell name, error message)`` of each cell that failed.
    seconds : float, default 0.0
        Wall time of the run, s (loading, planning and computing; tables and report
        excluded).
    """

    out: Path
    cells: list[Cell]
    computed: int = 0
    skipped: int = 0
    failed: list[tuple[str, str]] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        """True if no cell failed."""
        return not self.failed


def _pool_label(spec: PluginSpec) -> str:
    """The dataset's label without its seed: trials that differ only by seed are pooled."""
    if "seed" not in spec.params:
        return spec.label
    params = {k: v for k, v in spec.params.items() if k != "seed"}
    try:
        cls = get_registry().get("dataset", spec.plugin)
    except Exception:
        return spec.label
    return _label(cls, params)


def _spec_record(spec: PluginSpec, pool: bool = False) -> dict[str, Any]:
    rec = {"plugin": spec.plugin, "key": spec.key, "label": spec.label, "params": spec.params}
    if pool:
        rec["pool"] = _pool_label(spec)
    return rec


def write_plan(
    out: Path,
    experiment: Experiment,
    cells: Sequence[Cell],
    trials: Sequence[dict[str, Any]] = (),
) -> None:
    """Write ``plan.json``: the cells and trials in order, the specs, the compare/report settings.

    ``segpose report`` rebuilds everything from it and the store, without the
    experiment's data files or plugins.

    Parameters
    ----------
    out : Path
        The output directory (must exist); the file is written atomically.
    experiment : Experiment
        The experiment: its name, description, seed, specs (datasets with their
        ``pool`` label, the label without the seed), methods, ``[compare]``,
        ``[report]`` and joints are recorded.
    cells : sequence of Cell
        The planned cells, in order.
    trials : sequence of dict, default ()
        One record per loaded trial (``trial_id``, ``dataset_index``, ``dataset``,
        ``trial``, ``key``), in order.
    """
    plan = {
        "experiment": experiment.name,
        "description": experiment.description,
        "seed": experiment.seed,
        "datasets": [_spec_record(s, pool=True) for s in experiment.datasets],
        "prefilters": [_spec_record(s) for s in experiment.prefilters],
        "estimators": [_spec_record(s) for s in experiment.estimators],
        "methods": experiment.methods,
        "compare": asdict(experiment.compare),
        "report": experiment.report,
        "joints": list(experiment.joints),
        "cells": [asdict(c) for c in cells],
        "trials": list(trials),
    }
    atomic_write_text(out / PLAN_FILE, json.dumps(plan, indent=1, default=str))


def _versions() -> dict[str, Any]:
    out: dict[str, Any] = {"segpose": __version__, "python": sys.version.split()[0]}
    for pkg in (
        "numpy",
        "scipy",
        "pandas",
        "pyarrow",
        "matplotlib",
        "filterpy",
        "statsmodels",
        "dask",
    ):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            pass
    out["plugins"] = get_registry().versions()
    return out


def _failed_outcomes(jobs: Sequence[CellJob], exc: BaseException, where: str) -> list[CellOutcome]:
    msg = f"{where}: {type(exc).__name__}: {exc}"
    return [CellOutcome(j.cell, "failed", error=msg) for j in jobs]


def run_experiment(
    experiment: Experiment,
    out: str | Path,
    *,
    executor: str | Executor = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    plugin_modules: Sequence[str] = (),
    progress: Progress | None = None,
    report: bool = True,
) -> RunResult:
    """Run ``experiment`` into the directory ``out`` and write its tables (and report).

    Parameters
    ----------
    experiment : Experiment
        A validated experiment (:func:`~segpose.runner.load_experiment`).
    out : path-like
        Output directory (created). Cells already stored there with the same key are skipped.
    executor : {"serial", "local", "dask"} or Executor
        Where cells run (see :mod:`segpose.runner.executors`); an instance is used
        as given (and closed at the end).
    workers : int, optional
        Number of local processes or LocalCluster workers (default: cores).
    scheduler : str, optional
        Address of an existing Dask scheduler (implies ``executor="dask"``).
    force : bool, default False
        Recompute every cell, even those already stored.
    plugin_modules : sequence of str, default ()
        Local plugin modules (names or ``.py`` paths) to register in every worker.
    progress : callable, optional
        Called after each stored cell as ``progress(outcome, done, total)``.
    report : bool, default True
        Also build ``report.md`` with its tables and figures.

    Returns
    -------
    RunResult
        The planned cells, the numbers computed and skipped, the failures and the
        run's wall time. The directory then holds ``plan.json``, ``manifest.json``,
        ``experiment.toml``, the store, the tables (``cells``, ``apexes``,
        ``comparisons``, and ``joints``, ``trials``, ``signals`` when they apply) and,
        with ``report``, the report.
    """
    from .report import build_report
    from .tables import build_tables

    t0 = time.perf_counter()
    started = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    settings = Settings(experiment.reference_frame, experiment.periods, tuple(plugin_modules))
    store = CellStore(out)
    result = RunResult(out, [])
    exe_obj = (
        executor if isinstance(executor, Executor) else make_executor(executor, workers, scheduler)
    )
    with exe_obj as exe:
        loaded: list[list[Trial] | BaseException] = [ValueError("not loaded")] * len(
            experiment.datasets
        )
        trial_store = TrialStore(out)
        stored_trials = frozenset() if force else trial_store.keys()
        bases = [
            trial_key_base(spec_fingerprint(d), experiment.periods) for d in experiment.datasets
        ]
        load_tasks = [
            LoadTask(d.plugin, d.resolved, settings, d.label, base, stored_trials)
            for d, base in zip(experiment.datasets, bases)
        ]
        records: list[dict[str, Any]] = []
        load_work = 0.0
        t_load = time.perf_counter()
        for i, got in exe.map_unordered(load_and_analyse, load_tasks):
            if isinstance(got, LoadResult):
                loaded[i] = got.trials
                records += got.records
                load_work += got.seconds
            else:
                loaded[i] = got
        load_seconds = time.perf_counter() - t_load
        cells, groups = plan_cells(experiment, loaded)
        result.cells = cells
        planned_trials = [
            {
                "trial_id": tid,
                "dataset_index": di,
                "dataset": ds.label,
                "trial": trial.name,
                "key": trial_key(bases[di], tid),
            }
            for di, (ds, got) in enumerate(zip(experiment.datasets, loaded))
            if not isinstance(got, BaseException)
            for trial, tid in zip(got, trial_ids(ds, got))
        ]
        write_plan(out, experiment, cells, planned_trials)
        atomic_write_text(out / "experiment.toml", experiment.text)
        for rec in records:  # the truth signals' analyses, one record per trial
            trial_store.write(rec)
        todo = {c.key for c in cells if force or not store.finished(c)}
        result.skipped = len(cells) - len(todo)
        done = result.skipped
        total = len(cells)

        def record(o: CellOutcome) -> None:
            nonlocal done
            store.write(o)
            done += 1
            result.computed += 1
            if o.status != "ok":
                result.failed.append((o.cell.name, o.error))
            if progress is not None:
                progress(o, done, total)

        tasks: list[GroupTask] = []
        for (di, ti), gcells in groups.items():
            got = loaded[di]
            for pi, pf in enumerate(experiment.prefilters):
                jobs = tuple(
                    CellJob(
                        c,
                        experiment.estimators[c.estimator_index].plugin,
                        experiment.estimators[c.estimator_index].resolved,
                    )
                    for c in gcells
                    if c.prefilter_index == pi and c.key in todo
                )
                if not jobs:
                    continue
                if isinstance(got, BaseException):
                    for o in _failed_outcomes(
                        jobs, got, f"dataset {experiment.datasets[di].label}"
                    ):
                        record(o)
                    continue
                seed = group_seed(experiment.seed, jobs[0].cell.trial_id, pf.label)
                tasks.append(GroupTask(got[ti], pf.plugin, pf.resolved, jobs, settings, seed))
        for i, res in exe.map_unordered(run_group, tasks):
            outcomes = (
                _failed_outcomes(tasks[i].jobs, res, "worker")
                if isinstance(res, BaseException)
                else res
            )
            for o in outcomes:
                record(o)
        executor_info = exe.describe()
    result.seconds = time.perf_counter() - t0
    t_tables = time.perf_counter()
    _, _, comparisons = build_tables(out, store)
    tables_seconds = time.perf_counter() - t_tables
    manifest = {
        "experiment": {
            "name": experiment.name,
            "path": str(experiment.path),
            "content": experiment.text,
            "seed": experiment.seed,
        },
        "seeds": {
            "experiment": experiment.seed,
            "rule": "cell seed = first 4 bytes (LE) of SHA-256('<seed>\\0cell\\0<cell name>')",
            "datasets": {d.label: d.params.get("seed") for d in experiment.datasets},
        },
        "versions": _versions(),
        "timings": {
            "started": started,
            "finished": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
            "wall_seconds": result.seconds,
            "load_seconds": load_seconds,
            "load_work_seconds": load_work,
            "tables_seconds": tables_seconds,
            "comparison_work_seconds": float(comparisons.attrs.get("work_seconds", 0.0)),
            "cells": len(result.cells),
            "computed": result.computed,
            "skipped": result.skipped,
            "failed": len(result.failed),
        },
        "executor": executor_info,
        "plugin_modules": list(plugin_modules),
        "platform": {
            "platform": platform.platform(),
            "machine": platform.machine(),
            "processor": platform.processor(),
            "python": platform.python_implementation() + " " + platform.python_version(),
            "node": platform.node(),
        },
    }
    atomic_write_text(out / MANIFEST_FILE, json.dumps(manifest, indent=1, default=str))
    if report:
        build_report(out)
    return result
