"""Running an experiment: plan → compute → store, then the tables and the report.

:func:`run_experiment` is the orchestration only: it loads the trials and plans the cells
(:mod:`segpose.plan`), sends what the store does not hold yet to an executor
(:mod:`segpose.compute`), stores each outcome as it arrives (:mod:`segpose.store`), and
builds the tables and report from the store (:mod:`segpose.report`).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..compute import (
    ERROR,
    PART,
    CellJob,
    Executor,
    GroupTask,
    LoadResult,
    LoadTask,
    Settings,
    handle_signals,
    iter_group,
    load_and_analyse,
    make_executor,
    requested,
)
from ..compute.executors import ExecutorError
from ..compute.limits import (
    DEFAULT_CELL_TIMEOUT_S,
    DEFAULT_LOAD_TIMEOUT_S,
    limit_or_default,
    watchdog_s,
)
from ..compute.slurm import SlurmExecutor
from ..data import Trial, UnreadableTrial
from ..errors import SegposeError
from ..plan import (
    Cell,
    Experiment,
    count_cells,
    group_seed,
    plan_cells,
    spec_fingerprint,
    trial_ids,
    trial_key,
    trial_key_base,
)
from ..plan.executor_options import executor_options
from ..plan.experiment import check_cell_count
from ..report import build_report, build_tables
from ..report.figure_sets import start_drawing_processes
from ..store import (
    CellOutcome,
    CellStore,
    OutputLock,
    TrialStore,
    atomic_write_text,
    make_folder,
    remove_stale_temporaries,
    write_manifest,
    write_plan,
)
from .manifest import build_manifest

#: Called after each stored cell with (outcome, cells done, cells total).
Progress = Callable[[CellOutcome, int, int], None]
#: Called once the trials are loaded, before any cell runs (see runner.validate.check_trials).
Check = Callable[[Experiment, list[list[Trial | UnreadableTrial] | BaseException]], None]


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


class RunInterrupted(SegposeError):
    """A run stopped by SIGINT (Ctrl-C) or SIGTERM; every finished cell is stored.

    Parameters
    ----------
    result : RunResult
        What the run did until it stopped.
    signum : int
        The signal received.
    """

    def __init__(self, result: RunResult, signum: int) -> None:
        self.result = result
        self.signum = signum
        stored = result.skipped + result.computed
        super().__init__(
            f"interrupted ({signal.Signals(signum).name}): {stored} of {len(result.cells)} "
            f"cells stored in {result.out} ({len(result.failed)} failed); run the same "
            "command again to resume"
        )


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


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
    check: Check | None = None,
    cell_timeout_s: float | None = None,
    load_timeout_s: float | None = None,
    wait_for_lock: bool = False,
    **worker_limits: Any,
) -> RunResult:
    """Run ``experiment`` into the directory ``out`` and write its tables (and report).

    ``out`` is locked for the run. SIGINT and SIGTERM end every process of the run and
    raise :class:`RunInterrupted`; the stored cells are kept and the same call resumes.

    Parameters
    ----------
    experiment : Experiment
        A validated experiment (:func:`~segpose.plan.load_experiment`).
    out : path-like
        Output directory (created); cells stored there with the same key are skipped.
    executor : {"serial", "local", "dask", "slurm"} or Executor
        Where cells run (:mod:`segpose.compute.executors`; ``slurm``: the file's ``[executor]``
        table, :mod:`segpose.compute.slurm`); an instance is used as given.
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
        Also build ``report.md`` (tables, figures).
    check : callable, optional
        ``check(experiment, trials)`` after loading, before any cell (may raise).
    cell_timeout_s, load_timeout_s : float, optional
        Limits of each cell (and prefilter run) and dataset load, s; default: the file's, else
        600 and 3600 (:mod:`segpose.compute.limits`). A cell over it fails, its group goes on.
    wait_for_lock : bool, default False
        Wait for another run holding ``out`` to finish (default: fail).
    **worker_limits
        ``max_tasks_per_worker`` and ``max_worker_memory_mb`` of the worker processes.

    Returns
    -------
    RunResult
        The planned cells, the numbers computed and skipped, the failures, the wall
        time. ``out`` then holds the plan, manifest, store, tables (docs/runner.md) and,
        with ``report``, the report.

    Raises
    ------
    RunInterrupted
        After SIGINT or SIGTERM.
    OutputDirError
        If another run holds ``out``, or a file cannot be written there.
    """
    t0, out = time.perf_counter(), Path(out)
    make_folder(out)
    settings = _settings(experiment, plugin_modules, cell_timeout_s, load_timeout_s)
    result = RunResult(out, [])
    with OutputLock(out, wait=wait_for_lock), handle_signals():
        remove_stale_temporaries(out)
        if not isinstance(executor, Executor):
            executor = _executor(executor, experiment, out, workers, scheduler, worker_limits)
        try:
            _locked_run(executor, experiment, settings, result, force, progress, report, t0, check)
        except KeyboardInterrupt:
            raise RunInterrupted(result, requested() or signal.SIGINT) from None
    return result


def _executor(
    name: str,
    experiment: Experiment,
    out: Path,
    workers: int | None,
    scheduler: str | None,
    limits: dict[str, Any],
) -> Executor:
    """The executor called ``name``; SLURM's keeps its jobs' files under ``out`` and takes
    the experiment's ``[executor]`` options."""
    if name == "slurm":
        opts = executor_options(experiment.text, experiment.path)
        return SlurmExecutor(out / opts.folder, opts, **limits)
    return make_executor(name, workers, scheduler, **limits)


