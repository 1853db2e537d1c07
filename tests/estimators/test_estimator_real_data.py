"""The estimators and kinematics on real recordings (skipped where ../shared/data is absent)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.io as sio

import segpose
from segpose import MarkerTrajectories, PoseSeries
from segpose.geometry import rotation_angle, rotation_distance
from segpose.kinematics import bone_pose, cardan_angles, joint_rotation


def _rigid_box(real_data):
    ezc3d = pytest.importorskip("ezc3d")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = ezc3d.c3d(str(real_data / "pyomeca" / "markers_analogs.c3d"))
    labels = c["parameters"]["POINT"]["LABELS"]["value"]
    idx = [i for i, name in enumerate(labels) if name.startswith("boite:")]
    x = c["data"]["points"][:3, idx, :].transpose(2, 1, 0).astype(float)
    x[np.all(x == 0, axis=2)] = np.nan  # C3D marks missing samples with zeros
    rate = float(c["header"]["points"]["frame_rate"])
    return MarkerTrajectories(x, [labels[i] for i in idx], rate, "mm", source="markers_analogs.c3d")


def test_rigid_box_all_estimators_agree(real_data):
    """An 8-marker rigid box with gaps: the three estimators agree with each other."""
    box = _rigid_box(real_data)
    assert (~box.visible).any()  # the file has gaps: partial frames are exercised
    poses = {n: segpose.estimator(n).estimate(box) for n in ("svd", "pct", "solidification")}
    for p in poses.values():
        assert p.valid.all()
    assert np.nanmedian(poses["svd"].diagnostics["residual_mm"]) < 0.5
    assert np.degrees(rotation_angle(poses["svd"].rotations)).max() > 20  # it does move
    for n in ("pct", "solidification"):
        err = np.degrees(rotation_distance(poses[n].rotations, poses["svd"].rotations))
        assert err.max() < 5.0, n
    # PCT with the same weights at rest: the weights cannot turn the axes inside a rigid body
    assert np.nanmax(poses["pct"].diagnostics["residual_mm"]) < 5.0


@pytest.mark.parametrize(
    "params",
    [{}, {"tie_break": "conditioning"}, {"noise_mm": 0.0, "tie_break": "smallest_alpha"}],
)
def test_rigid_box_pct_tie_rules_stay_with_svd(real_data, params):
    """On a real rigid cluster every PCT tie rule stays within a degree of the SVD fit."""
    box = _rigid_box(real_data)
    svd = segpose.estimator("svd").estimate(box)
    pct = segpose.estimator("pct", **params).estimate(box)
    err = np.degrees(rotation_distance(pct.rotations, svd.rotations))
    assert err.max() < 1.0 and np.median(err) < 0.2, (err.max(), np.median(err))


def _sta_segment(real_data, segment):
    path = real_data / "sta" / "dataSample_OTTAWA_walking.mat"
    d = sio.loadmat(str(path), squeeze_me=True, struct_as_record=False)
    trial = next(v for k, v in d.items() if k.startswith("dataSample")).subj01.trial01
    seg = getattr(trial, segment)
    names = sorted(n for n in seg.mrk._fieldnames)
    local = np.stack([getattr(seg.mrk, n) for n in names], axis=1)  # markers in the bone frame
    R = seg.gRa.reshape(-1, 3, 3)  # row-major (PROVENANCE.md)
    t = seg.gta
    lab = np.einsum("tij,tnj->tni", R, local) + t[:, None, :]
    truth = PoseSeries(R, t, 120.0, "mm")
    return MarkerTrajectories(lab, names, 120.0, "mm", source=path.name), local, truth


@pytest.mark.parametrize("name", ["svd", "pct", "solidification"])
def test_sta_bone_pose_against_bone_pins(real_data, name):
    """Ottawa walking (bone pins): bone pose from the skin cluster is within the STA's reach."""
    est = segpose.estimator(name)
    errs = {}
    for seg in ("R_thigh", "R_shank"):
        markers, local, truth = _sta_segment(real_data, seg)
        pose = bone_pose(est.estimate(markers), truth)
        errs[seg] = np.degrees(rotation_distance(pose.rotations, truth.rotations))
        assert errs[seg][0] < 1e-9  # calibrated at frame 0
        # without STA (markers frozen in the bone frame) the bone pose is exact
        frozen = np.einsum("tij,nj->tni", truth.rotations, local[0]) + truth.translations[:, None]
        exact = bone_pose(est.estimate(markers.with_positions(frozen)), truth)
        assert rotation_distance(exact.rotations, truth.rotations).max() < 1e-8
        assert np.abs(exact.translations - truth.translations).max() < 1e-6
    assert max(np.median(e) for e in errs.values()) < 10.0
    # knee angles from the estimated bone poses stay close to the bone-pin ones
    th, sh = (_sta_segment(real_data, s) for s in ("R_thigh", "R_shank"))
    est_knee = cardan_angles(
        joint_rotation(
            bone_pose(est.estimate(th[0]), th[2]).rotations,
            bone_pose(est.estimate(sh[0]), sh[2]).rotations,
        ),
        "ZXY",
    )
    true_knee = cardan_angles(joint_rotation(th[2].rotations, sh[2].rotations), "ZXY")
    assert np.degrees(np.abs(est_knee[:, 0] - true_knee[:, 0])).max() < 15.0
