"""Rigid-body geometry shared by the core, the plugins and the conformance suite.

All functions are batched over frames (time first) and NaN-aware: a missing
marker simply does not take part in a frame's fit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Relative size of the second singular value of the cross-covariance H below which a
#: fit counts as collinear (no unique rotation about the line). For a rigid motion the
#: singular values of H are the eigenvalues of the reference scatter matrix.
COLLINEAR_TOL = 1e-9
#: Frames whose normalised, augmented cross-covariance (see :func:`kabsch_rotations`)
#: has a Frobenius condition number above this are left to the SVD.
POLAR_MAX_CONDITION = 1e4
#: Newton steps per round, the first POLAR_SCALED_STEPS of them with Frobenius scaling
#: (Higham 1986); with the augmentation, 5 steps reach rounding level for typical clusters.
POLAR_STEPS = 5
POLAR_SCALED_STEPS = 3
#: A frame has converged when its last (unscaled) Newton step moved it by less than this
#: (Frobenius norm): the step is its previous distance ε from the polar factor, and the
#: new distance is about ε² / 2, below rounding.
POLAR_STEP_TOL = 1e-8
#: Further rounds of POLAR_STEPS on the frames not yet converged, before the SVD takes them.
POLAR_EXTRA_ROUNDS = 2
#: Frames per block of the elementwise Newton arithmetic (keeps its arrays in cache).
POLAR_BLOCK = 4096
#: Batches up to this many frames run the Newton arithmetic on Python floats.
POLAR_SCALAR_FRAMES = 8

_Vec = NDArray[np.float64]
_Num = TypeVar("_Num", float, NDArray[np.float64])
_IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def fit_rigid(
    reference: ArrayLike,
    points: ArrayLike,
    weights: ArrayLike | None = None,
    *,
    min_markers: int = 3,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Fit a reference rigidly to each frame by least squares (Söderkvist & Wedin 1993).

    Minimises ``Σ_i w_i |R p_i + d - x_i(t)|²`` per frame over proper rotations
    ``R`` (det = +1, reflections excluded as in Challis 1995) and translations
    ``d``, using only the markers finite in both ``reference`` and that frame.

    Parameters
    ----------
    reference : array_like, shape (n, 3) or (T, n, 3)
        Reference positions ``p_i`` (one configuration, or one per frame), in the
        same units as ``points``; NaN = not usable.
    points : array_like, shape (T, n, 3)
        Measured positions ``x_i(t)``; NaN = missing.
    weights : array_like, shape (n,) or (T, n), optional
        Non-negative marker weights; a marker of weight 0 is left out. None (the
        default) weighs every marker 1.
    min_markers : int, default 3
        Frames with fewer usable markers get a NaN pose.

    Returns
    -------
    rotations : ndarray, shape (T, 3, 3)
        The rotation ``R`` of each frame (reference to frame); NaN where the
        pose is undefined.
    translations : ndarray, shape (T, 3)
        The translation ``d`` of each frame, in the units of ``points``; NaN
        where the pose is undefined.
    rms : ndarray, shape (T,)
        Root-mean-square distance between the fitted and measured markers, in
        the units of ``points``. NaN where the pose is undefined.

    Notes
    -----
    With ``H = Σ_i w_i (p_i − p̄)(x_i − x̄)ᵀ`` (weighted centroids ``p̄``, ``x̄``)
    the rotation is the Kabsch solution of :func:`kabsch_rotations`. The pose
    is undefined (NaN) with fewer than ``min_markers`` usable markers, or when
    ``H`` has rank < 2 (second singular value ``≤ COLLINEAR_TOL ×`` the first):
    collinear reference points *or* collinear measured points, either of which
    leaves the rotation about the line undetermined. For a rigid motion the
    singular values of ``H`` are the eigenvalues of the reference scatter, so
    the test is then the reference-side one.

    Every frame's result depends on that frame's data only, bit for bit (a
    caller may split the frames into blocks): frames in which every marker is
    visible, with one reference and one weight vector for all frames, take a
    shared-reference path; the others a masked one.
    """
    x = np.asarray(points, dtype=np.float64)
    T, n, _ = x.shape
    p = np.asarray(reference, dtype=np.float64)
    w = None if weights is None else np.asarray(weights, dtype=np.float64)
    R = np.full((T, 3, 3), np.nan)
    trans = np.full((T, 3), np.nan)
    sq = np.full(T, np.nan)  # sum of squared residuals over the usable markers
    count = np.zeros(T, dtype=np.intp)
    if p.ndim == 2 and (w is None or w.ndim <= 1):
        wv = np.ones(n) if w is None else np.broadcast_to(w, (n,))
        used = (wv > 0) & np.isfinite(p).all(axis=1)
        # isfinite of the total is a cheap "no NaN anywhere" test; an overflowing sum
        # only sends frames down the masked path, which is exact too.
        if np.isfinite(x.sum()):
            R, trans, sq = _fit_shared(p, x, wv, used)
            count[:] = used.sum()
        else:
            full = np.isfinite(x).all(axis=(1, 2))
            f, g = np.flatnonzero(full), np.flatnonzero(~full)
            R[f], trans[f], sq[f] = _fit_shared(p, x[f], wv, used)
            count[f] = used.sum()
            R[g], trans[g], sq[g], count[g] = _fit_masked(p, x[g], wv)
    else:
        R, trans, sq, count = _fit_masked(p, x, w)
    rms = np.sqrt(sq / np.maximum(count, 1))
    bad = (count < min_markers) | np.isnan(R[:, 0, 0])
    R[bad] = np.nan
    trans[bad] = np.nan
    rms[bad] = np.nan
    return R, trans, rms


