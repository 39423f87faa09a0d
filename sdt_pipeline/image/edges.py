"""The bead's sub-pixel edge points: a projection-aware edge model fitted on profiles.

Why a model fit and not an iso-line: the bead's image is a projection. Its intensity is
proportional to the path length through it, which near the silhouette at inward distance ``u``
is ``t(u) ∝ sqrt(u (2ρ − u))`` (``ρ``: half the chord of the bead along the profile, at most its
half width across the axis: exact across the axis, and along it for hemispherical caps), then
blurred by the PSF. A half-maximum iso-line therefore sits ~13 % of the radius inside the true
edge. Each edge profile (a row or a column of pixels
across the edge, whichever is closer to the edge normal) is fitted with::

    I(t) = B + A · [t ∝ sqrt(u (2ρ − u))] ⊗ Gaussian(σ),    u = e − t

whose blurred square-root edge is tabulated once (``Φ_k``: :mod:`~sdt_pipeline.image.edge_model`),
leaving four parameters per profile: the edge position ``e`` (sub-pixel), the blur ``σ`` (the
PSF, widened where the edge is oblique to the profile), the brightness ``A`` and the local
background ``B`` (the glow varies over hundreds of pixels: a sloped background would only trade
off against the edge). They are fitted for all profiles at once: ``B, A`` in closed form at each
``(e, σ)`` (variable projection), ``e, σ`` by damped Newton steps on that reduced cost, with
analytic first and second derivatives.

Points are ``(row, col)`` full-resolution pixels, pixel centres at integers; heights across the
capillary axis are apparent (magnified by the refractive index), see :mod:`sdt_pipeline.image.axis`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sdt_pipeline.image.edge_model import blurred_edge, pixel_edge_terms
from sdt_pipeline.image.profiles import across_half_chord, profile_chords, profile_lines
from sdt_pipeline.image.segment import OUTLINE_LEVEL, Segmentation

__all__ = [
    "EdgeFit",
    "EdgeProfiles",
    "blurred_edge",
    "fit_edges",
    "sample_and_fit",
]

# --- edge profiles ----------------------------------------------------------------------------

# Profile extent outside the coarse edge (px): covers the blur (a few σ) and the coarse outline's
# error (about half a coarse pixel), leaving background on the far side for B0, B1.
PROFILE_OUT_PX = 16
# Largest profile extent inside the coarse edge (px); also limited to half the local chord so the
# second-order expansion of the thickness holds.
PROFILE_IN_MAX_PX = 24
PROFILE_IN_MIN_PX = 6
# Bounds of the fitted Gaussian blur (px; the pixel's own width is modelled apart): below, the
# fit would be blind to it; above, it is no edge. X_MAX covers the longest profile over the
# smallest blur.
SIGMA_MIN_PX, SIGMA_MAX_PX, SIGMA_START_PX = 0.15, 12.0, 1.5
LM_ITERATIONS = 10
# After this many steps the fit stops once no more than LM_TAIL_FRACTION of the profiles are
# still moving: a step costs about as much for a handful of profiles as for all of them, and
# those few keep their last accepted point (as at LM_ITERATIONS), a small fraction of the
# points and each within a step of its optimum.
LM_TAIL_STEPS, LM_TAIL_FRACTION = 3, 0.02
# The fit starts this many blur widths outside the profile's low-level crossing (the
# blurred square-root edge reaches OUTLINE_LEVEL of its rise about there).
START_SHIFT_SIGMA = 0.5
# A profile's fit has converged when its edge moves less than this (px; far below the scatter
# of the edge points, ~0.05 px), or has stalled when its damping exceeds LM_GIVE_UP.
LM_TOLERANCE_PX, LM_GIVE_UP, LM_START_DAMPING = 5e-3, 1e6, 1e-3
# The damping's factor after a step that lowered the cost, and after one that did not; then it
# is at least LM_REJECT_DAMPING (the quadratic model failed there: a barely damped step would
# fail again).
LM_DAMPING_DOWN, LM_DAMPING_UP, LM_REJECT_DAMPING = 0.3, 10.0, 1.0
# The largest step of a fit iteration: in the edge (px), and in the blur (the factors it may
# grow or shrink by: from the start, sharp edges reach SIGMA_MIN_PX in two steps).
MAX_STEP_PX, MAX_SIGMA_GROWTH, MAX_SIGMA_SHRINK = 1.0, 2.0, 4.0
# Re-centring passes for profiles whose edge is off their window.
RECENTRE_PASSES = 2
# An edge fitted closer than this (px) to an end of its window is fitted again, re-centred.
EDGE_MARGIN_PX = 4
# A profile needs data on this fraction of its window (the rest: off the frame or saturated).
MIN_PROFILE_FILL = 0.6
# A profile whose rms residual exceeds this multiple of the median one is rejected (dust, a wall
# reflection or a neighbour crossing it).
RESIDUAL_REJECT_FACTOR = 3.0


@dataclass(frozen=True)
class EdgeProfiles:
    """Every edge profile of a fit and what was fitted on it: where another fit of the same
    frame starts (e.g. a drop's second pass with its own thickness scale,
    :func:`~sdt_pipeline.drop.edges.fit_projection_edges`).

    Attributes
    ----------
    base_rc, direction_rc : ndarray of int, shape (M, 2)
        Each profile's base pixel (after re-centring) and outward unit step.
    params : ndarray of float32, shape (M, 4)
        Fitted ``B, A, e, σ`` (``e`` from the base along the direction, px).
    kept : ndarray of bool, shape (M,)
        Profiles whose edge point was kept.
    fitted : ndarray of bool, shape (M,)
        Profiles whose fit succeeded (kept, or dropped only for an outlier residual).
    rho_px : ndarray, shape (M,), optional
        The half chord ``ρ`` of the model's path length along each profile (px).
    """

    base_rc: np.ndarray
    direction_rc: np.ndarray
    params: np.ndarray
    kept: np.ndarray
    fitted: np.ndarray
    rho_px: np.ndarray | None = None

    def start(self, direction_rc: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``(base_rc, init)`` for a fit of the same profiles (``direction_rc`` as laid out):
        these bases and the fitted profiles' parameters (NaN rows: fitted afresh); None when
        the profiles are not the same."""
        if direction_rc.shape != self.direction_rc.shape:
            return None
        if not np.array_equal(direction_rc, self.direction_rc):
            return None
        return self.base_rc.copy(), np.where(self.fitted[:, None], self.params, np.nan)


