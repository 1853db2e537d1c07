"""The pendulum simulator: physics, truth/marker consistency, measurement model, parameters."""

from __future__ import annotations

import numpy as np
import pytest
from segpose_plugins.datasets._pendulum_model import HINGE_MM, SLIDER_OFFSETS_MM, G, Rig, integrate
from segpose_plugins.datasets.pendulum import Pendulum

import segpose
from segpose import ParameterError
from segpose.geometry import fit_rigid, rotation_angle
from segpose.testing import check_plugin, plugin_checks


def _trial(**params):
    return next(segpose.dataset("pendulum", **params).trials())


def _about_x(R):
    """Angle of rotations about the lab X axis (they are pure X rotations here)."""
    return np.arctan2(R[:, 2, 1], R[:, 1, 1])


# ----------------------------------------------------------------- physics ----
@pytest.mark.parametrize(
    "params",
    [
        {},
        {"preset": "close"},
        {"theta0_deg": 80.0, "slider_offset_mm": 40.0, "duration_s": 30.0},
    ],
    ids=["paper", "close", "large-amplitude"],
)
def test_energy_drift_without_damping_is_below_1e_6(params):
    ds = Pendulum(**params)
    sim = ds.simulate()
    rig = sim["rig"]
    e = sim["energy_j"]
    above_rest = e[0] - rig.rest_energy
    assert above_rest > 0
    drift = np.max(np.abs(e - e[0])) / above_rest
    assert drift < 1e-6
    assert next(ds.trials()).metadata["energy_drift_rel"] == pytest.approx(drift)


def test_damping_dissipates_energy_at_the_rate_the_lagrangian_predicts():
    ds = Pendulum(hinge_damping_nms=0.02, slider_damping_nsm=0.5, rate_hz=1000.0, duration_s=5.0)
    sim = ds.simulate()
    _th, _r, w, v = sim["state"]
    e = sim["energy_j"]
    assert np.all(np.diff(e) <= 1e-12)  # never gains energy
    # dE/dt = -c_θ θ̇² - c_r ṙ² (Rayleigh dissipation), checked by central differences.
    dt = 1.0 / 1000.0
    dedt = (e[2:] - e[:-2]) / (2 * dt)
    expected = -(0.02 * w**2 + 0.5 * v**2)[1:-1]
    assert np.max(np.abs(dedt - expected)) < 1e-4 * np.max(np.abs(expected))


def test_pure_slider_oscillation_matches_the_closed_form():
    # θ ≡ 0 is invariant; r then obeys m r̈ = m g − k (r − r_s): r = r_eq + a cos(√(k/m) t).
    rig = Rig(M=0.922, m=2.05, k=187.5, I_total=0.4278, l_c=0.3, r_eq=0.38)
    t = np.linspace(0, 10, 1001)
    y = integrate(rig, 0.0, rig.r_eq + 0.02, t)
    assert np.max(np.abs(y[0])) == 0.0
    exact = rig.r_eq + 0.02 * np.cos(np.sqrt(rig.k / rig.m) * t)
    assert np.max(np.abs(y[1] - exact)) < 1e-9


def _lagrangian(rig, q, qd):
    """L = T − V written out independently of the model's equations."""
    th, r = q
    w, v = qd
    T = 0.5 * (rig.J + rig.m * r * r) * w * w + 0.5 * rig.m * v * v
    V = -(rig.M * rig.l_c + rig.m * r) * G * np.cos(th) + 0.5 * rig.k * (r - rig.r_s) ** 2
    return T - V


def _euler_lagrange_accel(rig, q, qd, h=1e-4):
    """q̈ from d/dt ∂L/∂q̇ = ∂L/∂q, every derivative by central finite differences."""
    e = np.eye(2)

    def L(qq, qqd):
        return _lagrangian(rig, qq, qqd)

    dL_dq = np.array([(L(q + h * e[i], qd) - L(q - h * e[i], qd)) / (2 * h) for i in range(2)])
    mass = np.empty((2, 2))
    mixed = np.empty((2, 2))  # ∂²L/∂q̇_i ∂q_j
    for i in range(2):
        for j in range(2):
            mass[i, j] = (
                L(q, qd + h * e[i] + h * e[j])
                - L(q, qd + h * e[i] - h * e[j])
                - L(q, qd - h * e[i] + h * e[j])
                + L(q, qd - h * e[i] - h * e[j])
            ) / (4 * h * h)
            mixed[i, j] = (
                L(q + h * e[j], qd + h * e[i])
                - L(q - h * e[j], qd + h * e[i])
                - L(q + h * e[j], qd - h * e[i])
                + L(q - h * e[j], qd - h * e[i])
            ) / (4 * h * h)
    return np.linalg.solve(mass, dL_dq - mixed @ qd)


def test_equations_of_motion_follow_from_the_lagrangian():
    rig = Pendulum().rig()
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = np.array([rng.uniform(-2.5, 2.5), rng.uniform(0.1, 0.6)])
        qd = rng.normal(size=2) * np.array([3.0, 0.5])
        expected = _euler_lagrange_accel(rig, q, qd)
        got = rig.rhs(0.0, np.r_[q, qd])[2:]
        assert np.allclose(got, expected, rtol=1e-5, atol=1e-5)