def _settings(
    experiment: Experiment,
    plugin_modules: Sequence[str],
    cell_timeout_s: float | None,
    load_timeout_s: float | None,
) -> Settings:
    """The analysis settings of the run; a time limit given overrides the experiment's, which
    overrides the default (:mod:`segpose.compute.limits`: every run is bounded)."""
    return Settings(
        experiment.periods,
        tuple(plugin_modules),
        limit_or_default(cell_timeout_s, experiment.cell_timeout_s, DEFAULT_CELL_TIMEOUT_S),
        limit_or_default(load_timeout_s, experiment.load_timeout_s, DEFAULT_LOAD_TIMEOUT_S),
    )


def _locked_run(
    exe_obj: Executor,
    experiment: Experiment,
    settings: Settings,
    result: RunResult,
    force: bool,
    progress: Progress | None,
    report: bool,
    t0: float,
    check: Check | None = None,
) -> None:
    """The run, once the output directory is locked: cells, tables, manifest, report."""
    started = _now()
    out = result.out
    store = CellStore(out, damaged="ignore")  # a damaged record is recomputed
    with exe_obj as exe:
        loaded = _run_cells(exe, experiment, settings, out, store, result, force, progress, check)
        executor_info = exe.describe()
    result.seconds = time.perf_counter() - t0
    plugin_modules = settings.plugin_modules
    if report:
        # the report's drawing processes import matplotlib (about 2 s) on the core that the
        # single-threaded statistics of the tables leave idle
        start_drawing_processes()
    _write_outputs(out, experiment, store, result, started, loaded, executor_info, plugin_modules)
    if report:
        build_report(out)


def _run_cells(
    exe: Executor,
    experiment: Experiment,
    settings: Settings,
    out: Path,
    store: CellStore,
    result: RunResult,
    force: bool,
    progress: Progress | None,
    check: Check | None = None,
) -> _Loaded:
    """Load the trials, plan and write the plan, then compute and store every cell to do."""
    loaded = _load(exe, experiment, settings, out, force, check)
    n = count_cells(experiment, loaded.trials)
    check_cell_count(n, experiment.max_cells, experiment.path, "")
    cells, groups = plan_cells(experiment, loaded.trials)
    result.cells = cells
    write_plan(out, experiment, cells, loaded.planned(experiment))
    atomic_write_text(out / "experiment.toml", experiment.text)
    for rec in loaded.records:  # the truth signals' analyses, one record per trial
        TrialStore(out).write(rec)
    recorder = _Recorder(store, result, force, progress)
    tasks = _group_tasks(experiment, settings, groups, loaded.trials, recorder)
    _compute(exe, tasks, recorder, watchdog_s(settings.cell_timeout_s))
    return loaded