@dataclass(frozen=True)
class EdgeFit:
    """Sub-pixel edge points of the bead.

    Attributes
    ----------
    boundary_px_rc : ndarray, shape (N, 2)
        Edge points, ``(row, col)`` full-resolution pixels (apparent across the axis).
    normal_rc : ndarray, shape (N, 2)
        Outward unit normals of the coarse outline at the points (``(row, col)`` components).
    sigma_px : ndarray, shape (N,)
        Fitted blur along each profile.
    residual : ndarray, shape (N,)
        Rms residual of each profile fit (frame units).
    saturated_fraction : float
        Fraction of profile samples at the sensor ceiling (excluded from the fits).
    n_rejected : int
        Profiles dropped (fit failed, outside the frame, outlier residual).
    profiles : EdgeProfiles or None
        All the profiles and their fits.
    saturation : float or None
        The sensor ceiling whose samples the fits left out (None: none).
    """

    boundary_px_rc: np.ndarray
    normal_rc: np.ndarray
    sigma_px: np.ndarray
    residual: np.ndarray
    saturated_fraction: float
    n_rejected: int
    profiles: EdgeProfiles | None = None
    saturation: float | None = None

    def moved(self, shift_rc) -> EdgeFit:
        """The same fit with its points and profiles moved by ``shift_rc`` (px): a region
        of interest's fit in the whole frame's pixels."""
        shift = np.asarray(shift_rc)
        profiles = self.profiles
        if profiles is not None:
            profiles = replace(profiles, base_rc=profiles.base_rc + shift.astype(int))
        return replace(self, boundary_px_rc=self.boundary_px_rc + shift, profiles=profiles)


