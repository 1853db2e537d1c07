"""The ``svd`` estimator against scipy / kineticstoolkit, its reference options, weights and errors."""

from __future__ import annotations

import kineticstoolkit.geometry as ktkgeo
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from segpose_plugins.estimators._reference import mean_shape, reference_configuration
from segpose_plugins.estimators.svd import SVDEstimator

from segpose.errors import DataError, ParameterError
from segpose.geometry import random_rotation, rotation_distance
from segpose.testing import make_motion


def _noisy(n=9, T=120, seed=4):
    return make_motion(T, n, seed=seed, artefact_mm=3.0, noise_mm=0.3)


def test_matches_scipy_align_vectors_per_frame():
    m = _noisy()
    pose = SVDEstimator().estimate(m.markers)
    x = m.markers.positions
    p = pose.reference
    for t in range(0, m.markers.n_frames, 7):
        rot, _ = Rotation.align_vectors(x[t] - x[t].mean(axis=0), p)
        assert rotation_distance(pose.rotations[t], rot.as_matrix()) < 1e-9
        assert np.allclose(pose.translations[t], x[t].mean(axis=0), atol=1e-9)


def test_matches_kineticstoolkit_register_points():
    m = _noisy(n=5)
    pose = SVDEstimator().estimate(m.markers)
    x = m.markers.positions
    T, n = x.shape[:2]
    ones = np.ones((T, 1, n))
    glob = np.concatenate([x.transpose(0, 2, 1), ones], axis=1)
    loc = np.concatenate([np.broadcast_to(pose.reference.T, (T, 3, n)), ones], axis=1)
    H = ktkgeo.register_points(glob, loc)
    assert rotation_distance(pose.rotations, H[:, :3, :3]).max() < 1e-9
    assert np.abs(pose.translations - H[:, :3, 3]).max() < 1e-9


def test_weights_match_scipy_weighted_fit_and_zero_weight_drops_marker():
    m = _noisy(n=6)
    w = {"M01": 3.0, "M02": 0.5, "M04": 0.0}
    pose = SVDEstimator(weights=w).estimate(m.markers)
    x = m.markers.positions
    wv = np.array([3.0, 0.5, 1.0, 0.0, 1.0, 1.0])
    for t in (0, 50, 99):
        c = (wv[:, None] * x[t]).sum(axis=0) / wv.sum()
        pc = (wv[:, None] * pose.reference).sum(axis=0) / wv.sum()
        rot, _ = Rotation.align_vectors(x[t] - c, pose.reference - pc, weights=wv)
        assert rotation_distance(pose.rotations[t], rot.as_matrix()) < 1e-9
    assert (pose.diagnostics["n_markers"] == 5).all()


def test_diagnostics_in_mm_whatever_the_units():
    m = _noisy(n=5)
    a = SVDEstimator().estimate(m.markers)
    b = SVDEstimator().estimate(m.markers.to_units("m"))
    assert np.allclose(a.diagnostics["residual_mm"], b.diagnostics["residual_mm"], atol=1e-9)
    assert 0.1 < np.median(a.diagnostics["residual_mm"]) < 5.0
    assert a.diagnostics["n_undefined"] == 0


def test_static_reference_is_exact():
    m = make_motion(80, 5, seed=8)
    static = {nm: list(map(float, m.body_points[i])) for i, nm in enumerate(m.markers.names)}
    pose = SVDEstimator(reference="static", static_positions=static).estimate(m.markers)
    c = m.body_points.mean(axis=0)
    # motion since the static pose is the true body → lab motion
    assert rotation_distance(pose.rotations, m.rotations).max() < 1e-9
    assert (
        np.abs(pose.translations - (m.translations + np.einsum("tij,j->ti", m.rotations, c))).max()
        < 1e-8
    )
    static_m = {k: [v / 1000 for v in xyz] for k, xyz in static.items()}
    pose_m = SVDEstimator(reference="static", static_positions=static_m, static_units="m").estimate(
        m.markers
    )
    assert rotation_distance(pose_m.rotations, pose.rotations).max() < 1e-9


