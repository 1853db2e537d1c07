"""The ``pct`` estimator: objective identities, the global minimum against the per-frame oracle,
ties (within rounding and within the marker noise), axis tracking through eigenvalue
crossings, gaps and parameter errors. The accuracy on the simulated rig is in
test_estimator_pct_noise.py."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from segpose_plugins.estimators._pct_axes import SIGNED_PERMUTATIONS, nearest_signed_permutation
from segpose_plugins.estimators._pct_objective import (
    NOISE_KAPPA,
    TIE_ATOL,
    TIE_RTOL,
    gap_and_slope,
    gap_at,
    lambda_at,
    moment_features,
)
from segpose_plugins.estimators._pct_reference import (
    eigen_norm,
    reference_pct,
    relative_displacements,
)
from segpose_plugins.estimators.pct import PCTEstimator

from segpose import MarkerTrajectories
from segpose.errors import ParameterError
from segpose.geometry import axis_angle_matrix, random_rotation, rotation_angle, rotation_distance
from segpose.testing import make_motion


def test_lambda_is_the_eigenvalue_norm():
    """Eq. 3 via the Frobenius norm equals the norm of the explicit inertia tensor's eigenvalues."""
    rng = np.random.default_rng(0)
    x = rng.normal(0, 30, (20, 7, 3)) + 1000.0
    u = rng.random((20, 7))
    vis = np.ones((20, 7), bool)
    vis[3, 2] = False
    alpha = rng.random(20) * 4
    lam = lambda_at(alpha[:, None], u, moment_features(x, vis), vis.sum(1).astype(float))[0]
    lam = lam[:, 0, 0]
    for t in range(20):
        v = vis[t]
        assert lam[t] == pytest.approx(eigen_norm(x[t, v], np.exp(-alpha[t] * u[t, v])), rel=1e-10)


def test_slope_matches_finite_difference():
    rng = np.random.default_rng(1)
    x = rng.normal(0, 30, (50, 9, 3))
    rest = x + rng.normal(0, 3, x.shape)
    u = rng.random((50, 9))
    vis = np.ones((50, 9), bool)
    f = np.concatenate([moment_features(x, vis), moment_features(rest, vis)], axis=1)
    nv = np.full(50, 9.0)
    a = rng.random(50) * 4
    g, dg = gap_and_slope(a, u, f, nv)
    assert np.allclose(g, gap_at(a[:, None], u, f, nv)[:, 0], rtol=1e-12, atol=1e-9)
    h = 1e-5
    fd = (gap_at((a + h)[:, None], u, f, nv) - gap_at((a - h)[:, None], u, f, nv))[:, 0] / (2 * h)
    assert np.allclose(dg, fd, rtol=1e-5, atol=1e-7 * np.abs(g).max())


def test_weights_give_the_most_displaced_marker_the_lowest_weight():
    m = make_motion(30, 6, seed=3, artefact_mm=4.0)
    p = m.markers.positions[0] - m.markers.positions[0].mean(0)
    u = relative_displacements(p, m.markers.positions[20])
    assert u.max() == 1.0 and u.min() >= 0
    w = np.exp(-2.0 * u)
    assert np.argmin(w) == np.argmax(u)


@pytest.mark.parametrize(
    "params",
    [
        {"noise_mm": 0.0, "tie_break": "smallest_alpha"},  # the first version's rule
        {},  # the default: ties within the noise
        {"tie_break": "conditioning"},
    ],
)
def test_fast_reaches_the_per_frame_oracle_F_on_every_frame(params):
    m = make_motion(300, 9, seed=17, artefact_mm=3.0, noise_mm=0.2)
    pose = PCTEstimator(**params).estimate(m.markers)
    _, F_ref, _ = reference_pct(m.markers, alpha_max=5.0)
    d = pose.diagnostics
    F, F_min, lam0 = d["F"], d["F_min"], d["lambda0"]
    # the global minimum found is "no worse" up to the rounding tolerance on |Λ_s − Λ_0| = √F
    assert (np.sqrt(F_min) <= np.sqrt(F_ref) * (1 + TIE_RTOL) + TIE_ATOL * lam0).all()
    # and strictly better where the oracle's local search stopped at a worse minimum
    assert (F_min < 0.5 * F_ref).sum() > 0
    # the chosen α ties with it: within rounding, or within NOISE_KAPPA noise deviations
    assert (F >= F_min).all()
    tol = np.sqrt(F_min) * (1 + TIE_RTOL) + TIE_ATOL * lam0 + NOISE_KAPPA * d["gap_noise"]
    assert (np.sqrt(F) <= tol).all()
    if params.get("noise_mm", 0.2) == 0:
        assert (d["gap_noise"] == 0).all()
        assert (np.sqrt(F) <= np.sqrt(F_ref) * (1 + TIE_RTOL) + TIE_ATOL * lam0).all()
    else:
        assert (F > F_min * (1 + 1e-6)).mean() > 0.2  # the noise tolerance is exercised


