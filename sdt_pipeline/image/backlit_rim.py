"""A backlit edge wherever the inside recovers: a dark band that rises linearly, then recovers.

:func:`~sdt_pipeline.image.brightfield.fit_step_edges` models the inside of the silhouette as a
flat dark rim then a flat core. Where the light comes back gradually inward (a rim that
recovers over a pixel or two, a ramp), the blurred profile's dark side rises sooner than a
flat rim's, and the flat model puts the edge up to half a pixel outside the silhouette. Here
the inside is a rim of width ``w`` rising linearly (slope ``s``) from the edge, that then
recovers exponentially, length ``λ``, to the core::

    T(x) = D + s x                                 0 <= x < w   (x inward from the edge e)
    T(x) = C − (C − D − s w) exp(−(x − w) / λ)     x >= w

(``s = 0``: a flat band then a recovery; ``λ → 0``: a ramp then the core; ``w → 0``: a
recovery from the edge), seen through the Gaussian PSF and pixel averaging, in closed form:
with ``S`` the pixel-averaged blurred step (:func:`blurred_step`), ``Q`` the pixel-averaged
blurred ramp ``x H(x)``, ``Q(x) = σ² [Ψ₂((x + ½)/σ) − Ψ₂((x − ½)/σ)]``,
``Ψ₂(u) = ((u² + 1) Φ(u) + u φ(u)) / 2``, and ``R`` the pixel-averaged blurred
``exp(−x/λ) H(x)``, ``R(x) = F(x + ½) − F(x − ½)``,
``F(u) = λ Φ(u/σ) − λ exp(σ²/2λ² − u/λ) Φ(u/σ − σ/λ)``; with ``x = e − t``, ``J = S(x − w) −
R(x − w)``::

    I(t) = B [1 − S(x)] + D [S(x) − J] + C J + s [Q(x) − Q(x − w) − w J]

The model is linear in the levels ``B, D, C, s``: they are solved for in closed form at every
``e, w, λ, σ`` (variable projection), and only those four are iterated. On about
:data:`SHAPE_PROFILES` profiles the rim's shape is chosen as the simplest model that fits
about as well (``_shape_fits``: no slope; ``w = 0`` too when the blur hides a flat part;
the slope only when it lowers χ² clearly); then the blur, the rim width and the recovery
length (in px along the outline's normal, ``/ cos`` along oblique profiles) are held at their
running median over :data:`SHAPE_WINDOW` neighbours around the outline, and each profile's
levels and edge fitted again, so that noise no longer trades the edge against the shape while
a cap's rim may differ from a side's. (The slope ``s`` is a level: each profile keeps its own,
as it keeps its ``D``.)
"""

from __future__ import annotations

import numpy as np

__all__ = ["RIM_PARAMS", "blurred_step", "fit_rim_profiles", "linearised", "rim_model"]

#: The parameters, in order: background, rim, core, edge, rim width, recovery length, blur and
#: the rim's slope (light per px inward).
RIM_PARAMS = ("B", "D", "C", "e", "w", "lam", "sigma", "s")
_LEVELS = [0, 1, 2, 7]  # the parameters the model is linear in
_NO_RAMP = np.array([1.0, 1.0, 1.0, 0.0])  # the levels' columns without the slope
# Bounds (px) of e (relative to the window), w, λ and σ; LM iterations, tolerance, give-up
# damping; the levels' ridge (relative to their normal matrix' trace).
_LO = np.array([-np.inf, -3.0, 0.15, 0.3])
_HI = np.array([np.inf, 30.0, 30.0, 8.0])
_ITERATIONS, _TOLERANCE_PX, _GIVE_UP, _RIDGE = 15, 1e-3, 1e4, 1e-9
# An LM step that lowers the sum of squares by less than this fraction of it ends the fit.
_SETTLED = 1e-4
# Gauss–Newton steps of the edges with the shape held, and their largest step (px).
_HELD_ITERATIONS, MAX_EDGE_STEP_PX = 8, 0.5
# Profiles whose shape parameters enter the medians: about SHAPE_PROFILES of those the flat
# model fitted (evenly spread), at least MIN_SHAPE_PROFILES.
SHAPE_PROFILES, MIN_SHAPE_PROFILES = 24, 12
# The shape at a profile is the median over this many fitted profiles about it (of the
# SHAPE_PROFILES around the outline: about a quarter of it, a cap or a side).
SHAPE_WINDOW = 7
# The recovery from the edge (no flat part) is taken when it raises χ² by at most this much per
# profile (one parameter's worth: 0.3-0.8 on exponential rims, 0.4-2.0 on a 2 px flat rim, 50
# and more on wider ones, in the camera-like renders of docs/drop_analysis.md).
FLAT_PART_CHI2 = 1.0
# The rim's slope is freed when it lowers χ² by more than this per profile per parameter it
# adds (on those renders: 4-7 on ramps; 0.2-1.4 on flat and exponential rims, 1.4-3 on thick).
RAMP_CHI2 = 2.0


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


