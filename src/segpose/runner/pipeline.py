"""Computing cells: one prefiltered trial shared by all its estimators.

The unit of work sent to an executor is a :class:`GroupTask`: one trial and one
prefilter with every (cluster, estimator) cell still to compute. The prefilter runs
once on all the trial's markers; each estimator then sees its cluster of the
prefiltered markers.

Notes
-----
The angle convention: where the truth is an angle ``θ(t)`` about a lab axis ``a``
(the pendulum's encoder), the estimated angle is measured, as in the paper
(section 2.1: the rotation "multiplied by the rotation ... in the rest position"),
from a reference frame ``r``::

    θ_est(t) = θ(r) + planar_angle(R(t) · R(r)ᵀ, a)

where ``R`` is the estimator's rotation and ``r`` the experiment's
``reference_frame`` (default: the first frame where both the pose and the truth
are defined). ``R(t)·R(r)ᵀ`` is the cluster's lab-frame rotation since frame
``r`` whatever reference configuration the estimator chose, so every estimator is
measured the same way. Where the truth is a bone pose, the cluster pose becomes
a bone pose with :func:`segpose.kinematics.bone_pose` (calibrated at the same
frame) and is scored with :func:`segpose.analysis.pose_errors`.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import os
import sys
import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..data import PoseSeries, Trial
from ..errors import DataError, SegposeError
from ..registry import get_registry
from .cells import Cell, derive_seed

#: Summary columns every cell has (NaN where they do not apply).
ANGLE_MEASURES = (
    "rms_deg",
    "max_err_deg",
    "lag_ms",
    "e_pct_max_mean",
    "e_pct_min_mean",
    "s_max_hz",
    "s_min_hz",
    "n_max",
    "n_min",
    "smoothness_deg",
    "hf_power_ratio",
)
POSE_MEASURES = (
    "orientation_rms_deg",
    "orientation_max_deg",
    "position_rms_mm",
    "position_max_mm",
)

_LOADED: set[tuple[int, str]] = set()


_CONTROLLER: tuple[int, Any] | None = None


def single_threaded() -> contextlib.AbstractContextManager[Any]:
    """Limit BLAS/OpenMP to one thread (threadpoolctl), on every executor alike.

    N workers then use N cores instead of oversubscribing them, and every executor runs
    the linear algebra with the same thread count, one condition of bit-identical
    results. A no-op when threadpoolctl is not installed. The library discovery (about
    2 ms, once per group before) is cached per process and redone only after new
    modules were imported (they may have loaded another native library).

    Returns
    -------
    contextlib.AbstractContextManager
        A context manager: inside its ``with`` block the native thread pools are
        limited to one thread (a :func:`contextlib.nullcontext` without threadpoolctl).
    """
    global _CONTROLLER
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - optional
        return contextlib.nullcontext()
    if _CONTROLLER is None or _CONTROLLER[0] != len(sys.modules):
        _CONTROLLER = (len(sys.modules), ThreadpoolController())
    return _CONTROLLER[1].limit(limits=1)  # type: ignore[no-any-return]


def load_plugin_module(spec: str) -> Any:
    """Import a plugin module (a dotted name, or a path to a ``.py`` file) and register it.

    Used by ``segpose run --plugin`` for local, unpublished plugins; idempotent.

    Parameters
    ----------
    spec : str
        A dotted module name (imported from ``sys.path``, then from the current
        directory), or a path to a ``.py`` file (anything ending in ``.py`` or holding
        a path separator), imported under its stem.

    Returns
    -------
    module
        The imported module, whose plugins are now registered (origin ``spec``).

    Raises
    ------
    PluginError
        If the named module cannot be imported.
    DataError
        If the ``.py`` file cannot be imported.
    """
    if spec.endswith(".py") or "/" in spec or "\\" in spec:
        path = Path(spec).resolve()
        name = path.stem
        module = sys.modules.get(name)
        if module is None or getattr(module, "__file__", None) != str(path):
            s = importlib.util.spec_from_file_location(name, path)
            if s is None or s.loader is None:
                raise DataError("cannot import plugin file", source=str(path))
            module = importlib.util.module_from_spec(s)
            sys.modules[name] = module
            s.loader.exec_module(module)
    else:
        try:
            try:
                module = importlib.import_module(spec)
            except ImportError:
                # ``segpose`` (a console script) does not put the current folder on sys.path;
                # a local plugin module is usually there (workers inherit sys.path).
                if os.getcwd() in sys.path:
                    raise
                sys.path.insert(0, os.getcwd())
                module = importlib.import_module(spec)
        except ImportError as exc:
            from ..errors import PluginError

            raise PluginError(f"--plugin {spec}: cannot import the module: {exc}") from None
    get_registry().register_module(module, origin=spec)
    return module


def ensure_plugins(modules: tuple[str, ...]) -> None:
    """Register the local plugin modules in this process (workers call it before each task).

    Parameters
    ----------
    modules : tuple of str
        Plugin module specs (see :func:`load_plugin_module`); each is loaded once per
        process and registry (again after the registry is reset).
    """
    reg = id(get_registry())  # a reset registry (reset_registry) needs the modules again
    for m in modules:
        if (reg, m) not in _LOADED:
            load_plugin_module(m)
            _LOADED.add((reg, m))


@dataclass(frozen=True)
class Settings:
    """Analysis settings shared by every cell of an experiment.

    Parameters
    ----------
    reference_frame : int or None, default None
        The experiment's ``reference_frame``: the frame the estimated angle and the
        bone calibration are measured from; None: the first frame where the pose and
        every truth of the cell are defined.
    periods : {"centred", "consecutive"}, default "centred"
        The reading of eq. 8.
    plugin_modules : tuple of str, default ()
        Local plugin modules each worker registers before a task.
    """

    reference_frame: int | None = None
    periods: str = "centred"
    plugin_modules: tuple[str, ...] = ()


@dataclass(frozen=True)
class CellJob:
    """One cell of a group: the cell and its estimator (plugin name and parameters).

    Parameters
    ----------
    cell : Cell
        The cell to compute.
    estimator : str
        The estimator's registry name.
    estimator_params : dict
        Its parameters (the spec's resolved parameters).
    """

    cell: Cell
    estimator: str
    estimator_params: dict[str, Any]


@dataclass(frozen=True)
class GroupTask:
    """One trial × one prefilter, with the cells to compute on the prefiltered trial.

    Parameters
    ----------
    trial : Trial
        The trial, as the dataset generated it.
    prefilter : str
        The prefilter's registry name.
    prefilter_params : dict
        Its parameters.
    jobs : tuple of CellJob
        The cells of this trial and prefilter still to compute.
    settings : Settings
        The experiment's analysis settings.
    seed : int
        Seed of NumPy's global generator for the prefilter run (:func:`group_seed`).
    """

    trial: Trial
    prefilter: str
    prefilter_params: dict[str, Any]
    jobs: tuple[CellJob, ...]
    settings: Settings
    seed: int


@dataclass
class CellOutcome:
    """The result of one cell: status, scalar measures, apexes and series.

    Parameters
    ----------
    cell : Cell
        The cell.
    status : {"ok", "failed"}
        Whether the cell was computed.
    error : str, default ""
        A failure's message (``"<where>: <ExceptionType>: <message>"``).
    seconds : float, default 0.0
        Numerical work of the cell (estimator and analysis), s.
    prefilter_seconds : float, default 0.0
        Time of the group's prefilter run, s (shared by its cells).
    summary : dict of str to float, default {}
        Scalar measures: :data:`ANGLE_MEASURES`, :data:`POSE_MEASURES` (NaN where they
        do not apply), ``n_frames``, ``n_valid_frames``, ``reference_frame`` and the
        other summary entries of :func:`segpose.analysis.compare_angle`.
    apexes : pandas.DataFrame or None, default None
        The per-true-apex table of the angle comparison (columns
        :data:`~segpose.analysis.APEX_COLUMNS`), None without an angle truth.
    series : mapping of str to ndarray or None, default None
        Column name → (T,) array: ``time_s`` and, where they apply, ``true_deg``,
        ``est_deg``, ``orientation_err_deg``, ``position_err_mm`` and the bone and
        true quaternion columns.
    detail : str, default ""
        The traceback of a failure that is not a segpose error, for the log.
    """

    cell: Cell
    status: str  # "ok" or "failed"
    error: str = ""
    seconds: float = 0.0
    prefilter_seconds: float = 0.0
    summary: dict[str, float] = field(default_factory=dict)
    apexes: pd.DataFrame | None = None
    # column name -> (T,) array; a plain dict (a DataFrame cost ~4 ms per 30 s cell to build)
    series: Mapping[str, np.ndarray] | None = None
    detail: str = ""  # traceback of a failure, for the log


def load_trials(plugin: str, params: dict[str, Any], settings: Settings) -> list[Trial]:
    """Generate all trials of one dataset spec (run on a worker; any exception propagates).

    Parameters
    ----------
    plugin : str
        The dataset's registry name.
    params : dict
        Its resolved parameters.
    settings : Settings
        The analysis settings (their ``plugin_modules`` are registered first).

    Returns
    -------
    list of Trial
        The dataset's trials, in the order it yields them.
    """
    ensure_plugins(settings.plugin_modules)
    ds = get_registry().create("dataset", plugin, **params)
    with single_threaded():
        return list(ds.trials())  # type: ignore[attr-defined]


@dataclass(frozen=True)
class LoadTask:
    """One dataset spec to generate, and how to analyse its trials' truth signals.

    ``label`` and ``key_base`` name and key its trials (:mod:`segpose.runner.signals`);
    trials whose key is in ``skip`` (already stored) are not analysed again.

    Parameters
    ----------
    plugin : str
        The dataset's registry name.
    params : dict
        Its resolved parameters.
    settings : Settings
        The analysis settings (``periods`` is the eq. 8 reading of the analyses).
    label : str
        The dataset's label.
    key_base : str
        :func:`~segpose.runner.signals.trial_key_base` of the dataset spec.
    skip : frozenset of str, default frozenset()
        Trial keys already stored.
    """

    plugin: str
    params: dict[str, Any]
    settings: Settings
    label: str
    key_base: str
    skip: frozenset[str] = frozenset()


@dataclass
class LoadResult:
    """The trials of one dataset spec and the new records of their truth signals.

    Parameters
    ----------
    trials : list of Trial
        The dataset's trials.
    records : list of dict
        One record per trial not skipped: ``key``, ``trial_id``, ``dataset`` and the
        entries of :func:`~segpose.runner.signals.analyse_trial`.
    seconds : float, default 0.0
        Time of the generation and signal analysis (numerical work), s.
    """

    trials: list[Trial]
    records: list[dict[str, Any]]
    seconds: float = 0.0  # generation and signal analysis (numerical work)


def load_and_analyse(task: LoadTask) -> LoadResult:
    """Generate the trials of ``task`` and analyse every truth signal of each, once.

    Parameters
    ----------
    task : LoadTask
        The dataset spec and how to key its trials.

    Returns
    -------
    LoadResult
        The trials and the records of those whose key is not in ``task.skip``.
    """
    from .cells import trial_ids
    from .signals import analyse_trial, trial_key

    t0 = time.perf_counter()
    trials = load_trials(task.plugin, task.params, task.settings)
    records = []
    with single_threaded():
        for trial, tid in zip(trials, trial_ids(task.label, trials)):
            key = trial_key(task.key_base, tid)
            if key in task.skip:
                continue
            rec = analyse_trial(trial, task.settings.periods)
            records.append({"key": key, "trial_id": tid, "dataset": task.label, **rec})
    return LoadResult(trials, records, time.perf_counter() - t0)


def _reference_frame(valid: np.ndarray, requested: int | None, source: str | None) -> int:
    if requested is not None:
        if requested >= valid.size or not valid[requested]:
            raise DataError(
                "the reference frame has no pose or no truth", source=source, frame=requested
            )
        return requested
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        raise DataError("no frame has both an estimated pose and a truth", source=source)
    return int(idx[0])


def estimated_angle(
    pose: PoseSeries, truth_deg: np.ndarray, axis: np.ndarray, reference_frame: int | None = None
) -> tuple[np.ndarray, int]:
    """Compute the estimated angle series and the reference frame used (see the module docs).

    Parameters
    ----------
    pose : PoseSeries
        The estimator's output for the cluster, T frames.
    truth_deg : ndarray, shape (T,)
        The true angle θ(t), deg, NaN where missing.
    axis : ndarray, shape (3,)
        The lab axis the angle is measured about (unit vector, right-hand rule).
    reference_frame : int, optional
        The reference frame ``r``; default: the first frame where both the pose and
        the truth are defined.

    Returns
    -------
    angle_deg : ndarray, shape (T,)
        The estimated angle θ_est(t) = θ(r) + planar_angle(R(t) · R(r)ᵀ, a), deg, NaN
        where the pose is undefined.
    reference_frame : int
        The frame ``r`` used.

    Raises
    ------
    DataError
        If the requested frame has no pose or no truth, or no frame has both.
    """
    from ..kinematics import planar_angle

    valid = pose.valid & np.isfinite(truth_deg)
    ref = _reference_frame(valid, reference_frame, None)
    rel = np.einsum("tij,kj->tik", pose.rotations, pose.rotations[ref])
    rad = np.asarray(planar_angle(rel, axis), dtype=np.float64)
    # Subtract the value at ``ref`` (0 up to unwrapping turns) so the angle is exactly θ(r) there.
    return truth_deg[ref] + np.degrees(rad - rad[ref]), ref


def _scalar(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def compute_cell(
    trial: Trial,
    prefiltered: Trial,
    job: CellJob,
    settings: Settings,
    cache: dict[Any, Any] | None = None,
) -> CellOutcome:
    """Estimate one cluster's pose and score it against the trial's truth.

    The outcome's ``seconds`` is the numerical work: the estimator and the analysis
    (:mod:`segpose.analysis`, :mod:`segpose.kinematics`), not the bookkeeping.
    Raises whatever the plugins or the analysis raise (the caller records it).

    Parameters
    ----------
    trial : Trial
        The trial as generated: its truth is the reference.
    prefiltered : Trial
        The same trial with the prefiltered markers: the estimator sees the cell's
        cluster of these.
    job : CellJob
        The cell and its estimator.
    settings : Settings
        The reference frame and eq. 8 reading.
    cache : dict, optional
        One dict per group that keeps what does not depend on the estimate (the true
        poses' quaternion columns) across the group's cells; default: a new one.

    Returns
    -------
    CellOutcome
        Status ``ok``, with the summary measures, the apexes (angle truth) and the
        series.

    Raises
    ------
    DataError
        If the estimator returns no valid pose, or no usable reference frame exists.
    """
    from ..analysis import compare_angle, pose_errors
    from ..kinematics import bone_pose
    from .joints import BONE_Q, TRUE_Q, quaternion_columns

    cache = {} if cache is None else cache
    cell = job.cell
    estimator = get_registry().create("estimator", job.estimator, **job.estimator_params)
    markers = prefiltered.cluster(cell.cluster)
    t0 = time.perf_counter()
    pose = estimator.estimate(markers)  # type: ignore[attr-defined]
    numerical = time.perf_counter() - t0
    valid = pose.valid  # a property that scans every rotation: read once
    if not valid.any():
        raise DataError("no usable frame: the estimator returned no pose", source=markers.source)
    time_s = markers.time
    summary: dict[str, float] = dict.fromkeys(ANGLE_MEASURES + POSE_MEASURES, float("nan"))
    summary["n_frames"] = float(pose.n_frames)
    summary["n_valid_frames"] = float(valid.sum())
    series: dict[str, np.ndarray] = {"time_s": time_s}
    apexes = None
    truth = trial.truth
    has_angle = truth.angle_deg is not None and truth.angle_axis is not None
    true_pose = truth.poses.get(cell.cluster)
    t0 = time.perf_counter()
    # One reference frame for the angle and the bone calibration: the requested one, or the
    # first frame where the pose and every truth of this cell are defined.
    usable = valid.copy()
    if has_angle:
        usable &= np.isfinite(np.asarray(truth.angle_deg))
    if true_pose is not None:
        usable &= true_pose.valid
    ref = _reference_frame(usable, settings.reference_frame, markers.source)
    summary["reference_frame"] = float(ref)
    if has_angle:
        assert truth.angle_deg is not None and truth.angle_axis is not None
        est_deg, _ = estimated_angle(pose, truth.angle_deg, truth.angle_axis, ref)
        cmp = compare_angle(time_s, truth.angle_deg, est_deg, periods=settings.periods)
        for k, v in cmp.summary.items():
            summary[k] = _scalar(v)
        apexes = cmp.apexes.reset_index(drop=True)
        series["true_deg"] = truth.angle_deg
        series["est_deg"] = est_deg
    bone = None
    if true_pose is not None:
        bone = bone_pose(pose, true_pose, reference_frame=ref)
        errs = pose_errors(true_pose, bone)
        o = np.asarray(errs["orientation_err_deg"], dtype=float)
        p = np.asarray(errs["position_err_mm"], dtype=float)
        if np.isfinite(o).any():
            summary["orientation_rms_deg"] = float(np.sqrt(np.nanmean(o**2)))
            summary["orientation_max_deg"] = float(np.nanmax(o))
        if np.isfinite(p).any():
            summary["position_rms_mm"] = float(np.sqrt(np.nanmean(p**2)))
            summary["position_max_mm"] = float(np.nanmax(p))
        series["orientation_err_deg"] = o
        series["position_err_mm"] = p
    numerical += time.perf_counter() - t0
    if true_pose is not None and bone is not None:
        # the bone rotations themselves, for joint angles between clusters (see joints.py);
        # the truth's are the same for every cell of the group: converted once
        series.update(quaternion_columns(bone.rotations, BONE_Q))
        qkey = ("true_q", id(true_pose))
        if qkey not in cache:
            cache[qkey] = (true_pose, quaternion_columns(true_pose.rotations, TRUE_Q))
        series.update(cache[qkey][1])
    return CellOutcome(cell, "ok", seconds=numerical, summary=summary, apexes=apexes, series=series)


def _failed(cell: Cell, exc: BaseException, seconds: float = 0.0, where: str = "") -> CellOutcome:
    msg = f"{type(exc).__name__}: {exc}"
    if where:
        msg = f"{where}: {msg}"
    detail = "" if isinstance(exc, SegposeError) else traceback.format_exc()
    return CellOutcome(cell, "failed", error=msg, seconds=seconds, detail=detail)


def run_group(task: GroupTask) -> list[CellOutcome]:
    """Compute every cell of ``task``, single-threaded.

    The prefilter runs once (NumPy's global generator seeded with ``task.seed``), then
    each cell with the generator seeded from the cell's seed, so a plugin that
    (wrongly) draws from it still gives the same result on every executor.

    Parameters
    ----------
    task : GroupTask
        One trial × one prefilter and the cells to compute.

    Returns
    -------
    list of CellOutcome
        One outcome per job, in order; a failure (of the prefilter: every cell) is
        recorded in its outcome, never raised.
    """
    with single_threaded():
        return _run_group(task)


def _run_group(task: GroupTask) -> list[CellOutcome]:
    """Compute every cell of ``task``; a failure is recorded in its cell, never raised.

    Each cell runs with NumPy's global generator seeded from the cell's seed, so a
    plugin that (wrongly) draws from it still gives the same result on every executor.
    """
    ensure_plugins(task.settings.plugin_modules)
    t0 = time.perf_counter()
    try:
        np.random.seed(task.seed)  # noqa: NPY002 - seeds sloppy plugins too
        pf = get_registry().create("prefilter", task.prefilter, **task.prefilter_params)
        prefiltered = task.trial.with_markers(pf.apply(task.trial.markers))  # type: ignore[attr-defined]
    except Exception as exc:
        return [_failed(j.cell, exc, 0.0, f"prefilter {j.cell.prefilter}") for j in task.jobs]
    pf_seconds = time.perf_counter() - t0
    out: list[CellOutcome] = []
    cache: dict[Any, Any] = {}
    for job in task.jobs:
        t1 = time.perf_counter()
        try:
            np.random.seed(job.cell.seed)  # noqa: NPY002
            res = compute_cell(task.trial, prefiltered, job, task.settings, cache)
        except Exception as exc:
            res = _failed(job.cell, exc, time.perf_counter() - t1)
        res.prefilter_seconds = pf_seconds
        out.append(res)
    return out


def group_seed(experiment_seed: int, trial_id: str, prefilter: str) -> int:
    """Return the seed of a (trial, prefilter) group's prefilter run.

    Parameters
    ----------
    experiment_seed : int
        The experiment's seed.
    trial_id : str
        The trial component of the group's cell names.
    prefilter : str
        The prefilter's label.

    Returns
    -------
    int
        ``derive_seed(experiment_seed, "group\\x00<trial_id>\\x00<prefilter>")``, 32 bits.
    """
    return derive_seed(experiment_seed, f"group\x00{trial_id}\x00{prefilter}")
