"""The data model: validation, units, selection, clusters."""

from __future__ import annotations

import numpy as np
import pytest

from segpose import DataError, MarkerTrajectories, PoseSeries, Trial, Truth
from segpose.data import unit_scale


def _markers(T: int = 10, n: int = 3, **kw) -> MarkerTrajectories:
    rng = np.random.default_rng(0)
    return MarkerTrajectories(
        positions=rng.normal(size=(T, n, 3)), names=[f"m{i}" for i in range(n)], rate=100, **kw
    )


def test_attributes_and_time() -> None:
    m = _markers(start_s=1.0)
    assert m.positions.shape == (10, 3, 3) and m.positions.dtype == np.float64
    assert m.names == ("m0", "m1", "m2")
    np.testing.assert_allclose(m.time, 1.0 + np.arange(10) / 100)
    assert m.visible.all()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"positions": np.zeros((5, 2))}, r"shape \(T, n, 3\)"),
        ({"names": ["a", "b"]}, "2 marker names for 3 markers"),
        ({"names": ["a", "a", "b"]}, "marker 'a': marker name appears twice"),
        ({"units": "inch"}, "unknown length unit 'inch'"),
        ({"rate": 0}, "positive number of Hz"),
        ({"rate": float("nan")}, "positive number of Hz"),
    ],
)
def test_bad_markers_are_named(kwargs: dict, match: str) -> None:
    base = {"positions": np.zeros((5, 3, 3)), "names": ["a", "b", "c"], "rate": 50.0}
    with pytest.raises(DataError, match=match):
        MarkerTrajectories(**{**base, **kwargs, "source": "x.c3d"})


def test_infinite_coordinate_names_marker_and_frame() -> None:
    x = np.zeros((5, 2, 3))
    x[3, 1, 2] = np.inf
    with pytest.raises(DataError, match=r"x.trc, marker 'b', frame 3"):
        MarkerTrajectories(x, ["a", "b"], 10, source="x.trc")


def test_units_are_explicit() -> None:
    m = _markers()
    mm = m.to_units("m")
    assert mm.units == "m"
    np.testing.assert_allclose(mm.positions * 1000, m.positions)
    assert m.to_units("mm") is m
    assert unit_scale("cm", "mm") == 10.0


def test_select_and_missing_marker() -> None:
    m = _markers(n=4)
    s = m.select(["m3", "m1"])
    assert s.names == ("m3", "m1")
    np.testing.assert_array_equal(s.positions[:, 0], m.positions[:, 3])
    with pytest.raises(DataError, match="marker 'zz': no such marker"):
        m.select(["zz"])


def test_trial_clusters_and_truth_are_checked() -> None:
    m = _markers()
    t = Trial(m, {"c": ["m0", "m2"]}, Truth(angle_deg=np.zeros(10), angle_axis=[0, 0, 2]))
    assert t.cluster("c").names == ("m0", "m2")
    np.testing.assert_allclose(t.truth.angle_axis, [0, 0, 1])
    with pytest.raises(DataError, match="marker 'nope'"):
        Trial(m, {"c": ["m0", "nope"]})
    with pytest.raises(DataError, match="truth angle has shape"):
        Trial(m, {"c": ["m0"]}, Truth(angle_deg=np.zeros(9)))
    with pytest.raises(DataError, match="no cluster 'x'"):
        t.cluster("x")


def test_pose_series_valid_and_transform() -> None:
    R = np.broadcast_to(np.eye(3), (4, 3, 3)).copy()
    R[2] = np.nan
    p = PoseSeries(R, np.arange(12.0).reshape(4, 3), rate=10)
    assert p.valid.tolist() == [True, True, False, True]
    pts = p.transform(np.ones((2, 3)))
    assert pts.shape == (4, 2, 3)
    np.testing.assert_allclose(pts[1, 0], [4, 5, 6])
    with pytest.raises(DataError, match="translations must have shape"):
        PoseSeries(R, np.zeros((3, 3)), rate=10)


def test_truth_signals_are_checked_against_the_frames() -> None:
    m = _markers()
    t = Trial(m, {"c": ["m0"]}, Truth(signals={"slider_mm": np.arange(10.0)}))
    assert not t.truth.empty and t.truth.signals["slider_mm"][3] == 3.0
    with pytest.raises(DataError, match="truth series 'slider_mm' has shape"):
        Trial(m, {"c": ["m0"]}, Truth(signals={"slider_mm": np.zeros(4)}))
