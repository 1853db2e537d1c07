"""Physics and measurement model of the Senesh & Wolf (2009) pendulum rig (section 3.1, Figs. 1, 11).

The rig is a compound planar pendulum (the "bone") swinging on a hinge, with a
slider (the "soft tissue") restrained to slide along the rod and held by
springs. Two generalised coordinates: the pendulum angle ``θ`` about the hinge
and the slider position ``r`` along the rod, measured from the hinge.

Lab frame (all positions in mm)
-------------------------------
* ``+Z`` is up (gravity along ``-Z``), the hinge axis is the lab ``+X`` axis and
  the hinge centre is at :data:`HINGE_MM`.
* ``θ`` is the rotation of the rod about ``+X`` (right-hand rule); at ``θ = 0``
  the rod hangs straight down (along ``-Z``) and the rod frame coincides with
  the lab axes. The rod's pose is therefore ``R(t) = Rx(θ(t))`` with origin at
  the hinge, and a rod point with body coordinates ``p`` is at ``R p + HINGE``.
* The swing is in the lab ``YZ`` plane.

Mechanics
---------
With ``J`` the moment of inertia about the hinge of everything that rotates
rigidly with the rod (the rod, and the slider's own inertia about its centre),
``M`` and ``l_c`` the rod's mass and centre-of-mass distance, ``m`` the slider
mass at distance ``r``, ``k`` the total spring stiffness and ``r_s`` the
spring-neutral position, the Lagrangian is

    L = ½ (J + m r²) θ̇² + ½ m ṙ² + (M l_c + m r) g cos θ − ½ k (r − r_s)²

and the Euler–Lagrange equations, with linear viscous damping ``c_θ`` (hinge)
and ``c_r`` (slider), are

    (J + m r²) θ̈ + 2 m r ṙ θ̇ + (M l_c + m r) g sin θ = −c_θ θ̇
    m r̈ − m r θ̇² − m g cos θ + k (r − r_s)            = −c_r ṙ.

The paper's ``I_total`` (0.4278 kg m², "estimated from the free vibration") is
read as the moment of inertia about the hinge of the whole system with the
slider at its static equilibrium ``r_eq = r_s + m g / k``: ``J = I_total − m
r_eq²``. The small-oscillation frequencies about the rest state decouple:
``f_slider = √(k/m) / 2π`` and ``f_pendulum = √(g (M l_c + m r_eq) / I_total) / 2π``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from segpose.geometry import axis_angle_matrix

#: Standard gravity, m/s².
G = 9.80665
#: Hinge centre in the lab, mm.
HINGE_MM = np.array([0.0, 0.0, 1000.0])
#: Hinge axis in the lab (unit vector).
HINGE_AXIS = np.array([1.0, 0.0, 0.0])

#: Geometry presets: values the paper does not give (lengths in mm, inertia in kg m²).
#: ``paper`` keeps the paper's I_total and gives f_slider / f_pendulum ≈ 1.95 (near the
#: 2:1 elastic-pendulum resonance); ``close`` is a short pendulum whose frequency is
#: within 15 % of the slider's (the paper's "close" frequencies, section 3.1).
PRESETS: dict[str, dict[str, float]] = {
    "paper": {
        "inertia_kg_m2": 0.4278,
        "rod_com_mm": 300.0,
        "slider_equilibrium_mm": 380.0,
        "static_centre_mm": 150.0,
    },
    "close": {
        "inertia_kg_m2": 0.0429,
        "rod_com_mm": 100.0,
        "slider_equilibrium_mm": 120.0,
        "static_centre_mm": 40.0,
    },
}

#: Static-part markers, offsets (mm) from the static centre in rod coordinates.
STATIC_OFFSETS_MM = np.array(
    [[30.0, 40.0, 25.0], [-30.0, -40.0, 20.0], [25.0, -35.0, -30.0], [-25.0, 45.0, -25.0]]
)
#: Slider markers, offsets (mm) from the slider centre in slider coordinates.
SLIDER_OFFSETS_MM = np.array(
    [
        [35.0, 30.0, 40.0],
        [-35.0, 30.0, -40.0],
        [30.0, -30.0, -45.0],
        [-30.0, -35.0, 45.0],
        [0.0, 45.0, 0.0],
    ]
)
STATIC_NAMES = ("S1", "S2", "S3", "S4")
SLIDER_NAMES = ("A1", "A2", "A3", "A4", "A5")


@dataclass(frozen=True)
class Rig:
    """Mechanical constants of the rig, SI units.

    Attributes
    ----------
    M, m : float
        Pendulum (rod) and slider masses, kg.
    k : float
        Total spring stiffness, N/m.
    I_total : float
        Moment of inertia about the hinge with the slider at rest, kg m².
    l_c : float
        Rod centre-of-mass distance from the hinge, m.
    r_eq : float
        Slider static-equilibrium distance from the hinge (θ = 0), m.
    c_theta, c_r : float
        Viscous damping of the hinge (N m s/rad) and of the slider (N s/m).
    """

    M: float
    m: float
    k: float
    I_total: float
    l_c: float
    r_eq: float
    c_theta: float = 0.0
    c_r: float = 0.0

    @property
    def r_s(self) -> float:
        """Spring-neutral slider position, m (``r_eq − m g / k``)."""
        return self.r_eq - self.m * G / self.k

    @property
    def J(self) -> float:
        """Inertia about the hinge of what rotates rigidly with the rod, kg m²."""
        return self.I_total - self.m * self.r_eq**2

    @property
    def f_slider_hz(self) -> float:
        """Natural frequency of the slider on its springs, Hz."""
        return float(np.sqrt(self.k / self.m) / (2 * np.pi))

    @property
    def f_pendulum_hz(self) -> float:
        """Small-angle natural frequency of the pendulum (slider at rest), Hz."""
        return float(
            np.sqrt(G * (self.M * self.l_c + self.m * self.r_eq) / self.I_total) / (2 * np.pi)
        )

    def rhs(self, _t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        """Time derivative of the state ``y = (θ, r, θ̇, ṙ)`` (the equations in the module doc)."""
        th, r, w, v = y
        M, m = self.M, self.m
        th_dd = (
            -(M * self.l_c + m * r) * G * np.sin(th) - 2 * m * r * v * w - self.c_theta * w
        ) / (self.J + m * r * r)
        r_dd = r * w * w + G * np.cos(th) - self.k / m * (r - self.r_s) - self.c_r / m * v
        return np.array([w, v, th_dd, r_dd])

    def energy(self, y: NDArray[np.float64]) -> NDArray[np.float64]:
        """Total mechanical energy (J) of states ``y`` with shape (4, T)."""
        th, r, w, v = y
        kinetic = 0.5 * (self.J + self.m * r**2) * w**2 + 0.5 * self.m * v**2
        potential = (
            -(self.M * self.l_c + self.m * r) * G * np.cos(th) + 0.5 * self.k * (r - self.r_s) ** 2
        )
        return kinetic + potential

    @property
    def rest_energy(self) -> float:
        """Energy of the rest state (θ = 0, r = r_eq, at rest), the minimum of the potential."""
        return float(self.energy(np.array([0.0, self.r_eq, 0.0, 0.0])))


def integrate(
    rig: Rig, theta0_rad: float, r0_m: float, times_s: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Integrate the equations of motion from rest at ``(θ0, r0)``; states at ``times_s``.

    Uses scipy's DOP853 (8th-order Runge–Kutta) with ``rtol = atol = 1e-12`` and
    its 7th-order dense output at the sample times, so that the energy of an
    undamped run drifts by less than 1e-6 of its energy above rest.

    Returns
    -------
    ndarray, shape (4, T)
        ``θ`` (rad), ``r`` (m), ``θ̇`` (rad/s), ``ṙ`` (m/s) at each sample time.
    """
    y0 = np.array([theta0_rad, r0_m, 0.0, 0.0])
    if len(times_s) == 1:
        return y0[:, None]
    sol = solve_ivp(
        rig.rhs,
        (float(times_s[0]), float(times_s[-1])),
        y0,
        method="DOP853",
        t_eval=times_s,
        rtol=1e-12,
        atol=1e-12,
    )
    if not sol.success:  # pragma: no cover - DOP853 on this smooth system does not fail
        raise RuntimeError(f"pendulum integration failed: {sol.message}")
    return np.asarray(sol.y)


