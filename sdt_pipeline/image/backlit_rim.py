"""A backlit edge wherever the inside recovers: the dark band with an exponential recovery.

:func:`~sdt_pipeline.image.brightfield.fit_step_edges` models the inside of the silhouette as a
flat dark rim then a flat core. Where the light comes back gradually inward (a rim that
recovers over a pixel or two, a ramp), the blurred profile's dark side rises sooner than a
flat rim's, and the flat model puts the edge up to half a pixel outside the silhouette. Here
the inside is a flat rim of width ``w`` that recovers exponentially, length ``λ``, to the
core::

    T(x) = D                               0 <= x < w       (x inward from the edge e)
    T(x) = C − (C − D) exp(−(x − w) / λ)   x >= w

seen through the Gaussian PSF and pixel averaging, which has a closed form: with ``S`` the
pixel-averaged blurred step (:func:`blurred_step`) and ``R``
the pixel-averaged blurred ``exp(−x/λ) H(x)``,
``R(x) = F(x + ½) − F(x − ½)``, ``F(u) = λ Φ(u/σ) − λ exp(σ²/2λ² − u/λ) Φ(u/σ − σ/λ)``::

    I(t) = B + (D − B) S(e − t) + (C − D) [S(e − w − t) − R(e − w − t)]

``λ → 0`` is the flat band, ``w → 0`` a recovery from the edge. About 48 profiles are fitted
with all seven parameters (from the flat model's result), and again with ``w = 0``, which wins
when it fits about as well; then the blur, the rim width and the
recovery length, common to the whole outline (in px along its normal), are held at their
medians over the profiles (``/ cos`` along oblique ones) and each profile's levels (in closed
form) and edge fitted again, so that noise no longer trades the edge against the shape.
"""

from __future__ import annotations

import numpy as np

__all__ = ["RIM_PARAMS", "blurred_step", "fit_rim_profiles", "linearised", "rim_model"]

#: The parameters, in order: background, rim, core, edge, rim width, recovery length, blur.
RIM_PARAMS = ("B", "D", "C", "e", "w", "lam", "sigma")
# Bounds (px) of w, λ and σ; LM iterations, tolerance, give-up damping; numerical step.
_LO = np.array([-np.inf, -np.inf, -np.inf, -np.inf, -3.0, 0.15, 0.3])
_HI = np.array([np.inf, np.inf, np.inf, np.inf, 30.0, 30.0, 8.0])
_ITERATIONS, _TOLERANCE_PX, _GIVE_UP, _STEP = 15, 1e-3, 1e6, 1e-5
# Gauss–Newton steps of the edges with the shape held, and their largest step (px).
_HELD_ITERATIONS, MAX_EDGE_STEP_PX = 8, 0.5
# Profiles whose shape parameters enter the medians: about SHAPE_PROFILES of those the flat
# model fitted (evenly spread), at least MIN_SHAPE_PROFILES.
SHAPE_PROFILES, MIN_SHAPE_PROFILES = 48, 12
# The recovery from the edge (no flat part) is taken when it raises χ² by at most this much per
# profile (one parameter's worth: 0.5-0.8 on exponential rims, 1.6-2.5 on a 2 px flat rim, more
# on wider ones, in the camera-like renders of docs/drop_analysis.md).
FLAT_PART_CHI2 = 1.0


_SQRT_2PI = np.sqrt(2.0 * np.pi)


def _pdf(u: np.ndarray) -> np.ndarray:
    return np.exp(-0.5 * u * u) / _SQRT_2PI


def blurred_step(x: np.ndarray, sigma: np.ndarray, *, derivatives: bool = False):
    """Pixel-averaged blurred unit step ``S(x)`` (0 outside, 1 inside; ``x`` inward distance
    from the edge, px) and optionally ``∂S/∂x``, ``∂S/∂σ``:
    ``S(x) = σ [Ψ((x + ½)/σ) − Ψ((x − ½)/σ)]``, ``Ψ(u) = u Φ(u) + φ(u)``."""
    from scipy.special import ndtr  # lazy: scipy is slow to import (see solver.law_table)

    hi, lo = (x + 0.5) / sigma, (x - 0.5) / sigma
    p_hi, p_lo = _pdf(hi), _pdf(lo)
    c_hi, c_lo = ndtr(hi), ndtr(lo)
    s = sigma * (hi * c_hi + p_hi - lo * c_lo - p_lo)
    if not derivatives:
        return s
    return s, c_hi - c_lo, p_hi - p_lo


def linearised(image: np.ndarray, camera_gamma: float) -> np.ndarray:
    """A frame recorded through a camera response ``value ∝ light^γ`` back in light units
    (float, its largest value kept): a half-level crossing moves with γ, the light does not.
    The full scale need not be known: it would only scale the result."""
    img = np.asarray(image, dtype=float)
    top = float(img.max()) if img.size else 1.0
    if top <= 0 or camera_gamma == 1.0:
        return img
    return top * (np.maximum(img, 0.0) / top) ** (1.0 / camera_gamma)


