"""Runner benchmarks: per-cell overhead, linear scaling, and cells/s per executor.

Run with ``.venv/bin/pytest benchmarks/bench_runner.py --benchmark-only -s`` (``-s`` shows
the figures). The baseline is the numerical work inside the same run, as the run timed it:
the cells' estimator + analysis times, each (trial, prefilter) group's prefilter time and the
trial generation (``numerical_seconds``). What the wall time adds is the runner's overhead:
planning, cell keys, storing every cell atomically, building the tables. Measuring both in
one run keeps the ratio meaningful on this shared 2-core machine. The same cells computed by
direct calls (prefilter → estimator → angle → analysis in a loop) are also reported.

Targets (asserted):

* 1 000 cells (25 seeds × 2 clusters × 5 prefilter settings × 4 estimator settings) of
  short trials (2 s at 120 Hz): wall time ≤ 1.3 × the numerical work, serially;
* linear cost: the overhead per cell of 1 000 cells is at most 1.5 × (+ 1 ms) that of
  480 cells;
* 200 cells of 30 s trials at 120 Hz: wall time ≤ 1.1 × the numerical work, serially
  (the per-cell overhead is small against the numerical work).

Reported (not asserted, the machine is shared): cells/s serial, with 2 local workers and on
a 2-worker Dask LocalCluster, and the time extrapolated to 1 000 cells of 30 s.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pandas as pd
import pytest

import segpose
from segpose.runner.cells import plan_cells
from segpose.runner.executors import DaskExecutor
from segpose.runner.experiment import parse_experiment
from segpose.runner.pipeline import CellJob, Settings, compute_cell
from segpose.runner.run import run_experiment

NEEDED = {"dataset": ["pendulum"], "prefilter": ["none", "kalman"], "estimator": ["svd"]}


def _require() -> None:
    reg = segpose.get_registry()
    for kind, names in NEEDED.items():
        for n in names:
            if n not in reg.names(kind):
                pytest.skip(f"{kind} plugin {n!r} not installed")


def _estimators() -> str:
    reg = segpose.get_registry()
    ests = ['plugin = "svd"', 'plugin = "svd"\nparams = { reference = "mean" }']
    for extra in ("solidification", "pct"):
        if extra in reg.names("estimator"):
            ests.append(f'plugin = "{extra}"')
    while len(ests) < 4:
        ests.append(
            f'plugin = "svd"\nparams = {{ reference = "frame", reference_frame = {len(ests)} }}'
        )
    return "\n".join(f"[[estimator]]\n{e}\n" for e in ests[:4])


def matrix(seeds: int, duration_s: float) -> str:
    """An experiment of ``seeds`` × 2 clusters × 5 prefilters × 4 estimators cells."""
    seed_list = ", ".join(str(s) for s in range(1, seeds + 1))
    return f"""
