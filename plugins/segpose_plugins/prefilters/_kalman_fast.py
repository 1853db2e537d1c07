"""Positions only, all channels at once: the fast path of the exact filter and smoother.

:mod:`._kalman_batch` computes the full state segment by segment; :meth:`KalmanPrefilter.apply`
needs only the positions, and this module gets them with one compiled pass over all
channels per output (:func:`scipy.signal.sosfilt` of the steady-state transfer function)
plus small exact corrections where the steady state does not hold:

* the input of the steady-state recursion is zeroed outside each channel's steady blocks,
  so the global pass only carries, into each steady block, the decaying tail of earlier
  blocks; at the start of each steady block the exact initial state (from the transient
  solved by :mod:`._kalman_batch`) replaces that tail: the output changes by
  ``c M^n (s_init - s_global)`` for the ``n_decay`` frames until ``M^n`` is negligible
  (< 1e-20), and ``s_global`` itself is a short dot product with the state's impulse
  response (older inputs have decayed below rounding);
* the smoother is written in innovation form, ``xs = x + D`` with
  ``D_j = C D_{j+1} + C K ν_{j+1}`` in steady blocks (ν the innovation, a second output of
  the forward recursion), so that its steady part is one more scalar pass, backward.

The result equals :mod:`._kalman_batch` to rounding (tested).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.signal
from numpy.typing import NDArray

from ._kalman_batch import Block, _solve_band
from ._taylor import steady_state

#: Tails of the steady recursion are dropped below this (relative to the state).
NEGLIGIBLE = 1e-20


@dataclass(frozen=True)
class StateSystem:
    """``s[k] = M s[k-1] + b u[k]`` with scalar outputs ``y_o[k] = c_o · s[k-1] + d_o u[k]``."""

    M: NDArray[np.float64]
    sos: tuple[NDArray[np.float64], ...]  # one SOS cascade per output
    h: NDArray[np.float64]  # (n, m): M^i b, the state's impulse response
    rows: tuple[NDArray[np.float64], ...]  # per output, (n, m): c_o M^i
    powers: NDArray[np.float64]  # (n + 1, m, m): M^i

    @property
    def n_decay(self) -> int:
        """Frames after which ``M^n`` is negligible."""
        return len(self.h)


def _sos(
    M: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], d: float
) -> NDArray[np.float64]:
    """SOS of ``H(z) = d + c (zI - M)⁻¹ b``, from eigenvalues rather than polynomial roots.

    Poles: eig(M). Zeros (d ≠ 0): eig(M - b c / d), since ``H = d det(zI - M + b c/d) /
    det(zI - M)``. Both are accurate where polynomial roots of clustered poles are not.
    """
    if d == 0.0:  # pragma: no cover - Kalman gains have a non-zero position component
        raise ValueError("a direct feed-through is needed for an SOS of equal degrees")
    zeros = np.linalg.eigvals(M - np.outer(b, c) / d)
    return scipy.signal.zpk2sos(zeros, np.linalg.eigvals(M), d)


def _make_system(
    M: NDArray[np.float64], b: NDArray[np.float64], outputs: list[tuple[NDArray[np.float64], float]]
) -> StateSystem:
    m = len(b)
    pw = [np.eye(m)]
    scale = max(1.0, float(np.abs(b).max()))
    while np.abs(pw[-1]).max() * scale > NEGLIGIBLE and len(pw) < 1_000_000:
        pw.append(pw[-1] @ M)
    powers = np.array(pw)  # M^0 … M^n, M^n negligible
    h = powers[:-1] @ b
    rows = tuple(np.einsum("j,njk->nk", c, powers[:-1]) for c, _ in outputs)
    sos = tuple(_sos(M, b, c, d) for c, d in outputs)
    for a in (powers, h, *rows):  # (sosfilt needs writable sos arrays)
        a.setflags(write=False)
    return StateSystem(M, sos, h, rows, powers)


@lru_cache(maxsize=128)
def forward_system(order: int, lam: float) -> StateSystem:
    """Steady filter; outputs: the position ``e₀ᵀ s[k]`` and the innovation ``z[k] - F₀ s[k-1]``."""
    ss = steady_state(order, lam)
    A, K, F = ss["A"], ss["K"], ss["F"]
    return _make_system(A, K, [(A[0].copy(), float(K[0])), (-F[0].copy(), 1.0)])


@lru_cache(maxsize=128)
def backward_system(order: int, lam: float) -> StateSystem:
    """Steady smoother correction ``D[j] = C D[j+1] + C K ν[j+1]``; output its position ``e₀ᵀ D``."""
    ss = steady_state(order, lam)
    C, K = ss["C"], ss["K"]
    CK = C @ K
    return _make_system(C, CK, [(C[0].copy(), float(CK[0]))])


def _state_before(
    sys: StateSystem, u: NDArray[np.float64], k: int, cols: NDArray[np.intp]
) -> NDArray[np.float64]:
    """State ``s[k-1]`` (m, c) of the global zero-state run, from the last ``n_decay`` inputs."""
    n = min(sys.n_decay, k)
    if n == 0:
        return np.zeros((sys.h.shape[1], len(cols)))
    window = u[k - n : k, cols][::-1]  # u[k-1], u[k-2], …
    return sys.h[:n].T @ window


def _correct_block(
    sys: StateSystem,
    u: NDArray[np.float64],
    ys: list[NDArray[np.float64]],
    k0: int,
    k1: int,
    cols: NDArray[np.intp],
    s_init: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Make the global outputs exact on ``[k0, k1)`` for ``cols`` given ``s[k0-1] = s_init``.

    Returns the exact state ``s[k1-1]``.
    """
    corr = s_init - _state_before(sys, u, k0, cols)
    n = min(k1 - k0, sys.n_decay)
    for y, rows in zip(ys, sys.rows):
        y[k0 : k0 + n, cols] += rows[:n] @ corr
    s_end = _state_before(sys, u, k1, cols)
    if k1 - k0 < sys.n_decay:
        s_end = s_end + sys.powers[k1 - k0] @ corr
    return s_end


