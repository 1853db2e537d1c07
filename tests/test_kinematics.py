"""segpose.kinematics against scipy.spatial.transform.Rotation and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from segpose import PoseSeries
from segpose.errors import DataError
from segpose.geometry import axis_angle_matrix, random_rotation
from segpose.kinematics import bone_pose, cardan_angles, helical_angle, joint_rotation, planar_angle


def _perpendicular(a, rng):
    v = np.cross(a, rng.standard_normal(3))
    return v / np.linalg.norm(v)


def test_planar_angle_of_pure_rotations_unwrapped_beyond_pi():
    axis = np.array([0.3, -0.5, 0.8])
    theta = np.linspace(-3.0, 12.0, 500)  # starts in (−π, π], then more than two turns
    R = Rotation.from_rotvec(np.outer(theta, axis / np.linalg.norm(axis))).as_matrix()
    assert np.allclose(planar_angle(R, axis), theta, atol=1e-12)
    wrapped = planar_angle(R, axis, unwrap=False)
    assert np.allclose(np.exp(1j * wrapped), np.exp(1j * theta)) and np.abs(wrapped).max() <= np.pi
    # reversing the axis reverses the angle (right-hand rule)
    assert np.allclose(planar_angle(R, -axis), -theta, atol=1e-12)


def test_planar_angle_is_the_twist_of_a_swing_twist_product():
    rng = np.random.default_rng(0)
    a = np.array([0.0, 0.0, 1.0])
    twist = rng.uniform(-3, 3, 200)
    swing_axes = np.array([_perpendicular(a, rng) for _ in range(200)])
    swing = rng.uniform(-1.2, 1.2, 200)
    R = (
        Rotation.from_rotvec(swing_axes * swing[:, None]) * Rotation.from_rotvec(np.outer(twist, a))
    ).as_matrix()
    got = planar_angle(R, a, unwrap=False)
    assert np.allclose(np.angle(np.exp(1j * (got - twist))), 0, atol=1e-10)


def test_planar_angle_nan_frames():
    R = axis_angle_matrix([1, 0, 0], np.linspace(0, 5, 50))
    R[10] = np.nan
    out = planar_angle(R, [1, 0, 0])
    assert np.isnan(out[10]) and np.isfinite(np.delete(out, 10)).all()
    assert np.allclose(np.delete(out, 10), np.delete(np.linspace(0, 5, 50), 10))
    with pytest.raises(DataError):
        planar_angle(R, [0, 0, 0])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 100_000))
def test_helical_angle_is_scipy_magnitude(seed):
    R = random_rotation(np.random.default_rng(seed), 20)
    assert np.allclose(helical_angle(R), Rotation.from_matrix(R).magnitude(), atol=1e-9)


def test_cardan_angles_invert_the_composition():
    rng = np.random.default_rng(1)
    a, b, c = rng.uniform(-1.4, 1.4, (3, 100))
    # intrinsic Z, then X, then Y: R = Rz(a) Rx(b) Ry(c)
    R = (
        axis_angle_matrix([0, 0, 1], a)
        @ axis_angle_matrix([1, 0, 0], b)
        @ axis_angle_matrix([0, 1, 0], c)
    )
    assert np.allclose(cardan_angles(R, "ZXY"), np.stack([a, b, c], 1), atol=1e-10)
    # extrinsic x, then y, then z: R = Rz(c) Ry(b) Rx(a)
    R2 = (
        axis_angle_matrix([0, 0, 1], c)
        @ axis_angle_matrix([0, 1, 0], b)
        @ axis_angle_matrix([1, 0, 0], a)
    )
    assert np.allclose(cardan_angles(R2, "xyz"), np.stack([a, b, c], 1), atol=1e-10)
    R2[3] = np.nan
    assert np.isnan(cardan_angles(R2, "xyz")[3]).all()
    with pytest.raises(DataError):
        cardan_angles(R, "ZXq")


def test_joint_rotation_against_scipy():
    rng = np.random.default_rng(2)
    P, D = random_rotation(rng, 30), random_rotation(rng, 30)
    expected = (Rotation.from_matrix(P).inv() * Rotation.from_matrix(D)).as_matrix()
    assert np.allclose(joint_rotation(P, D), expected, atol=1e-12)
    with pytest.raises(DataError):
        joint_rotation(P, D[:5])


def _cluster_and_bone(T=50, seed=3):
    rng = np.random.default_rng(seed)
    Rc = random_rotation(rng, T)
    dc = rng.normal(0, 300, (T, 3))
    # the bone is rigidly attached to the cluster: bone = cluster motion ∘ fixed offset
    Roff = random_rotation(rng)
    doff = rng.normal(0, 50, 3)
    Rb = Rc @ Roff
    ob = np.einsum("tij,j->ti", Rc, doff) + dc
    return PoseSeries(Rc, dc, 100.0, "mm"), PoseSeries(Rb, ob, 100.0, "mm")


def test_bone_pose_recovers_a_rigidly_attached_bone():
    cluster, bone = _cluster_and_bone()
    est = bone_pose(cluster, bone)
    assert est.diagnostics["reference_frame"] == 0
    assert np.allclose(est.rotations, bone.rotations, atol=1e-12)
    assert np.allclose(est.translations, bone.translations, atol=1e-9)
    # calibration at another frame, truth in metres: the output follows the truth's units
    bone_m = PoseSeries(bone.rotations, bone.translations / 1000, 100.0, "m")
    est2 = bone_pose(cluster, bone_m, reference_frame=17)
    assert est2.units == "m" and np.allclose(est2.translations, bone_m.translations, atol=1e-12)


def test_bone_pose_default_frame_skips_undefined_frames_and_errors():
    cluster, bone = _cluster_and_bone()
    R = bone.rotations.copy()
    R[:4] = np.nan
    bone_nan = PoseSeries(R, bone.translations, 100.0, "mm")
    assert bone_pose(cluster, bone_nan).diagnostics["reference_frame"] == 4
    with pytest.raises(DataError, match="frame 2"):
        bone_pose(cluster, bone_nan, reference_frame=2)
    with pytest.raises(DataError):
        bone_pose(cluster, bone_nan, reference_frame=99)
    short = PoseSeries(bone.rotations[:10], bone.translations[:10], 100.0)
    with pytest.raises(DataError):
        bone_pose(cluster, short)
