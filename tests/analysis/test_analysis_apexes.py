"""Apex detection, spline refinement, rejection of spurious bumps, pairing and eq. 8."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from segpose.analysis import (
    detect_apexes,
    dominant_frequency,
    find_apexes,
    pair_nearest,
    refine_extrema,
)
from segpose.analysis.sampling import sampling_interval
from segpose.errors import DataError, ParameterError

RATE = 120.0
T = np.arange(3600) / RATE  # 30 s, as in the rig


def sine(f0: float, phase: float = 0.3, amp: float = 20.0) -> np.ndarray:
    return amp * np.sin(2 * np.pi * f0 * T + phase)


@pytest.mark.parametrize("f0", [0.53, 0.71, 0.97, 1.37])  # non-integer samples per period
@pytest.mark.parametrize("periods", ["centred", "consecutive"])
def test_pure_sinusoid_frequency_is_exact_to_1e_6_hz(f0: float, periods: str) -> None:
    for phase in np.linspace(0, 2 * np.pi, 5, endpoint=False):
        df = find_apexes(T, sine(f0, phase), periods=periods)
        f = df["f_hz"].dropna().to_numpy()
        assert f.size >= 2 * int(30 * f0) - 8  # every apex but those near the ends
        np.testing.assert_allclose(f, f0, rtol=0, atol=1e-6)


def test_refined_apexes_match_the_analytic_sinusoid() -> None:
    f0, phase = 0.7, 0.3
    df = find_apexes(T, sine(f0, phase))
    w = 2 * np.pi * f0
    # maxima at w t + phase = pi/2 + 2 pi k, minima at 3 pi/2 + 2 pi k
    target = np.where(df["kind"] == "max", np.pi / 2, 3 * np.pi / 2)
    k = np.round((w * df["t_s"] + phase - target) / (2 * np.pi))
    t_exact = (target + 2 * np.pi * k - phase) / w
    np.testing.assert_allclose(df["t_s"], t_exact, atol=1e-6)  # s
    np.testing.assert_allclose(np.abs(df["theta_deg"]), 20.0, atol=1e-4)
    # kinds alternate and each kind is numbered 0.. in time order
    assert (df["kind"].to_numpy()[1:] != df["kind"].to_numpy()[:-1]).all()
    for kind in ("max", "min"):
        assert df.loc[df["kind"] == kind, "k"].tolist() == list(range((df["kind"] == kind).sum()))


def test_refine_extrema_against_a_dense_optimiser_on_a_beating_signal() -> None:
    """Amplitude-modulated signal: apexes are not at the carrier's peaks."""

    def g(t: np.ndarray | float) -> np.ndarray | float:
        return (1 + 0.6 * np.cos(2 * np.pi * 0.08 * t)) * 15 * np.sin(2 * np.pi * 0.9 * t + 1.0)

    x = np.asarray(g(T))
    df = find_apexes(T, x)
    # one apex of each kind per carrier cycle, none spurious
    assert abs((df["kind"] == "max").sum() - 27) <= 1 and abs((df["kind"] == "min").sum() - 27) <= 1
    for row in df.itertuples():
        sign = -1.0 if row.kind == "max" else 1.0
        res = minimize_scalar(
            lambda t, sign=sign: sign * g(t),
            bounds=(row.t_s - 0.05, row.t_s + 0.05),
            method="bounded",
            options={"xatol": 1e-10},
        )
        assert abs(res.x - row.t_s) < 2e-5
        assert abs(g(res.x) - row.theta_deg) < 1e-4


def test_refine_extrema_is_linear_and_handles_both_kinds() -> None:
    x = sine(0.7)
    idx = np.array([200, 300])
    off, val = refine_extrema(x, idx, 3, maximum=np.array([True, False]))
    off2, val2 = refine_extrema(-2.5 * x, idx, 3, maximum=np.array([False, True]))
    np.testing.assert_allclose(off, off2, atol=1e-12)
    np.testing.assert_allclose(val2, -2.5 * val, rtol=1e-12)
    assert np.all(np.abs(off) <= 1)


def test_eq8_readings_against_hand_computed_apex_times_of_a_chirp() -> None:
    """x = sin(phi), phi = 2 pi (f0 t + beta t^2 / 2): apexes where phi = pi/2 + pi j."""
    f0, beta = 0.7, 0.01
    x = np.sin(2 * np.pi * (f0 * T + 0.5 * beta * T**2))
    df = find_apexes(T, x, dominant_hz=0.85)
    j = np.arange(0, 80)
    phi = np.pi / 2 + np.pi * j
    t_exact = (-f0 + np.sqrt(f0**2 + 2 * beta * phi / (2 * np.pi))) / beta
    t_exact = t_exact[(t_exact > 0.05) & (t_exact < T[-1] - 0.05)]
    assert df.shape[0] == t_exact.size
    np.testing.assert_allclose(df["t_s"], t_exact, atol=2e-6)
    m = t_exact
    i = np.arange(2, m.size - 2)
    centred = (1 / (m[i] - m[i - 2]) + 1 / (m[i + 1] - m[i - 1]) + 1 / (m[i + 2] - m[i])) / 3
    i4 = np.arange(2, m.size - 4)
    consecutive = (
        1 / (m[i4] - m[i4 - 2]) + 1 / (m[i4 + 2] - m[i4]) + 1 / (m[i4 + 4] - m[i4 + 2])
    ) / 3
    got_c = find_apexes(T, x, dominant_hz=0.85, periods="centred")["f_hz"].to_numpy()
    got_s = find_apexes(T, x, dominant_hz=0.85, periods="consecutive")["f_hz"].to_numpy()
    np.testing.assert_allclose(got_c[i], centred, atol=1e-5)
    np.testing.assert_allclose(got_s[i4], consecutive, atol=1e-5)
    assert np.isnan(got_c[:2]).all() and np.isnan(got_c[-2:]).all()
    assert np.isnan(got_s[:2]).all() and np.isnan(got_s[-4:]).all()
    # the readings differ: the consecutive one runs one period ahead of the chirp
    assert np.all(got_s[i4] - got_c[i4] > 0.5 * beta * 1.0)


