"""Independent reference: kineticstoolkit's C3D reader gives the same markers (in metres)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import segpose

ktk = pytest.importorskip("kineticstoolkit")

# FunctionalWalk.c3d is left out: kineticstoolkit itself fails on its EVENT times.
FILES = [
    "btk/Eb015pr.c3d",
    "btk/FunctionalStatic.c3d",
    "kineticstoolkit/kinematics_racing_propulsion.c3d",
    "kineticstoolkit/kinematics_racing_probing_acromion_R.c3d",
    "pyomeca/markers_analogs.c3d",
]


@pytest.mark.parametrize("rel", FILES)
def test_same_markers_as_kineticstoolkit(real_data, rel):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = ktk.read_c3d(str(real_data / rel))["Points"]
    # kineticstoolkit keeps (0, 0, 0) as coordinates: compare without zero_is_missing
    m = segpose.read_trial(real_data / rel, zero_is_missing=False).markers.to_units("m")
    assert set(ref.data) == set(m.names)
    assert np.allclose(ref.time, m.time)  # same start-time convention (first frame / rate)
    ours = m.positions
    theirs = np.stack([ref.data[n][:, :3] for n in m.names], axis=1)
    assert np.array_equal(np.isnan(ours), np.isnan(theirs))
    assert np.nanmax(np.abs(ours - theirs)) < 1e-9
