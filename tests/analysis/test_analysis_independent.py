"""The paper's measures against an independent implementation, on signals never used elsewhere.

The reference below (``ref_*``) was written from the paper's section 3 (eqs. 8-10) and the
rules stated in docs/analysis.md only, without reading segpose's implementation:
``scipy.signal.find_peaks`` for the candidates and the spacing, a plain walk for each
apex's descents and bases, one ``scipy.interpolate.CubicSpline`` per apex with its
derivative's roots, brute-force nearest-in-time pairing, eq. 8 written period by period,
eq. 10, eq. 9, a lag searched by a loop over integer lags. It is slow and simple on purpose.
Where the two disagreed, the paper and the documented rules decided; the rules added or
made precise then (hidden bases at the record's ends and gaps, the window sizes in
samples, the FFT length, the band-edge bin) are in docs/analysis.md and the reference
follows that text.

The signals (damped and undamped sinusoids of 0.3-3 Hz, chirps drifting 20 %, beats,
amplitude modulation, offsets that change the apexes' signs, coloured noise, delay, gain,
NaN gaps, 50-500 Hz, 4 to 200 periods) are generated here and used by no other test.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy import signal as ssig
from scipy import stats as sstats
from scipy.fft import next_fast_len
from scipy.interpolate import CubicSpline
from statsmodels.stats.multitest import multipletests

from segpose.analysis import (
    band_edge_hz,
    compare_angle,
    correct_pvalues,
    dominant_frequency,
    f_test_dispersion,
    find_apexes,
    hf_power_ratio,
    paired_t_test,
    wilcoxon_test,
)

HALF = 3  # spline half-window of the documented rules (7 samples)


# --------------------------------------------------------------------------------------
# Independent reference
# --------------------------------------------------------------------------------------


def ref_fill(x: np.ndarray) -> np.ndarray:
    """Linear interpolation over NaN, constant beyond the first/last present sample."""
    ok = np.isfinite(x)
    idx = np.arange(x.size)
    return np.interp(idx, idx[ok], x[ok])


def ref_dominant(x: np.ndarray, dt: float) -> float:
    """Spectral peak: fill, detrend, Hann, >= 8x zero padding, >= 1 cycle/record, log-parabola."""
    y = ssig.detrend(ref_fill(x), type="linear") * np.hanning(x.size)
    nfft = next_fast_len(8 * x.size)
    mag = np.abs(np.fft.rfft(y, nfft))
    freqs = np.fft.rfftfreq(nfft, dt)
    lo = np.searchsorted(freqs, 1.0 / (x.size * dt) - 1e-12)
    k = lo + int(np.argmax(mag[lo:]))
    a, b, c = np.log(mag[k - 1 : k + 2])
    return float(freqs[k] + 0.5 * (a - c) / (a - 2 * b + c) * (freqs[1] - freqs[0]))


@dataclass
class RefApexes:
    t: np.ndarray  # refined times (s)
    theta: np.ndarray  # refined values
    idx: np.ndarray  # discrete sample
    is_max: np.ndarray
    f: np.ndarray  # eq. 8


def ref_refine(x: np.ndarray, i: int, maximum: bool) -> tuple[float, float]:
    """Extremum of the not-a-knot spline through x[i-3..i+3], within +-1 sample of i."""
    u = np.arange(-HALF, HALF + 1, dtype=float)
    cs = CubicSpline(u, x[i - HALF : i + HALF + 1])
    roots = cs.derivative().roots(extrapolate=False)
    cand = np.concatenate([[0.0], roots[(roots >= -1) & (roots <= 1)]])
    vals = cs(cand)
    j = int(np.argmax(vals) if maximum else np.argmin(vals))
    return float(cand[j]), float(vals[j])


def ref_descent(x: np.ndarray, p: int, step: int, reach: int) -> tuple[float, int]:
    """Walk from peak p (step -1 or +1) while not higher, within reach: descent and base."""
    lowest, base = x[p], p
    j = p + step
    while 0 <= j < x.size and abs(j - p) <= reach and x[j] <= x[p]:
        if x[j] < lowest:  # the first lowest point met from the peak
            lowest, base = x[j], j
        j += step
    return float(x[p] - lowest), base


def ref_peaks(
    x: np.ndarray, ok: np.ndarray, period_n: float, min_spacing: float, min_prom: float
) -> np.ndarray:
    """Maxima of the gap-filled x by the documented rules: spacing, then prominence."""
    n = x.size
    reach = int(np.ceil(period_n))
    size = reach if reach % 2 else reach + 1
    half = size // 2
    present = np.flatnonzero(ok)
    first, last = present[0], present[-1]

    def hidden(base: int) -> bool:
        near = ok[max(0, base - 1) : base + 2]
        return bool(base <= first or base >= last or not near.all())

    peaks, _ = ssig.find_peaks(x, distance=max(1.0, min_spacing * period_n))
    kept = []
    for p in peaks:
        window = x[max(0, p - half) : min(n, p + half + 1)]
        p2p = window.max() - window.min()
        dl, bl = ref_descent(x, int(p), -1, reach)
        dr, br = ref_descent(x, int(p), +1, reach)
        hl, hr = hidden(bl), hidden(br)
        prom = dr if (hl and not hr) else dl if (hr and not hl) else min(dl, dr)
        if p2p > 0 and prom >= min_prom * p2p:
            kept.append(p)
    return np.array(kept, dtype=int)


def ref_eq8(
    t: np.ndarray, is_max: np.ndarray, idx: np.ndarray, ok: np.ndarray, periods: str
) -> np.ndarray:
    """Eq. 8 at every apex, period by period, NaN unless the apexes used alternate, no gap."""
    m = t.size
    f = np.full(m, np.nan)
    lo_off, hi_off = (-2, 2) if periods == "centred" else (-2, 4)
    for i in range(m):
        a, b = i + lo_off, i + hi_off
        if a < 0 or b >= m:
            continue
        kinds = is_max[a : b + 1]
        if np.any(kinds[1:] == kinds[:-1]):
            continue
        if not ok[idx[a] : idx[b] + 1].all():
            continue
        if periods == "centred":
            p = [t[i] - t[i - 2], t[i + 1] - t[i - 1], t[i + 2] - t[i]]
        else:
            p = [t[i] - t[i - 2], t[i + 2] - t[i], t[i + 4] - t[i + 2]]
        f[i] = (1 / p[0] + 1 / p[1] + 1 / p[2]) / 3
    return f


def ref_apexes(
    time: np.ndarray,
    x: np.ndarray,
    f0: float,
    periods: str = "centred",
    min_spacing: float = 0.5,
    min_prom: float = 0.25,
) -> RefApexes:
    dt = time[1] - time[0]
    ok = np.isfinite(x)
    xf = ref_fill(x)
    period_n = 1.0 / f0 / dt
    rows = []
    for maximum in (True, False):
        sgn = 1.0 if maximum else -1.0
        for i in ref_peaks(sgn * xf, ok, period_n, min_spacing, min_prom):
            if i - HALF < 0 or i + HALF >= x.size or not ok[i - HALF : i + HALF + 1].all():
                continue
            off, val = ref_refine(x, int(i), maximum)
            rows.append((time[i] + off * dt, val, int(i), maximum))
    rows.sort()
    t = np.array([r[0] for r in rows])
    theta = np.array([r[1] for r in rows])
    idx = np.array([r[2] for r in rows], dtype=int)
    is_max = np.array([r[3] for r in rows], dtype=bool)
    return RefApexes(t, theta, idx, is_max, ref_eq8(t, is_max, idx, ok, periods))


def ref_pair(t_true: np.ndarray, t_est: np.ndarray, tol: float) -> np.ndarray:
    """Mutual nearest neighbours within tol: index into t_est, -1 if unpaired."""
    out = np.full(t_true.size, -1)
    if t_est.size == 0:
        return out
    for i, ti in enumerate(t_true):
        j = int(np.argmin(np.abs(t_est - ti)))
        back = int(np.argmin(np.abs(t_true - t_est[j])))
        if back == i and abs(t_est[j] - ti) <= tol:
            out[i] = j
    return out


def ref_e_pct(theta_m: np.ndarray, theta_e: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        e = (np.abs(theta_m) - np.abs(theta_e)) / np.abs(theta_m) * 100.0
    return np.where(np.abs(theta_m) > 0, e, np.nan)


def ref_dispersion(f_est: np.ndarray, f_true: np.ndarray) -> tuple[float, int]:
    d = f_est - f_true
    d = d[np.isfinite(d)]
    n = d.size
    return (float(np.sqrt(np.sum(d**2) / (n - 2))) if n > 2 else np.nan), n


def ref_lag(true: np.ndarray, est: np.ndarray, dt: float, max_lag_s: float) -> float:
    """Loop over integer lags: Pearson r of est[k + tau] with true[k] on present pairs."""
    n = true.size
    L = int(np.floor(max_lag_s / dt + 1e-9))
    taus = np.arange(-L, L + 1)
    r = np.full(taus.size, np.nan)
    for j, tau in enumerate(taus.tolist()):
        a = true[max(0, -tau) : n - max(0, tau)]
        b = est[max(0, tau) : n + min(0, tau)]
        ok = np.isfinite(a) & np.isfinite(b)
        if ok.sum() > 2:
            r[j] = np.corrcoef(a[ok], b[ok])[0, 1]
    j = int(np.nanargmax(r))
    if j == 0 or j == taus.size - 1:
        return np.nan
    y0, y1, y2 = r[j - 1], r[j], r[j + 1]
    return float((taus[j] + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)) * dt)


def ref_errors(true: np.ndarray, est: np.ndarray) -> dict[str, float]:
    e = est - true
    ok = np.isfinite(e)
    d2 = e[2:] - 2 * e[1:-1] + e[:-2]
    d2 = d2[np.isfinite(d2)]
    return {
        "rms_deg": float(np.sqrt(np.mean(e[ok] ** 2))),
        "max_err_deg": float(np.max(np.abs(e[ok]))),
        "smoothness_deg": float(np.sqrt(np.mean(d2**2))),
    }


def ref_spectrum(x: np.ndarray) -> np.ndarray:
    """|rfft|^2 of the gap-filled, de-meaned, Hann-windowed series."""
    y = ref_fill(x)
    return np.abs(np.fft.rfft((y - y.mean()) * np.hanning(y.size))) ** 2


def ref_band_edge(true: np.ndarray, dt: float, fraction: float = 0.99) -> float:
    """Lowest bin frequency at which the cumulated power (DC left out) reaches ``fraction``."""
    p = ref_spectrum(true)[1:]
    k = 1 + int(np.flatnonzero(np.cumsum(p) >= fraction * p.sum())[0])
    return float(np.fft.rfftfreq(true.size, dt)[k])


def ref_hf_ratio(true: np.ndarray, est: np.ndarray, dt: float, cutoff: float) -> float:
    """Error power in bins above the cutoff (the cutoff's own bin in band) / truth power."""
    both = np.isfinite(true) & np.isfinite(est)
    a = np.where(both, true, np.nan)
    e = np.where(both, est, np.nan) - a
    f = np.fft.rfftfreq(true.size, dt)
    above = f > cutoff + 1e-6 * f[1]
    return float(ref_spectrum(e)[above].sum() / ref_spectrum(a)[1:].sum())


def ref_compare(
    time: np.ndarray, true: np.ndarray, est: np.ndarray, f0: float, periods: str = "centred"
) -> tuple[RefApexes, RefApexes, dict[str, np.ndarray], dict[str, float]]:
    """Everything compare_angle reports that the paper defines, by the documented rules."""
    dt = time[1] - time[0]
    T0 = 1.0 / f0
    tr = ref_apexes(time, true, f0, periods)
    es = ref_apexes(time, est, f0, periods)
    m = tr.t.size
    t_est = np.full(m, np.nan)
    th_est = np.full(m, np.nan)
    f_est = np.full(m, np.nan)
    for kind in (True, False):
        it = np.flatnonzero(tr.is_max == kind)
        ie = np.flatnonzero(es.is_max == kind)
        j = ref_pair(tr.t[it], es.t[ie], 0.25 * T0)
        got = j >= 0
        t_est[it[got]] = es.t[ie[j[got]]]
        th_est[it[got]] = es.theta[ie[j[got]]]
        f_est[it[got]] = es.f[ie[j[got]]]
    e = ref_e_pct(tr.theta, th_est)
    s_max, n_max = ref_dispersion(f_est[tr.is_max], tr.f[tr.is_max])
    s_min, n_min = ref_dispersion(f_est[~tr.is_max], tr.f[~tr.is_max])
    with np.errstate(invalid="ignore"):
        e_max = np.nanmean(e[tr.is_max]) if np.isfinite(e[tr.is_max]).any() else np.nan
        e_min = np.nanmean(e[~tr.is_max]) if np.isfinite(e[~tr.is_max]).any() else np.nan
    cutoff = ref_band_edge(true, dt)
    summary = {
        **ref_errors(true, est),
        "n_frames_compared": float((np.isfinite(true) & np.isfinite(est)).sum()),
        "hf_cutoff_hz": cutoff,
        "hf_power_ratio": ref_hf_ratio(true, est, dt, cutoff),
        "n_true_max": tr.is_max.sum(),
        "n_true_min": (~tr.is_max).sum(),
        "n_est_max": es.is_max.sum(),
        "n_est_min": (~es.is_max).sum(),
        "n_paired_max": np.isfinite(t_est[tr.is_max]).sum(),
        "n_paired_min": np.isfinite(t_est[~tr.is_max]).sum(),
        "lag_ms": 1e3 * ref_lag(true, est, dt, 0.5 * T0),
        "e_pct_max_mean": e_max,
        "e_pct_min_mean": e_min,
        "s_max_hz": s_max,
        "s_min_hz": s_min,
        "n_max": n_max,
        "n_min": n_min,
    }
    return tr, es, {"t_est": t_est, "theta_est": th_est, "f_est": f_est, "e_pct": e}, summary


# --------------------------------------------------------------------------------------
# Signals never used elsewhere
# --------------------------------------------------------------------------------------


def coloured_noise(rng: np.random.Generator, n: int, sd: float, dt: float) -> np.ndarray:
    """Low-passed white noise (2nd-order Butterworth at 8 Hz), scaled to SD ``sd``."""
    b, a = ssig.butter(2, min(8.0 * 2 * dt, 0.9))
    y = ssig.lfilter(b, a, rng.standard_normal(n + 200))[200:]
    return sd * y / y.std()


def truth_signal(
    kind: str, t: np.ndarray, f0: float, amp: float, phase: float, p: float, dur: float
) -> np.ndarray:
    """One family of truth signals of a record ``dur`` s long; ``p`` in [0, 1) varies it."""
    w = 2 * np.pi * f0
    if kind == "sine":
        return amp * np.sin(w * t + phase)
    if kind == "damped":
        # total decay over the record between 1/2 and 1/20
        zeta_w = np.log(2 + 18 * p) / dur
        return amp * np.exp(-zeta_w * t) * np.sin(w * t + phase)
    if kind == "chirp":
        # instantaneous frequency drifts 20 % (up or down), centred on f0
        sign = 1.0 if p < 0.5 else -1.0
        k = sign * 0.2 * f0 / dur
        return amp * np.sin(2 * np.pi * ((f0 - 0.5 * k * dur) * t + 0.5 * k * t**2) + phase)
    if kind == "beats":
        # two close frequencies, 5-20 % apart, the second weaker (pendulum + slider)
        f2 = f0 * (1.05 + 0.15 * p)
        return amp * (np.sin(w * t + phase) + (0.25 + 0.4 * p) * np.sin(2 * np.pi * f2 * t))
    if kind == "am":
        fm = f0 / (6 + 10 * p)
        return (
            amp * (1 + (0.2 + 0.5 * p) * np.sin(2 * np.pi * fm * t + 1.1)) * np.sin(w * t + phase)
        )
    if kind == "offset":
        # mean far from 0 so that some apexes change sign, plus a slow drift
        c = amp * (-1.5 + 3.0 * p)
        drift = 0.3 * amp * np.sin(2 * np.pi * t / dur)
        return c + drift + amp * np.sin(w * t + phase)
    raise ValueError(kind)


KINDS = ("sine", "damped", "chirp", "beats", "am", "offset")


def make_case(
    seed: int,
    kind: str,
    rate: float,
    f0: float,
    n_periods: float,
    *,
    noise: float,
    delay_s: float,
    gain: float,
    offset: float,
    gaps: int,
    truth_gaps: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Truth and estimate; the estimate is gain x truth(t - delay) + offset + coloured noise."""
    rng = np.random.default_rng(seed)
    n = round(n_periods / f0 * rate)
    t = np.arange(n) / rate
    amp = rng.uniform(5.0, 40.0)
    phase = rng.uniform(0, 2 * np.pi)
    p = rng.uniform()
    true = truth_signal(kind, t, f0, amp, phase, p, n / rate)
    est = gain * truth_signal(kind, t - delay_s, f0, amp, phase, p, n / rate) + offset
    if noise > 0:
        est = est + coloured_noise(rng, n, noise, 1 / rate)
    for x, k in ((est, gaps), (true, truth_gaps)):
        for _ in range(k):
            length = int(rng.integers(1, max(2, int(0.3 * rate / f0))))
            start = int(rng.integers(0, max(1, n - length)))
            x[start : start + length] = np.nan
    return t, true, est


def assert_same(
    t: np.ndarray,
    true: np.ndarray,
    est: np.ndarray,
    f0: float,
    periods: str = "centred",
    dominant_hz: float | None = None,
) -> None:
    """compare_angle and the reference agree on every apex, pair and summary measure."""
    ours = compare_angle(t, true, est, periods=periods, dominant_hz=dominant_hz)
    tr, es, rows, summ = ref_compare(t, true, est, f0, periods)
    for name, got, ref in (
        ("true", ours.true_apex_set, tr),
        ("est", ours.est_apex_set, es),
    ):
        assert got.index.tolist() == ref.idx.tolist(), f"{name} apexes differ"
        assert got.is_max.tolist() == ref.is_max.tolist(), f"{name} kinds differ"
        np.testing.assert_allclose(got.t_s, ref.t, rtol=0, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(got.theta_deg, ref.theta, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(got.f_hz, ref.f, rtol=0, atol=1e-10, err_msg=name)
    table = ours.apexes
    for col, key in (
        ("t_est_s", "t_est"),
        ("theta_est_deg", "theta_est"),
        ("f_est_hz", "f_est"),
        ("e_pct", "e_pct"),
    ):
        np.testing.assert_allclose(
            table[col].to_numpy(float), rows[key], rtol=1e-9, atol=1e-9, err_msg=col
        )
    for key, value in summ.items():
        assert ours.summary[key] == pytest.approx(value, rel=1e-7, abs=1e-9, nan_ok=True), key


# (kind, rate Hz, f0 Hz, periods, noise deg, delay in T0, gain, offset deg, est gaps, truth gaps)
GRID = [
    ("sine", 120.0, 0.71, 30, 0.0, 0.0, 1.0, 0.0, 0, 0),
    ("sine", 50.0, 3.0, 200, 0.3, 0.05, 0.9, 0.0, 2, 0),
    ("sine", 500.0, 0.3, 4, 1.0, -0.1, 1.0, 2.0, 1, 1),
    ("damped", 200.0, 1.3, 40, 0.05, 0.02, 1.1, 0.0, 3, 0),
    ("damped", 60.0, 0.45, 200, 0.2, 0.0, 1.0, -3.0, 0, 2),
    ("damped", 500.0, 2.7, 4, 0.5, 0.2, 0.95, 0.0, 0, 0),
    ("chirp", 100.0, 0.9, 40, 0.1, 0.0, 1.0, 0.0, 2, 0),
    ("chirp", 250.0, 2.2, 200, 1.0, 0.3, 1.2, 1.0, 4, 1),
    ("chirp", 50.0, 0.35, 4.5, 0.0, -0.05, 0.8, 0.0, 0, 0),
    ("beats", 120.0, 0.7, 60, 0.2, 0.04, 1.0, 0.0, 2, 0),
    ("beats", 500.0, 1.6, 10, 0.05, 0.0, 0.9, -1.0, 1, 1),
    ("beats", 50.0, 2.9, 200, 0.5, 0.1, 1.05, 0.0, 3, 0),
    ("am", 120.0, 1.1, 40, 0.3, 0.0, 1.0, 0.0, 1, 0),
    ("am", 200.0, 0.3, 10, 1.0, 0.15, 0.9, 0.5, 0, 2),
    ("am", 60.0, 2.4, 200, 0.1, -0.2, 1.1, 0.0, 5, 0),
    ("offset", 120.0, 0.8, 30, 0.2, 0.0, 1.0, 0.0, 2, 0),
    ("offset", 500.0, 1.9, 40, 0.05, 0.05, 0.9, 3.0, 0, 1),
    ("offset", 50.0, 0.5, 4, 0.5, 0.4, 1.0, -2.0, 1, 0),
]


@pytest.mark.parametrize("periods", ["centred", "consecutive"])
@pytest.mark.parametrize("case", range(len(GRID)))
def test_reference_agrees_on_a_grid_of_unseen_signals(case: int, periods: str) -> None:
    kind, rate, f0, nper, noise, delay, gain, offset, gaps, tgaps = GRID[case]
    t, true, est = make_case(
        1000 + case,
        kind,
        rate,
        f0,
        nper,
        noise=noise,
        delay_s=delay / f0,
        gain=gain,
        offset=offset,
        gaps=gaps,
        truth_gaps=tgaps,
    )
    assert_same(t, true, est, f0, periods, dominant_hz=f0)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    kind=st.sampled_from(KINDS),
    rate=st.sampled_from([50.0, 60.0, 100.0, 120.0, 200.0, 250.0, 500.0]),
    f0=st.floats(0.3, 3.0),
    nper=st.sampled_from([4.0, 4.5, 7.3, 20.0, 200.0]),
    noise=st.sampled_from([0.0, 0.05, 0.2, 1.0]),
    delay=st.floats(-0.45, 0.45),
    gain=st.floats(0.7, 1.3),
    offset=st.floats(-5.0, 5.0),
    gaps=st.integers(0, 5),
    tgaps=st.integers(0, 2),
    periods=st.sampled_from(["centred", "consecutive"]),
)
def test_reference_agrees_on_random_unseen_signals(
    seed: int,
    kind: str,
    rate: float,
    f0: float,
    nper: float,
    noise: float,
    delay: float,
    gain: float,
    offset: float,
    gaps: int,
    tgaps: int,
    periods: str,
) -> None:
    if nper * rate / f0 > 40000:  # keep the brute-force reference quick
        nper = 20.0
    t, true, est = make_case(
        seed,
        kind,
        rate,
        f0,
        nper,
        noise=noise,
        delay_s=delay / f0,
        gain=gain,
        offset=offset,
        gaps=gaps,
        truth_gaps=tgaps,
    )
    # Both implementations follow the documented rules, which are unambiguous only where
    # the swing stands well above the noise: where a decayed swing is within a few noise
    # SDs, which of two bumps in one trough is "the" apex is not a question of the rules.
    win = max(int(rate / f0), 2)
    clean = true[np.isfinite(true)]
    swing = min(np.ptp(clean[:win]), np.ptp(clean[-win:])) / 2
    assume(noise == 0.0 or swing >= 10.0 * noise)
    assert_same(t, true, est, f0, periods, dominant_hz=f0)


@pytest.mark.parametrize("case", [0, 3, 6, 9, 12, 15])
def test_default_dominant_frequency_matches_the_reference(case: int) -> None:
    kind, rate, f0, nper, noise, delay, gain, offset, gaps, tgaps = GRID[case]
    t, true, est = make_case(
        2000 + case,
        kind,
        rate,
        f0,
        nper,
        noise=noise,
        delay_s=delay / f0,
        gain=gain,
        offset=offset,
        gaps=gaps,
        truth_gaps=tgaps,
    )
    f_ref = ref_dominant(true, t[1] - t[0])
    assert dominant_frequency(true, t[1] - t[0]) == pytest.approx(f_ref, rel=1e-12)
    assert abs(f_ref / f0 - 1) < 0.06  # the spectral peak is the oscillation's
    assert_same(t, true, est, f_ref)  # compare_angle finds f0 itself


# --------------------------------------------------------------------------------------
# Against the analytic signals themselves (independent of both implementations)
# --------------------------------------------------------------------------------------


def analytic_extrema(g: Callable[[np.ndarray], np.ndarray], t0: float, t1: float) -> np.ndarray:
    """Times of the extrema of a smooth g on [t0, t1]: roots of a fine central difference."""
    from scipy.optimize import brentq

    def dg(s: np.ndarray) -> np.ndarray:
        return (g(s + 1e-7) - g(s - 1e-7)) / 2e-7

    tt = np.linspace(t0, t1, 200_001)
    dv = dg(tt)
    cross = np.flatnonzero(np.sign(dv[:-1]) != np.sign(dv[1:]))
    return np.array([brentq(dg, tt[i], tt[i + 1], xtol=1e-13) for i in cross])


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("rate", [50.0, 120.0, 500.0])
def test_every_genuine_apex_is_found_including_those_at_the_record_ends(
    kind: str, rate: float
) -> None:
    """Each extremum whose 7-sample window lies in the record is found, and nothing else.

    Before the hidden-base rule, an apex within about T0/6 of either end was lost (scipy's
    prominence sees only the few samples on the cut side).
    """
    rng = np.random.default_rng(int(rate) + len(kind))
    missed_total = 0
    for _ in range(4):
        f0 = rng.uniform(0.3, 3.0)
        n = round(float(rng.choice([4.0, 10.0])) / f0 * rate)
        t = np.arange(n) / rate
        amp, phase, p = rng.uniform(5, 40), rng.uniform(0, 2 * np.pi), rng.uniform()
        dur = n / rate
        x = truth_signal(kind, t, f0, amp, phase, p, dur)
        found = find_apexes(t, x, dominant_hz=f0)
        # the discrete extremum must have 3 samples each side: true extrema within
        # [2.5, n - 3.5] samples can be detected (their nearest sample is >= 3 from an end)
        signal = partial(truth_signal, kind, f0=f0, amp=amp, phase=phase, p=p, dur=dur)
        exact = analytic_extrema(signal, 2.5 / rate, (n - 3.5) / rate)
        got = found["t_s"].to_numpy()
        for te in exact:
            near = np.abs(got - te)
            j = int(np.argmin(near))
            if near[j] > 0.5 / rate:
                missed_total += 1
                continue
            assert near[j] < 0.01 / rate  # the spline refinement: < 1 % of a sample
            assert (
                abs(
                    found["theta_deg"].iloc[j]
                    - truth_signal(kind, np.array([te]), f0, amp, phase, p, dur)[0]
                )
                < 1e-3
            )
        extra = [tg for tg in got if np.min(np.abs(exact - tg)) > 0.5 / rate]
        assert not extra, f"spurious apexes at {extra} s"
    assert missed_total == 0


def test_noise_bumps_at_the_record_ends_stay_rejected() -> None:
    """A hidden base never rescues a bump: in a trough both its descents are small."""
    rate, f0 = 120.0, 0.8
    t = np.arange(int(10 / f0 * rate)) / rate
    # the record starts and ends in a trough (minimum at t = 0 and at the end)
    x = -20 * np.cos(2 * np.pi * f0 * t)
    # 1 deg bumps 6 samples from each end: their outer base is the record's end (hidden)
    bump = np.exp(-0.5 * ((t - 0.05) / 0.01) ** 2)
    bump += np.exp(-0.5 * ((t - (t[-1] - 0.05)) / 0.01) ** 2)
    candidates = ssig.find_peaks(x + bump)[0]
    assert candidates[0] == 6 and candidates[-1] == t.size - 7  # the test can fail
    found = find_apexes(t, x + bump, dominant_hz=f0)
    clean = find_apexes(t, x, dominant_hz=f0)
    maxima = found.loc[found["kind"] == "max", "t_s"].to_numpy()
    np.testing.assert_allclose(maxima, clean.loc[clean["kind"] == "max", "t_s"], atol=1e-3)
    # the troughs at the ends are genuine minima, each found beside the bump
    assert (found["kind"] == "min").sum() == (clean["kind"] == "min").sum()


def test_an_apex_beside_a_long_gap_is_found_and_its_frequency_is_nan() -> None:
    """A gap hiding the trough after a maximum hides that side's base, not the apex."""
    rate, f0 = 100.0, 1.0
    t = np.arange(1000) / rate
    x = 10 * np.sin(2 * np.pi * f0 * t)
    x[530:640] = np.nan  # 1.1 periods: the extrema at 5.75 and 6.25 s are lost
    found = find_apexes(t, x, dominant_hz=f0)
    exact = 0.25 + 0.5 * np.arange(20)  # extrema at 0.25, 0.75, ... s
    missing = (exact * rate > 527) & (exact * rate < 643)  # 7-sample window not complete
    np.testing.assert_allclose(found["t_s"], exact[~missing], atol=1e-6)
    f = found.set_index(found["t_s"].round(2))["f_hz"]
    # eq. 8 (centred) uses two apexes either side: those reaching across the gap are NaN
    assert np.isnan(f[[4.75, 5.25, 6.75, 7.25]]).all()
    assert np.isfinite(f[[4.25, 7.75]]).all()


@pytest.mark.parametrize("rate", [50.0, 500.0])
@pytest.mark.parametrize("f0", [0.3, 3.0])
def test_eq8_on_a_chirp_follows_the_instantaneous_frequency(rate: float, f0: float) -> None:
    """Centred: F is the frequency at the apex; consecutive: half a period later (Hz)."""
    n = int(10 / f0 * rate)
    t = np.arange(n) / rate
    dur = n / rate
    k = 0.2 * f0 / dur  # the frequency drifts 20 % over the record
    x = 15 * np.sin(2 * np.pi * ((f0 - 0.5 * k * dur) * t + 0.5 * k * t**2) + 0.4)
    per_period = k / f0  # frequency change over one period, Hz

    def f_at(s: np.ndarray) -> np.ndarray:
        return f0 - 0.5 * k * dur + k * s

    cen = find_apexes(t, x, dominant_hz=f0, periods="centred").dropna()
    con = find_apexes(t, x, dominant_hz=f0, periods="consecutive").dropna()
    assert len(cen) >= 16 and len(con) >= 14
    assert np.max(np.abs(cen["f_hz"] - f_at(cen["t_s"].to_numpy()))) < 0.02 * per_period
    assert np.max(np.abs(con["f_hz"] - f_at(con["t_s"].to_numpy() + 0.5 / f0))) < 0.1 * per_period


@pytest.mark.parametrize("rate", [50.0, 120.0, 500.0])
def test_frequency_in_hz_lag_sign_and_e_pct_signs_on_known_distortions(rate: float) -> None:
    f0, amp = 1.3, 12.0
    t = np.arange(int(20 / f0 * rate)) / rate
    true = amp * np.sin(2 * np.pi * f0 * t + 0.2)
    # a pure gain: E% = 100 (1 - g) at maxima and minima, same times, dispersion 0
    c = compare_angle(t, true, 0.9 * true)
    np.testing.assert_allclose(c.apexes["e_pct"], 10.0, atol=1e-9)
    np.testing.assert_allclose(c.apexes["f_true_hz"].dropna(), f0, atol=1e-5)  # Hz, not rad/s
    assert c.summary["s_max_hz"] == pytest.approx(0, abs=1e-12)
    # a positive offset: amplitude over-stated at maxima (E% < 0), under-stated at minima
    c = compare_angle(t, true, true + 1.0)
    assert c.summary["e_pct_max_mean"] == pytest.approx(-100 / amp, rel=1e-6)
    assert c.summary["e_pct_min_mean"] == pytest.approx(100 / amp, rel=1e-6)
    # a delay of 0.1 period: est late -> lag > 0, pairs kept, frequencies unchanged
    d = 0.1 / f0
    late = amp * np.sin(2 * np.pi * f0 * (t - d) + 0.2)
    c = compare_angle(t, true, late)
    assert c.summary["lag_ms"] == pytest.approx(1e3 * d, abs=1e3 * 0.01 / rate)
    paired = c.apexes.dropna(subset=["t_est_s"])
    np.testing.assert_allclose(paired["t_est_s"] - paired["t_true_s"], d, atol=1e-3 / rate)
    assert c.summary["s_min_hz"] == pytest.approx(0, abs=1e-5)
    # a delay of 0.3 period (> pair tolerance 0.25 T0): no pair, the lag still measured
    d = 0.3 / f0
    c = compare_angle(t, true, amp * np.sin(2 * np.pi * f0 * (t - d) + 0.2))
    assert c.summary["n_paired_max"] == 0 and c.summary["n_paired_min"] == 0
    assert c.summary["lag_ms"] == pytest.approx(1e3 * d, abs=1e3 * 0.01 / rate)
    assert np.isnan(c.summary["s_max_hz"]) and np.isnan(c.summary["e_pct_max_mean"])


def test_hf_power_ratio_counts_the_band_edge_bin_in_band_however_it_is_rounded() -> None:
    """The default cutoff is a bin frequency, and k / (T dt), k * (1 / (T dt)) (numpy's
    rfftfreq) can differ by an ulp. Before the fix a cutoff one ulp below the bin counted the
    edge bin as high-frequency (+30 % here; 15x on one of the unseen signals)."""
    rate, n = 50.0, 88
    dt = 1 / rate
    t = np.arange(n) * dt
    true = 10 * np.sin(2 * np.pi * 2.2 * t)
    est = 0.95 * true + coloured_noise(np.random.default_rng(7), n, 0.5, dt)
    edge = band_edge_hz(true, dt)
    k = round(edge * n * dt)
    cutoffs = [edge, np.fft.rfftfreq(n, dt)[k], np.nextafter(edge, 0), np.nextafter(edge, 9)]
    ratios = [hf_power_ratio(true, est, dt, c) for c in cutoffs]
    # the reference: |rfft|^2 of the de-meaned, Hann-windowed error strictly above bin k
    w = np.hanning(n)
    pe = np.abs(np.fft.rfft((est - true - (est - true).mean()) * w)) ** 2
    pt = np.abs(np.fft.rfft((true - true.mean()) * w)) ** 2
    np.testing.assert_allclose(ratios, pe[k + 1 :].sum() / pt[1:].sum(), rtol=1e-12)
    assert pe[k] > 0.1 * pe[k + 1 :].sum()  # the edge bin matters here: the test can fail
    ratio = compare_angle(t, true, est).summary["hf_power_ratio"]
    assert ratio == pytest.approx(ratios[0], rel=1e-12)


def test_a_drift_larger_than_the_swing_needs_dominant_hz() -> None:
    """The documented limit of the spectral peak: a slow drift up to ~ the swing is fine."""
    rate, f0, amp = 120.0, 0.8, 20.0
    t = np.arange(int(20 / f0 * rate)) / rate
    u = t / (t[-1] + 1 / rate)
    swing = amp * np.sin(2 * np.pi * f0 * t + 0.3)
    n_exact = 40  # two extrema per period, none lost at the ends
    for drift in (2 * amp * (2 * u - 1) ** 2, 1 * amp * np.sin(2 * np.pi * u + 0.4)):
        assert len(find_apexes(t, swing + drift)) == n_exact
    large = 3 * amp * np.sin(2 * np.pi * u + 0.4)
    assert dominant_frequency(swing + large, 1 / rate) < 0.2 * f0  # the drift's peak
    assert len(find_apexes(t, swing + large)) < n_exact / 2
    assert len(find_apexes(t, swing + large, dominant_hz=f0)) == n_exact


@pytest.mark.parametrize("q", [0.01, 0.088, 0.35])
def test_quantised_plateaus_bound_the_apex_error_as_documented(q: float) -> None:
    """An encoder-like truth: the spline's overshoot at a flat top's corners (documented)."""
    rate, f0, amp = 120.0, 0.7137, 20.0
    t = np.arange(int(30 * rate)) / rate
    worst_t = worst_f = 0.0
    for phase in np.linspace(0, 2 * np.pi, 5, endpoint=False):
        x = np.round(amp * np.sin(2 * np.pi * f0 * t + phase) / q) * q
        found = find_apexes(t, x, dominant_hz=f0)
        ref = ref_apexes(t, x, f0)
        np.testing.assert_allclose(found["t_s"], ref.t, atol=1e-9)  # same measure
        w = 2 * np.pi * f0
        target = np.where(found["kind"] == "max", np.pi / 2, 3 * np.pi / 2)
        k = np.round((w * found["t_s"] + phase - target) / (2 * np.pi))
        exact = (target + 2 * np.pi * k - phase) / w
        worst_t = max(worst_t, float(np.max(np.abs(found["t_s"] - exact))) * rate)
        worst_f = max(worst_f, float(np.nanmax(np.abs(found["f_hz"] - f0))))
        assert np.max(np.abs(np.abs(found["theta_deg"]) - amp)) < q
    assert worst_t < 1.5  # samples
    assert worst_f < 5e-3  # Hz


# --------------------------------------------------------------------------------------
# Statistics against scipy / statsmodels on random data
# --------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    s_a=st.floats(1e-4, 1.0),
    s_b=st.floats(1e-4, 1.0),
    n_a=st.integers(3, 300),
    n_b=st.integers(3, 300),
    confidence=st.sampled_from([0.9, 0.95, 0.99]),
)
def test_f_test_against_scipy_with_eq10_degrees_of_freedom(
    s_a: float, s_b: float, n_a: int, n_b: int, confidence: float
) -> None:
    r = f_test_dispersion(s_a, n_a, s_b, n_b, confidence=confidence)
    f = s_a**2 / s_b**2
    dist = sstats.f(n_a - 2, n_b - 2)
    assert (r["df1"], r["df2"]) == (n_a - 2, n_b - 2)
    assert r["statistic"] == pytest.approx(f, rel=1e-12)
    assert r["p_one_sided"] == pytest.approx(dist.sf(f), rel=1e-9, abs=1e-300)
    assert r["p"] == pytest.approx(min(1.0, 2 * min(dist.sf(f), dist.cdf(f))), rel=1e-9)
    assert r["critical"] == pytest.approx(dist.ppf(confidence), rel=1e-10)
    assert r["significant"] == (f > dist.ppf(confidence))


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(5, 80),
    shift=st.floats(-1.0, 1.0),
    confidence=st.sampled_from([0.9, 0.95, 0.99]),
    n_nan=st.integers(0, 2),
    ties=st.booleans(),
)
def test_paired_t_and_wilcoxon_against_scipy_and_statsmodels(
    seed: int, n: int, shift: float, confidence: float, n_nan: int, ties: bool
) -> None:
    from statsmodels.stats.weightstats import DescrStatsW

    rng = np.random.default_rng(seed)
    a = rng.normal(0, 2, n)
    b = a - shift + rng.normal(0, 1, n)
    if ties:  # E% rounded to 0.1 %: ties and zero differences
        a, b = np.round(a, 1), np.round(b, 1)
        b[0] = a[0]
    a[rng.choice(n, n_nan, replace=False)] = np.nan
    ok = np.isfinite(a) & np.isfinite(b)
    d = a[ok] - b[ok]
    r = paired_t_test(a, b, confidence=confidence)
    assert r["n"] == ok.sum() and r["df"] == ok.sum() - 1
    if d.std() > 0:
        ref = sstats.ttest_rel(a[ok], b[ok])
        assert r["statistic"] == pytest.approx(ref.statistic, rel=1e-9)
        assert r["p"] == pytest.approx(ref.pvalue, rel=1e-9, abs=1e-15)
        lo, hi = DescrStatsW(d).tconfint_mean(alpha=1 - confidence)
        assert (r["ci_low"], r["ci_high"]) == (
            pytest.approx(lo, rel=1e-9, abs=1e-12),
            pytest.approx(hi, rel=1e-9, abs=1e-12),
        )
    nz = d[d != 0]
    w = wilcoxon_test(a, b)
    assert w["n"] == ok.sum() and w["n_nonzero"] == nz.size
    if nz.size >= 1:
        ref_w = sstats.wilcoxon(a[ok], b[ok], zero_method="wilcox")
        assert w["statistic"] == pytest.approx(ref_w.statistic, abs=1e-9)
        assert w["p"] == pytest.approx(ref_w.pvalue, rel=1e-9, abs=1e-15)
        ranks = sstats.rankdata(np.abs(nz))
        r_plus, r_minus = ranks[nz > 0].sum(), ranks[nz < 0].sum()
        assert w["effect"] == pytest.approx((r_plus - r_minus) / (r_plus + r_minus), abs=1e-12)


@settings(max_examples=80, deadline=None)
@given(
    p=st.lists(
        st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.01, 0.05, np.nan])),
        min_size=1,
        max_size=40,
    ),
    method=st.sampled_from(["holm", "fdr_bh", "bonferroni"]),
)
def test_correct_pvalues_against_statsmodels_with_ties_and_nan(p: list[float], method: str) -> None:
    arr = np.array(p, dtype=float)
    got = correct_pvalues(arr, method)
    ok = np.isfinite(arr)
    assert np.isnan(got[~ok]).all()
    if ok.any():
        ref = multipletests(arr[ok], method=method)[1]
        np.testing.assert_allclose(got[ok], ref, rtol=0, atol=1e-14)