def fit_edges(
    image: np.ndarray,
    seg: Segmentation,
    *,
    saturation: float | None = None,
    axis_angle_rad: float | None = None,
) -> EdgeFit:
    """Fit the blurred projected-thickness edge on profiles all around the bead.

    :data:`N_PROFILES` points are spread along the coarse outline (evenly in arc length plus
    turning angle); through each, the row or column of pixels closest to the outline's normal
    is the profile. Its thickness scale ``ρ`` is half the mask's chord along it, but (given the
    axis) at most half its widest chord across the axis
    (:func:`~sdt_pipeline.image.profiles.across_half_chord`):
    along the axis, at the poles, the thickness saturates within about the bead's radius
    (exactly so for hemispherical caps; a spheroid's half length holds only for a spheroid).
    With the half length, the model misfits the poles once the window reaches that far in
    (coarse pixels: ~20 px across the bead's radius), and their profiles were dropped as
    outliers in residual, cutting the poles short. Profiles whose fitted edge falls near an end
    of their window are re-centred on it and fitted again (:data:`RECENTRE_PASSES`); outliers in
    residual are dropped.

    Parameters
    ----------
    image : ndarray
        The full-resolution 2-D ``(row, col)`` frame (any numeric dtype).
    seg : Segmentation
        The bead found by :func:`sdt_pipeline.image.segment.segment_bead` (``found`` must be true).
    saturation : float, keyword-only, optional
        Sensor ceiling; samples at or above it are left out of the fits.
    axis_angle_rad : float, keyword-only, optional
        The bead's axis from the column direction (positive toward increasing row): caps the
        thickness scale of the profiles along it (None: half their chord, as for a spheroid).

    Returns
    -------
    EdgeFit
    """
    normal, base, direction, along_row = profile_lines(seg)
    cap = np.inf if axis_angle_rad is None else across_half_chord(seg, axis_angle_rad)
    rho = np.maximum(
        np.minimum(profile_chords(seg, base, along_row) / 2.0, cap),
        2.0 * PROFILE_IN_MIN_PX,
    )
    w_in = np.clip(rho / 2.0, PROFILE_IN_MIN_PX, PROFILE_IN_MAX_PX)

    params, resid, ok, start, n_sat, n_valid = _fit_window(
        image, base, direction, rho, w_in, saturation
    )
    # profiles whose edge lies near an end of the window (or beyond it: the coarse outline cuts
    # sharp poles short) are re-centred on their edge (or their level crossing) and fitted again
    for _ in range(RECENTRE_PASSES):
        e = params[:, 2].astype(float)
        redo = ~ok | (e > PROFILE_OUT_PX - EDGE_MARGIN_PX) | (e < -w_in + EDGE_MARGIN_PX)
        if not redo.any():
            break
        shift = np.rint(np.where(ok, e, start)[redo]).astype(int)
        base2 = base[redo] + direction[redo] * shift[:, None]
        p2, r2, ok2, st2, _, _ = _fit_window(
            image, base2, direction[redo], rho[redo], w_in[redo], saturation
        )
        idx = np.nonzero(redo)[0]
        base[idx], params[idx], resid[idx], ok[idx], start[idx] = base2, p2, r2, ok2, st2
    fitted = ok.copy()
    if ok.any():
        ok &= resid <= RESIDUAL_REJECT_FACTOR * np.median(resid[ok])
    e, sigma = params[:, 2].astype(float), params[:, 3].astype(float)
    boundary = base + direction * e[:, None]
    return EdgeFit(
        boundary_px_rc=boundary[ok],
        normal_rc=normal[ok],
        sigma_px=sigma[ok],
        residual=resid[ok],
        saturated_fraction=n_sat / max(n_valid, 1),
        n_rejected=int((~ok).sum()),
        profiles=EdgeProfiles(base, direction, params, ok, fitted, rho),
        saturation=saturation,
    )


def sample_and_fit(image, base, direction, rho, w_in, saturation, init=None):
    """Sample the profiles and fit them (from ``init``, see :func:`_fit_window`): ``(e, sigma,
    resid, ok, start, n_sat, n_valid)``."""
    params, resid, ok, start, n_sat, n_valid = _fit_window(
        image, base, direction, rho, w_in, saturation, init
    )
    e, sigma = params[:, 2].astype(float), params[:, 3].astype(float)
    return e, sigma, resid, ok, start, n_sat, n_valid


