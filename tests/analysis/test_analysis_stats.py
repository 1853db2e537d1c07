"""Statistics against scipy.stats and statsmodels, and hand-worked cases; pose errors."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sstats
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.weightstats import DescrStatsW

from segpose.analysis import (
    correct_pvalues,
    f_test_dispersion,
    paired_t_test,
    pool_dispersions,
    pool_trials,
    pose_errors,
    wilcoxon_test,
)
from segpose.data import PoseSeries
from segpose.errors import DataError, ParameterError
from segpose.geometry import axis_angle_matrix, random_rotation


@pytest.mark.parametrize(
    ("s_a", "n_a", "s_b", "n_b"), [(0.02, 27, 0.0045, 27), (0.01, 12, 0.013, 30)]
)
def test_f_test_matches_scipy(s_a: float, n_a: int, s_b: float, n_b: int) -> None:
    r = f_test_dispersion(s_a, n_a, s_b, n_b, confidence=0.99)
    f = s_a**2 / s_b**2
    assert r["statistic"] == pytest.approx(f, rel=1e-15)
    assert (r["df1"], r["df2"]) == (n_a - 2, n_b - 2)
    dist = sstats.f(n_a - 2, n_b - 2)
    assert abs(r["p_one_sided"] - dist.sf(f)) <= 1e-12
    assert abs(r["p"] - min(1.0, 2 * min(dist.sf(f), dist.cdf(f)))) <= 1e-12
    assert abs(r["critical"] - dist.ppf(0.99)) <= 1e-12
    assert r["significant"] == (f > dist.ppf(0.99))


def test_f_test_paper_numbers_and_edge_cases() -> None:
    # the paper's F_crit = 2.62 at 99 % is F(0.99; 24, 25): n = 26 and 27 apexes with n - 2 df
    assert f_test_dispersion(1.0, 26, 1.0, 27)["critical"] == pytest.approx(2.62, abs=5e-4)
    r = f_test_dispersion(np.sqrt(19.73), 27, 1.0, 27)
    assert r["significant"] and r["p_one_sided"] < 1e-6
    assert f_test_dispersion(1.0, 10, 0.0, 10)["statistic"] == np.inf
    nan = f_test_dispersion(float("nan"), 10, 1.0, 10)
    assert np.isnan(nan["p"]) and not nan["significant"]
    assert np.isnan(f_test_dispersion(1.0, 2, 1.0, 10)["p"])
    with pytest.raises(ParameterError, match="confidence"):
        f_test_dispersion(1, 10, 1, 10, confidence=99)
    with pytest.raises(ParameterError, match="s_b"):
        f_test_dispersion(1, 10, -1, 10)


def test_paired_t_matches_scipy_and_statsmodels() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(1.0, 1.0, 27)
    b = a + rng.normal(0.4, 0.8, 27)
    a[3] = np.nan  # dropped with its pair
    r = paired_t_test(a, b, confidence=0.95)
    ok = np.isfinite(a)
    ref = sstats.ttest_rel(a[ok], b[ok])
    assert abs(r["statistic"] - ref.statistic) <= 1e-12
    assert abs(r["p"] - ref.pvalue) <= 1e-12
    assert r["df"] == 25 and r["n"] == 26
    d = a[ok] - b[ok]
    lo, hi = DescrStatsW(d).tconfint_mean(alpha=0.05)
    assert r["ci_low"] == pytest.approx(lo, rel=1e-12) and r["ci_high"] == pytest.approx(
        hi, rel=1e-12
    )
    assert r["mean_diff"] == pytest.approx(d.mean(), rel=1e-14)
    assert r["effect"] == pytest.approx(d.mean() / d.std(ddof=1), rel=1e-12)


def test_paired_t_hand_worked() -> None:
    # d = [1, 2, 3]: mean 2, sd 1, se 1/sqrt(3), t = 2 sqrt(3), df 2
    r = paired_t_test([2.0, 4.0, 6.0], [1.0, 2.0, 3.0])
    assert r["statistic"] == pytest.approx(2 * np.sqrt(3))
    assert r["p"] == pytest.approx(2 * sstats.t.sf(2 * np.sqrt(3), 2), abs=1e-15)
    assert r["ci_low"] == pytest.approx(2 - 4.302652729911275 / np.sqrt(3), rel=1e-9)
    assert r["effect"] == pytest.approx(2.0)
    assert np.isnan(paired_t_test([1.0], [0.0])["p"])
    with pytest.raises(ParameterError, match="e_b"):
        paired_t_test([1, 2, 3], [1, 2])


def test_wilcoxon_matches_scipy_and_hand_worked_rank_biserial() -> None:
    rng = np.random.default_rng(5)
    a = rng.normal(0, 1, 30)
    b = a + rng.normal(0.3, 1, 30)
    b[[2, 9]] = a[[2, 9]]  # zero differences are discarded
    r = wilcoxon_test(a, b)
    ref = sstats.wilcoxon(a, b)
    assert r["statistic"] == ref.statistic and abs(r["p"] - ref.pvalue) <= 1e-12
    assert r["n"] == 30 and r["n_nonzero"] == 28
    # d = [1, -2, 3, 4]: ranks 1..4, R+ = 8, R- = 2, r = 6 / 10
    h = wilcoxon_test([1.0, -2.0, 3.0, 4.0], [0.0, 0.0, 0.0, 0.0])
    assert h["effect"] == pytest.approx(0.6) and h["statistic"] == 2.0
    assert h["p"] == pytest.approx(sstats.wilcoxon([1.0, -2.0, 3.0, 4.0]).pvalue, abs=1e-15)
    assert np.isnan(wilcoxon_test([1.0, 2.0], [1.0, 2.0])["p"])


@pytest.mark.parametrize("method", ["holm", "fdr_bh", "bonferroni"])
def test_correct_pvalues_matches_statsmodels(method: str) -> None:
    rng = np.random.default_rng(11)
    for m in (1, 2, 7, 40):
        p = np.concatenate((rng.uniform(0, 0.05, m // 2), rng.uniform(0, 1, m - m // 2)))
        p[0] = p[-1] if m > 1 else p[0]  # a tie
        ref = multipletests(p, method=method)[1]
        np.testing.assert_allclose(correct_pvalues(p, method), ref, rtol=0, atol=1e-15)


def test_correct_pvalues_hand_worked_and_nan() -> None:
    p = np.array([0.01, 0.04, 0.03, np.nan])
    np.testing.assert_allclose(correct_pvalues(p, "holm")[:3], [0.03, 0.06, 0.06])
    np.testing.assert_allclose(correct_pvalues(p, "fdr_bh")[:3], [0.03, 0.04, 0.04])
    np.testing.assert_allclose(correct_pvalues(p, "bonferroni")[:3], [0.03, 0.12, 0.09])
    assert np.isnan(correct_pvalues(p, "holm")[3])
    np.testing.assert_array_equal(correct_pvalues(p, "none"), p)
    with pytest.raises(ParameterError, match="method"):
        correct_pvalues(p, "sidak-ish")
    with pytest.raises(ParameterError, match="p"):
        correct_pvalues([1.5], "holm")


def test_pool_trials_matches_statsmodels_confidence_intervals() -> None:
    rng = np.random.default_rng(4)
    per_trial = pd.DataFrame(
        {
            "estimator": np.repeat(["pct", "svd"], 10),
            "seed": np.tile(np.arange(10), 2),
            "rms_deg": rng.normal(1, 0.2, 20),
            "s_max_hz": rng.normal(0.01, 0.002, 20),
        }
    )
    per_trial.loc[3, "rms_deg"] = np.nan
    out = pool_trials(per_trial, ["rms_deg", "s_max_hz"], by="estimator", confidence=0.9)
    assert list(out.columns) == [
        "estimator",
        "measure",
        "n",
        "mean",
        "sd",
        "sem",
        "ci_low",
        "ci_high",
    ]
    assert out[["estimator", "measure"]].values.tolist() == [
        ["pct", "rms_deg"],
        ["pct", "s_max_hz"],
        ["svd", "rms_deg"],
        ["svd", "s_max_hz"],
    ]
    for row in out.itertuples():
        v = per_trial.loc[per_trial["estimator"] == row.estimator, row.measure].dropna().to_numpy()
        ds = DescrStatsW(v)
        lo, hi = ds.tconfint_mean(alpha=0.1)
        assert row.n == v.size and row.mean == pytest.approx(v.mean(), rel=1e-12)
        assert row.sd == pytest.approx(v.std(ddof=1), rel=1e-12)
        assert row.ci_low == pytest.approx(lo, rel=1e-12) and row.ci_high == pytest.approx(
            hi, rel=1e-12
        )
    one = pool_trials(per_trial.iloc[:1], "rms_deg")
    assert one["n"].tolist() == [1] and np.isnan(one["ci_low"]).all()
    with pytest.raises(ParameterError, match="by"):
        pool_trials(per_trial, "rms_deg", by="prefilter")


def test_pose_errors_known_rotation_and_offset_in_other_units() -> None:
    rng = np.random.default_rng(8)
    T = 50
    R = random_rotation(rng, T)
    t_mm = rng.normal(0, 100, (T, 3))
    angles = np.linspace(0, 3.0, T)  # up to 172 deg
    axes = rng.normal(size=3)
    delta = axis_angle_matrix(axes, angles)
    est_R = R @ delta  # error rotation of known angle
    offset = rng.normal(size=3)
    offset *= 7.5 / np.linalg.norm(offset)
    est = PoseSeries(est_R, (t_mm + offset) / 1000.0, rate=100.0, units="m")
    true = PoseSeries(R, t_mm, rate=100.0, units="mm")
    nan_rot = est.rotations.copy()
    nan_rot[5] = np.nan
    est = PoseSeries(nan_rot, est.translations, rate=100.0, units="m")
    df = pose_errors(true, est)
    assert list(df.columns) == ["time_s", "orientation_err_deg", "position_err_mm"]
    ok = np.arange(T) != 5
    np.testing.assert_allclose(df["orientation_err_deg"][ok], np.degrees(angles[ok]), atol=1e-9)
    np.testing.assert_allclose(df["position_err_mm"][ok], 7.5, rtol=1e-9)
    assert df.loc[5, ["orientation_err_deg", "position_err_mm"]].isna().all()
    np.testing.assert_allclose(df["time_s"], np.arange(T) / 100.0)
    with pytest.raises(DataError, match="frames"):
        pose_errors(true, PoseSeries(R[:10], t_mm[:10], rate=100.0))


def test_pose_errors_on_real_bone_pin_data_against_scipy_rotations(real_data) -> None:  # type: ignore[no-untyped-def]
    """Ottawa walking (bone pins): a rigid fit of the thigh markers against the pin pose."""
    from scipy.io import loadmat
    from scipy.spatial.transform import Rotation

    from segpose.geometry import fit_rigid

    mat = loadmat(
        real_data / "sta" / "dataSample_OTTAWA_walking.mat", squeeze_me=True, struct_as_record=False
    )
    root = next(v for k, v in mat.items() if k.startswith("dataSample"))
    seg = root.subj01.trial01.R_thigh
    names = sorted(n for n in seg.mrk._fieldnames if n.startswith("M"))
    local = np.stack(
        [getattr(seg.mrk, n) for n in names], axis=1
    )  # (T, n, 3) in the bone frame, mm
    R_true = np.asarray(seg.gRa, dtype=np.float64).reshape(-1, 3, 3)  # row-major (PROVENANCE.md)
    t_true = np.asarray(seg.gta, dtype=np.float64)
    glob = np.einsum("tij,tnj->tni", R_true, local) + t_true[:, None, :]
    R_est, t_est, _ = fit_rigid(local[0], glob)  # bone pose as seen by a rigid cluster
    true = PoseSeries(R_true, t_true, rate=120.0)
    est = PoseSeries(R_est, t_est / 1000.0, rate=120.0, units="m")
    df = pose_errors(true, est)
    assert df.shape[0] == R_true.shape[0] and df.notna().all().all()
    ref_deg = Rotation.from_matrix(np.swapaxes(R_true, 1, 2) @ R_est).magnitude() * 180 / np.pi
    np.testing.assert_allclose(df["orientation_err_deg"], ref_deg, atol=1e-6)
    np.testing.assert_allclose(
        df["position_err_mm"], np.linalg.norm(t_est - t_true, axis=1), rtol=1e-12, atol=1e-9
    )
    assert df.loc[0, "orientation_err_deg"] < 1e-6 and df.loc[0, "position_err_mm"] < 1e-6
    # the soft-tissue artefact: a few degrees and millimetres, not noise, not nonsense
    assert 0.5 < df["orientation_err_deg"].max() < 30 and 1 < df["position_err_mm"].max() < 60


def test_pool_dispersions_equals_eq10_on_all_differences() -> None:
    rng = np.random.default_rng(9)
    diffs = [rng.normal(0, 0.01, n) for n in (12, 20, 7)]
    s = [np.sqrt(np.sum(d**2) / (d.size - 2)) for d in diffs]
    n = [d.size for d in diffs]
    sp, ne = pool_dispersions([*s, np.nan], [*n, 10])
    allsq = np.sum(np.concatenate(diffs) ** 2)
    assert ne == sum(n) - 2 * 3 + 2
    assert sp == pytest.approx(np.sqrt(allsq / (sum(n) - 6)), rel=1e-12)
    assert f_test_dispersion(sp, ne, 0.01, 30)["df1"] == sum(n) - 6
    assert np.isnan(pool_dispersions([0.1], [2])[0])
