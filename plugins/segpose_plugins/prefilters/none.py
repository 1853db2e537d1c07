"""The ``none`` prefilter: the identity, so that "no prefilter" is a cell like any other."""

from __future__ import annotations

import segpose
from segpose import MarkerTrajectories, Prefilter


class NoPrefilter(Prefilter):
    """The identity: returns the markers unchanged (a copy, NaN gaps untouched)."""

    name = "none"

    def __init__(self) -> None:
        pass

    def apply(self, markers: MarkerTrajectories) -> MarkerTrajectories:
        """Return a copy of ``markers``.

        Parameters
        ----------
        markers : MarkerTrajectories
            The trajectories to pass through.

        Returns
        -------
        MarkerTrajectories
            A new object with a copy of the positions (NaN gaps untouched) and
            the same names, rate, units, start and source.
        """
        return markers.with_positions(markers.positions.copy())


@segpose.hookimpl
def segpose_register_prefilters(register):  # type: ignore[no-untyped-def]
    """Register :class:`NoPrefilter`.

    Parameters
    ----------
    register : callable
        The registry's callback ``register(cls)`` for
        :class:`segpose.base.Prefilter` subclasses; called once, with
        :class:`NoPrefilter`.
    """
    register(NoPrefilter)
