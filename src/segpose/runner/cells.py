"""Cells: names, keys and seeds of the comparison matrix.

A cell is (trial, cluster, prefilter, estimator). Its **name** is
``trial/cluster/prefilter.label/estimator.label``, where ``trial`` is the
dataset's label when the dataset yields one trial (``pendulum[noise_mm=0.1,seed=1]``)
and ``dataset.label:trial.name`` when it yields several. Its **key** is a hash of
the name, every parameter that can change its result (dataset, prefilter and
estimator parameters as written, the content of the data files, the analysis
settings) and the versions of segpose and of the three plugins: a finished cell
whose key matches is never recomputed. Its **seed** derives from the experiment's
seed and the cell's name only, so it does not depend on the order or the executor.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from .. import __version__
from ..base import format_value
from ..data import Trial
from ..errors import ExperimentError
from ..registry import get_registry
from .experiment import PATH_PARAMS, Experiment, PluginSpec


def derive_seed(seed: int, name: str) -> int:
    """Derive a 32-bit seed from an experiment seed and a name (SHA-256; stable across platforms).

    Parameters
    ----------
    seed : int
        The experiment's seed (converted with ``int``).
    name : str
        What the seed is for (e.g. ``"prefilter[1]"`` or ``"cell\\x00<cell name>"``).

    Returns
    -------
    int
        The first 4 bytes (little-endian) of SHA-256(``"<seed>\\x00<name>"``), in
        [0, 2**32).
    """
    digest = hashlib.sha256(f"{int(seed)}\x00{name}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


def cell_seed(experiment_seed: int, cell_name: str) -> int:
    """Return the seed of cell ``cell_name`` (see :func:`derive_seed`).

    Parameters
    ----------
    experiment_seed : int
        The experiment's seed (``[experiment] seed``).
    cell_name : str
        The cell's name, ``trial/cluster/prefilter.label/estimator.label``.

    Returns
    -------
    int
        ``derive_seed(experiment_seed, "cell\\x00" + cell_name)``, a 32-bit seed that
        depends on neither the order of the cells nor the executor.
    """
    return derive_seed(experiment_seed, "cell\x00" + cell_name)


@dataclass(frozen=True)
class Cell:
    """One cell of the matrix (everything but the data).

    Parameters
    ----------
    name : str
        ``trial_id/cluster/prefilter/estimator`` (see the module docstring).
    key : str
        The cell key, 32 hex digits (:func:`cell_key`): a stored cell with this key
        is not recomputed.
    seed : int
        The cell's 32-bit seed (:func:`cell_seed`).
    dataset : str
        The dataset's label.
    dataset_index : int
        Index of the dataset spec in :attr:`Experiment.datasets`.
    trial : str
        The trial's :attr:`~segpose.data.Trial.name`.
    trial_id : str
        First component of the cell name: the dataset label, or
        ``dataset.label:trial.name`` when the dataset yields several trials.
    cluster : str
        The cluster estimated (``"*"`` when the dataset failed to load).
    prefilter : str
        The prefilter's label.
    prefilter_index : int
        Index of the prefilter spec in :attr:`Experiment.prefilters`.
    estimator : str
        The estimator's label.
    estimator_index : int
        Index of the estimator spec in :attr:`Experiment.estimators`.
    """

    name: str
    key: str
    seed: int
    dataset: str  # dataset label
    dataset_index: int  # index in Experiment.datasets
    trial: str  # Trial.name
    trial_id: str  # first component of the cell name
    cluster: str
    prefilter: str  # label
    prefilter_index: int
    estimator: str  # label
    estimator_index: int

    @property
    def method(self) -> str:
        """``prefilter/estimator``: the method the cell evaluates."""
        return f"{self.prefilter}/{self.estimator}"

    @property
    def unit(self) -> str:
        """``trial_id/cluster``: the cells of one unit are compared with each other."""
        return f"{self.trial_id}/{self.cluster}"


def _canonical(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        return format_value(value)  # 6 and 6.0 are the same parameter value
    return repr(value)


@lru_cache(maxsize=256)
def _content_hash(path: str) -> str:
    """SHA-256 of a file, or of a folder's files (relative names and contents), or "missing"."""
    p = Path(path)
    if not p.exists():
        return "missing"
    h = hashlib.sha256()
    files = sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
    for f in files:
        h.update(str(f.relative_to(p) if p.is_dir() else f.name).encode())
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()


def spec_fingerprint(spec: PluginSpec) -> dict[str, Any]:
    """Return what of a plugin spec enters the cell key: plugin, parameters, version, data files.

    Parameters
    ----------
    spec : PluginSpec
        A dataset, prefilter or estimator spec of the experiment.

    Returns
    -------
    dict
        ``plugin`` (registry name), ``params`` (the parameters as written, in a
        canonical form: keys sorted, ``6`` and ``6.0`` alike), ``version`` (the
        plugin's version, ``"?"`` if unknown) and, for a dataset, ``files``: the
        SHA-256 of each existing file or folder named by a path parameter
        (``path``, ``truth``).
    """
    versions = get_registry().versions()
    out: dict[str, Any] = {
        "plugin": spec.plugin,
        "params": _canonical(spec.params),
        "version": versions.get(f"{spec.kind}/{spec.plugin}", "?"),
    }
    if spec.kind == "dataset":
        out["files"] = {
            n: _content_hash(str(spec.resolved[n]))
            for n in PATH_PARAMS
            if isinstance(spec.resolved.get(n), str) and Path(spec.resolved[n]).exists()
        }
    return out