def test_static_reference_missing_marker_named():
    m = make_motion(20, 4, seed=8)
    static = {"M01": [0, 0, 0], "M02": [1, 0, 0], "M03": [0, 1, 0]}
    with pytest.raises(DataError, match="M04"):
        SVDEstimator(reference="static", static_positions=static).estimate(m.markers)


def test_reference_frame_and_mean_shape():
    m = make_motion(60, 6, seed=9)
    a = SVDEstimator(reference="frame", reference_frame=30).estimate(m.markers)
    assert rotation_distance(a.rotations[30], np.eye(3)) < 1e-12
    assert np.allclose(a.reference_centroid, m.markers.positions[30].mean(axis=0))
    with pytest.raises(DataError, match="beyond the last frame"):
        SVDEstimator(reference="frame", reference_frame=60).estimate(m.markers)
    # rigid cluster: the Procrustes mean shape is the cluster, placed at the first frame
    b = SVDEstimator(reference="mean").estimate(m.markers)
    assert np.abs(b.reference + b.reference_centroid - m.markers.positions[0]).max() < 1e-9


def test_mean_shape_minimises_the_total_residual():
    m = _noisy(n=6, T=200)
    x = m.markers.positions
    first = x[0].copy()
    gpa = mean_shape(m.markers, first)
    cost = [
        SVDEstimator()
        .estimate(m.markers.with_positions(np.concatenate([r[None], x])))
        .diagnostics["residual_mm"][1:]
        for r in (first, gpa)
    ]
    assert (cost[1] ** 2).sum() < (cost[0] ** 2).sum()


def test_reference_filled_when_no_frame_is_complete():
    m = make_motion(40, 5, seed=12)
    x = m.markers.positions.copy()
    x[:20, 0] = np.nan
    x[20:, 4] = np.nan
    gapped = m.markers.with_positions(x)
    ref = reference_configuration(gapped, method="first")
    assert np.isfinite(ref).all()
    # rigid: the filled reference is the cluster as it is at frame 0
    assert np.abs(ref - m.markers.positions[0]).max() < 1e-9
    pose = SVDEstimator().estimate(gapped)
    Rt = m.rotations @ m.rotations[0].T
    assert rotation_distance(pose.rotations, Rt).max() < 1e-9


@pytest.mark.parametrize(
    ("params", "parameter"),
    [
        ({"reference": "median"}, "reference"),
        ({"reference_frame": -1}, "reference_frame"),
        ({"reference_frame": 1.5}, "reference_frame"),
        ({"reference": "static"}, "static_positions"),
        ({"static_positions": {"M01": [0, 1]}}, "static_positions"),
        ({"static_units": "inch"}, "static_units"),
        ({"weights": {"M01": -1.0}}, "weights"),
        ({"weights": [1, 2, 3]}, "weights"),
    ],
)
def test_bad_parameters(params, parameter):
    with pytest.raises(ParameterError) as info:
        SVDEstimator(**params).validate()
    assert info.value.parameter == parameter


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(3, 10),
    seed=st.integers(0, 10_000),
    scale=st.sampled_from([1e-3, 1.0, 1e3]),
)
def test_property_exact_recovery_and_marker_order(n, seed, scale):
    rng = np.random.default_rng(seed)
    body = rng.normal(0, 50, (n, 3)) * scale
    T = 12
    R = random_rotation(rng, T)
    d = rng.normal(0, 500, (T, 3)) * scale
    x = np.einsum("tij,nj->tni", R, body) + d[:, None]
    from segpose import MarkerTrajectories

    mk = MarkerTrajectories(x, [f"m{i}" for i in range(n)], 100.0)
    pose = SVDEstimator().estimate(mk)
    assert rotation_distance(pose.rotations, R @ R[0].T).max() < 1e-9
    assert np.abs(pose.transform(pose.reference) - x).max() < 1e-9 * max(scale, 1.0) * 1e3
    perm = rng.permutation(n)
    other = SVDEstimator().estimate(mk.select([mk.names[i] for i in perm]))
    assert rotation_distance(other.rotations, pose.rotations).max() < 1e-9
