"""Measures of one estimated angle series against its truth (Senesh & Wolf 2009, section 3.3).

Each function is a small vectorised formula; :func:`segpose.analysis.compare_angle`
combines them. Sign conventions:

* error = estimate - truth (deg);
* E% (eq. 9) = (|θ_m| - |θ_e|) / |θ_m| x 100, θ_m the true (measured) apex and θ_e the
  estimated one: positive when the estimate under-states the amplitude;
* lag > 0 when the estimate is late: est(t) ≈ true(t - lag).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sfft

from ..errors import ParameterError
from .sampling import fill_gaps

FloatArray = NDArray[np.float64]


def relative_amplitude_error(theta_true: ArrayLike, theta_est: ArrayLike) -> FloatArray:
    """Compute the relative amplitude error of eq. 9, in percent, signed.

    E% = (|θ_m| - |θ_e|) / |θ_m| x 100 with θ_m the true apex angle and θ_e the
    estimated one. NaN where either is NaN or θ_m = 0 (no amplitude to compare).

    Parameters
    ----------
    theta_true, theta_est : array_like
        Apex angles (any unit, the same for both).

    Returns
    -------
    ndarray
        E% per apex.
    """
    m = np.abs(np.asarray(theta_true, dtype=np.float64))
    e = np.abs(np.asarray(theta_est, dtype=np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = (m - e) / m * 100.0
    return np.where(m > 0, out, np.nan)


#: Short name of :func:`relative_amplitude_error`, as the paper writes it (E%, eq. 9).
e_pct = relative_amplitude_error


def dispersion(f_est: ArrayLike, f_true: ArrayLike) -> tuple[float, int]:
    """Compute the dispersion of eq. 10: s = sqrt(Σ (F_i - F̂_i)² / (n - 2)).

    F_i are the estimated signal's instantaneous frequencies and F̂_i the truth's at
    the same (paired) apexes; pairs with a NaN on either side are left out and n
    counts the rest. The n - 2 degrees of freedom are the paper's.

    Parameters
    ----------
    f_est : array_like, shape (m,), Hz
        Eq. 8 frequencies of the estimated signal at the paired apexes (NaN where
        undefined or unpaired).
    f_true : array_like, shape (m,), Hz
        Eq. 8 frequencies of the truth at the same apexes, in the same order.

    Returns
    -------
    s : float
        In the unit of the frequencies (Hz); NaN when n <= 2.
    n : int
        Number of pairs used.
    """
    a = np.asarray(f_est, dtype=np.float64)
    b = np.asarray(f_true, dtype=np.float64)
    ok = np.isfinite(a) & np.isfinite(b)
    n = int(ok.sum())
    if n <= 2:
        return float("nan"), n
    d = a[ok] - b[ok]
    return float(np.sqrt(np.dot(d, d) / (n - 2))), n


def error_stats(true_deg: ArrayLike, est_deg: ArrayLike) -> dict[str, float]:
    """Compute the RMS, maximum absolute and second-difference RMS of the error est - true.

    Frames where either series is NaN are left out; the second difference uses
    only triples of consecutive frames that are all present.

    Parameters
    ----------
    true_deg : array_like, shape (T,)
        True angle, deg, NaN where missing.
    est_deg : array_like, shape (T,)
        Estimated angle on the same frames, deg, NaN where missing.

    Returns
    -------
    dict
        ``rms_deg``, ``max_err_deg``, ``smoothness_deg`` (RMS of
        e[t+1] - 2 e[t] + e[t-1]: near 0 for a smooth error, large for "noisy with
        fluctuation"), ``n_frames_compared`` (frames compared). NaN when nothing to compare.
    """
    err = np.asarray(est_deg, dtype=np.float64) - np.asarray(true_deg, dtype=np.float64)
    ok = np.isfinite(err)
    nan = float("nan")
    if not ok.any():
        return {"rms_deg": nan, "max_err_deg": nan, "smoothness_deg": nan, "n_frames_compared": 0.0}
    e = err[ok]
    d2 = err[2:] - 2.0 * err[1:-1] + err[:-2]
    d2 = d2[np.isfinite(d2)]
    return {
        "rms_deg": float(np.sqrt(np.mean(e * e))),
        "max_err_deg": float(np.max(np.abs(e))),
        "smoothness_deg": float(np.sqrt(np.mean(d2 * d2))) if d2.size else nan,
        "n_frames_compared": float(e.size),
    }


def lag_correlation(
    true_deg: ArrayLike, est_deg: ArrayLike, max_lag: int
) -> tuple[NDArray[np.intp], FloatArray]:
    """Compute the Pearson correlation of est[n + τ] with true[n] for |τ| <= max_lag.

    Each lag's coefficient uses only the frames where both shifted series are present
    (the present pairs), with their own means and variances (computed with FFTs of the
    series, their squares and their masks), so gaps and the record's ends do not bias
    the peak.

    Parameters
    ----------
    true_deg : array_like, shape (T,)
        True angle, deg, NaN where missing.
    est_deg : array_like, shape (T,)
        Estimated angle on the same uniform frames, deg, NaN where missing.
    max_lag : int
        Largest lag searched, in samples (>= 0).

    Returns
    -------
    lags : ndarray of int (2 max_lag + 1,)
        The lags τ in samples, from ``-max_lag`` to ``max_lag``.
    rho : ndarray (2 max_lag + 1,)
        Correlation coefficient per lag (NaN where undefined).
    """
    x = np.asarray(true_deg, dtype=np.float64)
    y = np.asarray(est_deg, dtype=np.float64)
    mx, my = np.isfinite(x), np.isfinite(y)
    x0, y0 = np.where(mx, x, 0.0), np.where(my, y, 0.0)
    # centre on overall means so that the sums below do not cancel catastrophically
    if mx.any():
        x0 = np.where(mx, x0 - x0[mx].mean(), 0.0)
    if my.any():
        y0 = np.where(my, y0 - y0[my].mean(), 0.0)
    nfft = sfft.next_fast_len(x.size + max_lag + 1)
    X, MX, X2 = (sfft.rfft(a, nfft) for a in (x0, mx.astype(np.float64), x0 * x0))
    Y, MY, Y2 = (sfft.rfft(a, nfft) for a in (y0, my.astype(np.float64), y0 * y0))

    def corr(A: NDArray[np.complex128], B: NDArray[np.complex128]) -> FloatArray:
        c = sfft.irfft(A * np.conj(B), nfft)  # c[τ] = Σ_n a[n + τ] b[n], circular
        return np.concatenate((c[nfft - max_lag :], c[: max_lag + 1]))

    n = np.round(corr(MY, MX))
    sy, sx, sxy = corr(Y, MX), corr(MY, X), corr(Y, X)
    syy, sxx = corr(Y2, MX), corr(MY, X2)
    with np.errstate(divide="ignore", invalid="ignore"):
        cov = sxy - sx * sy / n
        vx = sxx - sx * sx / n
        vy = syy - sy * sy / n
        rho = np.where((n > 2) & (vx > 0) & (vy > 0), cov / np.sqrt(vx * vy), np.nan)
    return np.arange(-max_lag, max_lag + 1), rho


def lag_seconds(true_deg: ArrayLike, est_deg: ArrayLike, dt: float, max_lag_s: float) -> float:
    """Compute the delay of the estimate behind the truth by cross-correlation.

    The lag is the τ maximising :func:`lag_correlation` within ±``max_lag_s``,
    refined to a fraction of a sample by the vertex of the parabola through the
    coefficients at τ-1, τ, τ+1. Positive when the estimate is late
    (est(t) ≈ true(t - lag)).

    Parameters
    ----------
    true_deg : array_like, shape (T,)
        True angle, deg, NaN where missing.
    est_deg : array_like, shape (T,)
        Estimated angle on the same frames, deg, NaN where missing.
    dt : float, s
        Sampling interval of both series.
    max_lag_s : float, s
        Half-width of the lag search window (rounded down to whole samples); NaN or
        less than one sample gives NaN.

    Returns
    -------
    float
        Lag in seconds; NaN when the maximum lies on the edge of the search window
        (no interior peak: the delay is larger than the window or undefined).
    """
    max_lag = int(np.floor(max_lag_s / dt)) if np.isfinite(max_lag_s) else 0
    if max_lag < 1:
        return float("nan")
    lags, rho = lag_correlation(true_deg, est_deg, max_lag)
    if not np.isfinite(rho).any():
        return float("nan")
    k = int(np.nanargmax(rho))
    if k == 0 or k == rho.size - 1 or not np.isfinite(rho[k - 1 : k + 2]).all():
        return float("nan")
    a, b, c = rho[k - 1 : k + 2]
    denom = a - 2.0 * b + c
    shift = 0.5 * (a - c) / denom if denom < 0 else 0.0
    return float((lags[k] + shift) * dt)


def _spectrum(x: FloatArray) -> FloatArray:
    """One-sided power of a de-meaned, gap-filled, Hann-windowed series (DC bin dropped)."""
    x = fill_gaps(x)
    x = x - x.mean()
    p = np.abs(sfft.rfft(x * np.hanning(x.size))) ** 2
    p[0] = 0.0
    return p


def band_edge_hz(true_deg: ArrayLike, dt: float, fraction: float = 0.99) -> float:
    """Return the lowest frequency below which ``fraction`` of the truth's power lies.

    The power is the one-sided spectrum of the gap-filled, de-meaned, Hann-windowed
    series, DC bin dropped.

    Parameters
    ----------
    true_deg : array_like, shape (T,)
        True angle, deg, NaN where missing (gaps are filled linearly).
    dt : float, s
        Sampling interval.
    fraction : float, default 0.99
        Fraction of the total power, in (0, 1].

    Returns
    -------
    float
        The band edge in Hz (a multiple of the frequency resolution 1 / (T dt));
        NaN when fewer than 8 samples are finite or the series has no power.
    """
    x = np.asarray(true_deg, dtype=np.float64)
    if np.isfinite(x).sum() < 8:
        return float("nan")
    p = _spectrum(x)
    total = p.sum()
    if total <= 0:
        return float("nan")
    k = int(np.searchsorted(np.cumsum(p), fraction * total))
    return float(k / (x.size * dt))


def hf_power_ratio(true_deg: ArrayLike, est_deg: ArrayLike, dt: float, cutoff_hz: float) -> float:
    """Compute the power of the error above ``cutoff_hz`` over the truth's total power.

    Both series are kept on the frames where both are present, the error est - true
    and the truth are gap-filled linearly, de-meaned and Hann-windowed (``np.hanning``),
    and their powers |rfft|² summed (the truth's total without the DC bin). The ratio
    is 0 for a perfect estimate and grows with the "noise with fluctuation" the paper
    sees in PCT-only estimates; a slow amplitude or offset error, inside the truth's
    band, leaves it near 0.

    Parameters
    ----------
    true_deg : array_like, shape (T,)
        True angle, deg, NaN where missing.
    est_deg : array_like, shape (T,)
        Estimated angle on the same frames, deg, NaN where missing.
    dt : float, s
        Sampling interval.
    cutoff_hz : float, Hz
        Frequencies strictly above it count as high-frequency error (e.g. the truth's
        :func:`band_edge_hz`); a bin within 1e-6 bin width of it is in-band, so the
        band-edge bin never depends on how its frequency was rounded.

    Returns
    -------
    float
        Dimensionless ratio; NaN when fewer than 8 frames have both series, the
        cutoff is not finite, or the truth has no power.
    """
    x = np.asarray(true_deg, dtype=np.float64)
    y = np.asarray(est_deg, dtype=np.float64)
    both = np.isfinite(x) & np.isfinite(y)
    if both.sum() < 8 or not np.isfinite(cutoff_hz):
        return float("nan")
    x = np.where(both, x, np.nan)
    pt = _spectrum(x)
    pe = _spectrum(np.where(both, y, np.nan) - x)
    bins = np.arange(pt.size)
    # a bin within 1e-6 of a bin width of the cutoff is in-band: the default cutoff
    # (band_edge_hz) is a bin frequency, and k/(T dt) or k*(1/(T dt)) differ by an ulp
    above = bins > cutoff_hz * x.size * dt + 1e-6
    total = pt.sum()
    return float(pe[above].sum() / total) if total > 0 else float("nan")


def backbone(apexes: pd.DataFrame, *, which: str = "true") -> pd.DataFrame:
    """Return the frequency backbone (section 3.1, Fig. 2): apex amplitude against frequency.

    Parameters
    ----------
    apexes : pandas.DataFrame
        Either a comparison's ``apexes`` table (columns theta_true_deg, f_true_hz,
        theta_est_deg, f_est_hz) or a :func:`find_apexes` table (theta_deg, f_hz).
    which : {"true", "est"}
        Which signal of a comparison table to use (ignored for a find_apexes table).

    Returns
    -------
    pandas.DataFrame
        Columns kind, k, amplitude_deg (|θ| at the apex), frequency_hz; rows whose
        amplitude or frequency is NaN are dropped.
    """
    if "theta_deg" in apexes.columns:
        theta, freq = apexes["theta_deg"], apexes["f_hz"]
    elif which in ("true", "est"):
        theta, freq = apexes[f"theta_{which}_deg"], apexes[f"f_{which}_hz"]
    else:
        raise ParameterError("backbone", "which", f"must be 'true' or 'est', got {which!r}")
    out = pd.DataFrame(
        {
            "kind": apexes["kind"].to_numpy(),
            "k": apexes["k"].to_numpy(),
            "amplitude_deg": np.abs(theta.to_numpy(dtype=np.float64)),
            "frequency_hz": freq.to_numpy(dtype=np.float64),
        }
    )
    return out.dropna(subset=["amplitude_deg", "frequency_hz"]).reset_index(drop=True)