def _basis(nl: np.ndarray, t: np.ndarray, *, slope: bool = False, params: bool = False):
    """The model's columns ``(m, n_t, 4)`` for the levels ``B, D, C, s`` (module docstring) at
    nonlinear parameters ``nl = (e, w, λ, σ)`` ``(m, 4)``; with ``slope``, also their
    derivatives along ``x = e − t`` (exact: ``∂Q/∂x = S``, ``∂R/∂x = F′(x + ½) − F′(x − ½)``,
    ``F′(u) = exp(σ²/2λ² − u/λ) Φ(u/σ − σ/λ)``); with ``params`` instead, their derivatives
    ``(m, n_t, 4, 4)`` over ``e, w, λ, σ`` (:func:`_param_derivatives`)."""
    from scipy.special import log_ndtr, ndtr  # lazy: scipy is slow to import

    e, w, lam, sig = (nl[:, k : k + 1] for k in range(4))
    x = e - t[None, :]

    def step_ramp(u):
        hi, lo = (u + 0.5) / sig, (u - 0.5) / sig
        p_hi, p_lo, c_hi, c_lo = _pdf(hi), _pdf(lo), ndtr(hi), ndtr(lo)
        step = sig * (hi * c_hi + p_hi - lo * c_lo - p_lo)
        ramp = (
            0.5 * sig * sig * ((hi * hi + 1) * c_hi + hi * p_hi - (lo * lo + 1) * c_lo - lo * p_lo)
        )
        return step, ramp, hi, lo, c_hi - c_lo, (p_hi, p_lo, c_hi, c_lo)

    s0, q0, hi0, lo0, ds0, at0 = step_ramp(x)
    sw, qw, hi, lo, dsw, atw = step_ramp(x - w)
    a, r = 0.5 * (sig / lam) ** 2, sig / lam
    e_hi = np.exp(a - (x - w + 0.5) / lam + log_ndtr(hi - r))
    e_lo = np.exp(a - (x - w - 0.5) / lam + log_ndtr(lo - r))
    ex = e_hi - e_lo
    inner = sw - lam * dsw + lam * ex  # S(x − w) − R(x − w)
    cols = np.stack([1.0 - s0, s0 - inner, inner, q0 - qw - w * inner], axis=-1)
    d_inner = dsw - ex  # ∂S/∂x − ∂R/∂x
    if params:
        parts = (s0, q0, hi0, lo0, ds0, at0, sw, qw, hi, lo, dsw, atw, e_hi, e_lo, inner, d_inner)
        return cols, _param_derivatives(w, lam, sig, *parts)
    if not slope:
        return cols
    return cols, np.stack([-ds0, ds0 - d_inner, d_inner, s0 - sw - w * d_inner], axis=-1)


def _param_derivatives(w, lam, sig, s0, q0, hi0, lo0, ds0, at0, sw, qw, hi, lo, dsw, atw,
                       e_hi, e_lo, inner, d_inner):  # fmt: skip
    """``∂cols/∂(e, w, λ, σ)`` ``(m, n_t, 4, 4)`` from :func:`_basis`' pieces, in closed form:
    ``∂S/∂σ = φ(h₊) − φ(h₋)``, ``∂Q/∂σ = 2Q/σ − σ [h₊Ψ(h₊) − h₋Ψ(h₋)]`` (``h± = (u ± ½)/σ``,
    ``Ψ(h) = hΦ(h) + φ(h)``), ``∂S′/∂σ = −[h₊φ(h₊) − h₋φ(h₋)]/σ`` and, for ``E± = exp(σ²/2λ²
    − (u ± ½)/λ) Φ(h± − σ/λ)``, ``∂E/∂σ = E σ/λ² − φ(h)(h/σ + 1/λ)``, ``∂E/∂λ = E (h σ/λ² −
    σ²/λ³) + φ(h) σ/λ²`` (``exp(σ²/2λ² − (u ± ½)/λ) φ(h± − σ/λ) = φ(h±)``)."""

    def d_sigma(step, ramp, h_p, h_m, at):
        p_p, p_m, c_p, c_m = at
        d_step = p_p - p_m
        d_ramp = 2 * ramp / sig - sig * (h_p * (h_p * c_p + p_p) - h_m * (h_m * c_m + p_m))
        return d_step, d_ramp, -(h_p * p_p - h_m * p_m) / sig

    ds0_s, dq0_s, _ = d_sigma(s0, q0, hi0, lo0, at0)
    dsw_s, dqw_s, ddsw_s = d_sigma(sw, qw, hi, lo, atw)
    p_hi, p_lo = atw[0], atw[1]
    lam2 = lam * lam
    de_s = (e_hi - e_lo) * sig / lam2 - p_hi * (hi / sig + 1 / lam) + p_lo * (lo / sig + 1 / lam)
    de_l = e_hi * (hi * sig / lam2 - sig * sig / (lam2 * lam)) + p_hi * sig / lam2
    de_l -= e_lo * (lo * sig / lam2 - sig * sig / (lam2 * lam)) + p_lo * sig / lam2
    di_s = dsw_s - lam * ddsw_s + lam * de_s
    di_l = -dsw + (e_hi - e_lo) + lam * de_l
    zero = np.zeros_like(s0)
    d_e = [-ds0, ds0 - d_inner, d_inner, s0 - sw - w * d_inner]
    d_w = [zero, d_inner, -d_inner, sw - inner + w * d_inner]
    d_l = [zero, -di_l, di_l, -w * di_l]
    d_s = [-ds0_s, ds0_s - di_s, di_s, dq0_s - dqw_s - w * di_s]
    return np.stack([np.stack(d, axis=-1) for d in (d_e, d_w, d_l, d_s)], axis=-1)