def _dense_gap(markers, n_alpha=2001, alpha_max=5.0):
    """g = Λ_s − Λ_0 on a dense α grid for every frame (rest = frame 0), via the tested Λ identity."""
    x = markers.positions
    vis = markers.visible
    p = x[0] - x[0].mean(0)
    u = np.stack([relative_displacements(p, x[t]) for t in range(len(x))])
    nv = vis.sum(1).astype(float)
    lam0 = eigen_norm(p, np.ones(len(p)))
    dense = np.linspace(0, alpha_max, n_alpha)
    f = np.concatenate(
        [moment_features(x, vis), moment_features(np.broadcast_to(p, x.shape), vis)], axis=1
    )
    g = gap_at(np.broadcast_to(dense, (len(x), n_alpha)), u, f, nv)
    return dense, g, lam0


def test_global_minimum_against_a_dense_grid():
    m = make_motion(200, 9, seed=23, artefact_mm=4.0, noise_mm=0.3)
    pose = PCTEstimator(grid_points=24).estimate(m.markers)
    _, g, lam0 = _dense_gap(m.markers)
    F = g**2
    gap = np.sqrt(pose.diagnostics["F_min"])
    assert (gap <= np.sqrt(F.min(axis=1)) * (1 + TIE_RTOL) + TIE_ATOL * lam0).all()
    n_min = (
        ((F[:, 1:-1] < F[:, :-2]) & (F[:, 1:-1] < F[:, 2:])).sum(1)
        + (F[:, 0] < F[:, 1])
        + (F[:, -1] < F[:, -2])
    )
    assert (n_min > 1).mean() > 0.1  # the trial does exercise multimodal frames


@pytest.mark.parametrize("noise_mm", [0.0, 0.2])
def test_several_zeros_resolve_to_the_smallest_alpha(noise_mm):
    """With tie_break="smallest_alpha" no α beyond the first zero of F is chosen."""
    m = make_motion(1000, 9, seed=17, artefact_mm=3.0, noise_mm=0.2)
    pose = PCTEstimator(noise_mm=noise_mm, tie_break="smallest_alpha").estimate(m.markers)
    dense, g, _ = _dense_gap(m.markers, 2001)
    crossings = np.signbit(g[:, 1:]) != np.signbit(g[:, :-1])
    assert (crossings.sum(1) > 1).sum() > 3  # several frames with two or more zeros of F
    first = dense[np.argmax(crossings, axis=1) + 1]
    has = crossings.any(1)
    assert (pose.diagnostics["alpha"][has] <= first[has] + 1e-12).all()


@pytest.mark.parametrize("tie_break", ["smallest_alpha", "conditioning"])
def test_rigid_cluster_ties_resolve_to_rest_weights(tie_break):
    m = make_motion(50, 7, seed=5)
    pose = PCTEstimator(tie_break=tie_break).estimate(m.markers)
    assert (pose.diagnostics["alpha"] == 0).all()
    assert np.sqrt(pose.diagnostics["F"].max()) <= 1e-12 * pose.diagnostics["lambda0"].max()
    assert rotation_distance(pose.rotations, m.rotations @ m.rotations[0].T).max() < 1e-9


def _rectangle_through_a_square(T=200):
    """A planar 4-marker cluster whose two in-plane principal moments cross (a ↔ b), no motion."""
    s = np.linspace(0, 1, T)
    a = 60 - 30 * s  # half-lengths: 60 → 30 and 30 → 60
    b = 30 + 30 * s
    h = np.full(T, 10.0)
    x = np.stack(
        [
            np.stack([a, 0 * s, h], 1),
            np.stack([-a, 0 * s, h], 1),
            np.stack([0 * s, b, -h], 1),
            np.stack([0 * s, -b, -h], 1),
        ],
        axis=1,
    )
    return x


@pytest.mark.parametrize("tracking", ["previous", "rigid_fit"])
def test_axis_order_kept_through_an_eigenvalue_crossing(tracking):
    x = _rectangle_through_a_square()
    G = random_rotation(np.random.default_rng(3))
    mk = MarkerTrajectories(x @ G.T + 500.0, ["a", "b", "c", "d"], 100.0)
    pose = PCTEstimator(tracking=tracking).estimate(mk)
    # the cluster does not rotate: without order tracking the frame would jump by 90°
    assert np.degrees(rotation_angle(pose.rotations)).max() < 1e-6
    assert pose.diagnostics["n_reorders"] > 0


