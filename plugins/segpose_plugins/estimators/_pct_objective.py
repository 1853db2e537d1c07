"""The PCT objective F(α) = (Λ_s − Λ_0)² (Senesh & Wolf 2009, eqs. 3–4) and its global minimisation.

Weight family (one distribution parameter α ≥ 0)
------------------------------------------------
For frame ``t`` let ``δ_i(t) = |R_ls(t) p_i + d_ls(t) − x_i(t)|`` be the distance
of marker ``i`` from its rest position expressed in the cluster frame, the
cluster frame being the unweighted least-squares (Kabsch) fit of the rest
configuration ``p`` to the frame. With ``u_i = δ_i / max_j δ_j`` (0 for all
markers when ``max_j δ_j`` is below 1e-9 × the cluster's RMS radius),

    w_i(α) = exp(−α u_i),   α ∈ [0, alpha_max],

normalised so that the weights of the visible markers sum to their number.
The marker with the largest displacement gets the lowest weight (the paper's
rule, section 2.1); α = 0 gives the rest weights (all 1). For a rigid cluster
every ``u_i = 0``: the weights, and F, do not depend on α.

Λ_0: the rest configuration with the same weights
--------------------------------------------------
``Λ_0(α)`` is the eigenvalue norm of the rest configuration's inertia tensor
with the *same* weights ``w(α)`` (and the same visible markers) as ``Λ_s(α)``.
The paper computes both "in terms of the n cluster points' weighting factor"
and the rest rotation ``R_G^0`` "in the minimization algorithm" (section 2.1);
with the same weights at rest the rotation ``R(t) R(0)ᵀ`` is exact for a rigid
cluster whatever the weights (with rest weights fixed at 1, a weight change
alone would rotate the principal axes inside the body: 40° errors were seen
on a rigid box of real data).

Λ without an eigen-decomposition
--------------------------------
With ``C`` the weighted covariance of the markers (weights normalised to mean 1)
and ``m`` the number of visible markers, the inertia tensor is
``I = m (tr C · 1 − C)``; its eigenvalue norm (eq. 3) is its Frobenius norm,
``Λ = m √(tr(C)² + ‖C‖²_F)``.

Global minimum
--------------
F is multimodal in α. It is evaluated on a grid over every frame at once. If
``g = Λ_s − Λ_0`` changes sign, its first root (smallest α) is refined by the
Illinois method to machine precision (F = 0 there). Otherwise the grid minima
of |g| (endpoints included) are refined by solving dg/dα = 0 (analytic
derivative of the moments) by the Illinois method in the neighbouring cells.

Ties, within the marker noise
-----------------------------
Every evaluated α (grid, root, refined minima) whose |g| is within
``|g|_min (1 + TIE_RTOL) + TIE_ATOL Λ_0 + NOISE_KAPPA τ`` of the smallest |g|
found ties with the global minimum. ``τ`` is the standard deviation of g that
i.i.d. marker noise of standard deviation σ (``noise``) produces, to first
order with the weights held fixed, at the α of the smallest |g|
(:func:`noise_sd`); σ = 0 leaves rounding-level ties only. For a near-rigid
cluster F is flat to within noise over much of ``[0, alpha_max]``, and its
exact minimiser jumps from frame to frame at random. Among the tied α:

* ``tie_break="conditioning"``: the α whose inertia tensors (now and at rest)
  have the largest smallest relative eigen-gap (:func:`conditioning_at`): the
  eigenvector frames of eqs. 1–2 are then the least sensitive to the noise;
* ``tie_break="smallest_alpha"``: the smallest α, closest to the rest weights.

Both are deterministic and invariant (rigid moves, marker order, units: σ is
converted to the data's units). σ = 0 with ``"smallest_alpha"`` is the rule of
the first version (ties within rounding, smallest α).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from segpose.geometry import fit_rigid

from ._pct_axes import covariance_relative_gap

#: Two values of α tie when their |Λ_s − Λ_0| differ by less than TIE_RTOL × the
#: smaller plus TIE_ATOL × Λ_0 (rounding level: Λ is accurate to ~1e-15 relative).
TIE_RTOL = 1e-9
TIE_ATOL = 1e-12
#: Two values of α also tie when their |Λ_s − Λ_0| differ by less than NOISE_KAPPA
#: standard deviations of its noise (about 95 % two-sided for a Gaussian).
NOISE_KAPPA = 2.0
#: Tie-break rules among the tied α.
TIE_BREAKS = ("conditioning", "smallest_alpha")
#: Displacements below this × the cluster's RMS radius count as zero (rigid).
RIGID_RTOL = 1e-9
#: Illinois steps on a sign-change bracket (converged to double precision after ~8 in tests).
ROOT_STEPS = 10
#: Grid minima of |Λ_s − Λ_0| refined per frame without a root (the lowest ones).
MAX_LOCAL_MINIMA = 3
#: Frames × α values per block in the evaluation of Λ (keeps the weights in cache):
#: 256 frames of a 32-point grid, all frames of a one-α refinement step at once.
CHUNK = 256 * 32


def displacement_scores(
    p: NDArray[np.float64], x: NDArray[np.float64], vis: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Relative displacements ``u`` (T, n) from rest, and the Kabsch rotations (T, 3, 3).

    ``u`` is 0 for missing markers and in frames where the cluster is rigid.
    """
    R, d, _ = fit_rigid(p, x)
    resid = np.matmul(p, np.ascontiguousarray(np.swapaxes(R, 1, 2)))  # contiguous: faster
    resid += d[:, None, :]
    all_visible = bool(vis.all())
    resid -= x if all_visible else np.where(vis[..., None], x, 0.0)
    resid *= resid
    delta = np.sqrt(resid[..., 0] + resid[..., 1] + resid[..., 2])  # |fitted − x|
    if not all_visible:
        delta[~vis] = 0.0
    delta = np.nan_to_num(delta, nan=0.0)
    radius = np.sqrt(
        (vis * (p**2).sum(axis=1)[None, :]).sum(axis=1) / np.maximum(vis.sum(axis=1), 1)
    )
    dmax = delta.max(axis=1)
    rigid = dmax <= RIGID_RTOL * radius
    u = np.where(rigid[:, None], 0.0, delta / np.where(rigid, 1.0, dmax)[:, None])
    return u, R