def _project(nl, t, vals, wts, *, slope: bool = False, ramp: bool = True):
    """The levels ``(m, 4)`` in closed form at ``nl`` (weighted least squares, a small ridge
    for a slope the rim's width does not show), the weighted residuals ``(m, n_t)`` and, with
    ``slope``, the model's derivative along ``x`` with those levels held; without ``ramp``, the
    rim's slope ``s`` is held at 0 (its column left out)."""
    out = _basis(nl, t, slope=slope)
    cols, dcols = out if slope else (out, None)
    if not ramp:
        cols = cols * _NO_RAMP
    basis = cols * wts[..., None]
    target = vals * wts
    ata = np.matmul(basis.transpose(0, 2, 1), basis)
    ridge = _RIDGE * np.einsum("mjj->m", ata) + 1e-300
    ata += ridge[:, None, None] * np.eye(4)
    atb = np.matmul(basis.transpose(0, 2, 1), target[..., None])
    levels = np.linalg.solve(ata, atb)[..., 0]
    resid = target - np.matmul(basis, levels[..., None])[..., 0]
    if not slope:
        return levels, resid
    return levels, resid, np.matmul(dcols, levels[..., None])[..., 0] * wts


def _full(levels: np.ndarray, nl: np.ndarray) -> np.ndarray:
    """``(m, 8)`` parameters in :data:`RIM_PARAMS` order."""
    out = np.empty((nl.shape[0], len(RIM_PARAMS)))
    out[:, _LEVELS], out[:, 3:7] = levels, nl
    return out


