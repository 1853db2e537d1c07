"""Exact time-varying Kalman filter and RTS smoother of the Taylor model, for many channels, fast.

Why this is fast and still exact
--------------------------------
The covariance/gain recursion (the Riccati recursion) does not depend on the data, only on
which frames are measured. So:

1. channels with the same gap pattern share one covariance schedule (the caller groups
   them);
2. after a transient the recursion reaches its steady state to rounding
   (``steady_state(...)['tol']``: 1e-13 relative, in the a-priori
   covariance and in the smoother gain), after which, until the next missing sample, the filter is a linear
   time-invariant (LTI) recursion ``s[k] = A s[k-1] + K z[k]``; it is run with
   :func:`scipy.signal.lfilter` (:func:`lti_run`), and the transient frames (the start, each
   gap and the frames after it until the gains converge again) with an explicit per-frame
   loop vectorised over the channels;
3. transients that start from the steady state and see a gap of g frames followed by
   measurements are identical wherever they occur, so they are computed once and cached
   (keyed by the model, the gap length and the initial covariance), as is the start-up
   transient.

Everything runs in the scaled coordinates of :mod:`._taylor` (state components all
lengths, covariances in units of the measurement variance), where the model depends on
the single number ``lam``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
import scipy.signal
from numpy.typing import NDArray

from ._taylor import steady_state


@dataclass(frozen=True)
class Transient:
    """Per-frame gains of a stretch where the gains are not (yet) at their steady state.

    ``K[j]`` is the gain at frame j (zero where the frame is unmeasured), ``C[j]`` the RTS
    gain ``P_filt[j] Fᵀ P_pred[j+1]⁻¹``, ``measured[j]`` whether frame j is updated.
    ``band_f`` / ``band_b`` hold the recursions ``x_j - A_j x_{j-1} = K_j z_j`` and
    ``xs_j - C_j xs_{j+1} = (I - C_j F) x_j`` as unit-triangular banded matrices (LAPACK
    band storage), so that a whole transient is one compiled triangular solve
    (:func:`scipy.linalg.lapack.dtbtrs`) instead of a Python loop over its frames.
    """

    K: NDArray[np.float64]
    C: NDArray[np.float64]
    measured: NDArray[np.bool_]
    band_f: NDArray[np.float64]
    band_b: NDArray[np.float64]


def _bands(
    F: NDArray[np.float64], K: NDArray[np.float64], C: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Band storage of the forward (lower) and backward (upper) transient recursions."""
    n, m = K.shape
    kd = 2 * m - 1
    A = F[None] - K[:, :, None] * F[0][None, None, :]  # A_j = (I - K_j H) F
    lower = np.zeros((kd + 1, n * m))
    upper = np.zeros((kd + 1, n * m))
    lower[0] = 1.0
    upper[kd] = 1.0
    if n > 1:
        j = np.arange(n - 1)[:, None, None]
        i = np.arange(m)[None, :, None]
        ell = np.arange(m)[None, None, :]
        # forward: row (j+1)m+i, column jm+l holds -A_{j+1}[i,l]; LAPACK lower: ab[r-c, c]
        r, c = (j + 1) * m + i, j * m + ell
        lower[r - c, c] = -A[1:]
        # backward: row jm+i, column (j+1)m+l holds -C_j[i,l]; LAPACK upper: ab[kd+r-c, c]
        r, c = j * m + i, (j + 1) * m + ell
        upper[kd + r - c, c] = -C[:-1]
    return lower, upper


