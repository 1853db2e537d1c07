"""The Taylor-series state model of Senesh & Wolf 2009, eqs. 5–7, and its steady-state response.

All matrices here are given twice:

* in *physical* coordinates, the state being the position and its derivatives in
  units/s^d (:func:`transition_matrix`, :func:`process_noise`), exactly as eqs. 5 and 6;
* in *scaled* coordinates, the d-th state component multiplied by ``t_s**d`` so that every
  component is a length, and every covariance divided by the measurement variance R.
  There the model depends on one pure number, ``lam = sigma2 * t_s**(2N+1) / R``
  (:func:`scaled_model`). The fast filter works in these coordinates: they are far better
  conditioned (eq. 6 spans ``t_s**1`` to ``t_s**(2N+1)``), and a filter designed for one
  rate and unit serves any other with the same ``lam``.

Also here: batched covariance propagation for the transients (:func:`propagators`,
:func:`a_priori_covariances`) and the exact steady-state (LTI) recursion of the full
state (:func:`lti_run`).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import scipy.linalg
import scipy.signal
from numpy.typing import NDArray
from scipy.optimize import brentq

#: −3 dB, as an amplitude ratio.
HALF_POWER = 1.0 / math.sqrt(2.0)


def transition_matrix(order: int, dt: float) -> NDArray[np.float64]:
    """Eq. 5: ``F[i, j] = dt**(j-i) / (j-i)!`` for ``j >= i`` (Taylor expansion to order N).

    Parameters
    ----------
    order : int
        N, the highest derivative in the state (state size N + 1).
    dt : float
        Sampling interval t_s in seconds.
    """
    m = order + 1
    F = np.zeros((m, m))
    for i in range(m):
        for j in range(i, m):
            F[i, j] = dt ** (j - i) / math.factorial(j - i)
    return F


def process_noise(order: int, dt: float, sigma2: float) -> NDArray[np.float64]:
    """Eq. 6: ``Q[i,j] = dt**(2N+3-i-j) / ((N+1-i)! (N+1-j)! (2N+3-i-j)) * sigma2``, i, j = 1..N+1.

    This is the covariance of the Taylor remainder when the (N+1)-th derivative is white
    noise of spectral density ``sigma2`` (units²/s^(2N+1)); for N = 2 it is filterpy's
    ``Q_continuous_white_noise(3, dt, sigma2)``.
    """
    n = order
    m = n + 1
    Q = np.empty((m, m))
    for i in range(1, m + 1):  # 1-based as in eq. 6
        for j in range(1, m + 1):
            p = 2 * n + 3 - i - j
            Q[i - 1, j - 1] = (
                dt**p / (math.factorial(n + 1 - i) * math.factorial(n + 1 - j) * p) * sigma2
            )
    return Q


def sigma2_eq7(order: int, dt: float, cutoff_hz: float, upper_bound_db: float) -> float:
    """Eq. 7: ``σ² = ((M ω̄^(N+2) exp(ω̄ t_s / 4π)) t_s)² / (3 t_s)``, in mm²/s^(2N+1).

    Reading of the units (the paper states none):

    * ``ω̄ = 2π · cutoff_hz`` in rad/s. The symbol is an angular frequency, and with it the
      exponent ``ω̄ t_s / 4π = (cutoff_hz / rate) / 2`` is a clean dimensionless number
      (half the normalised frequency), which it would not be with ω̄ in Hz.
    * ``M = 10**(upper_bound_db / 20)``: an amplitude given in dB (20 log10), relative to
      1 mm · s, i.e. the upper bound of the measured amplitude *spectral density*
      |X(f)| in mm/Hz ("upper bound" from the harmonic analysis). This is the only reading
      under which eq. 7 has the units eq. 6 needs: (mm·s · s^-(N+2) · s)² / s = mm²/s^(2N+1).

    With the paper's values (20 Hz, 80 dB, N = 2) this σ² is astronomically large and the
    filter barely filters (see the tests and docs/prefilters.md); the equation is kept
    as printed, for replication.
    """
    w = 2.0 * math.pi * cutoff_hz
    M = 10.0 ** (upper_bound_db / 20.0)
    return float(
        ((M * w ** (order + 2) * math.exp(w * dt / (4.0 * math.pi))) * dt) ** 2 / (3.0 * dt)
    )


def scale_vector(order: int, dt: float) -> NDArray[np.float64]:
    """``S = [1, dt, dt², …]``: scaled state = S · physical state (component-wise)."""
    return dt ** np.arange(order + 1, dtype=float)


def scaled_model(order: int, lam: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """F and Q of eqs. 5–6 in scaled coordinates (R = 1): ``F̃ = S F S⁻¹``, ``Q̃ = S Q S / R``.

    ``F̃[i,j] = 1/(j-i)!`` and ``Q̃ = process_noise(order, 1, lam)``: both are eqs. 5–6
    with t_s = 1 and σ² = lam.
    """
    return transition_matrix(order, 1.0), process_noise(order, 1.0, lam)


def lam_from_sigma2(order: int, dt: float, sigma2: float, measurement_var: float) -> float:
    """The dimensionless process-to-measurement noise ratio ``σ² t_s^(2N+1) / R``."""
    return float(sigma2 * dt ** (2 * order + 1) / measurement_var)


@lru_cache(maxsize=256)
def steady_state(order: int, lam: float) -> dict[str, NDArray[np.float64]]:
    """Steady state of the scaled filter: a-priori/a-posteriori covariance, gains.

    The discrete algebraic Riccati equation is solved by :func:`scipy.linalg.solve_discrete_are`
    and then polished by iterating the recursion itself, so that the fixed point is the
    one the step-by-step recursion reaches (to rounding).

    Returns
    -------
    dict
        ``P_pred`` (m,m), ``P_filt`` (m,m), ``K`` (m,) Kalman gain, ``A = (I - K H) F``
        (m,m), ``C`` (m,m) RTS smoother gain ``P_filt Fᵀ P_pred⁻¹``, ``F``, ``Q``, and
        ``FF = F ⊗ F`` (the flattened prediction), ``tol`` = [tolerance on P_pred, tolerance on C] within which a transient counts as
        converged (1e-11 relative, or the recursion's own rounding floor if larger;
        the position error this allows is ~1e-11 of an innovation, far below 1e-6 mm).
        Arrays are read-only.
    """
    F, Q = scaled_model(order, lam)
    m = order + 1
    H = np.zeros((1, m))
    H[0, 0] = 1.0
    P = scipy.linalg.solve_discrete_are(F.T, H.T, Q, np.eye(1))
    P = 0.5 * (P + P.T)
    FF = np.kron(F, F)

    def step(P: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        # one step exactly as the transient recursion does it (R = 1, flattened)
        p = P.ravel()
        K = p[::m] / (p[0] + 1.0)
        pf = p - np.multiply.outer(K, p[:m]).ravel()
        Pn = (FF @ pf + Q.ravel()).reshape(m, m)
        Pf = pf.reshape(m, m)
        return Pn, Pf @ F.T @ np.linalg.inv(Pn)

    for _ in range(500):  # polish: the DARE solver is accurate to ~1e-10 relative only
        Pn, _C = step(P)
        done = np.abs(Pn - P).max() <= 1e-15 * np.abs(P).max()
        P = Pn
        if done:
            break
    K = P[:, 0] / (P[0, 0] + 1.0)
    Pf = P - np.outer(K, P[0])
    A = F - np.outer(K, F[0])
    C = Pf @ F.T @ np.linalg.inv(P)
    # rounding floor of the recursion at its fixed point: convergence tests cannot be
    # stricter than this (the iterates wander by a few ulps around the fixed point)
    floor_P, floor_C, Pk = 0.0, 0.0, P
    for _ in range(50):
        Pk, Ck = step(Pk)
        floor_P = max(floor_P, float(np.abs(Pk - P).max()))
        floor_C = max(floor_C, float(np.abs(Ck - C).max()))
    tol = np.array(
        [
            max(1e-11 * float(np.abs(P).max()), 4.0 * floor_P),
            max(1e-11 * float(np.abs(C).max()), 4.0 * floor_C),
        ]
    )
    out = {"P_pred": P, "P_filt": Pf, "K": K, "A": A, "C": C, "F": F, "Q": Q, "tol": tol, "FF": FF}
    for v in out.values():
        v.setflags(write=False)
    return out


def frequency_response(
    order: int, lam: float, freq_norm: NDArray[np.float64], smoother: bool = False
) -> NDArray[np.complex128]:
    """Complex response, measured position → estimated position, of the steady-state filter.

    Parameters
    ----------
    order, lam : int, float
        Model order N and the scaled noise ratio (see :func:`lam_from_sigma2`).
    freq_norm : ndarray
        Frequencies as a fraction of the sampling rate (0 … 0.5).
    smoother : bool
        False: the causal filter, ``H(ω) = e₀ᵀ (I - A e^{-jω})⁻¹ K``. True: the fixed-interval
        RTS smoother, ``e₀ᵀ (I - C e^{jω})⁻¹ (I - C F) (I - A e^{-jω})⁻¹ K`` (zero phase).
    """
    ss = steady_state(order, lam)
    m = order + 1
    w = 2.0 * np.pi * np.asarray(freq_norm, dtype=float)
    eye = np.eye(m)
    zinv = np.exp(-1j * w)[:, None, None]
    Xf = np.linalg.solve(eye - ss["A"] * zinv, np.broadcast_to(ss["K"][:, None], (len(w), m, 1)))
    if smoother:
        U = (eye - ss["C"] @ ss["F"]) @ Xf
        Xf = np.linalg.solve(eye - ss["C"] / zinv, U)
    return Xf[:, 0, 0]


def minus3db_frequency(order: int, lam: float, smoother: bool = False) -> float:
    """Lowest normalised frequency (fraction of the rate) where |H| falls to −3 dB; 0.5 if never."""
    grid = np.linspace(0.0, 0.5, 2001)
    mag = np.abs(frequency_response(order, lam, grid, smoother))
    below = np.flatnonzero(mag <= HALF_POWER)
    if below.size == 0:
        return 0.5
    k = int(below[0])
    if k == 0:
        return 0.0

    def g(f: float) -> float:
        return (
            float(np.abs(frequency_response(order, lam, np.array([f]), smoother))[0]) - HALF_POWER
        )

    return float(brentq(g, grid[k - 1], grid[k], xtol=1e-13))


@lru_cache(maxsize=256)
def lam_for_cutoff(order: int, cutoff_norm: float, smoother: bool = False) -> float:
    """The scaled noise ratio whose steady-state response is −3 dB at ``cutoff_norm`` (× rate).

    The −3 dB frequency grows monotonically with lam; for a white (N+1)-th derivative
    the bandwidth scales as ``lam**(1/(2N+2))``, which gives the initial bracket.
    """
    guess = math.log((2.0 * math.pi * cutoff_norm) ** (2 * order + 2))

    def g(loglam: float) -> float:
        return math.log(minus3db_frequency(order, math.exp(loglam), smoother)) - math.log(
            cutoff_norm
        )

    lo, hi = guess - 8.0, guess + 8.0
    while g(lo) > 0:
        lo -= 8.0
    while g(hi) < 0:
        hi += 8.0
    return math.exp(brentq(g, lo, hi, xtol=1e-12, rtol=1e-12))


#: Unmeasured frames propagated per batched step of :func:`a_priori_covariances`.
CHUNK = 32
#: The measured-run propagators of :func:`propagators` stop where ``‖Ā^k‖`` is below this.
DECAYED = 1e-18


@lru_cache(maxsize=256)
def propagators(order: int, lam: float) -> dict[str, NDArray[np.float64]]:
    """Covariance propagators over k frames, for batched (all frames at once) Riccati steps.

    * unmeasured frames, k = 1 … :data:`CHUNK`: ``P_k = F^k P F^kᵀ + Q_k`` with
      ``Q_{k+1} = F Q_k Fᵀ + Q``;
    * measured frames (scaled, R = 1, H = e₀), k = 0 … until ``Ā^k`` has decayed: the
      Riccati difference equation solved around its steady state,
      ``P_k = P̄ + Ā^k δ (I + W_k δ)⁻¹ Ā^kᵀ`` with ``δ = P_0 − P̄``, ``Ā = F (I − K̄ H)``
      and ``W_k = Σ_{i<k} Ā^iᵀ Hᵀ (H P̄ Hᵀ + 1)⁻¹ H Ā^i``. Every term decays or converges,
      so all frames of a run follow from P_0 without loss of accuracy (tested against the
      step-by-step recursion to 1e-13 relative).
    """
    ss = steady_state(order, lam)
    F, Q, P, K = ss["F"], ss["Q"], ss["P_pred"], ss["K"]
    m = order + 1
    Fk, Qk = [F], [Q]
    for _ in range(CHUNK - 1):
        Fk.append(F @ Fk[-1])
        Qk.append(F @ Qk[-1] @ F.T + Q)
    Abar = F - np.outer(F @ K, np.eye(m)[0])
    s = float(P[0, 0]) + 1.0
    Ak, W = [np.eye(m)], [np.zeros((m, m))]
    while np.abs(Ak[-1]).max() > DECAYED and len(Ak) < 100_000:
        h = Ak[-1][0]
        W.append(W[-1] + np.outer(h, h) / s)
        Ak.append(Abar @ Ak[-1])
    out = {
        "Fk": np.array(Fk),
        "Qk": np.array(Qk),
        "Ak": np.array(Ak),
        "W": np.array(W),
        "rho": np.array(max(np.abs(np.linalg.eigvals(Abar)).max(), 1e-3)),  # decay per frame
    }
    for v in out.values():
        v.setflags(write=False)
    return out


def a_priori_covariances(
    order: int, lam: float, P: NDArray[np.float64], measured: bool, n: int
) -> NDArray[np.float64]:
    """A-priori covariances of frames 1 … n from that of frame 0, ``P``, all at once.

    All n frames are measured (``measured``; n < ``len(propagators(...)["Ak"])``) or all
    unmeasured (n ≤ :data:`CHUNK`).
    """
    pr = propagators(order, lam)
    if n > (len(pr["Ak"]) - 1 if measured else CHUNK):
        raise ValueError(f"{n} frames exceed the propagators' range")
    if measured:
        d = P - steady_state(order, lam)["P_pred"]
        Ak, W = pr["Ak"][1 : n + 1], pr["W"][1 : n + 1]
        Ad = Ak @ d
        Mt = np.swapaxes(np.eye(order + 1) + W @ d, 1, 2)
        X = np.swapaxes(np.linalg.solve(Mt, np.swapaxes(Ad, 1, 2)), 1, 2)  # Ā^k δ M_k⁻¹
        Pn = steady_state(order, lam)["P_pred"] + X @ np.swapaxes(Ak, 1, 2)
        return 0.5 * (Pn + np.swapaxes(Pn, 1, 2))
    Fk = pr["Fk"][:n]
    return Fk @ P @ np.swapaxes(Fk, 1, 2) + pr["Qk"][:n]


@lru_cache(maxsize=256)
def _schur(
    order: int, lam: float, which: str
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Complex Schur form ``M = Z T Zᴴ`` of the steady ``A`` (filter) or ``C`` (smoother)."""
    T, Z = scipy.linalg.schur(steady_state(order, lam)[which], output="complex")
    T.setflags(write=False)
    Z.setflags(write=False)
    return T, Z