def _compute(
    exe: Executor, tasks: list[GroupTask], recorder: _Recorder, watchdog_s: float | None
) -> None:
    """Run the groups, storing each cell as it arrives; after a worker's death or time-out,
    fail the cell it was computing and run the rest of its group again."""
    pending = tasks
    while pending:
        retry: list[GroupTask] = []
        received: dict[int, set[str]] = {}
        prefiltered: set[int] = set()
        for i, kind, value in exe.map_parts(iter_group, pending, watchdog_s):
            if kind == PART:
                if isinstance(value, CellOutcome):
                    recorder.record(value)
                    received.setdefault(i, set()).add(value.cell.key)
                else:  # the prefilter has run
                    prefiltered.add(i)
            elif kind == ERROR:
                got = received.pop(i, set())
                retry += _after_failure(pending[i], got, i in prefiltered, value, recorder)
                prefiltered.discard(i)
            else:
                received.pop(i, None)
                prefiltered.discard(i)
        pending = retry


def _after_failure(
    task: GroupTask, got: set[str], prefiltered: bool, exc: BaseException, recorder: _Recorder
) -> list[GroupTask]:
    """Record the cells a lost group did not return; return what is left to run again."""
    left = [j for j in task.jobs if j.cell.key not in got]
    if not left:
        return []
    reason = str(exc) if isinstance(exc, SegposeError) else f"{type(exc).__name__}: {exc}"
    if isinstance(exc, ExecutorError):  # the cluster lost the job: no plugin is the culprit
        for j in left:
            recorder.record(CellOutcome(j.cell, "failed", error=reason))
        return []
    if not prefiltered:  # lost before or in the prefilter: it is the culprit
        for o in _failed_outcomes(left, exc, f"prefilter {left[0].cell.prefilter}"):
            recorder.record(o)
        return []
    culprit = left[0]
    recorder.record(
        CellOutcome(
            culprit.cell,
            "failed",
            error=f"estimator {culprit.cell.estimator}: {reason} while computing this cell",
        )
    )
    return [dataclasses.replace(task, jobs=tuple(left[1:]))] if len(left) > 1 else []


def _write_outputs(
    out: Path,
    experiment: Experiment,
    store: CellStore,
    result: RunResult,
    started: str,
    loaded: _Loaded,
    executor_info: dict[str, Any],
    plugin_modules: Sequence[str],
) -> None:
    """Rebuild the tables from the store, then write the manifest with the run's timings."""
    t_tables = time.perf_counter()
    _, _, comparisons = build_tables(out, store)
    timings = {
        "started": started,
        "finished": _now(),
        "wall_seconds": result.seconds,
        "load_seconds": loaded.seconds,
        "load_work_seconds": loaded.work_seconds,
        "tables_seconds": time.perf_counter() - t_tables,
        "comparison_work_seconds": float(comparisons.attrs.get("work_seconds", 0.0)),
        "cells": len(result.cells),
        "computed": result.computed,
        "skipped": result.skipped,
        "failed": len(result.failed),
    }
    manifest = build_manifest(experiment, timings, executor_info, plugin_modules)
    # what the readers' plausibility check found in the trials analysed by this run (the
    # data are never changed; trials/<key>.json keeps every finding)
    manifest["plausibility"] = {
        rec["trial_id"]: rec["plausibility"][:20]
        for rec in loaded.records
        if rec.get("plausibility")
    }
    write_manifest(out, manifest)


@dataclass
class _Loaded:
    """Every dataset spec's trials (or the exception it raised) and their truth records."""

    trials: list[list[Trial | UnreadableTrial] | BaseException]
    bases: list[str]
    records: list[dict[str, Any]]
    seconds: float
    work_seconds: float

    def planned(self, experiment: Experiment) -> list[dict[str, Any]]:
        """One plan record per loaded trial: id, dataset index and label, name, key."""
        return [
            {
                "trial_id": tid,
                "dataset_index": di,
                "dataset": ds.label,
                "trial": trial.name,
                "key": trial_key(self.bases[di], tid),
            }
            for di, (ds, got) in enumerate(zip(experiment.datasets, self.trials))
            if not isinstance(got, BaseException)
            for trial, tid in zip(got, trial_ids(ds, got))
        ]