def test_equilibrium_is_at_rest():
    rig = Pendulum().rig()
    assert np.allclose(rig.rhs(0.0, np.array([0.0, rig.r_eq, 0.0, 0.0])), 0.0, atol=1e-12)
    assert rig.r_eq - rig.r_s == pytest.approx(rig.m * G / rig.k)


def _peak_hz(x, fs):
    x = x - x.mean()
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size), n=16 * x.size))
    return np.fft.rfftfreq(16 * x.size, 1 / fs)[np.argmax(spec)]


@pytest.mark.parametrize("preset", ["paper", "close"])
def test_metadata_frequencies_match_the_simulated_motion(preset):
    # Small θ, larger slider offset: the 2:1 coupling (θ̇² forcing at 2 f_pendulum) stays small.
    params = {"preset": preset, "theta0_deg": 1.0, "slider_offset_mm": 5.0, "duration_s": 40.0}
    tr = _trial(**params, noise_mm=0.0)
    md = tr.metadata
    f_theta = _peak_hz(tr.truth.angle_deg, tr.markers.rate)
    assert f_theta == pytest.approx(md["f_pendulum_hz"], rel=0.02)
    slider_mm = Pendulum(**params).simulate()["state"][1] * 1000.0
    f_r = _peak_hz(slider_mm, tr.markers.rate)
    assert f_r == pytest.approx(md["f_slider_hz"], rel=0.02)
    assert md["f_slider_hz"] == pytest.approx(np.sqrt(187.5 / 2.05) / (2 * np.pi))
    assert md["frequency_ratio"] == pytest.approx(md["f_slider_hz"] / md["f_pendulum_hz"])


def test_close_preset_puts_the_frequencies_within_15_percent():
    md = _trial(preset="close", duration_s=1.0).metadata
    assert (
        abs(md["f_slider_hz"] - md["f_pendulum_hz"]) / max(md["f_slider_hz"], md["f_pendulum_hz"])
        < 0.15
    )
    paper = _trial(duration_s=1.0).metadata
    assert paper["inertia_kg_m2"] == 0.4278
    assert paper["frequency_ratio"] > 1.5  # the paper preset is near the 2:1 resonance


# ---------------------------------------------------------- truth vs markers ----
def test_svd_fit_of_noise_free_static_cluster_recovers_theta_to_1e_9_rad():
    tr = _trial(noise_mm=0.0, theta0_deg=35.0)
    x = tr.cluster("static").positions
    R, _d, _ = fit_rigid(x[0], x)  # motion since frame 0, no knowledge of the body layout
    theta = np.radians(tr.truth.angle_deg)
    est = _about_x(R) + theta[0]
    assert np.max(np.abs(est - theta)) < 1e-9
    # and the rotation is purely about the hinge axis
    assert np.max(rotation_angle(R) - np.abs(_about_x(R))) < 1e-9


def test_truth_poses_map_the_static_markers_in_the_rod_frame():
    tr = _trial(noise_mm=0.0, duration_s=3.0)
    assert set(tr.truth.poses) == {"static", "appendage", "all"}
    pose = tr.truth.poses["static"]
    assert np.allclose(tr.truth.angle_axis, [1, 0, 0])
    assert np.allclose(_about_x(pose.rotations), np.radians(tr.truth.angle_deg), atol=1e-12)
    x = tr.cluster("static").positions
    body = np.einsum("ji,nj->ni", pose.rotations[0], x[0] - pose.translations[0])
    assert np.allclose(pose.transform(body), x, atol=1e-9)
    assert np.allclose(pose.translations, HINGE_MM)


def test_appendage_markers_slide_along_the_rod():
    tr = _trial(noise_mm=0.0, duration_s=5.0)
    pose = tr.truth.poses["appendage"]
    x = tr.cluster("appendage").positions
    body = np.einsum("tji,tnj->tni", pose.rotations, x - pose.translations[:, None, :])
    centre = body.mean(axis=1)
    offsets_mean = SLIDER_OFFSETS_MM.mean(axis=0)
    # the cluster is rigid in the rod frame except for a translation along the rod
    assert np.allclose(body - centre[:, None, :], body[0] - centre[0], atol=1e-9)
    slider_mm = Pendulum(noise_mm=0.0, duration_s=5.0).simulate()["state"][1] * 1000.0
    assert np.allclose(centre[:, 2] - offsets_mean[2], -slider_mm, atol=1e-9)
    assert np.ptp(slider_mm) > 5.0  # the artefact is there