def cell_key(
    name: str, experiment: Experiment, ds: PluginSpec, pf: PluginSpec, est: PluginSpec
) -> str:
    """Return the hex key of a cell: hash of its name, parameters and versions.

    Parameters
    ----------
    name : str
        The cell's name.
    experiment : Experiment
        The experiment (its analysis settings ``reference_frame`` and ``periods`` and
        its ``seed`` enter the key).
    ds : PluginSpec
        The cell's dataset spec.
    pf : PluginSpec
        The cell's prefilter spec.
    est : PluginSpec
        The cell's estimator spec.

    Returns
    -------
    str
        The first 32 hex digits of the SHA-256 of the canonical JSON of the name,
        segpose's version, the three :func:`spec_fingerprint` and the settings
        (see the module docstring).
    """
    payload = {
        "name": name,
        "segpose": __version__,
        "dataset": spec_fingerprint(ds),
        "prefilter": spec_fingerprint(pf),
        "estimator": spec_fingerprint(est),
        "analysis": {"reference_frame": experiment.reference_frame, "periods": experiment.periods},
        "seed": experiment.seed,
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def trial_ids(dataset: PluginSpec | str, trials: Sequence[Trial]) -> list[str]:
    """Return the trial component of the cell names of ``trials`` (one per trial).

    Parameters
    ----------
    dataset : PluginSpec or str
        The dataset's spec or its label.
    trials : sequence of Trial
        The trials the dataset yielded.

    Returns
    -------
    list of str
        ``[label]`` for a single trial, else ``"<label>:<trial.name>"`` for each trial,
        in order.
    """
    label = dataset if isinstance(dataset, str) else dataset.label
    if len(trials) == 1:
        return [label]
    return [f"{label}:{t.name}" for t in trials]


def plan_cells(
    experiment: Experiment, trials: Sequence[Sequence[Trial] | BaseException]
) -> tuple[list[Cell], dict[tuple[int, int], list[Cell]]]:
    """Plan every cell of ``experiment``, in a deterministic order.

    Parameters
    ----------
    experiment : Experiment
        The validated experiment.
    trials : sequence
        For each dataset spec (same order), its trials, or the exception its
        ``trials()`` raised (its cells are then planned with cluster ``*`` and fail).

    Returns
    -------
    cells : list of Cell
        Order: dataset, trial, cluster, prefilter, estimator.
    groups : dict
        ``(dataset_index, trial_index)`` → cells of that trial (all prefilters).

    Raises
    ------
    ExperimentError
        If a requested cluster is missing from a trial, or two cells get the same name.
    """
    cells: list[Cell] = []
    groups: dict[tuple[int, int], list[Cell]] = {}
    seen: dict[str, str] = {}
    for di, ds in enumerate(experiment.datasets):
        got = trials[di]
        if isinstance(got, BaseException):
            units: list[tuple[int, str, str, str]] = [(0, ds.label, ds.label, "*")]
        else:
            ids = trial_ids(ds, got)
            units = []
            for ti, (trial, tid) in enumerate(zip(got, ids)):
                wanted = ds.clusters if ds.clusters is not None else tuple(trial.clusters)
                for c in wanted:
                    if c not in trial.clusters:
                        raise ExperimentError(
                            f"{experiment.path}: {ds.key}.clusters: trial {trial.name!r} has no "
                            f"cluster {c!r}; it defines {sorted(trial.clusters)}"
                        )
                    units.append((ti, trial.name, tid, c))
        for ti, tname, tid, cluster in units:
            for pi, pf in enumerate(experiment.prefilters):
                for ei, est in enumerate(experiment.estimators):
                    name = f"{tid}/{cluster}/{pf.label}/{est.label}"
                    if name in seen:
                        raise ExperimentError(
                            f"{experiment.path}: {ds.key}: cell {name!r} is planned twice "
                            f"(also by {seen[name]}); give the datasets distinct parameters"
                        )
                    seen[name] = ds.key
                    cell = Cell(
                        name=name,
                        key=cell_key(name, experiment, ds, pf, est),
                        seed=cell_seed(experiment.seed, name),
                        dataset=ds.label,
                        dataset_index=di,
                        trial=tname,
                        trial_id=tid,
                        cluster=cluster,
                        prefilter=pf.label,
                        prefilter_index=pi,
                        estimator=est.label,
                        estimator_index=ei,
                    )
                    cells.append(cell)
                    groups.setdefault((di, ti), []).append(cell)
    return cells, groups