def lti_run(
    order: int, lam: float, which: str, U: NDArray[np.float64], s_init: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``s[n] = M s[n-1] + U[n]`` for n = 0 … L-1 with ``s[-1] = s_init``; M = steady ``A`` or ``C``.

    Exact LTI evaluation, numerically stable for poles near 1: in the complex Schur basis
    (``M = Z T Zᴴ``, Z unitary, T upper triangular) the recursion becomes m first-order
    recursions ``w_i[n] = t_ii w_i[n-1] + (Zᴴ U[n])_i + Σ_{k>i} t_ik w_k[n-1]``, solved from
    the last component up by :func:`scipy.signal.lfilter` (zero state) plus the zero-input
    response ``t_ii^(n+1) w_i[-1]``, kept while it is not negligible. (A transfer-function /
    direct-form evaluation of the whole system loses ~1/|p(1)| digits, 1e-8 relative for
    order 4 at low cutoffs.) The constant ``[s_init[0], 0, …]`` is a fixed point once
    ``(I - M) e₀ s_init[0]`` is subtracted from U, so it is removed first to keep the
    recursions working on small numbers.

    Parameters
    ----------
    U : ndarray (m, L, c)
        Input; states first (the layout used throughout this module).
    s_init : ndarray (m, c)
    """
    M = steady_state(order, lam)[which]
    T, Z = _schur(order, lam, which)
    m, L, c = U.shape
    off = s_init[0].copy()
    U = U - (np.eye(m) - M)[:, 0][:, None, None] * off[None, None, :]
    s0 = s_init.copy()
    s0[0] -= off
    Zr, Zi = Z.real, Z.imag
    Uf = U.reshape(m, L * c)
    # Zᴴ U with real GEMMs (numpy's complex matmul of thin arrays is ~100x slower)
    Wu = (Zr.T @ Uf - 1j * (Zi.T @ Uf)).reshape(m, L, c)
    w0 = Z.conj().T @ s0  # (m, c)
    W = np.empty_like(Wu)
    for i in range(m - 1, -1, -1):
        inp = Wu[i]
        for k in range(i + 1, m):
            inp = inp + T[i, k] * np.concatenate([w0[k][None], W[k, :-1]])
        W[i] = _first_order(complex(T[i, i]), inp)
        lam_i = complex(T[i, i])
        n_zi = (
            L
            if abs(lam_i) >= 1
            else min(L, int(np.log(1e-20) / np.log(max(abs(lam_i), 1e-300))) + 1)
        )
        W[i, :n_zi] += (lam_i ** np.arange(1, n_zi + 1))[:, None] * w0[i][None, :]
    S = (Zr @ W.real.reshape(m, L * c) - Zi @ W.imag.reshape(m, L * c)).reshape(m, L, c)
    S[0] += off
    return S


def _first_order(lam_i: complex, u: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Zero-state ``w[n] = λ w[n-1] + u[n]`` along axis 0, with real :func:`lfilter` calls.

    ``1/(1 - λ z⁻¹) = (1 - λ̄ z⁻¹) / (1 - 2 Re λ z⁻¹ + |λ|² z⁻²)``: the numerator is applied
    to the complex input, the real denominator to its real and imaginary parts at once
    (scipy's complex lfilter is several times slower than two real ones).
    """
    c = u.shape[1]
    if lam_i.imag == 0.0:
        num, den = u, [1.0, -lam_i.real]
    else:
        num = u.copy()
        num[1:] -= np.conj(lam_i) * u[:-1]
        den = [1.0, -2.0 * lam_i.real, abs(lam_i) ** 2]
    ri = np.concatenate([num.real, num.imag], axis=1)
    out = scipy.signal.lfilter([1.0], den, ri, axis=0)
    return out[:, :c] + 1j * out[:, c:]
