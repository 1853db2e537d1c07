"""Running: the angle convention, executors agree bit for bit, resume, failures, report rebuild."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from runner_helpers import HERE, PLUGIN, SMALL

from segpose.cli import main
from segpose.compute import CellJob, compute_cell
from segpose.compute.executors import DaskExecutor, make_executor
from segpose.plan import plan_cells
from segpose.plan.analysis import AnalysisSpec
from segpose.plan.experiment import parse_experiment
from segpose.report.tables import TIMING_COLUMNS
from segpose.runner import run_experiment
from segpose.store import CellStore

REPO = HERE.parents[1]


def _tables(out: Path) -> dict[str, pd.DataFrame]:
    cells = pd.read_parquet(out / "cells.parquet").drop(columns=list(TIMING_COLUMNS))
    store = CellStore(out)
    series = {k: store.series(store.read(k) or {}) for k in cells.loc[cells.status == "ok", "key"]}
    return {
        "cells": cells,
        "apexes": pd.read_parquet(out / "apexes.parquet"),
        "comparisons": pd.read_parquet(out / "comparisons.parquet"),
        **{f"series/{k}": v for k, v in series.items()},
    }


def assert_same_results(a: Path, b: Path) -> None:
    ta, tb = _tables(a), _tables(b)
    assert ta.keys() == tb.keys()
    for name in ta:
        pd.testing.assert_frame_equal(ta[name], tb[name], check_exact=True, obj=name)


def test_estimated_angle_is_the_truth_for_a_rigid_noise_free_cluster(tmp_path: Path) -> None:
    text = SMALL.replace(
        "params = { n_trials = 2, noise_mm = [0.1, 0.3] }",
        "params = { n_trials = 1, noise_mm = 0.0, artefact_mm = 0.0 }",
    )
    for ref in (None, 37):
        exp = parse_experiment(text, tmp_path / "e.toml")
        trial = next(iter(exp.datasets[0].build().trials()))  # type: ignore[attr-defined]
        cells = [c for c in plan_cells(exp, [[trial]])[0] if c.prefilter == "none"]
        est = exp.estimators[cells[0].estimator_index]
        job = CellJob(cells[0], est, AnalysisSpec(reference_frame=ref))
        got = compute_cell(trial, trial, job)
        s = got.series
        assert s is not None
        # θ_est(t) = θ(r) + angle of R(t)R(r)ᵀ about the axis: exact for a rigid rotation about it
        np.testing.assert_allclose(s["est_deg"], s["true_deg"], atol=1e-9, rtol=0)
        assert got.summary["rms_deg"] < 1e-9
        assert got.summary["reference_frame"] == (0 if ref is None else ref)
        assert got.summary["orientation_rms_deg"] < 1e-6 and got.summary["position_rms_mm"] < 1e-6
        assert got.apexes is not None and (got.apexes["e_pct"].abs() < 1e-6).all()


def test_serial_processes_and_dask_give_bit_identical_results(tmp_path: Path) -> None:
    exp = parse_experiment(SMALL, tmp_path / "small.toml")
    mods = (PLUGIN,)
    r1 = run_experiment(
        exp, tmp_path / "serial", executor="serial", plugin_modules=mods, report=False
    )
    r2 = run_experiment(
        exp, tmp_path / "local", executor="local", workers=2, plugin_modules=mods, report=False
    )
    # a real LocalCluster (2 workers; threads so that the test starts fast)
    r3 = run_experiment(
        exp,
        tmp_path / "dask",
        executor=DaskExecutor(2, processes=False),
        plugin_modules=mods,
        report=False,
    )
    assert r1.ok and r2.ok and r3.ok and r1.computed == r2.computed == r3.computed == 16
    assert_same_results(tmp_path / "serial", tmp_path / "local")
    assert_same_results(tmp_path / "serial", tmp_path / "dask")
    man = json.loads((tmp_path / "dask" / "manifest.json").read_text())
    assert man["executor"]["executor"] == "dask" and man["experiment"]["content"] == SMALL


def test_an_existing_dask_scheduler_is_used_through_its_address(tmp_path: Path) -> None:
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        exe = make_executor("local", scheduler=cluster.scheduler_address)  # address → dask
        assert isinstance(exe, DaskExecutor) and exe.workers == 1
        exp = parse_experiment(SMALL, tmp_path / "small.toml")
        res = run_experiment(exp, tmp_path / "remote", executor=exe, report=False)
        assert res.ok and res.computed == 16
    run_experiment(exp, tmp_path / "serial", executor="serial", report=False)
    assert_same_results(tmp_path / "serial", tmp_path / "remote")
    man = json.loads((tmp_path / "remote" / "manifest.json").read_text())
    assert man["executor"]["scheduler"] == cluster.scheduler_address


def test_rerun_skips_finished_cells_and_force_recomputes(tmp_path: Path) -> None:
    exp = parse_experiment(SMALL, tmp_path / "small.toml")
    out = tmp_path / "out"
    first = run_experiment(exp, out, executor="serial", report=False)
    again = run_experiment(exp, out, executor="serial", report=False)
    assert (first.computed, again.computed, again.skipped) == (16, 0, 16)
    forced = run_experiment(exp, out, executor="serial", force=True, report=False)
    assert forced.computed == 16
    # changing one prefilter parameter recomputes only that prefilter's cells
    changed = parse_experiment(SMALL.replace("window = 5", "window = 7"), tmp_path / "small.toml")
    part = run_experiment(changed, out, executor="serial", report=False)
    assert (part.computed, part.skipped) == (8, 8)


def _cli(args: list[str], env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    path = os.pathsep.join(p for p in (str(HERE), os.environ.get("PYTHONPATH", "")) if p)
    full_env = {**os.environ, "PYTHONPATH": path, **(env or {})}
    return subprocess.Popen(
        [sys.executable, "-m", "segpose.cli", *args],
        env=full_env,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_resume_after_sigkill_gives_the_uninterrupted_results(tmp_path: Path) -> None:
    exp_path = tmp_path / "small.toml"
    exp_path.write_text(SMALL)
    out = tmp_path / "killed"
    args = [
        "run",
        str(exp_path),
        "--out",
        str(out),
        "--executor",
        "serial",
        "--plugin",
        PLUGIN,
        "--no-report",
    ]
    proc = _cli(args, {"SEGPOSE_RT_SLEEP": "0.4"})
    store = out / "store"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if store.is_dir() and len(list(store.glob("*.json"))) >= 3:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    stored = len(list(store.glob("*.json")))
    assert 3 <= stored < 16, stored
    for f in store.glob("*.json"):  # every stored cell is complete JSON
        json.loads(f.read_text())
    rerun = _cli(args)
    _, err = rerun.communicate(timeout=120)
    assert rerun.returncode == 0, err
    assert f"{16 - stored} computed, {stored} already stored" in err
    # not a terminal: one plain progress line per computed cell, counting the stored ones
    assert f"segpose: [{stored + 1}/16] " in err and "segpose: [16/16] " in err
    reference = tmp_path / "reference"
    run_experiment(parse_experiment(SMALL, exp_path), reference, executor="serial", report=False)
    assert_same_results(out, reference)


FAILING = SMALL.replace(
    '[[estimator]]\nplugin = "rt_fit"\n',
    '[[estimator]]\nplugin = "rt_fit"\n[[estimator]]\nplugin = "rt_raise"\n'
    '[[estimator]]\nplugin = "rt_nopose"\n[[dataset]]\nplugin = "rt_swing"\n'
    "params = { fail = true }\n",
)


def test_a_failing_plugin_fails_only_its_cells_and_the_run_exits_1(tmp_path: Path) -> None:
    exp_path = tmp_path / "failing.toml"
    exp_path.write_text(FAILING)
    out = tmp_path / "out"
    r = CliRunner().invoke(
        main,
        [
            "run",
            str(exp_path),
            "--out",
            str(out),
            "--executor",
            "serial",
            "--plugin",
            PLUGIN,
            "--quiet",
            "--no-report",
        ],
    )
    assert r.exit_code == 1, r.output
    cells = pd.read_csv(out / "cells.csv", keep_default_na=False)
    broken = cells[cells.dataset.str.startswith("rt_swing[fail=true")]
    good = cells.drop(broken.index)
    assert len(broken) == 2 * 3 and broken["error"].str.contains("asked to fail").all()
    assert set(broken.status) == {"failed"} and set(broken.cluster) == {"*"}
    by = good.groupby("estimator")["status"].agg(set).to_dict()
    assert len(good) == 3 * 16 and by == {
        "rt_fit": {"ok"},
        "rt_raise": {"failed"},
        "rt_nopose": {"failed"},
    }
    raised = good[good.estimator == "rt_raise"]
    assert raised["error"].str.contains("RuntimeError: rt_raise always fails").all()
    assert good[good.estimator == "rt_nopose"]["error"].str.contains("no usable frame").all()
    n_failed = int((cells.status == "failed").sum())
    assert f"{n_failed} cell(s) failed" in r.output
    for name in cells.loc[cells.status == "failed", "cell"]:
        assert name in r.output
    # the cells that completed are compared as usual
    cmp = pd.read_csv(out / "comparisons.csv")
    assert len(cmp) > 0 and set(cmp.method_a) == {"rt_smooth[window=5]/rt_fit"}


def test_user_mistakes_exit_2_without_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(SMALL.replace('plugin = "rt_fit"', 'plugin = "no_such_estimator"'))
    r = CliRunner().invoke(main, ["run", str(bad), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert "estimator[0].plugin" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(main, ["reproduce", "no-such-paper", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "senesh2009" in r.output
    r = CliRunner().invoke(main, ["report", str(tmp_path)])
    assert r.exit_code == 2 and "no plan" in r.output
    with pytest.raises(Exception, match="workers"):
        make_executor("local", workers=0)


CONTRACT = {
    "cells": "cell dataset trial cluster prefilter estimator status error seconds rms_deg "
    "max_err_deg lag_ms e_pct_max_mean e_pct_min_mean s_max_hz s_min_hz n_max n_min".split(),
    "apexes": "cell kind k t_true_s theta_true_deg t_est_s theta_est_deg e_pct f_true_hz "
    "f_est_hz".split(),
    "comparisons": "test cell_a cell_b statistic df1 df2 p p_corrected critical significant "
    "effect".split(),
}


def test_report_is_rebuilt_from_stored_results_without_recomputing(tmp_path: Path) -> None:
    exp = parse_experiment(SMALL, tmp_path / "small.toml")
    out = tmp_path / "out"
    run_experiment(exp, out, executor="serial")
    report = (out / "report.md").read_text()
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert {"## Measures per method", "## Comparisons", "## Figures"} <= set(report.splitlines())
    assert any(f.startswith("angles__") for f in figs) and any(
        f.startswith("frequencies__") for f in figs
    )
    for ext in ("md", "tex", "csv"):
        assert (out / "tables" / f"methods.{ext}").is_file()
        assert (out / "tables" / f"comparisons.{ext}").is_file()
    # the output contract of issue 7: these columns first, in this order
    for name, first in CONTRACT.items():
        for ext in ("parquet", "csv"):
            df = (
                pd.read_parquet(out / f"{name}.parquet")
                if ext == "parquet"
                else pd.read_csv(out / f"{name}.csv")
            )
            assert list(df.columns[: len(first)]) == first, (name, ext)
    assert len(list((out / "series").glob("*.arrow"))) == 16
    # the series read back with pandas alone (Arrow IPC = Feather v2), bit-identical
    key = pd.read_parquet(out / "cells.parquet")["key"].iloc[0]
    s = pd.read_feather(out / "series" / f"{key}.arrow")
    pd.testing.assert_frame_equal(s, CellStore(out).series({"series": f"series/{key}.arrow"}))
    # and as arrays (the page's reading): the same columns, bit-identical values
    arrays = CellStore(out).series_arrays({"series": f"series/{key}.arrow"})
    assert arrays is not None and list(arrays) == list(s.columns)
    for column, values in arrays.items():
        assert np.array_equal(values, s[column].to_numpy(), equal_nan=True), column
    assert CellStore(out).series_arrays({}) is None
    assert {"time_s", "true_deg", "est_deg", "orientation_err_deg", "bone_qw"} <= set(s.columns)
    man = json.loads((out / "manifest.json").read_text())
    assert {"experiment", "versions", "seeds", "timings", "platform"} <= set(man)
    before = {p.name: p.stat().st_mtime_ns for p in (out / "store").iterdir()}
    cells_before = pd.read_parquet(out / "cells.parquet")
    for p in [out / "report.md", out / "cells.parquet", *(out / "figures").iterdir()]:
        p.unlink()
    r = CliRunner().invoke(main, ["report", str(out)])
    assert r.exit_code == 0, r.output
    assert (out / "report.md").read_text() == report
    assert sorted(p.name for p in (out / "figures").glob("*.png")) == figs
    assert {p.name: p.stat().st_mtime_ns for p in (out / "store").iterdir()} == before
    pd.testing.assert_frame_equal(pd.read_parquet(out / "cells.parquet"), cells_before)


def test_plugin_option_accepts_a_python_file(tmp_path: Path) -> None:
    from segpose.compute import load_plugin_module
    from segpose.registry import get_registry

    src = (HERE / "runner_test_plugins.py").read_text()
    src = src.replace('name = "rt_fit"', 'name = "rt_fit_copy"').replace(
        "    register(RaisingEstimator)\n    register(NoPoseEstimator)\n", ""
    )
    start = src.index("@segpose.hookimpl\ndef segpose_register_datasets")
    end = src.index("@segpose.hookimpl\ndef segpose_register_estimators")
    path = tmp_path / "my_local_plugin.py"
    path.write_text(src[:start] + src[end:])
    load_plugin_module(str(path))
    assert "rt_fit_copy" in get_registry().names("estimator")
    text = SMALL.replace('plugin = "rt_fit"', 'plugin = "rt_fit_copy"').replace(
        "none/rt_fit", "none/rt_fit_copy"
    )
    exp_path = tmp_path / "e.toml"
    exp_path.write_text(text)
    r = CliRunner().invoke(
        main,
        [
            "run",
            str(exp_path),
            "--out",
            str(tmp_path / "o"),
            "--executor",
            "local",
            "--workers",
            "2",
            "--plugin",
            PLUGIN,
            "--plugin",
            str(path),
            "--no-report",
            "--quiet",
        ],
    )
    assert r.exit_code == 0, r.output