def _fit_window(image, base, direction, rho, w_in, saturation, init=None):
    """Sample the profiles (integer pixels along a row or column) and fit them, from ``init``
    (``(M, 4)`` ``B, A, e, σ``; rows with NaN, or no ``init``: from the level crossing):
    ``(params, resid, ok, start, n_sat, n_valid)``."""
    # t: position along the profile, outward, 0 at the base point
    t = np.arange(-PROFILE_IN_MAX_PX, PROFILE_OUT_PX + 1)
    rows = base[:, :1] + direction[:, :1] * t[None, :]
    cols = base[:, 1:] + direction[:, 1:] * t[None, :]
    inside = (rows >= 0) & (rows < image.shape[0]) & (cols >= 0) & (cols < image.shape[1])
    vals = image[np.clip(rows, 0, image.shape[0] - 1), np.clip(cols, 0, image.shape[1] - 1)]
    # single precision throughout the fit: enough for 1e-4 px, and twice as fast
    vals = vals.astype(np.float32)
    wts = (inside & (t[None, :] >= -w_in[:, None])).astype(np.float32)
    n_valid = float(wts.sum())
    n_sat = 0.0
    if saturation is not None:
        sat = vals >= saturation
        n_sat = float((sat & (wts > 0)).sum())
        wts[sat] = 0.0
    t = t.astype(np.float32)
    start = _crossing_start(t, vals, wts)
    params, resid, ok = _fit_profiles(t, vals, wts, rho.astype(np.float32), start, init)
    e, resid = params[:, 2].astype(float), resid.astype(float)
    # the edge must lie well within the profile, on enough data
    ok &= (e > -w_in + 2) & (e < PROFILE_OUT_PX - 3)
    ok &= wts.sum(axis=1) > MIN_PROFILE_FILL * (w_in + PROFILE_OUT_PX)
    return params, resid, ok, start, n_sat, n_valid


def _fit_profiles(t, vals, wts, rho, start, init=None):
    """Batched damped Newton fit of ``B + A h(e − t; σ, ρ)`` on each row of ``vals``:
    ``(params, resid, ok)``.

    Variable projection: ``B, A`` enter linearly, so they are solved in closed form at each
    ``(e, σ)`` and the steps are taken on ``e, σ`` alone, with the exact Hessian of that
    reduced cost where it is positive definite (else its Gauss–Newton part), damped
    Levenberg–Marquardt style within a trust region. The start is ``init`` where given (rows
    without NaN: another fit of the same profiles), else where the profile crosses
    :data:`OUTLINE_LEVEL` of its rise, moved outward by :data:`START_SHIFT_SIGMA` blur widths
    (the cost is flat in ``e`` far from the edge).
    """
    m = vals.shape[0]
    given = np.zeros(m, bool) if init is None else np.isfinite(init).all(axis=1)
    e = start + START_SHIFT_SIGMA * SIGMA_START_PX
    sigma = np.full(m, SIGMA_START_PX)
    if given.any():  # another fit's edge and blur where it has them
        e[given], sigma[given] = init[given, 2], init[given, 3]
    data = _ProfileData(t, vals, wts, rho)
    # the profiles still fitted (idx) and their state, by rows: e, σ, damping, solve()'s rows
    state = np.concatenate([[e, sigma, np.full(m, LM_START_DAMPING)], data.solve(None, e, sigma)])
    idx = np.arange(m)
    final = np.empty((_COST + 1, m))  # the first rows of the state of the profiles done
    for step in range(LM_ITERATIONS):
        de, ds, limited = _damped_step(state)
        e_t = np.clip(state[0] + de, t[0], t[-1])
        s_t = np.clip(state[1] + ds, SIGMA_MIN_PX, SIGMA_MAX_PX)
        # a step below the tolerance: converged, the step taken (a Newton step's own error is
        # about its square); or stalled
        done = (np.abs(de) < LM_TOLERANCE_PX) & ~limited | (state[_DAMPING] > LM_GIVE_UP)
        if done.any():
            final[:, idx[done]] = np.concatenate(
                [[e_t[done], s_t[done]], state[2 : _COST + 1, done]]
            )
            keep = ~done
            state, idx, e_t, s_t = state[:, keep], idx[keep], e_t[keep], s_t[keep]
            if idx.size == 0:
                break
        if step >= LM_TAIL_STEPS and idx.size <= LM_TAIL_FRACTION * m:
            break
        trial = data.solve(None if idx.size == m else idx, e_t, s_t)
        better = trial[_COST - 3] < state[_COST]
        state[0], state[1] = (
            np.where(better, e_t, state[0]),
            np.where(better, s_t, state[1]),
        )
        state[3:] = np.where(better, trial, state[3:])
        lam = state[_DAMPING]
        state[_DAMPING] = np.where(
            better,
            lam * LM_DAMPING_DOWN,
            np.maximum(lam * LM_DAMPING_UP, LM_REJECT_DAMPING),
        )
    final[:, idx] = state[: _COST + 1]  # out of iterations, or the tail
    params = final[[3, 4, 0, 1]].T.astype(vals.dtype)  # B, A, e, σ
    resid = np.sqrt(np.maximum(final[_COST], 0.0) / np.maximum(data.sw - 4, 1))
    ok = np.isfinite(params).all(axis=1) & (params[:, 1] > 0)
    return params, resid, ok