def marker_positions(
    theta: NDArray[np.float64],
    r_mm: NDArray[np.float64],
    static_centre_mm: float,
    wobble_rad: NDArray[np.float64],
    wobble_shift_mm: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Noise-free lab positions of the 9 markers and the rod's pose.

    Parameters
    ----------
    theta : ndarray (T,)
        Pendulum angle, rad.
    r_mm : ndarray (T,)
        Slider centre distance from the hinge along the rod, mm.
    static_centre_mm : float
        Distance of the static marker plate's centre from the hinge, mm.
    wobble_rad, wobble_shift_mm : ndarray (T,)
        Rotation of the slider cluster about its own centre (about the
        hinge-parallel axis) and its shift perpendicular to the rod in the swing
        plane: the soft-tissue artefact beyond pure sliding.

    Returns
    -------
    positions : ndarray (T, 9, 3)
        Static markers S1–S4 then slider markers A1–A5, lab mm.
    rotations : ndarray (T, 3, 3)
        Rod-to-lab rotation ``Rx(θ)``.
    static_body : ndarray (4, 3)
        Static markers in rod coordinates (mm, origin at the hinge).
    """
    R = axis_angle_matrix(HINGE_AXIS, theta)
    rod_dir = np.array([0.0, 0.0, -1.0])
    static_body = static_centre_mm * rod_dir + STATIC_OFFSETS_MM
    # Slider markers in rod coordinates: centre slides along the rod, cluster wobbles.
    W = axis_angle_matrix(HINGE_AXIS, wobble_rad)
    centre = r_mm[:, None] * rod_dir + wobble_shift_mm[:, None] * np.array([0.0, 1.0, 0.0])
    slider_body = np.einsum("tij,nj->tni", W, SLIDER_OFFSETS_MM) + centre[:, None, :]
    body = np.concatenate([np.broadcast_to(static_body, (len(theta), 4, 3)), slider_body], axis=1)
    positions = np.einsum("tij,tnj->tni", R, body) + HINGE_MM
    return positions, R, static_body


def occlusion_mask(
    rng: np.random.Generator,
    n_frames: int,
    n_markers: int,
    rate_per_s: float,
    length: int,
    fs: float,
) -> NDArray[np.bool_]:
    """Marker dropouts: per marker, Poisson(rate × duration) gaps of ``length`` frames.

    Returns a boolean (T, n) array, True where the marker is occluded.
    """
    mask = np.zeros((n_frames, n_markers), dtype=bool)
    if rate_per_s <= 0:
        return mask
    counts = rng.poisson(rate_per_s * n_frames / fs, size=n_markers)
    frames = np.arange(n_frames)
    for j, c in enumerate(counts):  # loop over markers (9), not frames
        starts = rng.integers(0, n_frames, size=c)
        hit = (frames[:, None] >= starts[None, :]) & (frames[:, None] < starts[None, :] + length)
        mask[:, j] = hit.any(axis=1)
    return mask
