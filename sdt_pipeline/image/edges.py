"""The bead's sub-pixel edge points: a projection-aware edge model fitted on profiles.

Why a model fit and not an iso-line: the bead's image is a projection. Its intensity is
proportional to the path length through it, which near the silhouette at inward distance ``u``
is ``t(u) ∝ sqrt(u (2ρ − u))`` (``ρ``: half the chord of the bead along the profile; exact for a
spheroid along rows and columns), then blurred by the PSF. A half-maximum iso-line therefore
sits ~13 % of the radius inside the true edge. Each edge profile (a row or a column of pixels
across the edge, whichever is closer to the edge normal) is fitted with::

    I(t) = B + A · [t ∝ sqrt(u (2ρ − u))] ⊗ Gaussian(σ),    u = e − t

whose blurred square-root edge is tabulated once (``Φ_k``: :mod:`~sdt_pipeline.image.edge_model`),
leaving four parameters per profile: the edge position ``e`` (sub-pixel), the blur ``σ`` (the
PSF, widened where the edge is oblique to the profile), the brightness ``A`` and the local
background ``B`` (the glow varies over hundreds of pixels: a sloped background would only trade
off against the edge). They are fitted for all profiles at once (batched Levenberg–Marquardt
with analytic derivatives).

Points are ``(row, col)`` full-resolution pixels, pixel centres at integers; heights across the
capillary axis are apparent (magnified by the refractive index), see :mod:`sdt_pipeline.image.axis`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from sdt_pipeline.image.edge_model import blurred_edge
from sdt_pipeline.image.segment import OUTLINE_LEVEL, Segmentation, coarse_to_full

__all__ = ["EdgeFit", "EdgeProfiles", "blurred_edge", "fit_edges"]

# --- edge profiles ----------------------------------------------------------------------------

# Profile extent outside the coarse edge (px): covers the blur (a few σ) and the coarse outline's
# error (about half a coarse pixel), leaving background on the far side for B0, B1.
PROFILE_OUT_PX = 16
# Largest profile extent inside the coarse edge (px); also limited to half the local chord so the
# second-order expansion of the thickness holds.
PROFILE_IN_MAX_PX = 24
PROFILE_IN_MIN_PX = 6
# Number of edge profiles around the bead: ~one per 10-25 px of outline for a millimetre bead,
# half spread by arc length, half by turning angle (the caps get their share).
N_PROFILES = 160
# Fewer profiles for a small bead: at least this spacing (px) along its outline, and never fewer
# than MIN_PROFILES.
MIN_PROFILE_SPACING_PX, MIN_PROFILES = 2.0, 16
# Bounds of the fitted Gaussian blur (px; the pixel's own width is modelled apart): below, the
# fit would be blind to it; above, it is no edge. X_MAX covers the longest profile over the
# smallest blur.
SIGMA_MIN_PX, SIGMA_MAX_PX, SIGMA_START_PX = 0.15, 12.0, 1.5
LM_ITERATIONS = 10
# The fit starts this many blur widths outside the profile's low-level crossing (the
# blurred square-root edge reaches OUTLINE_LEVEL of its rise about there).
START_SHIFT_SIGMA = 0.5
# A profile's fit has converged when its edge moves less than this (px; far below the scatter
# of the edge points, ~0.05 px), or has stalled when its damping exceeds LM_GIVE_UP.
LM_TOLERANCE_PX, LM_GIVE_UP, LM_START_DAMPING = 5e-3, 1e6, 1e-3
# Outline smoothing (coarse px): removes the staircase of the mask's pixels; the turning angle
# that spreads the profiles is taken on a smoother copy still.
OUTLINE_SMOOTH_PX, TURNING_SMOOTH_PX = 5, 9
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
    :func:`~sdt_pipeline.image.drop_edges.fit_projection_edges`).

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
    """

    base_rc: np.ndarray
    direction_rc: np.ndarray
    params: np.ndarray
    kept: np.ndarray
    fitted: np.ndarray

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
    """

    boundary_px_rc: np.ndarray
    normal_rc: np.ndarray
    sigma_px: np.ndarray
    residual: np.ndarray
    saturated_fraction: float
    n_rejected: int
    profiles: EdgeProfiles | None = None


def _coarse_outline(seg: Segmentation) -> tuple[np.ndarray, np.ndarray]:
    """Outline points (full-res ``(row, col)``) and outward normals, spaced evenly in arc length
    plus turning angle (so that the sharp poles of a long bead get their share of points)."""
    contours, _ = cv2.findContours(
        seg.mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
    )
    pts = max(contours, key=len)[:, 0, ::-1].astype(float)  # (x, y) -> (row, col)
    # smooth the pixel staircase over a few coarse pixels, circularly
    k = OUTLINE_SMOOTH_PX
    ker = np.ones(k) / k
    ext = np.concatenate([pts[-k:], pts, pts[:k]])
    sm = np.column_stack([np.convolve(ext[:, i], ker, mode="same")[k:-k] for i in (0, 1)])
    closed = np.vstack([sm, sm[:1]])
    step = np.diff(closed, axis=0)
    seg_len = np.linalg.norm(step, axis=1)
    # turning from a more smoothed copy: the pixel staircase of a nearly straight side would
    # otherwise count as turning and draw points to whichever side happens to be stepped
    kt = TURNING_SMOOTH_PX
    ext = np.concatenate([step[-kt:], step, step[:kt]])
    smooth_step = np.column_stack(
        [np.convolve(ext[:, i], np.ones(kt) / kt, mode="same")[kt:-kt] for i in (0, 1)]
    )
    heading = np.unwrap(np.arctan2(smooth_step[:, 0], smooth_step[:, 1]))
    turn = np.abs(np.diff(heading, append=heading[:1] + (heading[-1] - heading[0])))
    perimeter = seg_len.sum()
    # one radian of turning counts as much as perimeter / 2π of arc length
    weight = seg_len + turn * perimeter / (2 * np.pi)
    param = np.concatenate([[0.0], np.cumsum(weight)])
    arc = np.concatenate([[0.0], np.cumsum(seg_len)])
    m = min(N_PROFILES, max(MIN_PROFILES, int(perimeter * seg.factor / MIN_PROFILE_SPACING_PX)))
    s = np.interp(np.linspace(0.0, param[-1], m, endpoint=False), param, arc)
    p = np.column_stack([np.interp(s, arc, closed[:, i]) for i in (0, 1)])
    tang = np.column_stack(
        [np.interp((s + 1.0) % arc[-1], arc, closed[:, i]) for i in (0, 1)]
    ) - np.column_stack([np.interp((s - 1.0) % arc[-1], arc, closed[:, i]) for i in (0, 1)])
    normal = np.column_stack([tang[:, 1], -tang[:, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12
    centre = p.mean(axis=0)
    if np.mean(np.sum((p - centre) * normal, axis=1)) < 0:
        normal = -normal
    # the outline runs through the centres of the mask's last pixels: move it to their outer side
    return coarse_to_full(p + 0.5 * normal, seg.factor), normal


def _chords(mask: np.ndarray, factor: int) -> tuple[np.ndarray, np.ndarray]:
    """Mask extent (full px) of each coarse row and each coarse column."""

    def extent(m):
        any_ = m.any(axis=1)
        first = np.argmax(m, axis=1)
        last = m.shape[1] - 1 - np.argmax(m[:, ::-1], axis=1)
        return np.where(any_, (last - first + 1) * factor, 0)

    return extent(mask), extent(mask.T)


def fit_edges(image: np.ndarray, seg: Segmentation, *, saturation: float | None = None) -> EdgeFit:
    """Fit the blurred projected-thickness edge on profiles all around the bead.

    :data:`N_PROFILES` points are spread along the coarse outline (evenly in arc length plus
    turning angle); through each, the row or column of pixels closest to the outline's normal
    is the profile. Profiles whose fitted edge falls near an end of their window are re-centred
    on it and fitted again (:data:`RECENTRE_PASSES`); outliers in residual are dropped.

    Parameters
    ----------
    image : ndarray
        The full-resolution 2-D ``(row, col)`` frame (any numeric dtype).
    seg : Segmentation
        The bead found by :func:`sdt_pipeline.image.segment.segment_bead` (``found`` must be true).
    saturation : float, keyword-only, optional
        Sensor ceiling; samples at or above it are left out of the fits.

    Returns
    -------
    EdgeFit
    """
    pts, normal = _coarse_outline(seg)
    row_chord, col_chord = _chords(seg.mask, seg.factor)
    horiz = np.abs(normal[:, 1]) >= np.abs(normal[:, 0])  # profile along a row
    step = np.where(horiz, np.sign(normal[:, 1]), np.sign(normal[:, 0])).astype(int)
    base = np.rint(pts).astype(int)
    ci = np.clip(base // seg.factor, 0, np.array(seg.mask.shape) - 1)
    chord = np.where(horiz, row_chord[ci[:, 0]], col_chord[ci[:, 1]]).astype(float)
    rho = np.maximum(chord / 2.0, 2.0 * PROFILE_IN_MIN_PX)
    w_in = np.clip(rho / 2.0, PROFILE_IN_MIN_PX, PROFILE_IN_MAX_PX)
    direction = np.where(horiz[:, None], [[0, 1]], [[1, 0]]) * step[:, None]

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
        profiles=EdgeProfiles(base, direction, params, ok, fitted),
    )


def _sample_and_fit(image, base, direction, rho, w_in, saturation, init=None):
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
    """Batched Levenberg–Marquardt of ``B + A h(e − t; σ, ρ)`` on each row of ``vals``:
    ``(params, resid, ok)``.

    The start is ``init`` where given (rows without NaN: another fit of the same profiles),
    else where the profile crosses :data:`OUTLINE_LEVEL` of its rise, moved outward by
    :data:`START_SHIFT_SIGMA` blur widths (the cost is flat in ``e`` far from the edge).
    """
    m = vals.shape[0]
    rho_b = rho[:, None]
    sw = wts.sum(axis=1)

    def linear(h):  # weighted least squares of vals ≈ B + A h, all rows at once
        hm = (wts * h).sum(axis=1) / sw
        vm = (wts * vals).sum(axis=1) / sw
        hc, vc = h - hm[:, None], vals - vm[:, None]
        amp = (wts * hc * vc).sum(axis=1) / np.maximum((wts * hc * hc).sum(axis=1), 1e-12)
        cost = (wts * (vc - amp[:, None] * hc) ** 2).sum(axis=1)
        return vm - amp * hm, amp, cost

    given = np.zeros(m, bool) if init is None else np.isfinite(init).all(axis=1)
    if given.all():  # another fit of the same profiles: start there
        params, edge = init.astype(vals.dtype), None
    else:
        sigma = np.full(m, SIGMA_START_PX, dtype=vals.dtype)
        e = (start + START_SHIFT_SIGMA * SIGMA_START_PX).astype(vals.dtype)
        # the edge and its derivatives at the start, once: B, A from it, then the residuals
        edge = blurred_edge(
            e[:, None] - t[None, :], sigma[:, None], rho_b, pixel=1.0, derivatives=True
        )
        b0, amp, _ = linear(edge[0])
        params = np.column_stack([b0, amp, e, sigma])  # B, A, e, sigma
        if given.any():  # another fit's parameters where it has them
            params[given] = init[given]
            edge = None

    def residuals(p, idx=slice(None), edge=None):
        """Weighted residuals and weighted Jacobian (the weights are 0 or 1: ``JᵀWJ`` is
        ``(WJ)ᵀ(WJ)``); ``edge``: ``blurred_edge`` at ``p`` when already known."""
        if edge is None:
            edge = blurred_edge(
                p[:, 2:3] - t[None, :], p[:, 3:4], rho_b[idx], pixel=1.0, derivatives=True
            )
        h, dh_du, dh_ds = edge
        w = wts[idx]
        model = p[:, 0:1] + p[:, 1:2] * h
        jac = np.stack([w, h * w, (p[:, 1:2] * w) * dh_du, (p[:, 1:2] * w) * dh_ds], axis=-1)
        return (vals[idx] - model) * w, jac

    r, jw = residuals(params, edge=edge)
    cost = (r**2).sum(axis=1)
    lam = np.full(m, LM_START_DAMPING)
    active = np.ones(m, bool)
    eye = np.eye(4)
    for _ in range(LM_ITERATIONS):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        rows = slice(None) if idx.size == m else idx  # views while every profile is active
        jw_i = jw[rows]
        jtj = np.matmul(jw_i.transpose(0, 2, 1), jw_i)
        g = np.matmul(jw_i.transpose(0, 2, 1), r[rows, :, None])[..., 0]
        diag = np.einsum("mjj->mj", jtj)
        a = jtj + (lam[idx, None] * (diag + 1e-12))[:, :, None] * eye
        delta = np.linalg.solve(a, g[..., None])[..., 0]
        trial = params[rows] + delta
        trial[:, 3] = np.clip(trial[:, 3], SIGMA_MIN_PX, SIGMA_MAX_PX)
        trial[:, 2] = np.clip(trial[:, 2], t[0], t[-1])
        r_t, jw_t = residuals(trial, rows)
        cost_t = (r_t**2).sum(axis=1)
        better = cost_t < cost[idx]
        bi = idx[better]
        params[bi], r[bi], jw[bi], cost[bi] = (
            trial[better],
            r_t[better],
            jw_t[better],
            cost_t[better],
        )
        lam[idx] = np.where(better, lam[idx] * 0.3, lam[idx] * 10.0)
        # a step below the tolerance, taken or not (float32 noise at the optimum): converged
        done = (np.abs(delta[:, 2]) < LM_TOLERANCE_PX) | (lam[idx] > LM_GIVE_UP)
        active[idx[done]] = False
    resid = np.sqrt(cost / np.maximum(sw - 4, 1))
    ok = np.isfinite(params).all(axis=1) & (params[:, 1] > 0)
    return params, resid, ok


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
