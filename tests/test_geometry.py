"""Rigid-fit geometry against scipy and closed forms."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from segpose.geometry import (
    axis_angle_matrix,
    fit_rigid,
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
