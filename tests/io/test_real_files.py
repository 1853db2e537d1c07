"""Every file in ../shared/data/real reads with the units, rate, labels and gaps PROVENANCE.md states."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

import segpose
from segpose.io import read_c3d_analogs

# file → (units, rate Hz, frames, markers)
EXPECTED = {
    "btk/Eb015pr.c3d": ("mm", 50.0, 450, 26),
    "btk/FunctionalStatic.c3d": ("mm", 120.0, 655, 116),
    "btk/FunctionalWalk.c3d": ("mm", 120.0, 438, 146),
    "ezc3d/Optotrak.c3d": ("mm", 30.0, 29, 54),
    "kineticstoolkit/kinematics_racing_probing_acromion_R.c3d": ("m", 69.5, 140, 41),
    "kineticstoolkit/kinematics_racing_propulsion.c3d": ("m", 69.993, 700, 41),
    "kineticstoolkit/kinematics_racing_static.c3d": ("m", 69.9, 700, 41),
    "opensim/subject01_static.trc": ("mm", 60.0, 300, 49),
    "opensim/subject01_walk1.trc": ("mm", 60.0, 151, 41),
    "pyomeca/markers_analogs.c3d": ("mm", 100.0, 580, 51),
}

# file → {marker: frames missing}, as PROVENANCE.md states them
GAPS = {
    "kineticstoolkit/kinematics_racing_propulsion.c3d": {
        "Sternum": 679,
        "NAR": 351,
        "ScapulaR1": 290,
        "NAG": 202,
        "ScapulaL2": 161,
        "ScapulaL3": 163,
        "ForearmL1": 26,
        "GloveR1": 11,
        "ArmL2": 7,
        "Probe1": 700,
    },
    "kineticstoolkit/kinematics_racing_static.c3d": {"GloveL2": 695, "GloveR1": 697},
    "pyomeca/markers_analogs.c3d": {"Daphnee:SCAP_CP": 92, "Daphnee:LARMl": 49},
    "btk/Eb015pr.c3d": {"LTH1": 41, "PV2": 59, "PV3": 47, "LFT1": 30},
    "ezc3d/Optotrak.c3d": {"Marker_52": 29, "Marker_53": 29},
    # coded (0, 0, 0) without negative residual: missing only with zero_is_missing
    "btk/FunctionalStatic.c3d": {
        "LKNEin": 655,
        "LANKin": 655,
        "RKNEin": 655,
        "RANKin": 655,
        "LFHD": 655,
    },
    # residual −1: missing in every frame
    "btk/FunctionalWalk.c3d": {"LKNEin": 438, "LFHD": 438, "LF01": 0, "RT05": 0},
    "kineticstoolkit/kinematics_racing_probing_acromion_R.c3d": {"Probe1": 0},  # "almost no gaps"
    "opensim/subject01_walk1.trc": {},
    "opensim/subject01_static.trc": {},
}


def _read(real_data, rel, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Optotrak's header announces more frames than it holds
        return segpose.read_trial(real_data / rel, **kw)


@pytest.mark.parametrize("rel", sorted(EXPECTED))
def test_file_reads_with_stated_units_rate_size_and_gaps(real_data, rel):
    units, rate, frames, n = EXPECTED[rel]
    tr = _read(real_data, rel)
    m = tr.markers
    assert m.units == units
    assert m.rate == pytest.approx(rate, abs=5e-4)
    assert (m.n_frames, m.n_markers) == (frames, n)
    outputs = {x for names in tr.metadata.get("model_outputs", {}).values() for x in names}
    assert tr.clusters == {"all": tuple(x for x in m.names if x not in outputs)}
    assert tr.name == (real_data / rel).stem
    assert len(set(m.names)) == n and all(m.names)
    missing = (~m.visible).sum(axis=0)
    for marker, count in GAPS[rel].items():
        assert missing[m.index(marker)] == count, marker
    if rel.endswith(".trc"):
        assert missing.sum() == 0
    if "probing" in rel:
        assert missing.sum() <= 5
    # a missing marker is NaN in all three coordinates, a visible one finite
    assert np.array_equal(np.isnan(m.positions).any(axis=2), np.isnan(m.positions).all(axis=2))


def test_zero_coded_markers_are_kept_when_asked(real_data):
    tr = _read(real_data, "btk/FunctionalStatic.c3d", zero_is_missing=False)
    assert (~tr.markers.visible).sum() == 0
    lk = tr.markers.positions[:, tr.markers.index("LKNEin")]
    assert np.all(lk == 0)


def test_eb015pr_uses_only_point_used_labels(real_data):
    m = _read(real_data, "btk/Eb015pr.c3d").markers
    for name in ("RTH1", "LTH4", "RSK1", "LSK4", "PV1", "pv4"):
        assert name in m.names


def _distance_std(m, names):
    x = m.select(names).positions
    stds = []
    for a, b in itertools.combinations(range(len(names)), 2):
        d = np.linalg.norm(x[:, a] - x[:, b], axis=1)
        stds.append(np.nanstd(d))
    return np.array(stds)


def test_rigid_box_is_rigid_in_mm(real_data):
    m = _read(real_data, "pyomeca/markers_analogs.c3d").markers
    box = [n for n in m.names if n.startswith("boite:")]
    assert len(box) == 8
    std = _distance_std(m, box)
    assert std.max() < 0.5 and std.min() > 0.01  # 0.07–0.34 mm in PROVENANCE.md


def test_metre_files_have_metre_sized_rigid_plates(real_data):
    m = _read(real_data, "kineticstoolkit/kinematics_racing_probing_acromion_R.c3d").markers
    probe = [f"Probe{i}" for i in range(1, 7)]
    assert _distance_std(m, probe).max() < 0.1e-3  # ~0.05 mm, in metres
    plate = [n for n in m.names if n.startswith("ArmR")]
    assert len(plate) == 3
    side = np.nanmean(
        np.linalg.norm(
            m.select(plate[:2]).positions[:, 0] - m.select(plate[:2]).positions[:, 1], axis=1
        )
    )
    assert 0.03 < side < 0.06  # 43 mm equilateral plate → metres
    assert m.to_units("mm").positions[0, 0, 0] == pytest.approx(m.positions[0, 0, 0] * 1000)


def test_functionalwalk_thigh_clusters_by_pattern(real_data):
    tr = _read(
        real_data, "btk/FunctionalWalk.c3d", clusters={"thigh_R": ["RF0*"], "shank_L": "LT0?"}
    )
    assert tr.clusters["thigh_R"] == ("RF01", "RF02", "RF03", "RF04", "RF05")
    assert tr.clusters["shank_L"] == ("LT01", "LT02", "LT03", "LT04", "LT05")
    std = _distance_std(tr.markers, list(tr.clusters["thigh_R"]))
    assert 0.3 < std.max() < 6.0  # skin clusters: 0.6–5 mm


def test_start_time_is_the_first_frame(real_data):
    m = _read(real_data, "btk/FunctionalWalk.c3d").markers
    assert m.start_s > 0  # the trial was cropped in Nexus: first frame 480 (1-based)
    trc = _read(real_data, "opensim/subject01_walk1.trc").markers
    assert trc.start_s == 0.0 and trc.time[-1] == pytest.approx(150 / 60)


def test_analog_channels_and_truth_channel(real_data):
    names, data, rate = read_c3d_analogs(real_data / "pyomeca/markers_analogs.c3d")
    assert rate == 2000.0 and data.shape == (38, 11600) and names[0] == "Voltage.1"
    tr = _read(real_data, "pyomeca/markers_analogs.c3d", truth_channel="Voltage.1", truth_scale=2.0)
    angle = tr.truth.angle_deg
    assert angle.shape == (580,)
    # 20 analog samples per point frame: frame i takes analog sample 20 i
    assert np.allclose(angle, 2.0 * data[0, ::20])
    assert np.array_equal(tr.truth.angles["Voltage.1"], angle)


def test_eb015pr_force_plate_channel_at_point_rate(real_data):
    names, data, rate = read_c3d_analogs(real_data / "btk/Eb015pr.c3d")
    tr = _read(real_data, "btk/Eb015pr.c3d", truth_channel="FZ1")
    assert rate == 200.0
    assert np.allclose(tr.truth.angle_deg, data[names.index("FZ1"), ::4])