def _run_riccati(
    order: int,
    lam: float,
    P: NDArray[np.float64],
    measured: NDArray[np.bool_],
    stop_when_converged: bool,
) -> tuple[Transient, NDArray[np.float64], bool]:
    """Step the covariance recursion from a-priori ``P`` over ``measured``.

    Stops early (when ``stop_when_converged``) before the first measured frame whose
    a-priori covariance is at the steady state. Returns the transient, the a-priori
    covariance of the frame after it, and whether it stopped on convergence.
    """
    ss = steady_state(order, lam)
    F, Q, Pss, Css = ss["F"], ss["Q"], ss["P_pred"], ss["C"]
    FT = F.T
    FF, q = ss["FF"], ss["Q"].ravel()
    tol_P, tol_C = ss["tol"]
    p00 = float(Pss[0, 0])
    m = order + 1
    flags = np.asarray(measured, dtype=bool).tolist()
    cap = min(len(flags), 512)
    Karr = np.zeros((cap, m))
    Pf_arr = np.empty((cap, m * m))
    n = 0
    converged = False
    p = np.ascontiguousarray(P, dtype=float).ravel()
    for flag in flags:
        if flag and stop_when_converged and abs(float(p[0]) - p00) <= tol_P:
            Pm = p.reshape(m, m)
            if float(np.abs(Pm - Pss).max()) <= tol_P:
                # the smoother gain is far more sensitive (P_pred⁻¹ is ill-conditioned at
                # high order): require it to have converged as well
                Kc = Pm[:, 0] / (Pm[0, 0] + 1.0)
                Pc = Pm - Kc[:, None] * Pm[0][None, :]
                Cc = Pc @ FT @ np.linalg.inv(F @ Pc @ FT + Q)
                if float(np.abs(Cc - Css).max()) <= tol_C:
                    converged = True
                    break
        if n == cap:  # grow the buffers
            cap = min(len(flags), 4 * cap)
            Karr = np.concatenate([Karr, np.zeros((cap - n, m))])
            Pf_arr = np.concatenate([Pf_arr, np.empty((cap - n, m * m))])
        if flag:
            # flattened step (vec(F P Fᵀ) = (F ⊗ F) vec(P)): half the cost of matrix calls
            K = p[::m] / (p[0] + 1.0)  # R = 1 in scaled coordinates; p[::m] = P[:, 0]
            pf = p - np.multiply.outer(K, p[:m]).ravel()
            Karr[n] = K
        else:
            pf = p
        Pf_arr[n] = pf
        n += 1
        p = FF @ pf + q
    Karr = Karr[:n]
    Pf3 = Pf_arr[:n].reshape(n, m, m)
    # the a-priori covariance of frame j+1 is F Pf[j] Fᵀ + Q; C[j] = Pf[j] Fᵀ (that)⁻¹
    C = Pf3 @ FT @ np.linalg.inv(F @ Pf3 @ FT + Q) if n else np.empty((0, m, m))
    band_f, band_b = _bands(F, Karr, C)
    meas = np.array(flags[:n], dtype=bool)
    return Transient(Karr, C, meas, band_f, band_b), p.reshape(m, m), converged


@lru_cache(maxsize=512)
def _cached_transient(order: int, lam: float, p0: float | None, gap: int) -> tuple[Transient, int]:
    """Transient from a diffuse start (``p0`` given, gap = 0) or from the steady state over a gap.

    Assumes every frame after the gap is measured; returns the transient and its length.
    """
    ss = steady_state(order, lam)
    P = p0 * np.eye(order + 1) if p0 is not None else ss["P_pred"].copy()
    horizon = 64
    while True:
        measured = np.ones(gap + horizon, dtype=bool)
        measured[:gap] = False
        tr, _, converged = _run_riccati(order, lam, P, measured, True)
        if converged:
            for a in (tr.K, tr.C, tr.measured, tr.band_f, tr.band_b):
                a.setflags(write=False)
            return tr, len(tr.K)
        horizon *= 4
        if horizon > 10_000_000:  # pragma: no cover - a stable filter always converges
            raise RuntimeError("Kalman covariance recursion did not converge")


@dataclass
class Block:
    """A run of frames ``[start, stop)`` of a segment: steady-state (``tr is None``) or a transient."""

    start: int
    stop: int
    tr: Transient | None


def schedule(order: int, lam: float, p0: float, measured: NDArray[np.bool_]) -> list[Block]:
    """The covariance schedule of one segment (``measured[0]`` must be True).

    Frame 0 starts from the diffuse prior ``p0 · I`` (scaled); the schedule alternates
    transients and steady-state blocks. Cached transients are used where the pattern
    matches (a start or a gap followed by measurements until convergence).
    """
    L = len(measured)
    ss = steady_state(order, lam)
    # next unmeasured frame at or after j (L if none)
    unmeasured = np.flatnonzero(~measured)
    blocks: list[Block] = []
    j = 0
    at_steady = False  # is the a-priori covariance of frame j the steady state?
    P = p0 * np.eye(order + 1)
    while j < L:
        if at_steady and measured[j]:
            k = int(np.searchsorted(unmeasured, j))
            stop = int(unmeasured[k]) if k < len(unmeasured) else L
            blocks.append(Block(j, stop, None))
            j = stop  # a-priori of the frame after a steady block is the steady state again
            continue
        # a transient: try the cache first
        if at_steady:
            after = np.flatnonzero(measured[j:])
            gap = int(after[0]) if after.size else L - j
            tr, n = _cached_transient(order, lam, None, gap)
        else:
            tr, n = _cached_transient(order, lam, p0, 0) if j == 0 else (None, 0)
        if tr is not None and np.array_equal(measured[j : j + n], tr.measured[: L - j]):
            # the whole cached transient, or its beginning where the segment ends inside it
            blocks.append(Block(j, min(j + n, L), tr))
            j += n
            at_steady = True
            continue
        # no cached pattern fits: step until converged (or the segment ends)
        P0 = ss["P_pred"].copy() if at_steady else P
        tr, P, conv = _run_riccati(order, lam, P0, measured[j:], True)
        n = len(tr.K)
        blocks.append(Block(j, j + n, tr))
        j += n
        at_steady = conv
    return blocks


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


