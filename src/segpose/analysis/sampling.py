"""Sampling helpers shared by the measures: uniform time check, gap filling, dominant frequency."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sfft

from ..errors import DataError

FloatArray = NDArray[np.float64]


def sampling_interval(time_s: ArrayLike) -> float:
    """Return the constant sampling interval of ``time_s`` in seconds.

    Parameters
    ----------
    time_s : array_like, shape (T,)
        Sample times in seconds, at least 2, finite and uniformly increasing.

    Returns
    -------
    float
        The interval in seconds (the median step; every step is within 1e-6 of it).

    Raises
    ------
    DataError
        If the times are not finite, not increasing or not uniform (to 1e-6 of the
        interval): the spline windows and the lag are defined in samples.
    """
    t = np.asarray(time_s, dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise DataError(f"time_s must be a 1-D array of at least 2 times, got shape {t.shape}")
    if not np.isfinite(t).all():
        raise DataError(
            "time_s has a non-finite time", frame=int(np.flatnonzero(~np.isfinite(t))[0])
        )
    d = np.diff(t)
    dt = float(np.median(d))
    bad = np.flatnonzero(np.abs(d - dt) > 1e-6 * abs(dt))
    if dt <= 0 or bad.size:
        frame = int(bad[0]) + 1 if bad.size else 1
        raise DataError(f"time_s must be uniformly increasing (median step {dt:g} s)", frame=frame)
    return dt


def fill_gaps(x: FloatArray) -> FloatArray:
    """Replace the NaN of ``x`` by linear interpolation (edges held), for detection only.

    Parameters
    ----------
    x : ndarray, shape (T,)
        A uniformly sampled series, NaN where missing; it is not modified.

    Returns
    -------
    ndarray, shape (T,)
        The series with each gap interpolated linearly between its neighbours and
        leading/trailing gaps held at the nearest present value; ``x`` itself when it
        has no NaN or no finite value at all.
    """
    ok = np.isfinite(x)
    if ok.all() or not ok.any():
        return x
    i = np.arange(x.size)
    return np.interp(i, i[ok], x[ok])


def dominant_frequency(signal: ArrayLike, dt: float) -> float:
    """Return the frequency (Hz) of the highest peak of the signal's amplitude spectrum.

    The signal (gaps filled linearly) is detrended, Hann-windowed and zero-padded
    eightfold; the peak is searched at frequencies of at least one cycle per record
    and refined by a parabola through the log-magnitudes of the three bins around it.

    Parameters
    ----------
    signal : array_like, shape (T,)
        The series (any unit), uniformly sampled, NaN where missing.
    dt : float, s
        Sampling interval.

    Returns
    -------
    float
        The dominant frequency in Hz; NaN when the signal has fewer than 8 finite
        samples or no variation.
    """
    x = np.asarray(signal, dtype=np.float64)
    ok = np.isfinite(x)
    if ok.sum() < 8:
        return float("nan")
    x = fill_gaps(x)
    n = x.size
    i = np.arange(n)
    x = x - np.polyval(np.polyfit(i, x, 1), i)
    nfft = sfft.next_fast_len(8 * n)
    mag = np.abs(sfft.rfft(x * np.hanning(n), nfft))
    first = int(np.ceil(nfft / n))  # bin of one cycle per record
    if first + 1 >= mag.size or not np.any(mag[first:] > 0):
        return float("nan")
    k = first + int(np.argmax(mag[first:]))
    shift = 0.0
    if first < k < mag.size - 1 and np.all(mag[k - 1 : k + 2] > 0):
        a, b, c = np.log(mag[k - 1 : k + 2])
        denom = a - 2 * b + c
        shift = 0.5 * (a - c) / denom if denom < 0 else 0.0
    return float((k + shift) / (nfft * dt))