def _load(
    exe: Executor,
    experiment: Experiment,
    settings: Settings,
    out: Path,
    force: bool,
    check: Check | None = None,
) -> _Loaded:
    """Generate every dataset's trials on the executor and analyse their truth signals;
    then ``check`` them (each dataset's trials or the exception it raised)."""
    stored_trials = frozenset() if force else TrialStore(out).keys()
    bases = [trial_key_base(spec_fingerprint(d), experiment.periods) for d in experiment.datasets]
    tasks = [
        LoadTask(d, settings, base, stored_trials) for d, base in zip(experiment.datasets, bases)
    ]
    loaded: list[list[Trial | UnreadableTrial] | BaseException] = [ValueError("not loaded")] * len(
        tasks
    )
    records: list[dict[str, Any]] = []
    work = 0.0
    t0 = time.perf_counter()
    watchdog = watchdog_s(settings.load_timeout_s)
    for i, kind, got in exe.map_parts(load_and_analyse, tasks, watchdog):
        if kind == PART and isinstance(got, LoadResult):
            loaded[i] = got.trials
            records += got.records
            work += got.seconds
        elif kind == ERROR:
            loaded[i] = got
    if check is not None:
        check(experiment, loaded)
    return _Loaded(loaded, bases, records, time.perf_counter() - t0, work)


class _Recorder:
    """Stores each outcome as it arrives and keeps the run's counts."""

    def __init__(
        self, store: CellStore, result: RunResult, force: bool, progress: Progress | None
    ) -> None:
        self.store, self.result, self.progress = store, result, progress
        self.todo = {c.key for c in result.cells if force or not store.finished(c)}
        result.skipped = len(result.cells) - len(self.todo)
        self.done = result.skipped

    def record(self, o: CellOutcome) -> None:
        """Store one outcome, count it, and report progress."""
        self.store.write(o)
        self.done += 1
        self.result.computed += 1
        if o.status != "ok":
            self.result.failed.append((o.cell.name, o.error))
        if self.progress is not None:
            self.progress(o, self.done, len(self.result.cells))


def _group_tasks(
    experiment: Experiment,
    settings: Settings,
    groups: dict[tuple[int, int], list[Cell]],
    loaded: list[list[Trial | UnreadableTrial] | BaseException],
    recorder: _Recorder,
) -> list[GroupTask]:
    """One task per (trial, prefilter) with cells still to compute; a failed dataset's
    cells are recorded as failed at once."""
    tasks: list[GroupTask] = []
    for (di, ti), gcells in groups.items():
        got = loaded[di]
        for pi, pf in enumerate(experiment.prefilters):
            jobs = tuple(
                CellJob(
                    c,
                    experiment.estimators[c.estimator_index],
                    experiment.analyses[c.analysis_index],
                )
                for c in gcells
                if c.prefilter_index == pi and c.key in recorder.todo
            )
            if not jobs:
                continue
            if isinstance(got, BaseException):
                for o in _failed_outcomes(jobs, got, f"dataset {experiment.datasets[di].label}"):
                    recorder.record(o)
                continue
            trial = got[ti]
            if isinstance(trial, UnreadableTrial):
                for j in jobs:
                    msg = f"trial {trial.name}: {trial.reason}"
                    recorder.record(CellOutcome(j.cell, "failed", error=msg))
                continue
            seed = group_seed(experiment.seed, jobs[0].cell.trial_id, pf.label)
            tasks.append(GroupTask(trial, pf, jobs, settings, seed))
    return tasks


def _failed_outcomes(jobs: Sequence[CellJob], exc: BaseException, where: str) -> list[CellOutcome]:
    what = str(exc) if isinstance(exc, SegposeError) else f"{type(exc).__name__}: {exc}"
    msg = f"{where}: {what}"
    return [CellOutcome(j.cell, "failed", error=msg) for j in jobs]