def moment_features(
    x: NDArray[np.float64], vis: NDArray[np.bool_], out: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """Per-marker moment features (T, 10, n): 1, x, y, z, xx, yy, zz, xy, xz, yz (0 where missing).

    Positions are first centred on each frame's unweighted visible centroid so
    that the covariance does not suffer from cancellation far from the origin.
    The moments of weights ``w`` (T, n) are then ``features @ w``. Missing
    markers have all-zero features, so they never weigh in. ``out`` (T, 10, n),
    if given, receives the features (saves a copy when stacking feature sets).
    """
    T, n, _ = x.shape
    all_visible = bool(vis.all())  # then the masks below are identities: skip them
    xs = x if all_visible else np.where(vis[..., None], x, 0.0)
    c = xs.sum(axis=1) / np.maximum(vis.sum(axis=1), 1)[:, None]
    if out is None:
        out = np.empty((T, 10, n))
    out[:, 0] = vis
    centred = xs - c[:, None, :]
    out[:, 1:4] = np.swapaxes(
        centred if all_visible else np.where(vis[..., None], centred, 0.0), 1, 2
    )
    X, Y, Z = out[:, 1], out[:, 2], out[:, 3]
    np.multiply(X, X, out=out[:, 4])
    np.multiply(Y, Y, out=out[:, 5])
    np.multiply(Z, Z, out=out[:, 6])
    np.multiply(X, Y, out=out[:, 7])
    np.multiply(X, Z, out=out[:, 8])
    np.multiply(Y, Z, out=out[:, 9])
    return out


def rest_moment_features(
    p: NDArray[np.float64], vis: NDArray[np.bool_], out: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """Moment features (T, 10, n) of the rest configuration ``p`` (n, 3), masked by ``vis``.

    ``p`` is centred on its centroid, so no per-frame centring is needed.
    ``out`` as for :func:`moment_features`.
    """
    one = np.ones((1, p.shape[0]), bool)
    return np.multiply(moment_features(p[None], one)[0][None], vis[:, None, :], out=out)


def covariance_from_moments(M: NDArray[np.float64]) -> NDArray[np.float64]:
    """Weighted covariance (B, 3, 3) from summed moments (B, 10)."""
    W = M[:, 0]
    m = M[:, 1:4] / W[:, None]
    S = M[:, 4:10] / W[:, None]
    C = np.empty((M.shape[0], 3, 3))
    C[:, 0, 0] = S[:, 0] - m[:, 0] ** 2
    C[:, 1, 1] = S[:, 1] - m[:, 1] ** 2
    C[:, 2, 2] = S[:, 2] - m[:, 2] ** 2
    C[:, 0, 1] = C[:, 1, 0] = S[:, 3] - m[:, 0] * m[:, 1]
    C[:, 0, 2] = C[:, 2, 0] = S[:, 4] - m[:, 0] * m[:, 2]
    C[:, 1, 2] = C[:, 2, 1] = S[:, 5] - m[:, 1] * m[:, 2]
    return C


def _covariance_entries(M: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """The weighted covariance's entries xx, yy, zz, xy, xz, yz from moments ``M`` (B, 10, ...)."""
    inv = 1.0 / M[:, 0]
    mx, my, mz = M[:, 1] * inv, M[:, 2] * inv, M[:, 3] * inv
    return (
        M[:, 4] * inv - mx * mx,
        M[:, 5] * inv - my * my,
        M[:, 6] * inv - mz * mz,
        M[:, 7] * inv - mx * my,
        M[:, 8] * inv - mx * mz,
        M[:, 9] * inv - my * mz,
    )


def lambda_from_moments(
    M: NDArray[np.float64], n_visible: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Λ (eq. 3) = Frobenius norm of the inertia tensor, from moments ``M`` (B, 10, ...).

    ``n_visible`` (B,) is the number of markers (the weights are normalised to
    mean 1 over them).
    """
    lam, _ = _lambda_and_conditioning(M, n_visible, False)
    return lam


def _lambda_and_conditioning(
    M: NDArray[np.float64], n_visible: NDArray[np.float64], conditioning: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Λ (as :func:`lambda_from_moments`) and, if asked, the relative eigen-gap, sharing C."""
    c = _covariance_entries(M)
    cxx, cyy, czz, cxy, cxz, cyz = c
    tr = cxx + cyy + czz
    fro2 = cxx * cxx + cyy * cyy + czz * czz + 2.0 * (cxy * cxy + cxz * cxz + cyz * cyz)
    nv = n_visible.reshape(n_visible.shape + (1,) * (tr.ndim - 1))
    norm = np.sqrt(tr * tr + fro2)
    return np.asarray(nv * norm), covariance_relative_gap(c, tr, norm) if conditioning else None


def lambda_at(
    alpha: NDArray[np.float64],
    u: NDArray[np.float64],
    feats: NDArray[np.float64],
    n_visible: NDArray[np.float64],
    conditioning: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Λ for several α per frame: ``alpha`` (B, K), ``u`` (B, n), ``feats`` (B, 10·c, n) → (B, c, K).

    ``feats`` stacks ``c`` point sets sharing the weights (e.g. now and at rest).
    With ``conditioning`` (``c`` = 2: now and at rest), also the smaller of the two inertia
    tensors' relative eigen-gaps (:func:`~._pct_axes.covariance_relative_gap`),
    (B, K); else None. Evaluated in chunks of ``CHUNK // K`` frames so that the
    (chunk, n, K) weights stay in cache without a Python loop over a few frames at a time.
    """
    B, K = alpha.shape
    c = feats.shape[1] // 10
    out = np.empty((B, c, K))
    if conditioning and c != 2:
        raise ValueError(f"conditioning needs 2 point sets (now, rest), got {c}")
    cond = np.empty((B, K)) if conditioning else None
    rows = max(1, CHUNK // max(K, 1))
    for s in range(0, B, rows):
        e = min(B, s + rows)
        w = np.exp(u[s:e, :, None] * -alpha[s:e, None, :])  # (b, n, K)
        M = np.matmul(feats[s:e], w).reshape(e - s, c, 10, K)
        lam, gap = _lambda_and_conditioning(np.moveaxis(M, 2, 1), n_visible[s:e], conditioning)
        out[s:e] = lam
        if cond is not None and gap is not None:
            np.minimum(gap[:, 0], gap[:, 1], out=cond[s:e])
    return out, cond


def conditioning_at(
    alpha: NDArray[np.float64],
    u: NDArray[np.float64],
    feats: NDArray[np.float64],
    n_visible: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Smallest relative eigen-gap of the inertia tensors now and at rest (B, K).

    ``alpha`` (B, K), ``feats`` (B, 20, n) = [now; rest]: the smaller of the two
    tensors' gaps, as the rotation ``R(t) R(0)ᵀ`` needs both eigenvector frames.
    """
    cond = lambda_at(alpha, u, feats, n_visible, conditioning=True)[1]
    assert cond is not None
    return cond


def _lambda_gradient_sq(M: NDArray[np.float64], M2: NDArray[np.float64]) -> NDArray[np.float64]:
    """``Σ_i |∂Λ/∂x_i|² / m²`` from moments with weights w (``M``, (B, 10)) and w² (``M2``).

    With ``r_i = x_i − μ``, ``A = tr C · 1 + C`` and ``s = Λ / m``:
    ``∂Λ/∂x_i = m (2 w_i / (W s)) A r_i`` (the weights held fixed; the centroid
    term vanishes because ``Σ w_i r_i = 0``), so the sum is
    ``4 tr(A² S₂) / (W² s²)`` with ``S₂ = Σ w_i² r_i r_iᵀ``, a moment of the weights w².
    """
    W = M[:, 0]
    m = [M[:, k] / W for k in (1, 2, 3)]  # weighted mean μ
    P = [M2[:, k] for k in (1, 2, 3)]  # Σ w² x
    pairs = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    c = _covariance_entries(M)
    s2 = [  # S₂ = Σ w² x xᵀ − μ Pᵀ − P μᵀ + (Σ w²) μ μᵀ, in the order of ``pairs``
        M2[:, 4 + k] - m[i] * P[j] - P[i] * m[j] + M2[:, 0] * m[i] * m[j]
        for k, (i, j) in enumerate(pairs)
    ]
    tr = c[0] + c[1] + c[2]
    a = (c[0] + tr, c[1] + tr, c[2] + tr, c[3], c[4], c[5])  # A = C + tr C · 1
    aa = (  # A², symmetric
        a[0] * a[0] + a[3] * a[3] + a[4] * a[4],
        a[3] * a[3] + a[1] * a[1] + a[5] * a[5],
        a[4] * a[4] + a[5] * a[5] + a[2] * a[2],
        a[0] * a[3] + a[3] * a[1] + a[4] * a[5],
        a[0] * a[4] + a[3] * a[5] + a[4] * a[2],
        a[3] * a[4] + a[1] * a[5] + a[5] * a[2],
    )
    inner = aa[0] * s2[0] + aa[1] * s2[1] + aa[2] * s2[2]
    inner += 2.0 * (aa[3] * s2[3] + aa[4] * s2[4] + aa[5] * s2[5])
    norm2 = tr * tr + c[0] ** 2 + c[1] ** 2 + c[2] ** 2 + 2.0 * (c[3] ** 2 + c[4] ** 2 + c[5] ** 2)
    return np.asarray(4.0 * inner / (W * W * norm2))


def noise_sd(
    alpha: NDArray[np.float64],
    u: NDArray[np.float64],
    feats: NDArray[np.float64],
    n_visible: NDArray[np.float64],
    sigma: float,
) -> NDArray[np.float64]:
    """Standard deviation τ (B,) of g = Λ_s − Λ_0 at one α per frame under marker noise σ.

    First-order propagation of i.i.d. Gaussian noise of standard deviation
    ``sigma`` (trial units) on every coordinate of the markers now *and* at rest
    (the rest configuration is a measured frame by default; with a noise-free
    static reference this overstates τ by at most √2), the weights held fixed:
    ``τ = σ √(|∇_x Λ_s|² + |∇_p Λ_0|²)``. ``feats`` (B, 20, n) = [now; rest].
    """
    w = np.exp(-alpha[:, None] * u)
    MM = np.matmul(feats, np.stack([w, w * w], axis=2))  # (B, 20, 2): weights w and w²
    now = _lambda_gradient_sq(MM[:, :10, 0], MM[:, :10, 1])
    rest = _lambda_gradient_sq(MM[:, 10:, 0], MM[:, 10:, 1])
    return np.asarray(sigma * n_visible * np.sqrt(now + rest))


def gap_at(alpha, u, feats, n_visible):  # type: ignore[no-untyped-def]
    """g = Λ_s − Λ_0 (B, K) for ``feats`` (B, 20, n) = [now; rest]."""
    lam = lambda_at(alpha, u, feats, n_visible)[0]
    return lam[:, 0] - lam[:, 1]


def _lambda_and_derivative(
    M: NDArray[np.float64], D: NDArray[np.float64], n_visible: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Λ and dΛ/dα from moments M (B, 10) and their α-derivatives D (B, 10).

    With raw moments W, P, Q: ``μ = P / W``, ``C = Q / W − μ μᵀ`` and
    ``C' = Q' / W − Q W' / W² − (μ' μᵀ + μ μ'ᵀ)`` with ``μ' = P' / W − P W' / W²``;
    ``Λ' = m² (tr C · tr C' + ⟨C, C'⟩) / Λ``.
    """
    inv = 1.0 / M[:, 0]
    dW = D[:, 0] * inv  # W'/W
    mu = [M[:, k] * inv for k in (1, 2, 3)]
    dmu = [D[:, k] * inv - mu[k - 1] * dW for k in (1, 2, 3)]
    pairs = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    C, dC = [], []
    for col, (i, j) in enumerate(pairs, start=4):
        q = M[:, col] * inv
        C.append(q - mu[i] * mu[j])
        dC.append(D[:, col] * inv - q * dW - (dmu[i] * mu[j] + mu[i] * dmu[j]))
    tr, dtr = C[0] + C[1] + C[2], dC[0] + dC[1] + dC[2]
    fro2 = C[0] ** 2 + C[1] ** 2 + C[2] ** 2 + 2.0 * (C[3] ** 2 + C[4] ** 2 + C[5] ** 2)
    inner = sum(C[k] * dC[k] for k in range(3)) + 2.0 * sum(C[k] * dC[k] for k in range(3, 6))
    root = np.sqrt(tr * tr + fro2)
    return n_visible * root, n_visible * (tr * dtr + inner) / root


def gap_and_slope(
    alpha: NDArray[np.float64],
    u: NDArray[np.float64],
    feats: NDArray[np.float64],
    n_visible: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """g = Λ_s − Λ_0 and dg/dα at one α per frame (B,), ``feats`` (B, 20, n) = [now; rest]."""
    w = np.exp(-alpha[:, None] * u)
    MM = np.matmul(feats, np.stack([w, -u * w], axis=2))  # (B, 20, 2): moments, α-derivative
    ls, ds = _lambda_and_derivative(MM[:, :10, 0], MM[:, :10, 1], n_visible)
    l0, d0 = _lambda_and_derivative(MM[:, 10:, 0], MM[:, 10:, 1], n_visible)
    return ls - l0, ds - d0


def _illinois(fun, a, b, fa, fb, steps):  # type: ignore[no-untyped-def]
    """Vectorised Illinois (modified regula falsi) on brackets [a, b] with sign(fa) ≠ sign(fb)."""
    for _ in range(steps):
        den = fb - fa
        c = np.where(den != 0, b - fb * (b - a) / np.where(den != 0, den, 1.0), b)
        c = np.clip(c, np.minimum(a, b), np.maximum(a, b))
        fc = fun(c)
        cross = np.signbit(fc) != np.signbit(fb)
        a, fa = np.where(cross, b, a), np.where(cross, fb, 0.5 * fa)
        b, fb = c, fc
    return b, fb


def minimise_alpha(
    u: NDArray[np.float64],
    feats: NDArray[np.float64],
    nv: NDArray[np.float64],
    scale: NDArray[np.float64],
    alpha_max: float,
    grid_points: int,
    noise: float = 0.0,
    tie_break: str = "smallest_alpha",
) -> tuple[NDArray[np.float64], ...]:
    """The chosen global minimiser α (T,) of F and |Λ_s − Λ_0| there, frames given as rows.

    ``feats`` (T, 20, n) stacks the moment features now and at rest; ``scale``
    (T,) is Λ_0 at the rest weights, the unit of the absolute tie tolerance;
    ``noise`` is the marker noise σ in trial units and ``tie_break`` one of
    :data:`TIE_BREAKS` (see the module docstring).

    Returns
    -------
    alpha, gap : ndarray (T,)
        The chosen α and |g| there.
    gap_min : ndarray (T,)
        The smallest |g| found (the global minimum of √F over the family).
    tau : ndarray (T,)
        The noise standard deviation of g at the α of ``gap_min`` (0 if ``noise`` is 0).
    """
    T = u.shape[0]
    grid = np.linspace(0.0, alpha_max, grid_points)
    by_conditioning = tie_break == "conditioning"
    lam, cond_grid = lambda_at(
        np.broadcast_to(grid, (T, grid_points)), u, feats, nv, conditioning=by_conditioning
    )
    g = lam[:, 0] - lam[:, 1]
    cand_a = [np.broadcast_to(grid, (T, grid_points))]
    cand_g = [np.abs(g)]
    rows = np.arange(T)

    # --- the first sign change of g: Illinois to a root (F = 0) --------------
    change = (np.signbit(g[:, :-1]) != np.signbit(g[:, 1:])) & (g[:, :-1] != 0) & (g[:, 1:] != 0)
    has_root = change.any(axis=1)
    r = np.flatnonzero(has_root)
    if len(r):
        k = np.argmax(change[r], axis=1)
        sub = (u[r], feats[r], nv[r])

        def g_of(a: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.asarray(gap_at(a[:, None], *sub)[:, 0])

        b, gb = _illinois(g_of, grid[k], grid[k + 1], g[r, k], g[r, k + 1], ROOT_STEPS)
        a_root = np.full(T, np.inf)
        g_root = np.full(T, np.inf)
        a_root[r], g_root[r] = b, np.abs(gb)
        cand_a.append(a_root[:, None])
        cand_g.append(g_root[:, None])

    # --- no sign change: refine the lowest grid minima of |g| (dg/dα = 0) ----
    a = np.abs(g)
    pad = np.pad(a, ((0, 0), (1, 1)), constant_values=np.inf)
    local = (a <= pad[:, :-2]) & (a <= pad[:, 2:]) & ~has_root[:, None]
    if local.any():
        score = np.where(local, a, np.inf)
        n_keep = min(MAX_LOCAL_MINIMA, grid_points)
        # the columns of the (at most) n_keep lowest local minima: rows with no more
        # minima than that (nearly all) take them all, the others partition
        many = local.sum(axis=1) > n_keep
        fr, col = np.nonzero(local & ~many[:, None])  # row-major: each row's minima in order
        starts = np.searchsorted(fr, np.arange(T))
        rank = np.arange(len(fr)) - starts[fr]  # 0, 1, … within each row
        best = np.zeros((T, n_keep), dtype=np.intp)
        best[fr, rank] = col
        if many.any():
            best[many] = np.argpartition(score[many], n_keep - 1, axis=1)[:, :n_keep]
        keep = np.zeros((T, n_keep), dtype=bool)
        keep[fr, rank] = True
        keep &= np.isfinite(np.take_along_axis(score, best, axis=1))
        keep[many] = np.isfinite(np.take_along_axis(score[many], best[many], axis=1))
        fr, slot = np.nonzero(keep)
        k = best[fr, slot]
        lo, hi = grid[np.maximum(k - 1, 0)], grid[np.minimum(k + 1, grid_points - 1)]
        sub = (u[fr], feats[fr], nv[fr])
        _, slo = gap_and_slope(lo, *sub)
        _, shi = gap_and_slope(hi, *sub)
        ok = np.signbit(slo) != np.signbit(shi)
        fr, slot, lo, hi, slo, shi = fr[ok], slot[ok], lo[ok], hi[ok], slo[ok], shi[ok]
        sub = (u[fr], feats[fr], nv[fr])

        def slope_of(a: NDArray[np.float64]) -> NDArray[np.float64]:
            return gap_and_slope(a, *sub)[1]

        b, _ = _illinois(slope_of, lo, hi, slo, shi, ROOT_STEPS)
        gb = np.abs(gap_at(b[:, None], *sub)[:, 0])
        a_in = np.full((T, n_keep), np.inf)
        g_in = np.full((T, n_keep), np.inf)
        a_in[fr, slot], g_in[fr, slot] = b, gb
        cand_a.append(a_in)
        cand_g.append(g_in)

    A = np.concatenate(cand_a, axis=1)
    G = np.concatenate(cand_g, axis=1)
    best = np.argmin(G, axis=1)
    g_min = G[rows, best]
    tol = g_min * (1 + TIE_RTOL) + TIE_ATOL * scale
    tau = np.zeros(T)
    if noise > 0:
        tau = noise_sd(A[rows, best], u, feats, nv, noise)
        tol = tol + NOISE_KAPPA * tau
    ok = G <= tol[:, None]
    choice = np.argmin(np.where(ok, A, np.inf), axis=1)  # the smallest tied α
    if cond_grid is not None:
        # The best-conditioned among the tied grid points (their eigen-gaps came with
        # Λ) and the global minimiser (the other refined minima lie within a grid
        # cell of a grid point). Computed on every row: nearly all have ties.
        a_best = A[rows, best]
        cond = np.where(ok[:, :grid_points], cond_grid, -np.inf)
        cond = np.concatenate([conditioning_at(a_best[:, None], u, feats, nv), cond], axis=1)
        alphas = np.concatenate([a_best[:, None], A[:, :grid_points]], axis=1)
        # equal conditioning (a rigid noise-free cluster): the smallest such α
        top = cond >= cond.max(axis=1, keepdims=True)
        pick = np.argmin(np.where(top, alphas, np.inf), axis=1)
        choice = np.where(pick == 0, best, pick - 1)
    return A[rows, choice], G[rows, choice], g_min, tau