def test_wobble_rotates_the_slider_cluster_about_its_centre():
    tr = _trial(noise_mm=0.0, duration_s=4.0, wobble_deg=3.0, wobble_mm=2.0, wobble_phase_deg=30.0)
    x = tr.cluster("appendage").positions
    Rapp, _, _ = fit_rigid(x[0], x)
    rod = tr.truth.poses["appendage"].rotations
    rel = np.einsum("tji,tjk->tik", rod, Rapp @ rod[0])  # appendage rotation in the rod frame
    f = tr.metadata["f_slider_hz"]
    t = tr.markers.time
    alpha = np.radians(3.0) * np.sin(2 * np.pi * f * t + np.radians(30.0))
    assert np.allclose(_about_x(rel), alpha - alpha[0], atol=1e-9)
    static = _trial(noise_mm=0.0, duration_s=4.0)
    assert not np.allclose(static.cluster("appendage").positions, x)


# -------------------------------------------------------- measurement model ----
def test_noise_has_the_requested_std_and_is_seeded():
    clean = _trial(noise_mm=0.0, duration_s=10.0)
    noisy = _trial(noise_mm=0.15, duration_s=10.0, seed=4)
    e = noisy.markers.positions - clean.markers.positions
    assert np.std(e) == pytest.approx(0.15, rel=0.03)
    assert abs(np.mean(e)) < 0.01
    again = _trial(noise_mm=0.15, duration_s=10.0, seed=4)
    assert np.array_equal(again.markers.positions, noisy.markers.positions)
    other = _trial(noise_mm=0.15, duration_s=10.0, seed=5)
    assert not np.array_equal(other.markers.positions, noisy.markers.positions)


def test_occlusions_make_nan_gaps_of_the_requested_length():
    tr = _trial(duration_s=20.0, occlusion_rate=0.5, occlusion_s=0.25, seed=2)
    hidden = ~tr.markers.visible
    assert tr.metadata["occluded_samples"] == hidden.sum()
    # expected hidden fraction ≈ rate × length (small overlaps aside)
    assert 0.05 < hidden.mean() < 0.2
    for j in range(9):
        runs = np.diff(np.flatnonzero(np.diff(np.r_[0, hidden[:, j].astype(int), 0])))[::2]
        interior = runs[:-1] if hidden[-1, j] else runs
        assert np.all(interior >= 30)  # 0.25 s × 120 Hz = 30 frames (merged gaps are longer)
    assert np.isnan(tr.markers.positions[hidden]).all()


def test_trial_layout_units_rate_and_name():
    ds = segpose.dataset("pendulum", noise_mm=0.1, seed=1, duration_s=2.0)
    tr = next(ds.trials())
    assert tr.markers.units == "mm" and tr.markers.rate == 120.0 and tr.markers.n_frames == 240
    assert {k: len(v) for k, v in tr.clusters.items()} == {"static": 4, "appendage": 5, "all": 9}
    assert tr.name == ds.label == "pendulum[duration_s=2,noise_mm=0.1,seed=1]"
    assert tr.truth.angle_deg[0] == pytest.approx(20.0)


# --------------------------------------------------------------- parameters ----
def test_a_list_parameter_says_grids_belong_in_the_experiment_file():
    with pytest.raises(ParameterError, match="experiment file") as info:
        segpose.dataset("pendulum", noise_mm=[0.1, 0.2])
    assert info.value.parameter == "noise_mm"


@pytest.mark.parametrize(
    ("params", "parameter"),
    [
        ({"noise_mm": -0.1}, "noise_mm"),
        ({"rate_hz": 0}, "rate_hz"),
        ({"preset": "nope"}, "preset"),
        ({"inertia_kg_m2": 0.1}, "inertia_kg_m2"),
        ({"seed": 1.5}, "seed"),
        ({"theta0_deg": 200.0}, "theta0_deg"),
        ({"slider_offset_mm": -500.0}, "slider_offset_mm"),
        ({"duration_s": float("nan")}, "duration_s"),
    ],
)
def test_bad_parameters_raise_parameter_error_naming_them(params, parameter):
    with pytest.raises(ParameterError) as info:
        segpose.dataset("pendulum", **params)
    assert info.value.parameter == parameter


def test_explicit_geometry_overrides_the_preset():
    ds = Pendulum(preset="close", rod_com_mm=110.0)
    assert ds.geometry()["rod_com_mm"] == 110.0
    assert ds.geometry()["inertia_kg_m2"] == 0.0429


@pytest.mark.parametrize(
    "check", list(plugin_checks(Pendulum(duration_s=3.0))), ids=lambda c: c.__name__
)
def test_conformance(check):
    check(Pendulum(duration_s=3.0, occlusion_rate=0.2))


def test_check_plugin_passes():
    check_plugin(segpose.dataset("pendulum", duration_s=2.0, preset="close"))


def test_slider_signal_matches_the_appendage_markers():
    """truth.signals["slider_mm"] is the slider's travel: the appendage markers carry it."""
    trial = next(segpose.dataset("pendulum", duration_s=5.0, noise_mm=0.0).trials())
    rod = trial.truth.poses["appendage"]
    x = trial.cluster("appendage").positions.mean(axis=1)
    local = np.einsum("tji,tj->ti", rod.rotations, x - rod.translations)
    s = trial.truth.signals["slider_mm"]
    assert np.ptp(s) > 10.0
    # the rod points along −z in rod coordinates: travel away from the hinge is −z
    assert np.std(local[:, 2] + s) < 1e-6