[experiment]
name = "bench"
seed = 0
[[dataset]]
plugin = "pendulum"
params = {{ duration_s = {duration_s}, rate_hz = 120.0, seed = [{seed_list}] }}
clusters = ["static", "appendage"]
[[prefilter]]
plugin = "none"
[[prefilter]]
plugin = "kalman"
params = {{ equivalent_cutoff_hz = [4.0, 6.0, 10.0] }}
[[prefilter]]
plugin = "kalman"
params = {{ equivalent_cutoff_hz = 6.0, smoother = true }}
{_estimators()}
[compare]
baseline = "none/svd"
tests = ["f_dispersion", "paired_t"]
"""


def direct_seconds(text: str, path: Path) -> tuple[float, int]:
    """The baseline: the same cells computed by direct calls (trials generated beforehand)."""
    exp = parse_experiment(text, path)
    trials = [list(d.build().trials()) for d in exp.datasets]  # type: ignore[attr-defined]
    cells, groups = plan_cells(exp, trials)
    t0 = time.perf_counter()
    for (di, ti), gcells in groups.items():
        trial = trials[di][ti]
        for pi, pf in enumerate(exp.prefilters):
            pre = trial.with_markers(pf.build().apply(trial.markers))  # type: ignore[attr-defined]
            for c in gcells:
                if c.prefilter_index == pi:
                    est = exp.estimators[c.estimator_index]
                    compute_cell(trial, pre, CellJob(c, est.plugin, est.resolved), Settings())
    return time.perf_counter() - t0, len(cells)


def runner_seconds(
    text: str, out: Path, executor: object = "serial", workers: int | None = None
) -> float:
    """Wall time of ``run_experiment`` (trial generation included, as in a real run)."""
    exp = parse_experiment(text, out.parent / "bench.toml")
    t0 = time.perf_counter()
    res = run_experiment(exp, out, executor=executor, workers=workers, report=False)  # type: ignore[arg-type]
    dt = time.perf_counter() - t0
    assert res.ok, res.failed[:3]
    return dt


def numerical_seconds(out: Path) -> float:
    """The numerical work inside a serial run, as the run itself timed it.

    Σ of the cells' estimator + analysis times, of each (trial, prefilter) group's prefilter
    time and of the trial generation: what remains of the wall time is the runner's overhead
    (planning, keys, storing, tables), measured in the same run under the same load.
    """
    cells = pd.read_parquet(out / "cells.parquet")
    groups = cells.drop_duplicates(["trial_id", "prefilter"])
    load = json.loads((out / "manifest.json").read_text())["timings"]["load_seconds"]
    return float(cells["seconds"].sum() + groups["prefilter_seconds"].sum() + load)


def test_overhead_and_linearity_1000_short_cells(benchmark, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    _require()
    runner_seconds(matrix(1, 2.0), tmp_path / "warmup")  # imports and first calls
    half = runner_seconds(matrix(12, 2.0), tmp_path / "half")
    n_half = 12 * 2 * 5 * 4
    run = benchmark.pedantic(
        lambda: runner_seconds(matrix(25, 2.0), tmp_path / "full"), rounds=1, iterations=1
    )
    n = 1000
    work, work_half = numerical_seconds(tmp_path / "full"), numerical_seconds(tmp_path / "half")
    over = 1e3 * (run - work) / n
    over_half = 1e3 * (half - work_half) / n_half
    direct, n_direct = direct_seconds(matrix(25, 2.0), tmp_path / "bench.toml")
    assert n_direct == n
    benchmark.extra_info.update(
        runner_s=run,
        numerical_s=work,
        ratio=run / work,
        overhead_ms_per_cell=over,
        overhead_ms_per_cell_480=over_half,
        direct_loop_s=direct,
    )
    print(
        f"\n1000 short cells (2 s at 120 Hz), serial: {run:.2f} s wall, {work:.2f} s numerical "
        f"(ratio {run / work:.2f}); overhead {over:.2f} ms/cell ({over_half:.2f} ms/cell for "
        f"{n_half} cells); {n / run:.0f} cells/s; the same cells by direct calls: {direct:.2f} s"
    )
    assert run <= 1.3 * work, (run, work)
    assert over <= 1.5 * over_half + 1.0, (over, over_half)  # linear: overhead/cell does not grow


def test_30s_trials_per_executor(benchmark, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    _require()
    text = matrix(5, 30.0)
    serial = benchmark.pedantic(
        lambda: runner_seconds(text, tmp_path / "serial"), rounds=1, iterations=1
    )
    work = numerical_seconds(tmp_path / "serial")
    local = runner_seconds(text, tmp_path / "local", "local", 2)
    dask = runner_seconds(text, tmp_path / "dask", DaskExecutor(2))
    n = 200
    rows = {
        "numerical work (in the serial run)": work,
        "serial": serial,
        "local, 2 workers": local,
        "dask LocalCluster, 2 workers": dask,
    }
    print(f"\n{n} cells of 30 s at 120 Hz (3600 frames):")
    for k, v in rows.items():
        print(f"  {k:36s} {v:7.2f} s  {n / v:6.1f} cells/s  -> 1000 cells in {1000 * v / n:6.0f} s")
    benchmark.extra_info.update(dict(rows), cells=n, ratio=serial / work)
    assert serial <= 1.1 * work, (serial, work)
