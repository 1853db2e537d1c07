"""ISB STA MAT files: global markers, truth poses, NaN frames, and the gRa row-major check."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.io import loadmat

from segpose.geometry import axis_angle_matrix, random_rotation
from segpose.io.sta import gra_layout_check, joint_spread, read_sta, sampling_rate

# file stem → (rate Hz, frames, {segment: markers}, pose NaN frames)
STA = {
    "OTTAWA_walking": (120.0, 120, {"R_thigh": 4, "R_shank": 4}, 0),
    "OTTAWA_hopping": (120.0, 375, {"R_thigh": 4, "R_shank": 4}, 0),
    "CSUOHIO_running": (200.0, 115, {"R_thigh": 5, "R_shank": 6}, 0),
    "FOROIT_hipKneeFlex": (120.0, 1328, {"R_thigh": 12, "R_shank": 4}, 0),
    "S2M_armAbd": (300.0, 1760, {"L_scapula": 8, "L_humerus": 6}, 0),
    "NTU_kneeFlex": (30.0, 120, {"L_thigh": 6, "L_shank": 4}, 0),
    "NTU_walking": (30.0, 89, {"R_thigh": 6, "R_shank": 4}, 13),
    "NTU_sit2stand": (30.0, 146, {"R_thigh": 6, "R_shank": 4}, 0),
    "UNIBO_stepUp": (6.0, 13, {"R_thigh": 19, "R_shank": 10}, 0),
    "UNIBO_kneeAgainstGravity": (6.0, 15, {"R_thigh": 19, "R_shank": 10}, 0),
    "ARTANIM_armAbd": (30.0, 27, {"R_scapula": 57, "R_humerus": 4}, 0),
}


def _file(real_data, stem):
    return real_data / "sta" / f"dataSample_{stem}.mat"


@pytest.mark.parametrize("stem", sorted(STA))
def test_sta_file_reads_into_one_trial(real_data, stem):
    rate, frames, segs, nan_frames = STA[stem]
    (trial,) = read_sta(_file(real_data, stem))
    m = trial.markers
    assert m.units == "mm" and m.rate == rate and m.n_frames == frames
    assert {k: len(v) for k, v in trial.clusters.items()} == segs
    for seg, names in trial.clusters.items():
        assert all(n.startswith(f"{seg}_M") for n in names)
        pose = trial.truth.poses[seg]
        assert int((~pose.valid).sum()) == nan_frames
        # where the pose is missing the markers are too (kept as NaN, not dropped)
        assert not trial.cluster(seg).visible[~pose.valid].any()
    lab, task = stem.split("_", 1)
    assert trial.metadata["lab"] == lab and trial.metadata["task"] == task
    assert "10.1016/j.jbiomech.2017.02.004" in trial.metadata["citation"]
    check = trial.metadata["gra_check"]
    assert check["layout"] == "row"
    assert check["proper_error"] < 1e-5


@pytest.mark.parametrize("stem", ["OTTAWA_walking", "NTU_walking", "S2M_armAbd"])
def test_global_markers_are_the_bone_frame_markers_moved_by_the_truth_pose(real_data, stem):
    (trial,) = read_sta(_file(real_data, stem))
    mat = loadmat(str(_file(real_data, stem)), squeeze_me=True, struct_as_record=False)
    top = mat[f"dataSample_{stem}"].subj01.trial01
    for seg, names in trial.clusters.items():
        S = getattr(top, seg)
        local = np.stack([getattr(S.mrk, n.split("_")[-1]) for n in names], axis=1)
        R = np.asarray(S.gRa, float).reshape(-1, 3, 3)  # row-major, independent of the reader
        expected = np.einsum("tij,tnj->tni", R, local) + np.asarray(S.gta, float)[:, None, :]
        got = trial.cluster(seg).positions
        assert np.array_equal(np.isnan(got), np.isnan(expected))
        assert np.allclose(got, expected, equal_nan=True, atol=1e-9)


def test_row_major_reading_wins_the_joint_consistency_check_in_every_file(real_data):
    ratios = {}
    for stem in STA:
        (trial,) = read_sta(_file(real_data, stem))
        c = trial.metadata["gra_check"]
        ratios[stem] = c["spread_column_mm"] / c["spread_row_mm"]
        assert c["spread_row_mm"] < 10.0, stem  # a joint centre fixed in both bones to < 1 cm
    assert min(ratios.values()) > 1.5, ratios


def _knee(T=80, seed=0):
    """Synthetic thigh/shank poses with a hinge at a knee point (row-major truth)."""
    rng = np.random.default_rng(seed)
    base = random_rotation(rng)
    swing = axis_angle_matrix([1, 0, 0], np.linspace(0, 0.8, T))
    R_thigh = base @ swing
    t_thigh = np.array([100.0, 200.0, 900.0]) + rng.normal(scale=20, size=(T, 3))
    knee_in_thigh = np.array([0.0, -400.0, 0.0])  # thigh origin at the hip
    flex = axis_angle_matrix([0, 0, 1], np.linspace(0, 1.5, T))
    R_shank = R_thigh @ flex
    knee_in_shank = np.array([0.0, 20.0, 0.0])  # shank origin just below the knee
    knee = np.einsum("tij,j->ti", R_thigh, knee_in_thigh) + t_thigh
    t_shank = knee - np.einsum("tij,j->ti", R_shank, knee_in_shank)
    return (R_thigh, t_thigh), (R_shank, t_shank)


def test_layout_check_detects_row_and_column_layouts_on_synthetic_knee():
    (Ra, ta), (Rb, tb) = _knee()
    row = {"thigh": (Ra.reshape(-1, 9), ta), "shank": (Rb.reshape(-1, 9), tb)}
    col = {
        "thigh": (np.swapaxes(Ra, 1, 2).reshape(-1, 9), ta),
        "shank": (np.swapaxes(Rb, 1, 2).reshape(-1, 9), tb),
    }
    r = gra_layout_check(row)
    c = gra_layout_check(col)
    assert r["layout"] == "row" and c["layout"] == "column"
    assert r["spread_row_mm"] < 1e-9 and c["spread_column_mm"] < 1e-9
    assert r["spread_column_mm"] > 10 and c["spread_row_mm"] > 10
    assert r["proper_error"] < 1e-12
    assert gra_layout_check({"thigh": row["thigh"]})["layout"] == "undecided"


def test_joint_spread_ignores_nan_frames_and_is_zero_for_a_ball_joint():
    (Ra, ta), (Rb, tb) = _knee(seed=3)
    ta = ta.copy()
    ta[5] = np.nan
    assert joint_spread(Ra, ta, Rb, tb) < 1e-9
    assert np.isnan(joint_spread(Ra[:2], ta[:2], Rb[:2], tb[:2]))


def test_column_layout_option_changes_the_poses(real_data):
    f = _file(real_data, "OTTAWA_walking")
    (row,) = read_sta(f)
    (col,) = read_sta(f, layout="column")
    assert np.allclose(
        col.truth.poses["R_thigh"].rotations,
        np.swapaxes(row.truth.poses["R_thigh"].rotations, 1, 2),
    )


def test_unimelb_files_are_skipped_with_a_warning(real_data):
    for stem in ("UNIMELB_kneeFlex", "UNIMELB_stepUp"):
        with pytest.warns(UserWarning, match="no segment has both skin markers and a bone pose"):
            assert read_sta(_file(real_data, stem)) == []


def test_sampling_rate_parsing():
    class Info:
        _fieldnames = ("sampling_frequency", "Reference_data_source")

        def __init__(self, fs, ref):
            self.sampling_frequency = fs
            self.Reference_data_source = ref

    assert (
        sampling_rate(Info("60 Hz downsample to 30Hz", "CT/fluoroscopy registration, 30fps")) == 30
    )
    assert sampling_rate(Info("120 Hz", "fluoroscopy at 30Hz")) == 30
    assert sampling_rate(Info("300Hz", "pin markers")) == 300
    assert sampling_rate(Info("unknown", "pins")) is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert sampling_rate(None) is None


def test_raw_markers_keep_the_unfilled_gaps(real_data):
    f = _file(real_data, "S2M_armAbd")
    (filled,) = read_sta(f)
    (raw,) = read_sta(f, raw_markers=True)
    assert "L_humerus_M04" not in filled.markers.names  # removed by the contributors
    m04 = raw.markers.select(["L_humerus_M04"])
    assert (~m04.visible).sum() == 170  # gaps as in mrk_raw
    assert np.isnan(m04.positions).sum() == 510  # PROVENANCE.md counts NaN values
    assert (~filled.markers.visible).sum() == 0
    assert set(filled.metadata["landmarks_bone_frame_mm"]["L_humerus"]) == {"EL", "EM", "GHC"}
