"""Rigid-body geometry shared by the core, the plugins and the conformance suite.

All functions are batched over frames (time first) and NaN-aware: a missing
marker simply does not take part in a frame's fit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Relative size of the second singular value below which a marker set counts as
#: collinear (no unique rotation about the line).
COLLINEAR_TOL = 1e-9


def fit_rigid(
    reference: ArrayLike,
    points: ArrayLike,
    weights: ArrayLike | None = None,
    *,
    min_markers: int = 3,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Least-squares rigid fit of a reference configuration to each frame (Söderkvist & Wedin 1993).

    Minimises ``Σ_i w_i |R p_i + d - x_i(t)|²`` per frame over proper rotations
    ``R`` (det = +1, reflections excluded as in Challis 1995) and translations
    ``d``, using only the markers finite in both ``reference`` and that frame.

    Parameters
    ----------
    reference : array_like, shape (n, 3) or (T, n, 3)
        Reference positions ``p_i`` (one configuration, or one per frame).
    points : array_like, shape (T, n, 3)
        Measured positions ``x_i(t)``; NaN = missing.
    weights : array_like, shape (n,) or (T, n), optional
        Non-negative marker weights (default 1).
    min_markers : int
        Frames with fewer usable markers get a NaN pose.

    Returns
    -------
    rotations : ndarray, shape (T, 3, 3)
    translations : ndarray, shape (T, 3)
    rms : ndarray, shape (T,)
        Root-mean-square distance between the fitted and measured markers.
        NaN where the pose is undefined (too few markers, or collinear ones).
    """
    x = np.asarray(points, dtype=np.float64)
    T, n, _ = x.shape
    p = np.asarray(reference, dtype=np.float64)
    p = np.broadcast_to(p, (T, n, 3)) if p.ndim == 2 else p
    w = np.ones((T, n)) if weights is None else np.broadcast_to(np.asarray(weights, float), (T, n))
    ok = np.isfinite(x).all(axis=2) & np.isfinite(p).all(axis=2) & (w > 0)
    wm = np.where(ok, w, 0.0)
    xs = np.where(ok[..., None], x, 0.0)
    ps = np.where(ok[..., None], p, 0.0)
    wsum = wm.sum(axis=1)
    safe = np.where(wsum > 0, wsum, 1.0)
    cx = np.einsum("tn,tnk->tk", wm, xs) / safe[:, None]
    cp = np.einsum("tn,tnk->tk", wm, ps) / safe[:, None]
    xc = np.where(ok[..., None], xs - cx[:, None, :], 0.0)
    pc = np.where(ok[..., None], ps - cp[:, None, :], 0.0)
    # Cross-covariance H = Σ w p xᵀ; R = V diag(1,1,det) Uᵀ with H = U S Vᵀ.
    H = np.einsum("tn,tni,tnj->tij", wm, pc, xc)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("tji,tkj->tik", Vt, U)))
    d = np.where(d == 0, 1.0, d)
    D = np.zeros((T, 3, 3))
    D[:, 0, 0] = 1.0
    D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    R = np.einsum("tji,tjk,tlk->til", Vt, D, U)
    trans = cx - np.einsum("tij,tj->ti", R, cp)
    # Degenerate frames: too few markers, or (near-)collinear reference points.
    sp = np.linalg.svd(np.einsum("tn,tni,tnj->tij", wm, pc, pc), compute_uv=False)
    collinear = sp[:, 1] <= COLLINEAR_TOL * np.maximum(sp[:, 0], np.finfo(float).tiny)
    bad = (ok.sum(axis=1) < min_markers) | collinear
    resid = np.einsum("tij,tnj->tni", R, ps) + trans[:, None, :] - xs
    sq = np.where(ok, (resid**2).sum(axis=2), 0.0)
    rms = np.sqrt(sq.sum(axis=1) / np.maximum(ok.sum(axis=1), 1))
    R[bad] = np.nan
    trans[bad] = np.nan
    rms = np.where(bad, np.nan, rms)
    return R, trans, rms


def rotation_angle(R: ArrayLike) -> NDArray[np.float64]:
    """Angle of each rotation matrix in radians (the screw / helical angle), shape (...,).

    Uses ``atan2(|axial vector|, (trace - 1) / 2)``, accurate near 0 and π.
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
    """Geodesic distance ``angle(A Bᵀ)`` between rotations, radians."""
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    return rotation_angle(A @ np.swapaxes(B, -1, -2))


def random_rotation(rng: np.random.Generator, size: int | None = None) -> NDArray[np.float64]:
    """Uniformly distributed random rotation(s) (QR of a Gaussian matrix, sign-fixed)."""
    shape = (1 if size is None else size, 3, 3)
    q, r = np.linalg.qr(rng.standard_normal(shape))
    q = q * np.sign(np.einsum("tii->ti", r))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1
    return q[0] if size is None else q


def axis_angle_matrix(axis: ArrayLike, angle: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices about one unit ``axis`` by ``angle`` (radians, any shape) → (..., 3, 3)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    th = np.asarray(angle, dtype=np.float64)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    s = np.sin(th)[..., None, None]
    c = np.cos(th)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)