def rim_model(params: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Model values ``(m, n_t)`` of profiles ``(m, 8)`` parameters (:data:`RIM_PARAMS`)."""
    cols = _basis(params[:, 3:7], t)
    return np.matmul(cols, params[:, _LEVELS][..., None])[..., 0]


def _project_jac(nl, ks, t, vals, wts, ramp):
    """:func:`_project`'s levels and residuals at ``nl``, and the projected residuals' Jacobian
    ``(m, n_t, len(ks))`` over the parameters ``ks``, in closed form (Golub–Pereyra: with ``B``
    the weighted columns, ``c`` the levels, ``N = BᵀB`` plus the ridge and ``dB`` a parameter's
    derivative, ``∂r = −(1 − B N⁻¹Bᵀ) dB c − B N⁻¹ dBᵀ r``)."""
    cols, d = _basis(nl, t, params=True)
    keep = np.ones(4) if ramp else _NO_RAMP
    basis = cols * (keep * wts[..., None])
    d_b = d[..., ks] * (keep[:, None] * wts[..., None, None])  # (m, n_t, 4, k)
    target = vals * wts
    ata = np.matmul(basis.transpose(0, 2, 1), basis)
    ata += (_RIDGE * np.einsum("mjj->m", ata) + 1e-300)[:, None, None] * np.eye(4)
    levels = np.linalg.solve(ata, np.matmul(basis.transpose(0, 2, 1), target[..., None]))[..., 0]
    r = target - np.matmul(basis, levels[..., None])[..., 0]
    v = np.einsum("mnlk,ml->mnk", d_b, levels)
    rhs = np.matmul(basis.transpose(0, 2, 1), v) - np.einsum("mnlk,mn->mlk", d_b, r)
    return levels, r, np.matmul(basis, np.linalg.solve(ata, rhs)) - v


def _lm(t, vals, wts, nl, free, ramp=True):
    """Batched Levenberg–Marquardt of the projected residuals over the ``free`` ones of
    ``nl = (e, w, λ, σ)`` (:func:`_project_jac`; ``ramp``: the slope ``s`` free too); the
    parameters and the weighted sum of squares per profile; ``free`` ``(4,)``, or ``(m, 4)``
    per profile (several fits in one batch: a held parameter's Jacobian column is 0)."""
    m = nl.shape[0]
    free = np.broadcast_to(free, (m, 4))
    ks = np.nonzero(free.any(axis=0))[0]
    lo, hi = _LO.copy(), _HI.copy()
    lo[0], hi[0] = t[0], t[-1]
    levels, r, jac = _project_jac(nl, ks, t, vals, wts, ramp)
    jac *= free[:, None, ks]
    cost = (r**2).sum(axis=1)
    damping = np.full(m, 1e-3)
    active = np.ones(m, bool)
    for _ in range(_ITERATIONS):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        jtj = np.matmul(jac[idx].transpose(0, 2, 1), jac[idx])
        g = -np.matmul(jac[idx].transpose(0, 2, 1), r[idx, :, None])[..., 0]
        diag = np.einsum("mjj->mj", jtj)
        a = jtj + (damping[idx, None] * (diag + 1e-12))[:, :, None] * np.eye(ks.size)
        try:
            delta = np.linalg.solve(a, g[..., None])[..., 0]
        except np.linalg.LinAlgError:
            break
        trial = nl[idx].copy()
        trial[:, ks] = np.clip(trial[:, ks] + delta, lo[ks], hi[ks])
        # the Jacobian at the trial too: a step taken is where the next one starts from
        lev_t, r_t, jac_t = _project_jac(trial, ks, t, vals[idx], wts[idx], ramp)
        jac_t *= free[idx][:, None, ks]
        cost_t = (r_t**2).sum(axis=1)
        better = cost_t < cost[idx]
        settled = better & (cost[idx] - cost_t < _SETTLED * cost_t)
        bi = idx[better]
        nl[bi], levels[bi], r[bi], jac[bi], cost[bi] = (
            trial[better], lev_t[better], r_t[better], jac_t[better], cost_t[better])  # fmt: skip
        damping[idx] = np.where(better, damping[idx] * 0.3, damping[idx] * 10.0)
        de = np.abs(delta[:, 0]) if ks[0] == 0 else np.zeros(idx.size)
        done = (better & (de < _TOLERANCE_PX)) | settled | (damping[idx] > _GIVE_UP)
        active[idx[done]] = False
    return _full(levels, nl), cost


def _flat_result(start: np.ndarray) -> np.ndarray:
    m = start.shape[0]
    return np.column_stack([start[:, :5], np.zeros(m), start[:, 5], np.zeros(m)])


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
        ``(m, 8)`` parameters (:data:`RIM_PARAMS`) and the rms residual per profile.
    """
    m = vals.shape[0]
    sub = np.nonzero(ok)[0]
    sub = sub[:: max(1, sub.size // SHAPE_PROFILES)]  # the shape's medians need no more
    if sub.size < MIN_SHAPE_PROFILES:
        return _flat_result(start), np.full(m, np.inf)
    fitted, ramp = _shape_fits(t, vals[sub], wts[sub], start[sub])
    good = np.isfinite(fitted).all(axis=1)
    if good.sum() < MIN_SHAPE_PROFILES:
        return _flat_result(start), np.full(m, np.inf)
    shape = _local_shape(sub[good], fitted[good][:, 4:7] * cos[sub][good, None], m)
    nl = np.column_stack([start[:, 3], shape / cos[:, None]])
    return _fit_held(t, vals, wts, nl, ramp)


def _local_shape(at: np.ndarray, shapes: np.ndarray, m: int) -> np.ndarray:
    """The rim's shape ``(w, λ, σ)`` along the normal at each of the ``m`` profiles (in order
    around the outline): the running median over :data:`SHAPE_WINDOW` fitted neighbours
    (``shapes`` at profiles ``at``), interpolated around the closed outline. The rim is not the
    same all around a real drop: across the axis it is seen magnified by ``n``, and its width
    follows the surface's curvature, so a cap's is narrower than a side's."""
    k = min(SHAPE_WINDOW, at.size) // 2
    ext = np.concatenate([shapes[-k:], shapes, shapes[:k]]) if k else shapes
    windows = np.lib.stride_tricks.sliding_window_view(ext, 2 * k + 1, axis=0)
    local = np.median(windows, axis=-1)
    return np.column_stack([np.interp(np.arange(m), at, local[:, j], period=m) for j in range(3)])


def _shape_fits(t, vals, wts, start):
    """The rim's shape on the profiles that set it: the simplest model that fits about as well
    as the richer ones. The recovery without a slope (``s = 0``, from the flat band's start and
    from a recovery at the edge), then with ``w = 0`` too (a recovery from the edge itself)
    instead when it raises χ² by at most :data:`FLAT_PART_CHI2` per profile, and the rim with
    its slope instead of either only when that lowers χ² by more than :data:`RAMP_CHI2` per
    profile per parameter it adds (the median profile's χ²: a few profiles a satellite or dust
    spoils do not choose for the outline). A flat part or a slope the blur hides trades against the
    edge and would bias the shape's median outward (a 1 px flat part, 0.15 px of edge, on
    exponential rims; a 4 px sloped part, 0.2 px). Returns the ``(m, 8)`` parameters and
    whether the slope is free."""
    e0, w0, s0 = start[:, 3], np.clip(start[:, 4], 0.0, None), start[:, 5]
    m = e0.size
    # the flat band's start and the recovery from the edge (w held at 0), in one batch
    starts = np.vstack([np.column_stack([e0, w0, 0.3 + 0 * e0, s0]),
                        np.column_stack([e0, 0 * e0, 2 + 0 * e0, s0])])  # fmt: skip
    free = np.ones((2 * m, 4), bool)
    free[m:, 1] = False
    both, costs = _lm(t, np.vstack([vals, vals]), np.vstack([wts, wts]), starts, free, False)
    flat, cost, no_flat, cost_0 = both[:m], costs[:m], both[m:], costs[m:]
    free = np.ones(4, bool)
    better = cost_0 < cost  # the richer model stuck where the simpler one fits better
    flat[better], cost[better] = no_flat[better], cost_0[better]
    sloped, cost_s = _lm(t, vals, wts, flat[:, 3:7].copy(), free, True)
    dof = np.maximum(wts.sum(axis=1) - len(RIM_PARAMS), 1)
    ok = np.isfinite(cost) & np.isfinite(cost_0) & np.isfinite(cost_s)
    if not ok.any():
        return flat, False
    var = float(np.sum(cost_s[ok]) / np.sum(dof[ok]))

    def extra(c_simple, c_rich):  # χ² the simpler model adds: the median profile's
        return float(np.median(c_simple[ok] - c_rich[ok])) / max(var, 1e-300)

    simple, c_simple, k = (no_flat, cost_0, 2) if extra(cost_0, cost) <= FLAT_PART_CHI2 else (
        flat, cost, 1)  # fmt: skip
    if extra(c_simple, cost_s) > RAMP_CHI2 * k:
        return sloped, True
    return simple, False


def _fit_held(t, vals, wts, nl, ramp):
    """The edges with the shape held: the levels by linear least squares at each ``e``, ``e``
    by damped Gauss–Newton steps on the projected residuals, the model's exact derivative along
    ``x`` with the levels held (Kaufman's variable projection). A profile is done when a step
    fails (the next would be the same) or moves its edge by less than :data:`_TOLERANCE_PX`."""
    levels, r, dr = _project(nl, t, vals, wts, slope=True, ramp=ramp)
    cost = (r**2).sum(axis=1)
    active = np.arange(nl.shape[0])
    for _ in range(_HELD_ITERATIONS):
        if active.size == 0:
            break
        # r = target − model, ∂r/∂e = −∂model/∂x
        step = (dr[active] * r[active]).sum(axis=1)
        step /= np.maximum((dr[active] ** 2).sum(axis=1), 1e-30)
        trial = nl[active].copy()
        trial[:, 0] += np.clip(step, -MAX_EDGE_STEP_PX, MAX_EDGE_STEP_PX)
        lev_t, r_t, dr_t = _project(trial, t, vals[active], wts[active], slope=True, ramp=ramp)
        cost_t = (r_t**2).sum(axis=1)
        better = cost_t < cost[active]
        bi = active[better]
        nl[bi], levels[bi], r[bi], dr[bi], cost[bi] = (
            trial[better], lev_t[better], r_t[better], dr_t[better], cost_t[better])  # fmt: skip
        active = active[better & (np.abs(step) >= _TOLERANCE_PX)]
    return _full(levels, nl), np.sqrt(cost / np.maximum(wts.sum(axis=1) - 4 - ramp, 1))