# Rows of a fit's state (_fit_profiles): e, σ, the damping, then _ProfileData.solve's: B, A, the
# cost, the gradient (2), the Gauss–Newton matrix (3: ee, eσ, σσ) and the Hessian (3).
_DAMPING, _COST, _GAUSS_NEWTON, _HESSIAN = 2, 5, slice(8, 11), slice(11, 14)


def _damped_step(state):
    """The damped Newton step ``(Δe, Δσ)`` of a fit's state (see :func:`_fit_profiles`), in
    ``e`` alone where ``σ`` sits at a bound it would cross, and whether the trust region cut
    it."""
    sigma, lam = state[1], state[_DAMPING]
    g_e, g_s = state[_COST + 1 : _COST + 3]
    h_ee, h_es, h_ss = state[_HESSIAN]
    newton = (h_ee > 0) & (h_ss > 0) & (h_ee * h_ss > h_es * h_es)
    m_ee, m_es, m_ss = np.where(newton, state[_HESSIAN], state[_GAUSS_NEWTON])
    d_ee, d_ss = m_ee * (1 + lam) + 1e-12, m_ss * (1 + lam) + 1e-12
    det = d_ee * d_ss - m_es * m_es
    de = (d_ss * g_e - m_es * g_s) / det
    ds = (d_ee * g_s - m_es * g_e) / det
    pinned = np.where(ds < 0, sigma <= SIGMA_MIN_PX, sigma >= SIGMA_MAX_PX)
    de = np.where(pinned, g_e / d_ee, de)
    ds = np.where(pinned, 0.0, ds)
    # a trust region: the quadratic model is poor farther out (the cost in σ is far from
    # quadratic for sharp edges), and a step there would only be rejected
    room = sigma * np.where(ds > 0, MAX_SIGMA_GROWTH - 1, 1 - 1 / MAX_SIGMA_SHRINK)
    over = np.maximum(np.abs(de) * (1 / MAX_STEP_PX), np.abs(ds) / room)
    scale = 1 / np.maximum(over, 1)
    return de * scale, ds * scale, over > 1


class _ProfileData:
    """The profiles of a fit, with what the linear solve and the steps reuse."""

    def __init__(self, t, vals, wts, rho):
        self.n = vals.shape[1]
        self.u_first = -t[0]  # e − t at the first sample, less e
        self.vals, self.wts, self.rho = vals, wts, rho
        self.sw = wts.sum(axis=1, dtype=np.float64)
        self.sw_safe = np.maximum(self.sw, 1)  # a profile without data: all its sums are 0
        self.vm = (wts * vals).sum(axis=1, dtype=np.float64) / self.sw_safe
        self.vc = (vals - self.vm[:, None].astype(vals.dtype)) * wts  # centred, weighted

    def solve(self, rows, e, sigma):
        """At ``(e, σ)`` of the profiles ``rows`` (None: all): ``B, A``, the cost, and half the
        reduced cost's descent gradient, Gauss–Newton matrix and Hessian in ``e, σ``
        (``g_e, g_s, n_ee, n_es, n_ss, h_ee, h_es, h_ss``), ``(11, k)``."""
        rows = slice(None) if rows is None else rows
        e32, sigma32 = e.astype(np.float32), sigma.astype(np.float32)
        model, at, x = pixel_edge_terms(
            e32 + self.u_first, sigma32, self.rho[rows], self.n, second=True
        )
        h = model[:, 0]
        w, vc, sw = self.wts[rows], self.vc[rows], self.sw_safe[rows]

        def dot(a, b):  # in double precision: the cost decides the steps to the last digits
            return np.einsum("mj,mj->m", a, b, dtype=np.float64)

        hm = dot(w, h) / sw
        hc = (h - hm[:, None].astype(h.dtype)) * w  # centred on the weighted mean
        s_hh = np.maximum(dot(hc, hc), 1e-12)
        amp = dot(hc, vc) / s_hh
        r = vc - amp[:, None].astype(h.dtype) * hc  # weighted residuals
        cost = dot(r, r)
        base = self.vm[rows] - amp * hm
        # the products the steps need, at once: ∂h/∂u, ∂h/∂σ against w, hc, r, w ∂h/∂u,
        # w ∂h/∂σ (the weights are 0 or 1)
        jac = model[:, 1:3] * w[:, None, :]
        prod = np.matmul(model[:, 1:3], np.stack([w, hc, r, jac[:, 0], jac[:, 1]], axis=-1))
        (me, pe, re, c_ee, c_es), (ms, ps, rs, _, c_ss) = prod[:, 0].T, prod[:, 1].T
        c_ee, c_es, c_ss = c_ee - me * me / sw, c_es - me * ms / sw, c_ss - ms * ms / sw
        a2 = amp * amp
        # ∂(model)/∂e = A ∂h/∂u; the Jacobian projected off the span of 1 and h (Kaufman)
        gauss_newton = (
            a2 * (c_ee - pe * pe / s_hh),
            a2 * (c_es - pe * ps / s_hh),
            a2 * (c_ss - ps * ps / s_hh),
        )
        # the exact Hessian adds the terms in the residuals (those of B, A's own change too)
        r_ee, r_es, r_ss = _residual_curvature(r, at, x, sigma32)
        qe, qs = re - amp * pe, rs - amp * ps
        hessian = (
            a2 * c_ee - qe * qe / s_hh - amp * r_ee,
            a2 * c_es - qe * qs / s_hh - amp * r_es,
            a2 * c_ss - qs * qs / s_hh - amp * r_ss,
        )
        return np.stack([base, amp, cost, amp * re, amp * rs, *gauss_newton, *hessian])


