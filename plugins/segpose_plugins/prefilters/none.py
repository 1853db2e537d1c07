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
        """Return a copy of ``markers``."""
        return markers.with_positions(markers.positions.copy())


@segpose.hookimpl
def segpose_register_prefilters(register):  # type: ignore[no-untyped-def]
    """Register :class:`NoPrefilter`."""
    register(NoPrefilter)
