"""Rigid-fit geometry against scipy and closed forms."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from segpose.geometry import (
    COLLINEAR_TOL,
    axis_angle_matrix,
    fit_rigid,
    kabsch_rotations,
    random_rotation,
    rotation_angle,
    rotation_distance,
)


def test_fit_rigid_matches_scipy_align_vectors_on_noisy_data() -> None:
    rng = np.random.default_rng(1)
    ref = rng.normal(size=(6, 3)) * 50
    ref -= ref.mean(axis=0)
    Rt = random_rotation(rng, 20)
    x = np.einsum("tij,nj->tni", Rt, ref) + rng.normal(size=(20, 1, 3)) * 100
    x += rng.normal(scale=0.5, size=x.shape)
    w = rng.uniform(0.5, 2.0, size=6)
    R, _, rms = fit_rigid(ref, x, w)
    for t in range(20):
        xc = x[t] - np.average(x[t], axis=0, weights=w)
        rs, _ = Rotation.align_vectors(xc, ref - np.average(ref, axis=0, weights=w), weights=w)
        assert rotation_distance(R[t], rs.as_matrix()) < 1e-10
    assert np.all(rms > 0) and np.all(rms < 2)


def test_fit_rigid_exact_and_nan_aware() -> None:
    rng = np.random.default_rng(2)
    ref = rng.normal(size=(5, 3)) * 40
    Rt = random_rotation(rng, 8)
    dt = rng.normal(size=(8, 3)) * 300
    x = np.einsum("tij,nj->tni", Rt, ref) + dt[:, None]
    x[1, 0] = np.nan
    x[2, :3] = np.nan  # only 2 markers left → NaN pose
    R, d, rms = fit_rigid(ref, x)
    ok = np.ones(8, bool)
    ok[2] = False
    assert np.isnan(R[2]).all() and np.isnan(d[2]).all() and np.isnan(rms[2])
    assert rotation_distance(R[ok], Rt[ok]).max() < 1e-12
    np.testing.assert_allclose(d[ok], dt[ok], atol=1e-9)


def test_fit_rigid_never_reflects_and_rejects_collinear() -> None:
    ref = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    mirrored = ref * np.array([1, 1, -1.0])
    R, _, _ = fit_rigid(ref, mirrored[None])
    assert np.isclose(np.linalg.det(R[0]), 1.0)
    line = np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2.0]])
    R, _, _ = fit_rigid(line, line[None])
    assert np.isnan(R).all()


def test_rotation_angle_and_axis_angle_against_scipy() -> None:
    rng = np.random.default_rng(3)
    rv = Rotation.random(50, random_state=4)
    np.testing.assert_allclose(rotation_angle(rv.as_matrix()), rv.magnitude(), atol=1e-12)
    axis = rng.normal(size=3)
    ang = np.linspace(-3, 3, 11)
    ref = Rotation.from_rotvec(np.outer(ang, axis / np.linalg.norm(axis))).as_matrix()
    np.testing.assert_allclose(axis_angle_matrix(axis, ang), ref, atol=1e-12)
    Q = random_rotation(rng, 100)
    np.testing.assert_allclose(np.linalg.det(Q), 1.0)
    np.testing.assert_allclose(
        Q @ np.swapaxes(Q, 1, 2), np.broadcast_to(np.eye(3), Q.shape), atol=1e-12
    )


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(3, 12),
    scale=st.sampled_from([1e-3, 1.0, 1e3]),
)
def test_fit_rigid_recovers_any_rigid_motion(seed: int, n: int, scale: float) -> None:
    rng = np.random.default_rng(seed)
    ref = rng.normal(size=(n, 3)) * 50 * scale
    if np.linalg.svd(ref - ref.mean(0), compute_uv=False)[1] < 1e-3 * 50 * scale:
        return  # (near-)collinear draw: no unique rotation
    Rt = random_rotation(rng, 5)
    dt = rng.normal(size=(5, 3)) * 1000 * scale
    x = np.einsum("tij,nj->tni", Rt, ref) + dt[:, None]
    R, d, rms = fit_rigid(ref, x)
    assert rotation_distance(R, Rt).max() < 1e-9
    np.testing.assert_allclose(d, dt, atol=1e-9 * 1000 * scale)
    assert np.all(rms < 1e-9 * 100 * scale)


# --- the polar (Newton) path of kabsch_rotations against the SVD path -------------------


def _cross_covariance(ref: np.ndarray, x: np.ndarray) -> np.ndarray:
    """H = Σ (p − p̄)(x − x̄)ᵀ per frame, written independently of fit_rigid."""
    pc = ref - ref.mean(axis=0)
    xc = x - x.mean(axis=1, keepdims=True)
    return np.einsum("ni,tnj->tij", pc, xc)


def _svd_kabsch(H: np.ndarray) -> np.ndarray:
    """Kabsch with the reflection fix, one frame at a time (textbook form)."""
    out = np.empty_like(H)
    for t, h in enumerate(H):
        U, _, Vt = np.linalg.svd(h)
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
        out[t] = Vt.T @ D @ U.T
    return out


def test_polar_path_matches_svd_on_well_conditioned_data() -> None:
    rng = np.random.default_rng(11)
    ref = rng.normal(size=(8, 3)) * [60.0, 40.0, 20.0]
    Rt = random_rotation(rng, 500)
    x = np.einsum("tij,nj->tni", Rt, ref) + rng.normal(size=(500, 1, 3)) * 1000
    x += rng.normal(scale=2.0, size=x.shape)  # skin-artefact-sized noise
    H = _cross_covariance(ref, x)
    R, via_svd = kabsch_rotations(H)
    assert not via_svd.any()  # all frames took the Newton path
    R_svd, _ = kabsch_rotations(H, method="svd")
    assert rotation_distance(R, R_svd).max() < 1e-12
    assert rotation_distance(R, _svd_kabsch(H)).max() < 1e-12
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14
    )


def test_polar_path_planar_and_three_marker_clusters() -> None:
    rng = np.random.default_rng(12)
    planar = np.c_[rng.normal(size=(5, 2)) * 50, np.zeros(5)]  # rank-2 H
    triangle = np.array([[0.0, 0, 0], [80, 0, 0], [20, 50, 0]])
    for ref in (planar, triangle):
        Rt = random_rotation(rng, 50)
        x = np.einsum("tij,nj->tni", Rt, ref) + rng.normal(size=(50, 1, 3)) * 500
        R, via_svd = kabsch_rotations(_cross_covariance(ref, x))
        assert not via_svd.any()  # H̃ = H + cof H / ‖H‖ is well conditioned though H is singular
        assert rotation_distance(R, Rt).max() < 1e-12
        noisy = x + rng.normal(scale=1.0, size=x.shape)
        H = _cross_covariance(ref, noisy)
        R, via_svd = kabsch_rotations(H)
        assert not via_svd.any()
        assert rotation_distance(R, _svd_kabsch(H)).max() < 1e-12
        Rf, _, rms = fit_rigid(ref, x)
        assert rotation_distance(Rf, Rt).max() < 1e-12 and np.all(rms < 1e-9)


def test_reflection_inducing_data_gives_the_proper_kabsch_rotation() -> None:
    rng = np.random.default_rng(13)
    # thin cluster mirrored through its plane: det H < 0 with a small s3 → Newton path
    thin = rng.normal(size=(6, 3)) * [50.0, 30.0, 1.0]
    # fully 3-D cluster mirrored: det H < 0 with s3 close to s2 → the SVD takes it
    thick = rng.normal(size=(6, 3)) * [50.0, 45.0, 40.0]
    for ref, expect_svd in ((thin, False), (thick, True)):
        Rt = random_rotation(rng, 40)
        mirrored = ref * [1.0, 1.0, -1.0]
        x = np.einsum("tij,nj->tni", Rt, mirrored) + rng.normal(scale=0.5, size=(40, 6, 3))
        H = _cross_covariance(ref, x)
        assert np.all(np.linalg.det(H) < 0)
        R, via_svd = kabsch_rotations(H)
        assert np.all(via_svd == expect_svd)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-13)
        assert rotation_distance(R, _svd_kabsch(H)).max() < 1e-12
        for t in range(0, 40, 13):  # scipy's align_vectors also excludes reflections
            rs, _ = Rotation.align_vectors(x[t] - x[t].mean(0), ref - ref.mean(0))
            assert rotation_distance(R[t], rs.as_matrix()) < 1e-9


def test_fit_rigid_gives_nan_for_collinear_measured_markers() -> None:
    rng = np.random.default_rng(14)
    ref = rng.normal(size=(5, 3)) * 40  # not collinear
    Rt = random_rotation(rng, 6)
    x = np.einsum("tij,nj->tni", Rt, ref) + 100.0
    line = np.linspace(-1, 1, 5)[:, None] * np.array([60.0, 10.0, -25.0]) + 300.0
    x[[1, 4]] = line  # measured markers on a line
    R, d, rms = fit_rigid(ref, x)
    bad = np.zeros(6, bool)
    bad[[1, 4]] = True
    assert np.isnan(R[bad]).all() and np.isnan(d[bad]).all() and np.isnan(rms[bad]).all()
    assert rotation_distance(R[~bad], Rt[~bad]).max() < 1e-12
    # the same frames one by one, and with weights / a missing marker (masked path)
    for t in (1, 4):
        assert np.isnan(fit_rigid(ref, x[t : t + 1])[0]).all()
    xm = x.copy()
    xm[:, 0] = np.nan
    R, _, _ = fit_rigid(ref, xm, np.linspace(1, 2, 5))
    assert np.isnan(R[bad]).all() and np.isfinite(R[~bad]).all()


def test_rank_test_is_exact_near_the_tolerance() -> None:
    # s2 / s1 just below / above COLLINEAR_TOL: the invariant bounds cannot decide,
    # the SVD does, with exactly the documented rule.
    rng = np.random.default_rng(15)
    U, V = random_rotation(rng, 2)
    ratios = np.r_[COLLINEAR_TOL * np.array([0.5, 0.9, 1.1, 2.0, 1e-3]), 0.05]
    H = np.stack([U @ np.diag([1.0, r, 0.0]) @ V.T for r in ratios]) * 7.0
    R, via_svd = kabsch_rotations(H)
    s = np.linalg.svd(H, compute_uv=False)
    expected_nan = s[:, 1] <= COLLINEAR_TOL * s[:, 0]
    assert np.array_equal(np.isnan(R[:, 0, 0]), expected_nan)
    assert list(expected_nan) == [True, True, False, False, True, False]
    assert via_svd[:4].all()  # within a factor 9 of the tolerance: decided by the SVD
    assert not via_svd[4] and not via_svd[5]  # clearly rank 1 / clearly defined (Newton path)
    assert rotation_distance(R[5], _svd_kabsch(H[5:])[0]) < 1e-12


def test_fallback_to_svd_is_exercised_and_exact() -> None:
    rng = np.random.default_rng(16)
    U, V = random_rotation(rng, 2)
    cases = [
        np.diag([1.0, 1.0, -1.0]),  # a pure reflection: det H̃ < 0
        np.diag([1.0, 1e-6, 0.0]),  # rank 2 but ill-conditioned (κ beyond POLAR_MAX_CONDITION)
        np.diag([1.0, 0.3, 0.2]),  # well conditioned: Newton path
    ]
    H = np.stack([U @ D @ V.T for D in cases])
    R, via_svd = kabsch_rotations(H)
    assert via_svd.tolist() == [True, True, False]
    R_svd, _ = kabsch_rotations(H, method="svd")
    assert np.array_equal(R[:2], R_svd[:2])
    assert rotation_distance(R[2], R_svd[2]) < 1e-12
    # the fallback also runs inside fit_rigid: a mirrored regular tetrahedron
    tet = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) * 30
    R, _, _ = fit_rigid(tet, (tet * [1.0, 1.0, -1.0])[None])
    assert kabsch_rotations(_cross_covariance(tet, (tet * [1.0, 1.0, -1.0])[None]))[1][0]
    np.testing.assert_allclose(np.linalg.det(R[0]), 1.0)


def test_fit_rigid_frames_are_independent_bit_for_bit() -> None:
    """A frame's result does not depend on the other frames of the call (blocks, small batches)."""
    rng = np.random.default_rng(17)
    ref = rng.normal(size=(6, 3)) * 40
    Rt = random_rotation(rng, 60)
    x = np.einsum("tij,nj->tni", Rt, ref) + rng.normal(size=(60, 1, 3)) * 500
    x += rng.normal(scale=1.0, size=x.shape)
    x[rng.random((60, 6)) < 0.1] = np.nan
    x[7] = ref[0] + np.linspace(0, 1, 6)[:, None] * [1.0, 2.0, 3.0]  # collinear frame
    w = rng.uniform(0.5, 2.0, 6)
    for args in ((ref, x), (ref, x, w)):
        whole = fit_rigid(*args)
        for size in (1, 5, 9, 23):  # scalar (≤ POLAR_SCALAR_FRAMES) and vector batches
            for s in range(0, 60, size):
                part = fit_rigid(args[0], args[1][s : s + size], *args[2:])
                for a, b in zip(whole, part, strict=True):
                    assert np.array_equal(a[s : s + size], b, equal_nan=True)