def _residual_curvature(r, at, x, sigma):
    """``Σ r ∂²h/∂u²``, ``Σ r ∂²h/∂u∂σ``, ``Σ r ∂²h/∂σ²`` of each profile, by parts over
    the pixel boundaries (:func:`~sdt_pipeline.image.edge_model.pixel_edge_terms`): with
    ``d`` the residuals' differences there and ``S, Q₁, Q₂`` the boundary terms, ``∂²/∂u² ↔
    S/σ``, ``∂²/∂u∂σ ↔ Q₁ − x S/σ``, ``∂²/∂σ² ↔ Q₂ − x Q₁ + x² S/σ``."""
    d = np.zeros((r.shape[0], r.shape[1] + 1), dtype=r.dtype)
    d[:, :-1] = r
    d[:, 1:] -= r
    dx = d * x
    sums = np.matmul(np.stack([d, dx, dx * x], axis=1), at[:, 2:5].transpose(0, 2, 1))
    inv_sigma = 1 / sigma.astype(np.float64)
    return (
        sums[:, 0, 0] * inv_sigma,
        sums[:, 0, 1] - sums[:, 1, 0] * inv_sigma,
        sums[:, 0, 2] - sums[:, 1, 1] + sums[:, 2, 0] * inv_sigma,
    )


def _crossing_start(t, vals, wts) -> np.ndarray:
    """Outermost position (along ``t``, outward) where each profile is above the outline level."""
    n_end = 4  # samples averaged at each end for the inner and outer levels
    w_out = wts[:, -n_end:]
    outer = (vals[:, -n_end:] * w_out).sum(axis=1) / np.maximum(w_out.sum(axis=1), 1)
    first_in = np.argmax(wts > 0, axis=1)
    idx = first_in[:, None] + np.arange(n_end)[None, :]
    inner = np.take_along_axis(vals, np.minimum(idx, vals.shape[1] - 1), axis=1).mean(axis=1)
    level = outer + OUTLINE_LEVEL * (inner - outer)
    above = (vals > level[:, None]) & (wts > 0)
    last = vals.shape[1] - 1 - np.argmax(above[:, ::-1], axis=1)
    last = np.where(above.any(axis=1), last, 0)
    nxt = np.minimum(last + 1, vals.shape[1] - 1)
    v0 = np.take_along_axis(vals, last[:, None], axis=1)[:, 0]
    v1 = np.take_along_axis(vals, nxt[:, None], axis=1)[:, 0]
    frac = np.clip((v0 - level) / np.where(v0 > v1, v0 - v1, 1.0), 0.0, 1.0)
    return t[last] + frac * (t[nxt] - t[last])
