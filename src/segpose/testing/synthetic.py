"""Synthetic clusters with a known motion, for conformance checks and tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..data import MarkerTrajectories
from ..geometry import axis_angle_matrix


@dataclass(frozen=True)
class SyntheticMotion:
    """Markers generated from a known rigid motion (plus optional artefact and noise).

    Parameters
    ----------
    markers : MarkerTrajectories
        The measured markers (rigid motion plus artefact and noise), in the
        units asked of :func:`make_motion`.
    rotations : ndarray, shape (T, 3, 3)
        True rotation of the rigid body (body → lab) at each frame.
    translations : ndarray, shape (T, 3)
        True position of the body origin in the lab at each frame, in mm
        (whatever the units of ``markers``).
    body_points : ndarray, shape (n, 3)
        Marker positions in the body frame (before artefact), in mm.
    """

    markers: MarkerTrajectories
    rotations: NDArray[np.float64]
    translations: NDArray[np.float64]
    body_points: NDArray[np.float64]


def make_cluster(n_markers: int, rng: np.random.Generator, size_mm: float = 80.0) -> NDArray:
    """Draw random, well-spread body-frame marker positions.

    The points are drawn uniformly in a box of side ``size_mm`` (half as deep
    along z, like a skin cluster) until, for three markers or more, they are
    well spread: second singular value of the centred points above 0.2 times the
    first (not collinear) and every pair farther apart than 0.1 × ``size_mm``.

    Parameters
    ----------
    n_markers : int
        Number of markers, at least 1 (one or two are returned as drawn).
    rng : numpy.random.Generator
        The source of randomness.
    size_mm : float, mm, default 80.0
        Side of the box the points are drawn in.

    Returns
    -------
    ndarray, shape (n_markers, 3)
        Marker positions in the body frame, in mm, centred near the origin.

    Raises
    ------
    ValueError
        If ``n_markers`` is less than 1.
    """
    if n_markers < 1:
        raise ValueError(f"n_markers must be >= 1, got {n_markers}")
    while True:
        pts = rng.uniform(-size_mm / 2, size_mm / 2, size=(n_markers, 3))
        if n_markers < 3:  # no spread condition can hold for one or two points
            return pts
        pts[:, 2] *= 0.5  # flatter, like a skin cluster
        c = pts - pts.mean(axis=0)
        sv = np.linalg.svd(c, compute_uv=False)
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(n_markers) * 1e9
        if sv[min(1, len(sv) - 1)] > 0.2 * sv[0] and d.min() > 0.1 * size_mm:
            return pts


def make_motion(
    n_frames: int = 240,
    n_markers: int = 6,
    *,
    rate: float = 120.0,
    seed: int = 0,
    artefact_mm: float = 0.0,
    noise_mm: float = 0.0,
    amplitude_rad: float = 0.6,
    units: str = "mm",
) -> SyntheticMotion:
    """Generate a smooth 3-D rigid motion of a random cluster, optionally with skin-like artefact.

    Parameters
    ----------
    n_frames, n_markers : int
        Size of the trial: number of frames (default 240) and of markers
        (default 6).
    rate : float, Hz, default 120.0
        Sampling rate.
    seed : int, default 0
        Seed of everything random (cluster, axes, frequencies, artefact, noise).
    artefact_mm : float, mm, default 0.0
        Amplitude of a smooth, marker-specific displacement (soft-tissue-like,
        at frequencies near the motion's); 0 for a rigid cluster.
    noise_mm : float, mm, default 0.0
        Standard deviation of white measurement noise; 0 for none.
    amplitude_rad : float, rad, default 0.6
        Amplitude of the rotation about the first of two moving axes (the
        second swings by half of it).
    units : {"mm", "cm", "m"}, default "mm"
        Units of the returned markers (the generator works in mm).

    Returns
    -------
    SyntheticMotion
        The markers (named ``M01``, ``M02``, …) with the true rotations,
        translations (mm) and body-frame points they were generated from.
    """
    rng = np.random.default_rng(seed)
    body = make_cluster(n_markers, rng)
    t = np.arange(n_frames) / rate
    f1, f2 = 0.7 + 0.2 * rng.random(), 1.1 + 0.3 * rng.random()
    a1 = axis_angle_matrix(rng.standard_normal(3), amplitude_rad * np.sin(2 * np.pi * f1 * t))
    a2 = axis_angle_matrix(
        rng.standard_normal(3), 0.5 * amplitude_rad * np.sin(2 * np.pi * f2 * t + 1)
    )
    R0 = axis_angle_matrix(rng.standard_normal(3), rng.uniform(0, np.pi))
    R = a1 @ a2 @ R0
    d = np.stack(
        [300 * np.sin(2 * np.pi * 0.5 * t), 150 * np.cos(2 * np.pi * 0.3 * t), 40 * t], axis=1
    ) + np.array([500.0, -200.0, 900.0])
    local = np.broadcast_to(body, (n_frames, n_markers, 3)).copy()
    if artefact_mm:
        phase = rng.uniform(0, 2 * np.pi, size=(n_markers, 3))
        freq = rng.uniform(0.6, 1.6, size=(n_markers, 3))
        local += artefact_mm * np.sin(2 * np.pi * freq[None] * t[:, None, None] + phase[None])
    x = np.einsum("tij,tnj->tni", R, local) + d[:, None, :]
    if noise_mm:
        x = x + rng.normal(0.0, noise_mm, size=x.shape)
    names = [f"M{i + 1:02d}" for i in range(n_markers)]
    mk = MarkerTrajectories(x, names, rate, "mm", source=f"synthetic(seed={seed})")
    return SyntheticMotion(mk.to_units(units), R, d, body)