def _recovery(x: np.ndarray, sigma: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """``R(x)``: pixel-averaged blurred ``exp(−x/λ) H(x)`` (see the module docstring)."""
    from scipy.special import log_ndtr, ndtr  # lazy: scipy is slow to import

    a = 0.5 * (sigma / lam) ** 2

    def big_f(u):
        return lam * ndtr(u / sigma) - lam * np.exp(a - u / lam + log_ndtr(u / sigma - sigma / lam))

    return big_f(x + 0.5) - big_f(x - 0.5)


def _parts(params: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The step ``S(e − t)`` and the inner term ``S(e − w − t) − R(e − w − t)`` per profile."""
    e, w, lam, sig = (params[:, k : k + 1] for k in range(3, len(RIM_PARAMS)))
    x = e - t[None, :]
    return blurred_step(x, sig), blurred_step(x - w, sig) - _recovery(x - w, sig, lam)


def rim_model(params: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Model values ``(m, n_t)`` of profiles ``(m, 7)`` parameters (:data:`RIM_PARAMS`)."""
    step, inner = _parts(params, t)
    b, d, c = (params[:, k : k + 1] for k in range(3))
    return b + (d - b) * step + (c - d) * inner


def _jacobian(params: np.ndarray, t: np.ndarray, free: np.ndarray, base: np.ndarray):
    """Jacobian ``(m, n_t, 7)``: the levels' in closed form (the model is linear in them), the
    others' by forward differences (zero for held parameters)."""
    jac = np.zeros((*base.shape, params.shape[1]))
    step, inner = _parts(params, t)
    jac[..., 0], jac[..., 1], jac[..., 2] = 1.0 - step, step - inner, inner
    for k in np.nonzero(free[3:])[0] + 3:
        h = _STEP * np.maximum(1.0, np.abs(params[:, k]))
        p = params.copy()
        p[:, k] += h
        jac[..., k] = (rim_model(p, t) - base) / h[:, None]
    return jac


def _lm(t, vals, wts, params, free):
    """Batched Levenberg–Marquardt of :func:`rim_model` over the ``free`` parameters."""
    m, n_p = params.shape
    model = rim_model(params, t)
    r = (vals - model) * wts
    cost = (r**2).sum(axis=1)
    jac = _jacobian(params, t, free, model)
    damping = np.full(m, 1e-3)
    active = np.ones(m, bool)
    eye = np.eye(n_p)
    fixed = np.diag((~free).astype(float))
    for _ in range(_ITERATIONS):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        jw = jac[idx] * wts[idx, :, None]
        jtj = np.matmul(jw.transpose(0, 2, 1), jw)
        g = np.matmul(jw.transpose(0, 2, 1), r[idx, :, None])[..., 0]
        diag = np.einsum("mjj->mj", jtj)
        a = jtj + (damping[idx, None] * (diag + 1e-12))[:, :, None] * eye + fixed
        try:
            delta = np.linalg.solve(a, g[..., None])[..., 0]
        except np.linalg.LinAlgError:
            break
        trial = np.clip(params[idx] + delta * free, _LO, _HI)
        trial[:, 3] = np.clip(trial[:, 3], t[0], t[-1])
        model_t = rim_model(trial, t)
        r_t = (vals[idx] - model_t) * wts[idx]
        cost_t = (r_t**2).sum(axis=1)
        better = cost_t < cost[idx]
        bi = idx[better]
        params[bi], r[bi], cost[bi] = trial[better], r_t[better], cost_t[better]
        if bi.size:
            jac[bi] = _jacobian(params[bi], t, free, model_t[better])
        damping[idx] = np.where(better, damping[idx] * 0.3, damping[idx] * 10.0)
        done = (better & (np.abs(delta[:, 3]) < _TOLERANCE_PX)) | (damping[idx] > _GIVE_UP)
        active[idx[done]] = False
    n_free = int(free.sum())
    resid = np.sqrt(cost / np.maximum(wts.sum(axis=1) - n_free, 1))
    return params, resid


def fit_rim_profiles(
    t: np.ndarray,
    vals: np.ndarray,
    wts: np.ndarray,
    start: np.ndarray,
    ok: np.ndarray,
    cos: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Fit :func:`rim_model` to every profile, the shape held common in a second pass.

    Parameters
    ----------
    t : ndarray
        ``(n_t,)`` sample positions along the profiles (px, outward).
    vals, wts : ndarray
        ``(m, n_t)`` samples and their weights (0: left out).
    start : ndarray
        ``(m, 6)`` the flat band model's ``B, D, C, e, w, σ`` (the start).
    ok : ndarray of bool
        ``(m,)`` the profiles the flat model fitted (they set the common shape).
    cos : ndarray
        ``(m,)`` the cosine between each profile and the outline's normal.

    Returns
    -------
    (ndarray, ndarray)
        ``(m, 7)`` parameters (:data:`RIM_PARAMS`) and the rms residual per profile.
    """
    m = vals.shape[0]
    free_all = np.ones(len(RIM_PARAMS), bool)
    sub = np.nonzero(ok)[0]
    sub = sub[:: max(1, sub.size // SHAPE_PROFILES)]  # the shape's medians need no more
    if sub.size < MIN_SHAPE_PROFILES:
        return np.column_stack([start[:, :5], np.zeros(m), start[:, 5]]), np.full(m, np.inf)
    # two starts: the flat band (its rim width, a short recovery) and a recovery from the edge
    ones = np.ones(sub.size)
    flat = np.column_stack([start[sub, :5], 0.3 * ones, start[sub, 5]])
    fitted, cost = _lm(t, vals[sub], wts[sub], flat, free_all)
    soft = np.column_stack([start[sub, :4], 0.0 * ones, 2.0 * ones, start[sub, 5]])
    soft, cost_soft = _lm(t, vals[sub], wts[sub], soft, free_all)
    fitted[cost_soft < cost] = soft[cost_soft < cost]
    fitted = _no_flat_part(t, vals[sub], wts[sub], soft, fitted, np.minimum(cost, cost_soft))
    good = np.isfinite(fitted).all(axis=1)
    if good.sum() < MIN_SHAPE_PROFILES:
        return np.column_stack([start[:, :5], np.zeros(m), start[:, 5]]), np.full(m, np.inf)
    shape = np.median(fitted[good][:, 4:] * cos[sub][good, None], axis=0)  # along the normal
    params = np.column_stack([start[:, :4], np.zeros((m, 3))])
    params[:, 4:] = shape[None, :] / cos[:, None]
    return _fit_held(t, vals, wts, params)


def _no_flat_part(t, vals, wts, soft, fitted, resid):
    """The recovery from the edge itself (``w = 0``) instead of the free fits when it fits the
    profiles about as well (χ² at most :data:`FLAT_PART_CHI2` higher per profile): a flat part
    ``w`` trades against the edge where the blur hides it, and would bias the shape's median
    outward (a 1 px flat part, 0.15 px of edge, on exponential rims)."""
    held = np.ones(len(RIM_PARAMS), bool)
    held[4] = False
    start = soft.copy()
    start[:, 4] = 0.0
    no_flat, resid_0 = _lm(t, vals, wts, start, held)
    dof = np.maximum(wts.sum(axis=1) - len(RIM_PARAMS), 1)
    ok = np.isfinite(resid) & np.isfinite(resid_0)
    if not ok.any():
        return fitted
    var = float(np.sum((resid**2 * dof)[ok]) / np.sum(dof[ok]))
    extra = float(np.sum((resid_0**2 * (dof + 1) - resid**2 * dof)[ok])) / max(var, 1e-300)
    return no_flat if extra <= FLAT_PART_CHI2 * ok.sum() else fitted


def _levels(params, t, vals, wts):
    """The levels ``B, D, C`` in closed form at each profile's ``e`` (the model is linear in
    them), and the weighted residuals."""
    step, inner = _parts(params, t)
    basis = np.stack([1.0 - step, step - inner, inner], axis=-1) * wts[..., None]
    target = vals * wts
    ata = np.matmul(basis.transpose(0, 2, 1), basis) + 1e-12 * np.eye(3)
    atb = np.matmul(basis.transpose(0, 2, 1), target[..., None])
    levels = np.linalg.solve(ata, atb)[..., 0]
    return levels, target - np.matmul(basis, levels[..., None])[..., 0]


def _fit_held(t, vals, wts, params):
    """The edges with the shape held: ``B, D, C`` by linear least squares at each ``e``, ``e``
    by damped Gauss–Newton steps on the reduced residuals (variable projection)."""
    h = 1e-4
    levels, r = _levels(params, t, vals, wts)
    cost = (r**2).sum(axis=1)
    for _ in range(_HELD_ITERATIONS):
        shifted = params.copy()
        shifted[:, 3] += h
        _, r_h = _levels(shifted, t, vals, wts)
        jac = (r_h - r) / h
        step = -(jac * r).sum(axis=1) / np.maximum((jac * jac).sum(axis=1), 1e-30)
        trial = params.copy()
        trial[:, 3] += np.clip(step, -MAX_EDGE_STEP_PX, MAX_EDGE_STEP_PX)
        levels_t, r_t = _levels(trial, t, vals, wts)
        cost_t = (r_t**2).sum(axis=1)
        better = cost_t < cost
        params[better], levels[better], r[better], cost[better] = (
            trial[better],
            levels_t[better],
            r_t[better],
            cost_t[better],
        )
        if not better.any() or np.all(np.abs(step[better]) < _TOLERANCE_PX):
            break
    params[:, :3] = levels
    return params, np.sqrt(cost / np.maximum(wts.sum(axis=1) - 4, 1))
