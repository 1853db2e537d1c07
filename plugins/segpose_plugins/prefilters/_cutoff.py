"""Automatic cutoff frequencies after Winter: harmonic analysis and residual analysis.

Winter (Biomechanics and Motor Control of Human Movement, ch. 2 — ref. [17] of Senesh & Wolf
2009, who select their cutoff "using harmonic analysis") gives two recipes:

* **harmonic analysis** (:func:`harmonic_cutoff`): look at the power spectrum of the
  measured trajectories; above the signal's band it flattens to the white noise floor of
  the measurement, and the cutoff is where the signal sinks into that floor;
* **residual analysis** (:func:`residual_cutoff`): filter at many cutoffs; the RMS residual
  between raw and filtered data falls linearly with the cutoff once only noise is removed;
  extrapolate that line to 0 Hz and pick the cutoff where the residual equals its intercept.

Both pool every coordinate of every marker of the trial (one cutoff per trial, as in the
paper) and use only gap-free stretches of data. Both are invariant to the length unit.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.signal
from numpy.typing import NDArray

from segpose import DataError, MarkerTrajectories

#: Shortest gap-free stretch (frames) used in the spectrum.
MIN_RUN = 32
#: The noise floor is the median PSD above this fraction of the Nyquist frequency.
FLOOR_BAND = 0.8
#: Signal is "present" where the PSD exceeds the floor by this factor (signal power = noise power).
SIGNAL_OVER_FLOOR = 2.0
#: Number of cutoffs tried by the residual analysis, and the top of their range (× rate).
N_RESIDUAL_CUTOFFS = 100
RESIDUAL_MAX = 0.45


def _runs(visible: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Maximal runs ``[start, stop)`` of True."""
    v = np.concatenate([[False], visible, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(v))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def pooled_spectrum(markers: MarkerTrajectories) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Welch power spectral density summed over the 3 coordinates, averaged over markers and runs.

    Each gap-free run of at least :data:`MIN_RUN` frames contributes, weighted by its length;
    segments are linearly detrended (Winter removes the trend so the ends match).

    Returns
    -------
    freqs : ndarray (F,), Hz
    psd : ndarray (F,), units²/Hz
    """
    vis = markers.visible
    runs = [(i, a, b) for i in range(markers.n_markers) for a, b in _runs(vis[:, i])]
    longest = max((b - a for _, a, b in runs), default=0)
    if longest < MIN_RUN:
        raise DataError(
            f"harmonic analysis needs a gap-free stretch of at least {MIN_RUN} frames; "
            f"the longest is {longest}",
            source=markers.source,
        )
    nperseg = int(2 ** np.floor(np.log2(min(longest, max(MIN_RUN, 4 * markers.rate)))))
    total = np.zeros(nperseg // 2 + 1)
    weight = 0.0
    freqs = np.fft.rfftfreq(nperseg, 1.0 / markers.rate)
    for i, a, b in runs:
        if b - a < nperseg:
            continue
        x = markers.positions[a:b, i, :]
        freqs, p = scipy.signal.welch(x, fs=markers.rate, nperseg=nperseg, detrend="linear", axis=0)
        total += (b - a) * p.sum(axis=1)
        weight += b - a
    return np.asarray(freqs, dtype=np.float64), total / weight


def harmonic_cutoff(markers: MarkerTrajectories) -> float:
    """Cutoff (Hz) where the pooled spectrum sinks into the measurement's white noise floor.

    The floor is the median PSD above :data:`FLOOR_BAND` × Nyquist; the cutoff is the highest
    frequency below that band whose PSD (3-bin running median, against spikes) still exceeds
    :data:`SIGNAL_OVER_FLOOR` × floor, i.e. where the signal power is at least the noise
    power. If the spectrum never exceeds the floor, the lowest non-zero frequency is returned.
    """
    freqs, psd = pooled_spectrum(markers)
    nyq = markers.rate / 2.0
    top = freqs >= FLOOR_BAND * nyq
    floor = float(np.median(psd[top]))
    smooth = scipy.signal.medfilt(psd, 3)
    above = np.flatnonzero((smooth > SIGNAL_OVER_FLOOR * floor) & ~top & (freqs > 0))
    if above.size == 0:
        return float(freqs[1])
    k = int(above[-1])
    # interpolate the crossing in log-PSD between bin k and k+1
    lo, hi = np.log(smooth[k]), np.log(max(smooth[k + 1], 1e-300))
    target = np.log(SIGNAL_OVER_FLOOR * floor)
    frac = 0.0 if lo == hi else float(np.clip((lo - target) / (lo - hi), 0.0, 1.0))
    return float(freqs[k] + frac * (freqs[k + 1] - freqs[k]))


def residual_cutoff(
    markers: MarkerTrajectories, filtered_at: Callable[[float], NDArray[np.float64]]
) -> float:
    """Winter's residual analysis: the cutoff where the residual equals the noise line's intercept.

    Parameters
    ----------
    markers : MarkerTrajectories
        The raw data.
    filtered_at : callable
        ``filtered_at(fc)`` returns the positions (T, n, 3) filtered at cutoff ``fc`` Hz,
        NaN where not filtered.

    Notes
    -----
    Cutoffs are tried on a grid of :data:`N_RESIDUAL_CUTOFFS` values from ``rate/250`` to
    :data:`RESIDUAL_MAX` × rate. The residual ``R(fc)`` is the RMS over every finite sample
    of every coordinate. A straight line is fitted to ``R`` over the upper half of the grid
    (where only noise is being removed); its value at 0 Hz, ``a``, estimates the noise RMS.
    The result is the lowest cutoff with ``R(fc) <= a``, linearly interpolated on the grid.
    """
    rate = markers.rate
    grid = np.linspace(rate / 250.0, RESIDUAL_MAX * rate, N_RESIDUAL_CUTOFFS)
    raw = markers.positions
    res = np.empty(len(grid))
    for k, fc in enumerate(grid):
        d = filtered_at(float(fc)) - raw
        d = d[np.isfinite(d)]
        if d.size == 0:
            raise DataError("residual analysis: no sample could be filtered", source=markers.source)
        res[k] = np.sqrt(np.mean(d**2))
    upper = grid >= grid[len(grid) // 2]
    _slope, intercept = np.polyfit(grid[upper], res[upper], 1)
    below = np.flatnonzero(res <= intercept)
    if below.size == 0 or below[0] == 0:
        return float(grid[0])
    k = int(below[0])
    r0, r1 = res[k - 1], res[k]
    frac = float((r0 - intercept) / (r0 - r1)) if r0 != r1 else 1.0
    return float(grid[k - 1] + frac * (grid[k] - grid[k - 1]))
