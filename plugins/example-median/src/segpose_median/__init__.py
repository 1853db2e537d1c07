"""A running-median prefilter: the example of a third-party segpose plugin."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import median_filter

import segpose
from segpose import MarkerTrajectories, ParameterError, Prefilter


class MedianPrefilter(Prefilter):
    """Running median over a window of ``window_s`` seconds, per coordinate.

    Removes isolated spikes (marker swaps, ghost markers) while keeping edges.
    Each gap-free segment is filtered on its own (``mode="nearest"`` at its ends);
    NaN samples stay NaN. A median is not linear, so the output does not rotate
    with the input: the class declares ``rotation_equivariant = False``.

    Parameters
    ----------
    window_s : float, s, default 0.05
        Window length; the window spans the odd number of samples nearest to
        ``window_s * rate``, at least 1. Must be positive.
    """

    name = "median"
    rotation_equivariant = False

    def __init__(self, window_s: float = 0.05) -> None:
        self.window_s = window_s

    def validate(self) -> None:
        """Check that ``window_s`` is a positive number.

        Raises
        ------
        ~segpose.errors.ParameterError
            If ``window_s`` is not an int or float greater than 0.
        """
        if not isinstance(self.window_s, int | float) or not self.window_s > 0:
            raise ParameterError(self.name, "window_s", f"must be > 0 s, got {self.window_s!r}")

    def apply(self, markers: MarkerTrajectories) -> MarkerTrajectories:
        """Filter every gap-free run of every coordinate.

        Parameters
        ----------
        markers : MarkerTrajectories
            The trajectories to filter, NaN where a marker is missing.

        Returns
        -------
        MarkerTrajectories
            The running medians, same markers, frames, rate and units; a sample
            where the marker is missing (any coordinate NaN) is NaN in all three
            coordinates.

        Raises
        ------
        ~segpose.errors.ParameterError
            If ``window_s`` is invalid (see :meth:`validate`).
        """
        self.validate()
        width = max(1, round(self.window_s * markers.rate) // 2 * 2 + 1)
        x = markers.positions
        out = np.full(x.shape, np.nan)
        ok = np.asarray(np.isfinite(x).all(axis=2))
        for i in range(x.shape[1]):
            edges = np.flatnonzero(np.diff(np.r_[0, ok[:, i].astype(int), 0]))
            for start, stop in zip(edges[::2], edges[1::2]):
                out[start:stop, i] = median_filter(
                    x[start:stop, i], size=(width, 1), mode="nearest"
                )
        return markers.with_positions(out)


@segpose.hookimpl
def segpose_register_prefilters(register):  # type: ignore[no-untyped-def]
    """Register :class:`MedianPrefilter`.

    Parameters
    ----------
    register : callable
        The registry's callback ``register(cls)`` for
        :class:`segpose.base.Prefilter` subclasses; called once, with
        :class:`MedianPrefilter`.
    """
    register(MedianPrefilter)
