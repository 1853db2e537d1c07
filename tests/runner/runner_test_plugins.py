"""Test-local plugins for the runner tests (registered with ``--plugin runner_test_plugins``).

They depend only on the core (segpose.testing, segpose.geometry), so that the runner is
tested without the real prefilters, estimators and datasets.

* dataset ``rt_swing``: planar swings about the lab z axis of a random 5-marker cluster,
  with smooth marker-specific artefact and noise; truth = the angle and the true pose.
* prefilter ``rt_smooth``: a centred moving average over ``window`` samples.
* estimator ``rt_fit``: the least-squares rigid fit (segpose.geometry.fit_rigid) to the
  first frame; sleeps ``$SEGPOSE_RT_SLEEP`` seconds per call (to kill a run mid-matrix).
* estimator ``rt_raise``: always raises RuntimeError.
* estimator ``rt_nopose``: returns no valid frame.
"""

from __future__ import annotations

import os
import time

import numpy as np
from scipy.ndimage import uniform_filter1d

import segpose
from segpose import Dataset, MarkerTrajectories, PoseEstimator, PoseSeries, Prefilter, Trial, Truth
from segpose.geometry import axis_angle_matrix, fit_rigid
from segpose.testing import make_cluster

AXIS = np.array([0.0, 0.0, 1.0])


class SwingDataset(Dataset):
    """Planar swings with skin-like artefact: ``n_trials`` trials of ``n_frames`` at ``rate_hz``."""

    name = "rt_swing"

    def __init__(
        self,
        n_trials: int = 2,
        n_frames: int = 600,
        rate_hz: float = 60.0,
        amplitude_deg: float = 25.0,
        artefact_mm: float = 1.0,
        noise_mm: float = 0.2,
        seed: int = 0,
        fail: bool = False,
    ) -> None:
        self.n_trials = n_trials
        self.n_frames = n_frames
        self.rate_hz = rate_hz
        self.amplitude_deg = amplitude_deg
        self.artefact_mm = artefact_mm
        self.noise_mm = noise_mm
        self.seed = seed
        self.fail = fail

    def trials(self):  # type: ignore[no-untyped-def]
        """Yield the trials (deterministic in the parameters); raise if ``fail``."""
        if self.fail:
            raise segpose.DataError("rt_swing was asked to fail", source="rt_swing")
        for i in range(self.n_trials):
            rng = np.random.default_rng([self.seed, i])
            body = make_cluster(5, rng) + np.array([0.0, -300.0, 0.0])  # below the hinge
            t = np.arange(self.n_frames) / self.rate_hz
            f = 0.8 + 0.2 * rng.random()
            theta = self.amplitude_deg * np.exp(-0.03 * t) * np.cos(2 * np.pi * f * t)
            R = axis_angle_matrix(AXIS, np.radians(theta))
            d = np.zeros((self.n_frames, 3))
            local = np.broadcast_to(body, (self.n_frames, 5, 3)).copy()
            phase = rng.uniform(0, 2 * np.pi, size=(5, 3))
            fa = rng.uniform(0.6, 1.6, size=(5, 3))
            local += self.artefact_mm * np.sin(2 * np.pi * fa * t[:, None, None] + phase)
            x = np.einsum("tij,tnj->tni", R, local) + d[:, None, :]
            x = x + rng.normal(0.0, self.noise_mm, size=x.shape)
            names = [f"M{k}" for k in range(5)]
            mk = MarkerTrajectories(x, names, self.rate_hz, "mm", source=f"rt_swing#{i}")
            pose = PoseSeries(R, d, self.rate_hz, "mm")
            truth = Truth(angle_deg=theta, angle_axis=AXIS, poses={"c5": pose, "c3": pose})
            clusters = {"c5": tuple(names), "c3": tuple(names[:3])}
            yield Trial(mk, clusters, truth, f"swing{i}", {"f_hz": f})


class SmoothPrefilter(Prefilter):
    """Centred moving average over ``window`` samples (per coordinate)."""

    name = "rt_smooth"

    def __init__(self, window: int = 3) -> None:
        self.window = window

    def validate(self) -> None:
        """``window`` must be a positive odd integer."""
        if not isinstance(self.window, int) or self.window < 1 or self.window % 2 == 0:
            raise segpose.ParameterError(
                self.name, "window", f"must be odd ≥ 1, got {self.window!r}"
            )

    def apply(self, markers: MarkerTrajectories) -> MarkerTrajectories:
        """Moving average along time."""
        y = uniform_filter1d(markers.positions, self.window, axis=0, mode="nearest")
        return markers.with_positions(y)


class FitEstimator(PoseEstimator):
    """Rigid least-squares fit of every frame to the first frame."""

    name = "rt_fit"

    def __init__(self) -> None:
        pass

    def estimate(self, markers: MarkerTrajectories) -> PoseSeries:
        """Fit each frame; sleeps ``$SEGPOSE_RT_SLEEP`` s first."""
        time.sleep(float(os.environ.get("SEGPOSE_RT_SLEEP", "0")))
        ref = markers.positions[0]
        c = ref.mean(axis=0)
        R, d, rms = fit_rigid(ref - c, markers.positions)
        return PoseSeries(
            R,
            d,
            markers.rate,
            markers.units,
            reference=ref - c,
            reference_centroid=c,
            names=markers.names,
            diagnostics={"rms": rms},
        )


class RaisingEstimator(PoseEstimator):
    """Always raises (failure isolation)."""

    name = "rt_raise"

    def __init__(self) -> None:
        pass

    def estimate(self, markers: MarkerTrajectories) -> PoseSeries:
        """Raise RuntimeError."""
        raise RuntimeError("rt_raise always fails")


class NoPoseEstimator(PoseEstimator):
    """Returns a pose series with no valid frame."""

    name = "rt_nopose"

    def __init__(self) -> None:
        pass

    def estimate(self, markers: MarkerTrajectories) -> PoseSeries:
        """All-NaN poses."""
        T = markers.n_frames
        return PoseSeries(np.full((T, 3, 3), np.nan), np.full((T, 3), np.nan), markers.rate)


@segpose.hookimpl
def segpose_register_datasets(register):  # type: ignore[no-untyped-def]
    """Register the test dataset."""
    register(SwingDataset)


@segpose.hookimpl
def segpose_register_prefilters(register):  # type: ignore[no-untyped-def]
    """Register the test prefilter."""
    register(SmoothPrefilter)


@segpose.hookimpl
def segpose_register_estimators(register):  # type: ignore[no-untyped-def]
    """Register the test estimators."""
    register(FitEstimator)
    register(RaisingEstimator)
    register(NoPoseEstimator)