def _fit_shared(
    p: NDArray[np.float64], x: NDArray[np.float64], wv: NDArray[np.float64], used: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Rigid fit of one reference ``p`` (n, 3) with weights ``wv`` (n,) to complete frames.

    Markers not ``used`` (zero weight or NaN in the reference) are left out.
    Returns rotations, translations and the sums of squared residuals.
    """
    T = x.shape[0]
    wv = np.where(used, wv, 0.0)
    p = np.where(used[:, None], p, 0.0)
    wsum = wv.sum() if used.any() else 1.0
    cp = (wv @ p) / wsum
    cx = np.matmul(wv, x) / wsum  # (T, 3)
    xc = x - cx[:, None, :]  # centred: exact cancellation far from the origin
    pc = p - cp
    H = np.matmul((wv[:, None] * pc).T, xc)  # Σ w (p − p̄)(x − x̄)ᵀ, (T, 3, 3)
    R, _ = kabsch_rotations(H)
    trans = cx - np.einsum("tij,j->ti", R, cp)
    if not used.all():
        pc, xc = pc[used], xc[:, used]
    # residual R (p − p̄) − (x − x̄) = R p + d − x
    resid = np.matmul(pc, np.ascontiguousarray(np.swapaxes(R, 1, 2)))  # contiguous: 2× faster
    resid -= xc
    flat = resid.reshape(T, resid.shape[1] * 3)
    return R, trans, np.einsum("ti,ti->t", flat, flat)


def _fit_masked(
    p: NDArray[np.float64], x: NDArray[np.float64], w: NDArray[np.float64] | None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
    """Rigid fit with per-frame masks (missing markers, per-frame references or weights).

    Returns rotations, translations, the sums of squared residuals and the
    numbers of usable markers.
    """
    T, n, _ = x.shape
    p = np.broadcast_to(p, (T, n, 3)) if p.ndim == 2 else p
    wt = np.ones((T, n)) if w is None else np.broadcast_to(w, (T, n))
    ok = np.isfinite(x).all(axis=2) & np.isfinite(p).all(axis=2) & (wt > 0)
    wm = np.where(ok, wt, 0.0)
    xs = np.where(ok[..., None], x, 0.0)
    ps = np.where(ok[..., None], p, 0.0)
    wsum = wm.sum(axis=1)
    safe = np.where(wsum > 0, wsum, 1.0)[:, None]
    cx = np.matmul(wm[:, None, :], xs)[:, 0] / safe
    cp = np.matmul(wm[:, None, :], ps)[:, 0] / safe
    # centred, and 0 where unused (so unused markers add nothing below)
    xc = np.where(ok[..., None], xs - cx[:, None, :], 0.0)
    pc = np.where(ok[..., None], ps - cp[:, None, :], 0.0)
    H = np.matmul(np.swapaxes(pc * wm[..., None], 1, 2), xc)
    R, _ = kabsch_rotations(H)
    trans = cx - np.einsum("tij,tj->ti", R, cp)
    resid = np.matmul(pc, np.ascontiguousarray(np.swapaxes(R, 1, 2)))
    resid -= xc
    flat = resid.reshape(T, resid.shape[1] * 3)
    return R, trans, np.einsum("ti,ti->t", flat, flat), ok.sum(axis=1)


def kabsch_rotations(
    H: ArrayLike, *, method: str = "polar"
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Return the proper rotations ``R`` maximising ``tr(R H)`` for cross-covariances ``H``.

    This is the rotation step of :func:`fit_rigid` (``H = Σ w p xᵀ``, centred):
    with ``H = U S Vᵀ``, ``R = V diag(1, 1, det(V Uᵀ)) Uᵀ`` (Kabsch 1976; the
    reflection fix of Challis 1995).

    Parameters
    ----------
    H : array_like, shape (T, 3, 3)
        One weighted, centred cross-covariance ``Σ w (p − p̄)(x − x̄)ᵀ`` per
        frame (reference points ``p``, measured points ``x``); it must be finite.
    method : {"polar", "svd"}, default "polar"
        ``"svd"``: LAPACK's SVD of every frame. ``"polar"``: the same
        rotations from a scaled Newton iteration on 3 × 3 cofactors evaluated
        elementwise over all frames, the SVD being kept for the frames where
        that iteration is not certified (see Notes).

    Returns
    -------
    rotations : ndarray, shape (T, 3, 3)
        NaN where ``H`` has rank < 2 (second singular value ``≤ COLLINEAR_TOL ×``
        the first): the rotation is not unique there.
    via_svd : ndarray of bool, shape (T,)
        The frames whose rotation (or rank decision) came from the SVD (all of
        them with ``method="svd"``).

    Raises
    ------
    ValueError
        If ``method`` is neither ``"polar"`` nor ``"svd"``.

    Notes
    -----
    Polar path. Let ``s1 ≥ s2 ≥ s3`` be the singular values of ``H`` and
    ``δ = det(U) det(V)``. Its cofactor matrix is ``cof H = δ U diag(s2 s3, s1 s3, s1 s2) Vᵀ``,
    so ``H̃ = H + cof(H) / ‖H‖_F`` has the same singular vectors and the singular
    values ``s_k + δ (s_i s_j) / ‖H‖_F``. With ``δ = +1`` they are all positive; with
    ``δ = −1`` (a reflection would fit better) the first two stay positive and the
    third changes sign whenever ``s3 < s1 s2 / ‖H‖_F``. In both cases the
    orthogonal polar factor of ``H̃`` is ``U diag(1, 1, δ) Vᵀ``, i.e. ``Rᵀ``, and
    ``det H̃ > 0`` tells that the case applies. Even a rank-2 ``H`` (three markers,
    planar clusters) gives a well-conditioned ``H̃`` (``s3 → s1 s2 / ‖H‖_F``).

    The polar factor is found by Newton's iteration ``X ← (γ X + X⁻ᵀ / γ) / 2``
    (Higham 1986), Frobenius-scaled in its first steps, from
    ``X₀ = H̃ / ‖H‖_F``, with ``X⁻ᵀ = cof X / det X`` written out. A frame is
    certified when ``det X₀ > 0``, the Frobenius condition number of ``X₀`` is
    ``≤ POLAR_MAX_CONDITION`` and the last unscaled step is ``≤ POLAR_STEP_TOL``.

    The rank test uses the invariants ``‖H‖²_F = Σ s_k²`` and
    ``‖cof H‖²_F = Σ_{i<j} s_i² s_j²``, which bound ``(s2 / s1)²`` within
    ``[‖cof H‖² / (3 ‖H‖⁴), 9 ‖cof H‖² / ‖H‖⁴]``; frames between the two decisions
    go to the SVD, so the test is exactly ``s2 ≤ COLLINEAR_TOL · s1``.
    """
    H = np.asarray(H, dtype=np.float64)
    T = H.shape[0]
    if method == "svd":
        R, undefined = _kabsch_svd(H)
        R[undefined] = np.nan
        return R, np.ones(T, bool)
    if method != "polar":
        raise ValueError(f"method must be 'polar' or 'svd', got {method!r}")
    h = np.ascontiguousarray(H.reshape(T, 9).T)  # one contiguous (T,) array per entry
    q = np.empty((9, T))
    done = np.empty(T, bool)
    undefined = np.empty(T, bool)
    if T <= POLAR_SCALAR_FRAMES:
        for t, row in enumerate(h.T.tolist()):
            q[:, t], done[t], undefined[t] = _polar_frame(row)
    else:
        for s in range(0, T, POLAR_BLOCK):
            blk = slice(s, s + POLAR_BLOCK)
            q[:, blk], done[blk], undefined[blk] = _polar_block(h[:, blk])
    R = np.ascontiguousarray(np.swapaxes(q.T.reshape(T, 3, 3), 1, 2))  # R = polar(H̃)ᵀ
    via_svd = ~done & ~undefined
    if via_svd.any():
        R[via_svd], undefined[via_svd] = _kabsch_svd(H[via_svd])
    R[undefined] = np.nan
    return R, via_svd


def _kabsch_svd(H: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """LAPACK path: ``R = V diag(1, 1, det(V Uᵀ)) Uᵀ`` and the exact rank test (rank < 2)."""
    U, s, Vt = np.linalg.svd(H)
    undefined = s[:, 1] <= COLLINEAR_TOL * np.maximum(s[:, 0], np.finfo(float).tiny)
    d = np.sign(np.linalg.det(np.matmul(U, Vt)))  # det(V Uᵀ) = det(U) det(V)
    Vt[:, 2, :] *= np.where(d == 0, 1.0, d)[:, None]
    return np.matmul(np.swapaxes(Vt, 1, 2), np.swapaxes(U, 1, 2)), undefined


def _cofactor(a: Sequence[_Num]) -> list[_Num]:
    """Cofactor matrix (row-major, 9 entries) of the row-major 3 × 3 entries ``a``."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    return [
        a4 * a8 - a5 * a7,
        a5 * a6 - a3 * a8,
        a3 * a7 - a4 * a6,
        a2 * a7 - a1 * a8,
        a0 * a8 - a2 * a6,
        a1 * a6 - a0 * a7,
        a1 * a5 - a2 * a4,
        a2 * a3 - a0 * a5,
        a0 * a4 - a1 * a3,
    ]


def _sum_sq(a: Sequence[_Num]) -> _Num:
    """Sum of squares of the entries, left to right (the same order for arrays and floats)."""
    out = a[0] * a[0]
    for v in a[1:]:
        out = out + v * v
    return out


def _polar_start(h: Sequence[_Num], sqrt: Callable[[Any], Any]) -> tuple[Any, ...]:
    """Invariants of H, ``X₀ = H̃ / ‖H‖_F`` and the tests of :func:`kabsch_rotations`.

    Returns (undefined, good, x₀, (cofactors, det, ‖x₀‖², ‖cof‖²) of x₀), where
    ``undefined`` flags a certain rank < 2 and ``good`` the frames the Newton
    iteration may take.
    """
    f = _sum_sq(h)  # ‖H‖²_F
    c = _cofactor(h)
    g = _sum_sq(c)  # ‖cof H‖²_F
    tol = COLLINEAR_TOL * COLLINEAR_TOL * f * f
    undefined = 9.0 * g <= tol  # (s2/s1)² ≤ 9 g / f² ≤ TOL², also f = 0
    inv_f = 1.0 / (np.where(f > 0, f, 1.0) if isinstance(f, np.ndarray) else (f if f > 0 else 1.0))
    inv_s = sqrt(inv_f)
    x = [hk * inv_s + ck * inv_f for hk, ck in zip(h, c, strict=True)]
    c = _cofactor(x)
    det = x[0] * c[0] + x[1] * c[1] + x[2] * c[2]
    nx, nc = _sum_sq(x), _sum_sq(c)  # κ_F(X₀)² = ‖X₀‖²_F ‖cof X₀‖²_F / det²
    lim = POLAR_MAX_CONDITION * det
    # not 3·tol < g (a rank decision only the SVD can make) → not good either
    good = (g > 3.0 * tol) & (det > 0) & (nx * nc <= lim * lim)
    return undefined, good, x, (c, det, nx, nc)


def _newton(
    x: list[_Num], sqrt: Callable[[Any], Any], first: tuple[Any, ...] | None = None
) -> tuple[list[_Num], _Num]:
    """POLAR_STEPS Newton steps on ``x``; returns the iterate and the squared size of the last step.

    ``first`` = (cofactors, det, ‖x‖², ‖cof x‖²) of ``x`` if already known.
    Written with arithmetic operators only, so that the same code runs on
    (t,) arrays and on floats with bit-identical results (IEEE-754 rounds +, −,
    ×, ÷ and √ correctly).
    """
    step = x[0]
    for k in range(POLAR_STEPS):
        if k == 0 and first is not None:
            c, det, nx, nc = first
        else:
            c = _cofactor(x)
            det = x[0] * c[0] + x[1] * c[1] + x[2] * c[2]
            if k < POLAR_SCALED_STEPS:
                nx, nc = _sum_sq(x), _sum_sq(c)
        if k < POLAR_SCALED_STEPS:
            gamma = sqrt(sqrt(nc / (nx * det * det)))  # √(‖X⁻¹‖_F / ‖X‖_F)
            a, b = 0.5 * gamma, 0.5 / (gamma * det)
            x = [a * v + b * w for v, w in zip(x, c, strict=True)]
        elif k < POLAR_STEPS - 1:
            b = 0.5 / det
            x = [0.5 * v + b * w for v, w in zip(x, c, strict=True)]
        else:  # last step unscaled and measured: X⁻ᵀ/2 − X/2
            b = 0.5 / det
            dx = [b * w - 0.5 * v for v, w in zip(x, c, strict=True)]
            step = _sum_sq(dx)
            x = [v + d for v, d in zip(x, dx, strict=True)]
    return x, step


def _polar_block(h: NDArray[np.float64]) -> tuple[_Vec, NDArray[np.bool_], NDArray[np.bool_]]:
    """Polar path of :func:`kabsch_rotations` on the entries ``h`` (9, t) of t frames' H.

    Returns the polar factors of ``H̃`` (9, t), the certified frames and the
    frames certainly of rank < 2.
    """
    undefined, good, x, first = _polar_start(list(h), np.sqrt)
    if not good.all():  # iterate on the identity there: finite arithmetic, result unused
        c, det, nx, nc = first
        x = [np.where(good, v, e) for v, e in zip(x, _IDENTITY, strict=True)]
        c = [np.where(good, v, e) for v, e in zip(c, _IDENTITY, strict=True)]
        first = (c, *(np.where(good, v, e) for v, e in ((det, 1.0), (nx, 3.0), (nc, 3.0))))
    x, step = _newton(x, np.sqrt, first)
    done = good & (step <= POLAR_STEP_TOL**2)
    for _ in range(POLAR_EXTRA_ROUNDS):
        todo = np.flatnonzero(good & ~done)
        if len(todo) == 0:
            break
        sub, step = _newton([v[todo] for v in x], np.sqrt)
        for v, s in zip(x, sub, strict=True):
            v[todo] = s
        done[todo] = step <= POLAR_STEP_TOL**2
    return np.array(x), done, undefined


def _polar_frame(h: Sequence[float]) -> tuple[list[float], bool, bool]:
    """:func:`_polar_block` for one frame in Python floats (same operations, same bits).

    Used for small batches, where numpy's per-call overhead on 1-element arrays
    would cost more than LAPACK's SVD.
    """
    undefined, good, x, first = _polar_start(h, math.sqrt)
    if not good:
        return x, False, bool(undefined)
    x, step = _newton(x, math.sqrt, first)
    done = step <= POLAR_STEP_TOL**2
    for _ in range(POLAR_EXTRA_ROUNDS):
        if done:
            break
        x, step = _newton(x, math.sqrt)
        done = step <= POLAR_STEP_TOL**2
    return x, bool(done), bool(undefined)


def rotation_angle(R: ArrayLike) -> NDArray[np.float64]:
    """Return the angle of each rotation matrix (the screw / helical angle).

    Uses ``atan2(|axial vector|, (trace - 1) / 2)``, accurate near 0 and π.

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)
        Rotation matrices (any leading shape); NaN entries give a NaN angle.

    Returns
    -------
    ndarray, shape (...,)
        The rotation angle of each matrix in radians, in [0, π].
    """
    R = np.asarray(R, dtype=np.float64)
    axial = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
        axis=-1,
    )
    s = 0.5 * np.linalg.norm(axial, axis=-1)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(s, c)


def rotation_distance(A: ArrayLike, B: ArrayLike) -> NDArray[np.float64]:
    """Return the geodesic distance ``angle(A Bᵀ)`` between rotations.

    Parameters
    ----------
    A : array_like, shape (..., 3, 3)
        First rotation matrices.
    B : array_like, shape (..., 3, 3)
        Second rotation matrices; the leading shape broadcasts against ``A``'s.

    Returns
    -------
    ndarray, shape (...,)
        The angle of the relative rotation ``A Bᵀ`` in radians, in [0, π]
        (see :func:`rotation_angle`).
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    return rotation_angle(A @ np.swapaxes(B, -1, -2))


def random_rotation(rng: np.random.Generator, size: int | None = None) -> NDArray[np.float64]:
    """Draw uniformly distributed random rotations (QR of a Gaussian matrix, sign-fixed).

    Parameters
    ----------
    rng : numpy.random.Generator
        The source of randomness (the result depends only on its state).
    size : int, optional
        Number of rotations to draw; None (the default) draws a single one.

    Returns
    -------
    ndarray
        One proper rotation matrix of shape (3, 3) if ``size`` is None, else
        ``size`` of them, shape (size, 3, 3).
    """
    shape = (1 if size is None else size, 3, 3)
    q, r = np.linalg.qr(rng.standard_normal(shape))
    q = q * np.sign(np.einsum("tii->ti", r))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1
    return q[0] if size is None else q


def axis_angle_matrix(axis: ArrayLike, angle: ArrayLike) -> NDArray[np.float64]:
    """Return the rotation matrices about one ``axis`` by ``angle`` (Rodrigues' formula).

    Parameters
    ----------
    axis : array_like, shape (3,)
        The rotation axis; it is normalised, so it need not be a unit vector
        (but must not be zero).
    angle : array_like
        Rotation angle(s) in radians, any shape; positive angles turn by the
        right-hand rule about ``axis``.

    Returns
    -------
    ndarray, shape angle.shape + (3, 3)
        One rotation matrix per angle.
    """
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    th = np.asarray(angle, dtype=np.float64)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    s = np.sin(th)[..., None, None]
    c = np.cos(th)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)