def _solve_band(
    band: NDArray[np.float64], rhs: NDArray[np.float64], uplo: str
) -> NDArray[np.float64]:
    """Solve a unit-triangular banded system for a transient; ``rhs`` (m, n, c) → (m, n, c)."""
    m, n, c = rhs.shape
    b = np.ascontiguousarray(rhs.transpose(1, 0, 2)).reshape(n * m, c)
    sol, info = scipy.linalg.lapack.dtbtrs(band[:, : n * m], b, uplo=uplo, diag="U")
    if info != 0:  # pragma: no cover - unit diagonal: never singular
        raise RuntimeError(f"banded solve failed (info={info})")
    return sol.reshape(n, m, c).transpose(1, 0, 2)


def filter_segment(
    order: int, lam: float, blocks: list[Block], z: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Forward filter (a-posteriori states, (m, L, c)) of one segment; ``z`` (L, c), 0 where unmeasured.

    The prior of frame 0 is ``[z[0], 0, …, 0]`` with the diffuse covariance the schedule
    was built with.
    """
    ss = steady_state(order, lam)
    F, K_ss = ss["F"], ss["K"]
    L, c = z.shape
    m = order + 1
    X = np.empty((m, L, c))
    x = np.zeros((m, c))
    x[0] = z[0]  # the prior mean at frame 0
    for b in blocks:
        zb = z[b.start : b.stop][None]
        if b.tr is None:
            X[:, b.start : b.stop] = lti_run(order, lam, "A", K_ss[:, None, None] * zb, x)
        else:
            n = b.stop - b.start
            K = b.tr.K[:n]
            rhs = K.T[:, :, None] * zb
            # the first frame also sees the state before the block (or the prior)
            prev = x if b.start == 0 else F @ x
            rhs[:, 0] += prev - K[0][:, None] * prev[0][None, :]
            X[:, b.start : b.stop] = _solve_band(b.tr.band_f, rhs, "L")
        x = X[:, b.stop - 1]
    return X


def smooth_segment(
    order: int, lam: float, blocks: list[Block], X: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Fixed-interval RTS smoother of one segment from its filtered states ``X`` (m, L, c)."""
    ss = steady_state(order, lam)
    F, C_ss = ss["F"], ss["C"]
    m, L, c = X.shape
    XS = np.empty_like(X)
    XS[:, L - 1] = X[:, L - 1]
    # Work on the smoothing correction D_j = xs_j - x_j, which obeys
    # D_j = C_j D_{j+1} + C_j (x_{j+1} - F x_j): its input is small (innovation-sized), so
    # no large positions cancel.
    for b in reversed(blocks):
        last = min(b.stop, L - 1)  # frames b.start … last-1 are smoothed here
        if last <= b.start:
            continue
        n = last - b.start
        Xb = X[:, b.start : last]
        step = X[:, b.start + 1 : last + 1] - (F @ Xb.reshape(m, n * c)).reshape(m, n, c)
        D_last = XS[:, last] - X[:, last]
        if b.tr is None:
            U = (C_ss @ step[:, ::-1].reshape(m, n * c)).reshape(m, n, c)
            D = lti_run(order, lam, "C", U, D_last)[:, ::-1]
        else:
            C = b.tr.C[:n]
            rhs = np.einsum("nij,jnc->inc", C, step)
            rhs[:, -1] += C[-1] @ D_last
            D = _solve_band(b.tr.band_b, rhs, "U")
        XS[:, b.start : last] = Xb + D
    return XS
