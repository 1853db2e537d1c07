"""compare_angle and its measures: E% (eq. 9), eq. 10, errors, lag, smoothness, HF power."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from segpose.analysis import (
    APEX_COLUMNS,
    backbone,
    compare_angle,
    dispersion,
    e_pct,
    error_stats,
    hf_power_ratio,
    lag_seconds,
    relative_amplitude_error,
)
from segpose.errors import DataError, ParameterError

RATE = 120.0
T = np.arange(3600) / RATE
CONTRACT_KEYS = {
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
}


def rig_like(t: np.ndarray) -> np.ndarray:
    """A decaying swing with a beating second component, as the 2:1 rig produces."""
    return 25 * np.exp(-t / 40) * np.sin(2 * np.pi * 0.71 * t) + 4 * np.exp(-t / 25) * np.sin(
        2 * np.pi * 1.43 * t + 0.4
    )


def test_signal_against_itself() -> None:
    x = rig_like(T)
    c = compare_angle(T, x, x)
    assert CONTRACT_KEYS <= set(c.summary)
    assert list(c.apexes.columns) == list(APEX_COLUMNS)
    for key in (
        "rms_deg",
        "max_err_deg",
        "smoothness_deg",
        "hf_power_ratio",
        "s_max_hz",
        "s_min_hz",
    ):
        assert c.summary[key] == 0.0, key
    assert c.summary["e_pct_max_mean"] == 0.0 and c.summary["e_pct_min_mean"] == 0.0
    assert (c.apexes["e_pct"] == 0).all()
    assert abs(c.summary["lag_ms"]) < 1e-9
    np.testing.assert_array_equal(c.apexes["t_est_s"], c.apexes["t_true_s"])
    assert c.summary["n_max"] == c.apexes.query("kind == 'max'")["f_true_hz"].notna().sum() > 10


def test_e_pct_hand_worked_and_signed() -> None:
    np.testing.assert_allclose(e_pct([10.0, -8.0, 5.0], [9.0, -10.0, -5.0]), [10.0, -25.0, 0.0])
    assert np.isnan(e_pct([0.0, np.nan], [1.0, 1.0])).all()
    assert e_pct is relative_amplitude_error  # the column's name and the descriptive one
    # a scaled estimate: the spline is linear in the data, so E% is exact at every apex
    x = rig_like(T)
    c = compare_angle(T, x, 0.9 * x)
    np.testing.assert_allclose(c.apexes["e_pct"], 10.0, atol=1e-9)
    # an offset (the noisy first frame) moves E% at maxima and minima in opposite directions
    c = compare_angle(T, x, x + 1.0)
    assert c.summary["e_pct_max_mean"] < 0 < c.summary["e_pct_min_mean"]


def test_dispersion_eq10_hand_worked() -> None:
    s, n = dispersion([1.0, 2.0, 3.0, np.nan, 5.0], [1.5, 2.0, 2.0, 4.0, 5.0])
    assert n == 4
    assert s == pytest.approx(np.sqrt((0.25 + 0 + 1 + 0) / 2))
    assert np.isnan(dispersion([1, 2], [1, 3])[0])


def test_summary_dispersion_and_mean_e_pct_follow_the_apex_table() -> None:
    rng = np.random.default_rng(7)
    x = rig_like(T)
    y = x + rng.normal(0, 0.5, T.size)
    c = compare_angle(T, x, y)
    for kind in ("max", "min"):
        rows = c.apexes[c.apexes["kind"] == kind]
        ok = rows["f_true_hz"].notna() & rows["f_est_hz"].notna()
        d = (rows["f_est_hz"] - rows["f_true_hz"])[ok].to_numpy()
        assert c.summary[f"n_{kind}"] == ok.sum()
        assert c.summary[f"s_{kind}_hz"] == pytest.approx(
            np.sqrt(np.sum(d**2) / (d.size - 2)), rel=1e-12
        )
        assert c.summary[f"e_pct_{kind}_mean"] == pytest.approx(rows["e_pct"].mean(), rel=1e-12)
        e = (np.abs(rows["theta_true_deg"]) - np.abs(rows["theta_est_deg"])) / np.abs(
            rows["theta_true_deg"]
        )
        np.testing.assert_allclose(rows["e_pct"], 100 * e, rtol=1e-12)


def test_unpaired_true_apexes_are_nan_and_neighbours_keep_their_partners() -> None:
    x = rig_like(T)
    ref = compare_angle(T, x, x).apexes
    lost = ref.index[(ref["kind"] == "max")][8]
    y = x.copy()
    y[np.abs(T - ref.loc[lost, "t_true_s"]) < 0.12] = np.nan  # the estimate misses one apex
    c = compare_angle(T, x, y)
    row = c.apexes.loc[lost]
    assert np.isnan([row.t_est_s, row.theta_est_deg, row.e_pct, row.f_est_hz]).all()
    others = c.apexes.drop(index=lost)
    np.testing.assert_allclose(others["t_est_s"], others["t_true_s"], atol=1e-9)
    assert c.summary["n_paired_max"] == c.summary["n_true_max"] - 1
    # delayed by more than the pairing tolerance (a quarter period): nothing pairs
    late = np.interp(T - 0.3 / 0.71, T, x, left=np.nan)
    c = compare_angle(T, x, late)
    assert c.apexes["t_est_s"].isna().all() and np.isnan(c.summary["s_max_hz"])


@pytest.mark.parametrize("k", [0, 1, 3, 7, -5])
def test_integer_delay_gives_lag_k_over_rate(k: int) -> None:
    x = rig_like(T)
    y = rig_like(T - k / RATE)
    c = compare_angle(T, x, y)
    assert c.summary["lag_ms"] == pytest.approx(1e3 * k / RATE, abs=1e-3 * 1e3 / RATE)


@pytest.mark.parametrize("delay", [0.25, 2.5, 4.7, -1.3])
def test_fractional_delay_and_gaps(delay: float) -> None:
    x = rig_like(T)
    y = rig_like(T - delay / RATE)
    y[500:560] = np.nan
    lag = lag_seconds(x, y, 1 / RATE, 0.5 / 0.71)
    assert lag * RATE == pytest.approx(delay, abs=2e-3)
    # a numpy shift by whole samples, NaN at the start, same answer
    z = np.concatenate((np.full(4, np.nan), x[:-4]))
    assert lag_seconds(x, z, 1 / RATE, 0.5) * RATE == pytest.approx(4.0, abs=1e-3)
    # no interior maximum within the window -> NaN, never the window's edge
    assert np.isnan(lag_seconds(x, rig_like(T - 0.3), 1 / RATE, 0.1))


def test_error_stats_hand_worked() -> None:
    true = np.array([0.0, 1.0, 2.0, 3.0, 4.0, np.nan])
    est = np.array([0.0, 2.0, 2.0, 3.0, 2.0, 1.0])
    s = error_stats(true, est)
    err = np.array([0.0, 1.0, 0.0, 0.0, -2.0])
    assert s["rms_deg"] == pytest.approx(np.sqrt(np.mean(err**2)))
    assert s["max_err_deg"] == 2.0 and s["n_frames_compared"] == 5
    d2 = np.array([0 - 2 + 0, 1 - 0 + 0, 0 - 0 - 2])  # e[t-1] - 2 e[t] + e[t+1]
    assert s["smoothness_deg"] == pytest.approx(np.sqrt(np.mean(d2**2)))


def test_smoothness_and_hf_power_separate_noise_from_slow_errors() -> None:
    rng = np.random.default_rng(1)
    x = rig_like(T)
    noisy = x + rng.normal(0, 0.5, T.size)  # "noisy with fluctuation"
    slow = 0.95 * x + 0.5  # amplitude and offset error, smooth
    cn, cs = compare_angle(T, x, noisy), compare_angle(T, x, slow)
    assert cn.summary["smoothness_deg"] > 100 * cs.summary["smoothness_deg"]
    assert cn.summary["hf_power_ratio"] > 100 * cs.summary["hf_power_ratio"]
    # white noise of variance v: the error's power above the band over the truth's power
    cutoff = cn.summary["hf_cutoff_hz"]
    expected = 0.25 * (1 - cutoff / (RATE / 2)) / np.mean((x - x.mean()) ** 2)
    assert cn.summary["hf_power_ratio"] == pytest.approx(expected, rel=0.1)
    assert 1.4 < cutoff < 1.6  # the truth's second component is inside its band
    assert hf_power_ratio(x, x, 1 / RATE, 2.0) == 0.0
    # second difference of white noise of SD s has SD sqrt(1 + 4 + 1) s
    assert cn.summary["smoothness_deg"] == pytest.approx(np.sqrt(6) * 0.5, rel=0.05)


def test_backbone_tables() -> None:
    x = rig_like(T)
    c = compare_angle(T, x, 0.9 * x)
    bt, be = c.backbone("true"), c.backbone("est")
    assert list(bt.columns) == ["kind", "k", "amplitude_deg", "frequency_hz"]
    assert (bt["amplitude_deg"] > 0).all() and bt["frequency_hz"].between(0.6, 0.8).all()
    np.testing.assert_allclose(be["amplitude_deg"], 0.9 * bt["amplitude_deg"], rtol=1e-12)
    assert backbone(c.est_apexes).shape[0] == be.shape[0]
    with pytest.raises(ParameterError, match="which"):
        c.backbone("both")


def test_periods_option_changes_only_the_frequencies() -> None:
    rng = np.random.default_rng(2)
    x = rig_like(T)
    y = x + rng.normal(0, 0.5, T.size)
    a = compare_angle(T, x, y, periods="centred")
    b = compare_angle(T, x, y, periods="consecutive")
    pd.testing.assert_frame_equal(
        a.apexes.drop(columns=["f_true_hz", "f_est_hz"]),
        b.apexes.drop(columns=["f_true_hz", "f_est_hz"]),
    )
    assert a.summary["s_max_hz"] != b.summary["s_max_hz"]


def test_bad_arguments() -> None:
    x = rig_like(T)
    with pytest.raises(DataError):
        compare_angle(T, x, x[:-1])
    with pytest.raises(ParameterError, match="periods"):
        compare_angle(T, x, x, periods="opposite")
    with pytest.raises(ParameterError, match="pair_tolerance"):
        compare_angle(T, x, x, pair_tolerance=0.8)
    with pytest.raises(ParameterError, match="dominant_hz"):
        compare_angle(T, x, x, dominant_hz=-1.0)
    flat = compare_angle(T, np.zeros(T.size), np.zeros(T.size))  # nothing oscillates
    assert flat.apexes.shape[0] == 0 and np.isnan(flat.summary["s_max_hz"])
    assert flat.summary["rms_deg"] == 0.0
    empty = compare_angle(T, x, np.full(T.size, np.nan))
    assert empty.apexes["t_est_s"].isna().all() and np.isnan(empty.summary["rms_deg"])


@settings(max_examples=25, deadline=None)
@given(
    f0=st.floats(0.4, 1.4),
    amp=st.floats(2.0, 60.0),
    phase=st.floats(0.0, 2 * np.pi),
    scale=st.floats(0.5, 1.5),
    k=st.integers(-6, 6),
)
def test_invariances_of_scaled_and_delayed_sinusoids(
    f0: float, amp: float, phase: float, scale: float, k: int
) -> None:
    """E% depends only on the scale; the lag only on the delay; eq. 10 sees neither."""
    x = amp * np.sin(2 * np.pi * f0 * T + phase)
    y = scale * amp * np.sin(2 * np.pi * f0 * (T - k / RATE) + phase)
    c = compare_angle(T, x, y)
    assert c.summary["lag_ms"] == pytest.approx(1e3 * k / RATE, abs=2e-3 * 1e3 / RATE)
    paired = c.apexes["e_pct"].notna()
    assert paired.sum() >= c.apexes.shape[0] - 2  # at most the two end apexes lost to the delay
    np.testing.assert_allclose(c.apexes.loc[paired, "e_pct"], 100 * (1 - scale), atol=1e-3)
    assert c.summary["s_max_hz"] < 1e-5 and c.summary["s_min_hz"] < 1e-5