def positions(
    order: int,
    lam: float,
    z: NDArray[np.float64],
    groups: list[tuple[NDArray[np.intp], list[tuple[int, int, list[Block]]]]],
    smoother: bool,
) -> NDArray[np.float64]:
    """Filtered (or smoothed) positions of every channel.

    Parameters
    ----------
    z : ndarray (T, C)
        Measurements, offset-free (the caller subtracts one value per channel), 0 where
        not measured.
    groups : list of (channel indices, segments)
        Channels sharing a gap pattern, and that pattern's segments ``(a, b, blocks)``
        (blocks in segment-local frames, from :func:`._kalman_batch.schedule`).

    Returns
    -------
    ndarray (T, C)
        NaN outside the segments.
    """
    ss = steady_state(order, lam)
    F, K_ss, C_ss = ss["F"], ss["K"], ss["C"]
    T = z.shape[0]
    fwd = forward_system(order, lam)
    # z is 0 where unmeasured, so zeroing the (short) transients leaves the steady input
    u = z.copy()
    for cols, segs in groups:
        for a, _, blocks in segs:
            for bl in blocks:
                if bl.tr is not None:
                    u[a + bl.start : a + bl.stop, cols] = 0.0
    y = scipy.signal.sosfilt(fwd.sos[0], u, axis=0)
    nu = scipy.signal.sosfilt(fwd.sos[1], u, axis=0) if smoother else y
    ys = [y, nu] if smoother else [y]
    out = y  # steady blocks are corrected in place; transients and gaps overwritten below
    memo = []  # per segment: full states needed by the backward pass
    for cols, segs in groups:
        for a, b, blocks in segs:
            x = np.zeros((order + 1, len(cols)))
            x[0] = z[a, cols]  # prior mean of the segment's first frame
            keep: dict[int, NDArray[np.float64]] = {}  # local frame -> full state (m, c)
            tv: dict[int, NDArray[np.float64]] = {}  # block start -> full states (m, n, c)
            for bl in blocks:
                g0, g1 = a + bl.start, a + bl.stop
                if bl.tr is None:
                    x = _correct_block(fwd, u, ys, g0, g1, cols, x)
                else:
                    n = bl.stop - bl.start
                    K = bl.tr.K[:n]
                    zb = z[g0:g1, cols][None]
                    rhs = K.T[:, :, None] * zb
                    prev = x if bl.start == 0 else F @ x
                    rhs[:, 0] += prev - K[0][:, None] * prev[0][None, :]
                    X = _solve_band(bl.tr.band_f, rhs, "L")
                    tv[bl.start] = X
                    out[g0:g1, cols] = X[0]
                    x = X[:, -1]
                keep[bl.stop - 1] = x
            memo.append((cols, a, b, blocks, keep, tv))
        # NaN outside the segments: before the first, in long gaps, after the last
        edges = [0] + [e for a, b, _ in segs for e in (a, b)] + [T]
        for lo, hi in zip(edges[::2], edges[1::2]):
            if hi > lo:
                out[lo:hi, cols] = np.nan
    if not smoother:
        return out
    bwd = backward_system(order, lam)
    # backward input: ν[j+1] for frames j whose successor is in the same steady block
    w = np.zeros_like(z)
    for cols, a, _, blocks, _, _ in memo:
        for bl in blocks:
            if bl.tr is None and bl.stop - bl.start > 1:
                j0, j1 = a + bl.start, a + bl.stop - 1
                w[j0:j1, cols] = nu[j0 + 1 : j1 + 1, cols]
    wr = np.ascontiguousarray(w[::-1])
    dpos = scipy.signal.sosfilt(bwd.sos[0], wr, axis=0)
    for cols, a, b, blocks, keep, tv in memo:
        L = b - a
        D_next = np.zeros((order + 1, len(cols)))  # D at the frame after the current block
        for bl in reversed(blocks):
            if bl.tr is None:
                if bl.stop == L:  # the segment ends inside this block: D[L-1] = 0
                    J, D_J = L - 1, np.zeros_like(D_next)
                else:  # D[k1-1] = C (D[k1] + x[k1] - F x[k1-1]), x[k1] from the next transient
                    J = bl.stop - 1
                    x_next = tv[bl.stop][:, 0]
                    D_J = C_ss @ (D_next + x_next - F @ keep[bl.stop - 1])
                gJ = a + J
                out[gJ, cols] += D_J[0]
                if J > bl.start:  # frames start … J-1, backward: reverse index r = T-1-j
                    r0, r1 = T - gJ, T - (a + bl.start)
                    D_start = _correct_block(bwd, wr, [dpos], r0, r1, cols, D_J)
                    out[a + bl.start : gJ, cols] += dpos[r0:r1, cols][::-1]
                else:
                    D_start = D_J
                D_next = D_start
            else:
                last = min(bl.stop, L - 1)
                n = last - bl.start
                if n <= 0:
                    continue  # the segment's last frame: D = 0
                X = tv[bl.start]
                x_after = (
                    keep[bl.stop - 1]
                    if bl.stop == L
                    else _state_at(bl, blocks, keep, tv, F, K_ss, z, a, cols)
                )
                Xn = (
                    np.concatenate([X[:, 1:n], x_after[:, None]], axis=1)
                    if n == X.shape[1]
                    else X[:, 1 : n + 1]
                )
                Xb = X[:, :n]
                m, c = Xb.shape[0], Xb.shape[2]
                step = Xn - (F @ Xb.reshape(m, n * c)).reshape(m, n, c)
                Cj = bl.tr.C[:n]
                rhs = np.einsum("nij,jnc->inc", Cj, step)
                rhs[:, -1] += Cj[-1] @ D_next
                D = _solve_band(bl.tr.band_b, rhs, "U")
                out[a + bl.start : a + last, cols] += D[0]
                D_next = D[:, 0]
    return out


def _state_at(
    bl: Block,
    blocks: list[Block],
    keep: dict[int, NDArray[np.float64]],
    tv: dict[int, NDArray[np.float64]],
    F: NDArray[np.float64],
    K_ss: NDArray[np.float64],
    z: NDArray[np.float64],
    a: int,
    cols: NDArray[np.intp],
) -> NDArray[np.float64]:
    """Full filtered state at the frame after transient ``bl`` (the first of the next block)."""
    k = bl.stop
    if k in tv:
        return tv[k][:, 0]
    # a steady block starts at k: x[k] = x[k-1] + K (z[k] - (F x[k-1])₀) predicted from x[k-1]
    xp = F @ keep[k - 1]
    return xp + K_ss[:, None] * (z[a + k, cols] - xp[0])[None, :]
