"""tables/spm.csv against spm1d called directly on the same (independently normalised) curves."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import spm1d
from scipy.ndimage import gaussian_filter1d

from segpose.report.spm import SPM_COLUMNS, draw_spm, spm_tables


class _Store:
    """Series by cell key (what spm_tables reads of a CellStore)."""

    def __init__(self, series: dict[str, pd.DataFrame]) -> None:
        self.data = series

    def read(self, key: str) -> dict[str, Any] | None:
        return {"key": key} if key in self.data else None

    def series(self, rec: dict[str, Any]) -> pd.DataFrame:
        return self.data[rec["key"]]

    def series_arrays(self, rec: dict[str, Any]) -> dict[str, np.ndarray]:
        return {c: v.to_numpy() for c, v in self.data[rec["key"]].items()}


def _smooth(rng: np.random.Generator, n: int) -> np.ndarray:
    return gaussian_filter1d(rng.normal(size=n), 8.0, mode="wrap") * 3


def _fixture(n_thigh: int = 8, n_humerus: int = 2) -> tuple[pd.DataFrame, _Store, dict]:
    """svd, pct (noisy), copy (= svd) and planted (svd + 3° over 30–60 %) on two segments."""
    rng = np.random.default_rng(11)
    rows, series, raw = [], {}, {}
    for cluster, n in (("R_thigh", n_thigh), ("L_humerus", n_humerus)):
        for j in range(n):
            frames = 150 + 20 * j  # trials of different lengths: time normalisation matters
            t = np.arange(frames) / 120.0
            base = 2.0 + _smooth(rng, frames)
            u = t / t[-1] * 100
            errs = {
                "svd": base,
                "pct": base + _smooth(rng, frames),
                "copy": base.copy(),
                "planted": base + 0.3 * _smooth(rng, frames) + 3.0 * ((u >= 30) & (u <= 60)),
            }
            for est, e in errs.items():
                key = f"{cluster}-{j}-{est}"
                series[key] = pd.DataFrame({"time_s": t, "orientation_err_deg": e})
                raw[key] = (t, e)
                rows.append(
                    {
                        "status": "ok",
                        "cluster": cluster,
                        "prefilter": "none",
                        "analysis": "",
                        "estimator": est,
                        "key": key,
                        "trial_id": f"trial{cluster}{j}",
                        "unit": f"trial{cluster}{j}/{cluster}",
                    }
                )
    return pd.DataFrame(rows), _Store(series), raw


def _curve(raw: dict, key: str) -> np.ndarray:
    t, e = raw[key]
    return np.interp(np.linspace(t[0], t[-1], 101), t, e)


def _row(spm: pd.DataFrame, segment: str, method: str) -> pd.DataFrame:
    return spm[(spm["segment"] == segment) & (spm["method"] == method)]


@pytest.fixture(scope="module")
def tables(tmp_path_factory: pytest.TempPathFactory) -> tuple[pd.DataFrame, pd.DataFrame, Any]:
    cells, store, raw = _fixture()
    out = tmp_path_factory.mktemp("run")
    spm, curves, drawn = spm_tables(out, {"trials": []}, cells, "svd", store=store)
    return spm, curves, (raw, drawn, out)


@pytest.mark.parametrize("method", ["pct", "planted"])
def test_spm_table_equals_spm1d_directly(tables: Any, method: str) -> None:
    spm, _, (raw, _, _) = tables
    a = np.stack([_curve(raw, f"R_thigh-{j}-{method}") for j in range(8)])
    b = np.stack([_curve(raw, f"R_thigh-{j}-svd") for j in range(8)])
    ref = spm1d.stats.ttest_paired(a, b).inference(0.05, two_tailed=True, interp=True)
    rows = _row(spm, "thigh", method)
    assert list(spm.columns) == list(SPM_COLUMNS)
    assert (rows["n_trials"] == 8).all() and (rows["normalised_by"] == "time (8)").all()
    assert rows["t_critical"].iloc[0] == pytest.approx(ref.zstar)
    assert rows["fwhm_nodes"].iloc[0] == pytest.approx(ref.fwhm)
    if not ref.clusters:
        assert len(rows) == 1 and rows["note"].iloc[0] == "no supra-threshold cluster"
        assert math.isnan(rows["cluster_p"].iloc[0])
        return
    assert len(rows) == len(ref.clusters)
    for (_, r), c in zip(rows.iterrows(), ref.clusters, strict=True):
        assert (r["cluster_start_pct"], r["cluster_end_pct"]) == pytest.approx(c.endpoints)
        assert r["cluster_p"] == pytest.approx(c.P)


def test_planted_difference_found_over_30_to_60_percent(tables: Any) -> None:
    spm, _, _ = tables
    rows = _row(spm, "thigh", "planted")
    assert len(rows) == 1
    r = rows.iloc[0]
    assert r["direction"] == "above baseline" and r["cluster_p"] < 0.05
    assert 25 <= r["cluster_start_pct"] <= 33 and 57 <= r["cluster_end_pct"] <= 65


def test_exact_copy_and_too_few_trials_give_no_cluster(tables: Any) -> None:
    spm, _, _ = tables
    copy = _row(spm, "thigh", "copy")
    assert len(copy) == 1 and "identical" in copy["note"].iloc[0]
    assert math.isnan(copy["cluster_start_pct"].iloc[0])
    few = _row(spm, "humerus", "pct")
    assert len(few) == 1 and few["note"].iloc[0] == "2 paired trial(s) < 3: no test"


def test_curves_are_mean_and_sd_across_trials(tables: Any) -> None:
    _, curves, (raw, _, _) = tables
    c = curves[(curves["segment"] == "thigh") & (curves["method"] == "pct")]
    y = np.stack([_curve(raw, f"R_thigh-{j}-pct") for j in range(8)])
    assert len(c) == 101 and (c["n_trials"] == 8).all()
    np.testing.assert_allclose(c["mean_deg"], y.mean(axis=0))
    np.testing.assert_allclose(c["sd_deg"], y.std(axis=0, ddof=1))


def test_gait_events_of_the_trial_record_give_the_window(tmp_path: Path) -> None:
    from segpose.store.trials import TrialStore

    cells, store, raw = _fixture(n_thigh=3, n_humerus=0)
    plan = {"trials": [{"trial_id": "trialR_thigh0", "key": "k0"}]}
    events = {"heel_strike": [0.2, 1.0]}
    TrialStore(tmp_path).write({"key": "k0", "metadata": {"events_s": events}})
    spm, curves, _ = spm_tables(tmp_path, plan, cells, "svd", store=store)
    assert set(spm["normalised_by"]) == {"cycle (1), time (2)"}
    t, e = raw["R_thigh-0-svd"]
    one = curves[(curves["method"] == "svd")]
    y = np.stack(
        [np.interp(np.linspace(0.2, 1.0, 101), t, e)]
        + [_curve(raw, f"R_thigh-{j}-svd") for j in (1, 2)]
    )
    np.testing.assert_allclose(one["mean_deg"], y.mean(axis=0))


def test_figure_is_drawn(tables: Any) -> None:
    _, _, (_, drawn, out) = tables
    path = Path(out) / "spm.png"
    caption = draw_spm(drawn[("thigh", "none", "")], "svd", "thigh, none", path)
    assert path.exists() and path.with_suffix(".pdf").exists() and "t*" in caption