def test_tracking_rules_agree_on_smooth_rigid_motion():
    m = make_motion(150, 6, seed=44)
    a = PCTEstimator(tracking="previous").estimate(m.markers)
    b = PCTEstimator(tracking="rigid_fit").estimate(m.markers)
    assert rotation_distance(a.rotations, b.rotations).max() < 1e-9


def test_nearest_signed_permutation_is_exact():
    X = np.random.default_rng(0).standard_normal((3000, 3, 3))
    brute = np.argmax(X.reshape(-1, 9) @ SIGNED_PERMUTATIONS.reshape(24, 9).T, axis=1)
    assert (nearest_signed_permutation(X) == brute).all()
    assert (np.linalg.det(SIGNED_PERMUTATIONS) > 0).all() and len(SIGNED_PERMUTATIONS) == 24


def test_visible_subset_used_now_and_at_rest():
    m = make_motion(80, 6, seed=61)
    x = m.markers.positions.copy()
    x[10:40, 1] = np.nan
    x[50:60, [0, 4]] = np.nan
    pose = PCTEstimator().estimate(m.markers.with_positions(x))
    assert pose.valid.all()
    assert rotation_distance(pose.rotations, m.rotations @ m.rotations[0].T).max() < 1e-9
    assert (pose.diagnostics["n_markers"][50:60] == 4).all()


def test_diagnostics_are_per_frame_and_counted():
    m = make_motion(100, 9, seed=2, artefact_mm=3.0, noise_mm=0.2)
    d = PCTEstimator().estimate(m.markers).diagnostics
    for k in (
        "alpha",
        "F",
        "F_min",
        "gap_noise",
        "conditioning",
        "lambda0",
        "residual_mm",
        "handedness_fixed",
        "axes_flipped",
        "axes_reordered",
    ):
        assert np.shape(d[k]) == (100,)
    assert ((d["alpha"] >= 0) & (d["alpha"] <= 5)).all()
    assert d["n_handedness_fixes"] == int(d["handedness_fixed"].sum())
    assert d["n_undefined"] == 0


@pytest.mark.parametrize(
    ("params", "parameter"),
    [
        ({"alpha_max": 0.0}, "alpha_max"),
        ({"alpha_max": float("inf")}, "alpha_max"),
        ({"grid_points": 2}, "grid_points"),
        ({"grid_points": 10.0}, "grid_points"),
        ({"tracking": "none"}, "tracking"),
        ({"noise_mm": -0.1}, "noise_mm"),
        ({"noise_mm": float("nan")}, "noise_mm"),
        ({"noise_mm": True}, "noise_mm"),
        ({"tie_break": "largest_alpha"}, "tie_break"),
        ({"reference": "last"}, "reference"),
    ],
)
def test_bad_parameters(params, parameter):
    with pytest.raises(ParameterError) as info:
        PCTEstimator(**params).validate()
    assert info.value.parameter == parameter


@settings(max_examples=20, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(3, 9),
    angle=st.floats(-3.0, 3.0),
    tie_break=st.sampled_from(["smallest_alpha", "conditioning"]),
)
def test_property_global_move_invariance(seed, n, angle, tie_break):
    m = make_motion(40, n, seed=seed, artefact_mm=2.0, noise_mm=0.1)
    G = axis_angle_matrix(np.random.default_rng(seed).standard_normal(3), angle)
    moved = m.markers.with_positions(m.markers.positions @ G.T - 77.0)
    a = PCTEstimator(tie_break=tie_break).estimate(m.markers)
    b = PCTEstimator(tie_break=tie_break).estimate(moved)
    assert np.allclose(a.diagnostics["alpha"], b.diagnostics["alpha"], atol=1e-6)
    assert rotation_distance(b.rotations, G @ a.rotations @ G.T).max() < 1e-6


@pytest.mark.parametrize(
    ("tracking", "tie_break"),
    [
        ("previous", "smallest_alpha"),
        ("rigid_fit", "smallest_alpha"),
        ("rigid_fit", "conditioning"),
    ],
)
def test_blocks_of_frames_give_the_same_result(monkeypatch, tracking, tie_break):
    import segpose_plugins.estimators.pct as pct_module

    m = make_motion(120, 7, seed=8, artefact_mm=3.0, noise_mm=0.2)
    x = m.markers.positions.copy()
    x[30:50, 2] = np.nan
    mk = m.markers.with_positions(x)
    whole = PCTEstimator(tracking=tracking, tie_break=tie_break).estimate(mk)
    monkeypatch.setattr(pct_module, "BLOCK", 17)
    blocks = PCTEstimator(tracking=tracking, tie_break=tie_break).estimate(mk)
    assert np.array_equal(whole.rotations, blocks.rotations, equal_nan=True)
    assert np.array_equal(whole.diagnostics["alpha"], blocks.diagnostics["alpha"], equal_nan=True)
