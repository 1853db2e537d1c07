"""The none prefilter: the identity, conforming like any other cell."""

from __future__ import annotations

import numpy as np

import segpose
from segpose.testing import check_plugin, make_motion


def test_identity_returns_a_copy_with_gaps_untouched() -> None:
    mk = make_motion(100, 3, seed=1, noise_mm=0.2).markers
    x = mk.positions.copy()
    x[10:20, 1] = np.nan
    mk = mk.with_positions(x)
    out = segpose.prefilter("none").apply(mk)
    assert np.array_equal(out.positions, mk.positions, equal_nan=True)
    assert out.positions is not mk.positions
    assert (out.names, out.rate, out.units) == (mk.names, mk.rate, mk.units)


def test_conformance() -> None:
    check_plugin(segpose.prefilter("none"))