def test_spurious_bumps_are_rejected_in_a_noisy_signal() -> None:
    rng = np.random.default_rng(3)
    f0 = 0.7
    clean = sine(f0)
    noisy = clean + rng.normal(0, 0.6, T.size)
    # narrow bumps of 3 deg near the zero crossings and in the troughs
    for tc in np.arange(0.9, 29, 1.3):
        noisy += 3.0 * np.exp(-0.5 * ((T - tc) / 0.03) ** 2)
    df = find_apexes(T, noisy, dominant_hz=dominant_frequency(clean, 1 / RATE))
    truth = find_apexes(T, clean)
    for kind in ("max", "min"):
        got = df.loc[df["kind"] == kind, "t_s"].to_numpy()
        ref = truth.loc[truth["kind"] == kind, "t_s"].to_numpy()
        assert got.size == ref.size  # nothing spurious kept, nothing genuine lost
        assert np.max(np.abs(got - ref)) < 0.25 / f0 / 2


def test_apex_in_a_gap_is_dropped_and_frequencies_next_to_it_are_nan() -> None:
    x = sine(0.7)
    ref = find_apexes(T, x)
    gap_t = ref.loc[10, "t_s"]
    y = x.copy()
    y[np.abs(T - gap_t) < 0.1] = np.nan
    got = find_apexes(T, y, dominant_hz=0.7)
    assert got.shape[0] == ref.shape[0] - 1
    assert np.min(np.abs(got["t_s"] - gap_t)) > 0.3
    # the periods of eq. 8 never bridge the gap
    near = np.abs(got["t_s"] - gap_t) < 1.5
    assert got.loc[near, "f_hz"].isna().all()
    far = got["f_hz"].notna()
    np.testing.assert_allclose(got.loc[far, "f_hz"], 0.7, atol=1e-6)


def test_pair_nearest_is_one_to_one_and_never_shifts() -> None:
    ref = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    other = np.array([0.05, 2.1, 2.2, 3.3, 3.9])  # 1.0 lost, 2.2 spurious
    j = pair_nearest(ref, other, 0.25)
    assert j.tolist() == [0, -1, 1, -1, 4]  # 3.0: nearest is 3.3, beyond tolerance
    assert pair_nearest(ref, np.array([]), 0.25).tolist() == [-1] * 5
    assert pair_nearest(ref, np.array([2.05]), 0.25).tolist() == [-1, -1, 0, -1, -1]
    # a one-sample delay in a whole sequence pairs everything with its own partner
    assert pair_nearest(ref, ref + 0.1, 0.25).tolist() == [0, 1, 2, 3, 4]


def test_dominant_frequency_of_a_sinusoid_with_offset_and_drift() -> None:
    x = sine(0.83) + 5 + 0.1 * T
    assert abs(dominant_frequency(x, 1 / RATE) - 0.83) < 2e-3
    assert np.isnan(dominant_frequency(np.ones(100), 1 / RATE))
    assert np.isnan(dominant_frequency(np.full(100, np.nan), 1 / RATE))


def test_bad_inputs_raise_named_errors() -> None:
    with pytest.raises(DataError, match="uniform"):
        sampling_interval(np.array([0.0, 0.1, 0.3]))
    with pytest.raises(DataError, match="frame 1"):
        sampling_interval(np.array([0.0, np.nan, 0.3]))
    with pytest.raises(ParameterError, match="half_window"):
        detect_apexes(sine(0.7), T, 1 / 0.7, half_window=1)
    with pytest.raises(ParameterError, match="periods"):
        find_apexes(T, sine(0.7), periods="harmonic")
    assert detect_apexes(np.full(T.size, np.nan), T, 1.0).t_s.size == 0
    assert detect_apexes(sine(0.7), T, float("nan")).t_s.size == 0


def test_vectorised_refinement_equals_a_per_apex_spline_on_noisy_data() -> None:
    """Independent loop: one CubicSpline per apex on the real time axis, dense search."""
    from scipy.interpolate import CubicSpline

    rng = np.random.default_rng(12)
    x = sine(0.71) + rng.normal(0, 0.8, T.size)
    got = detect_apexes(x, T, 1 / 0.71)
    assert got.t_s.size > 30
    for t_s, theta, i, is_max in zip(got.t_s, got.theta_deg, got.index, got.is_max):
        w = slice(i - 3, i + 4)
        cs = CubicSpline(T[w], x[w])
        dense = np.linspace(T[i - 1], T[i + 1], 20001)
        v = cs(dense) if is_max else -cs(dense)
        j = int(np.argmax(v))
        assert abs(dense[j] - t_s) < 2 * (dense[1] - dense[0])
        assert abs(cs(dense[j]) - theta) < 1e-6
