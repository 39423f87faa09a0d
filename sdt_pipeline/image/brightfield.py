"""Backlit (brightfield) frames: the dark silhouette of a drop and its outer step edge.

A backlit drop is a silhouette: a bright background, and inside the drop's outline a dark rim
(rays refracted out of the objective's aperture), often a brighter core; the capillary's walls
are dark lines. Nothing here is a projection: the edge is the *outer step* of the silhouette.
(Whether a frame is backlit at all: :func:`sdt_pipeline.image.polarity.detect_polarity`.)

- :func:`segment_silhouette`: the drop at coarse resolution (as
  :func:`~sdt_pipeline.image.segment.segment_bead`, with the sign turned): the dark residual
  thresholded at :data:`~sdt_pipeline.image.segment.OUTLINE_LEVEL` of the rim's depth, the
  rim's ring closed and filled. Wall lines (dark across the whole field along the axis, or thin
  dark lines across it when the capillary is tilted) are cut out first; a drop that reaches one
  is reported as touching the wall.
- :func:`fit_step_edges`: on profiles across the coarse outline (as
  :func:`~sdt_pipeline.image.edges.fit_edges`), the model of a dark band seen through a Gaussian
  PSF and pixel averaging::

      I(t) = B + (D − B) S(e − t) + (C − D) S(e − w − t),
      S(x) = pixel average of Φ(x / σ) = σ [Ψ((x + ½)/σ) − Ψ((x − ½)/σ)],  Ψ(u) = u Φ(u) + φ(u)

  (``t`` outward; ``B`` background, ``D`` rim, ``C`` core, ``e`` the outer edge, ``w`` the rim
  width, ``σ`` the blur along the profile). The outer step's position is unbiased for any
  symmetric blur; the rim's inner side is modelled so that a narrow rim does not pull it. A
  second pass holds each profile's blur at the PSF's (the median over the profiles, widened by
  ``1/cos`` along oblique ones), which would otherwise trade off against ``e`` and ``w`` where
  the rim is only about two blurs wide. (Narrower than ~2.5 blurs, the rim's two sides merge
  into one dip and noise biases the edge outward: ~0.1 px at 2 blurs, on synthetic drops.)
  A third pass fits a rim that recovers inward (:mod:`~sdt_pipeline.image.backlit_rim`).
- Another object merged with the silhouette at coarse resolution (a satellite droplet, dust)
  is cut off at its neck (:mod:`~sdt_pipeline.image.backlit_objects`).

Coordinates as in :mod:`sdt_pipeline.image.axis`; the results are the same dataclasses as for the
fluorescent bead (:class:`~sdt_pipeline.image.segment.Segmentation`,
:class:`~sdt_pipeline.image.edges.EdgeFit`), so :func:`~sdt_pipeline.image.shape.bead_shape`
applies unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from sdt_pipeline.image.backlit_objects import cut_necks
from sdt_pipeline.image.backlit_rim import blurred_step, fit_rim_profiles
from sdt_pipeline.image.edges import (
    EDGE_MARGIN_PX,
    MIN_PROFILE_FILL,
    PROFILE_IN_MIN_PX,
    RECENTRE_PASSES,
    RESIDUAL_REJECT_FACTOR,
    EdgeFit,
)
from sdt_pipeline.image.polarity import CoarseResidual, coarse_residual
from sdt_pipeline.image.profiles import profile_chords, profile_lines
from sdt_pipeline.image.segment import (
    MIN_BEAD_AREA_FRACTION,
    MIN_SNR,
    OUTLINE_LEVEL,
    SIMILAR_SIGNAL_FRACTION,
    Segmentation,
    fill_holes,
    mask_moments,
    otsu,
    pixels_per_coarse,
)

__all__ = ["Silhouette", "blurred_step", "fit_step_edges", "segment_silhouette"]


# --- the silhouette ---------------------------------------------------------------------------

# A row (column, for a vertical axis) dark over at least this fraction of its length is a wall
# line, or the rim of a drop longer than the field (told apart by :func:`_spanning_bands`).
# A tilted wall is a thin component across the field instead: at most this fraction of the
# field's height thick on average.
WALL_ROW_FRACTION = 0.9
WALL_LINE_THICKNESS_FRACTION = 0.04


@dataclass(frozen=True)
class Silhouette:
    """The backlit drop found in one frame.

    Attributes
    ----------
    segmentation : Segmentation
        As for a bead: ``peak`` is the rim's depth below the background (frame units, > 0),
        ``background`` the bright level around the drop.
    wall_contact : bool
        The drop's mask reaches a wall line (it touches the capillary wall).
    wall_lines : bool
        Wall lines were seen (and cut out) at coarse resolution.
    others : ndarray of bool or None
        Coarse mask of other objects that touched the drop's silhouette and were cut off at
        their neck (:func:`~sdt_pipeline.image.backlit_objects.cut_necks`); None: none.
    """

    segmentation: Segmentation
    wall_contact: bool
    wall_lines: bool
    others: np.ndarray | None = None


def _spanning_bands(dark_fraction: np.ndarray) -> np.ndarray:
    """Rows (or columns) of the wall lines among those dark across the field: all of them when
    they form one or two bands, else only the outermost two bands (the ones inside are a drop
    longer than the field, its rim seen as dark lines too)."""
    spanning = dark_fraction >= WALL_ROW_FRACTION
    edges = np.diff(np.concatenate([[0], spanning.astype(int), [0]]))
    starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    if starts.size > 2:
        for a, b in zip(starts[1:-1], stops[1:-1], strict=True):
            spanning[a:b] = False
    return spanning


def _wall_rows(dark: np.ndarray, axis_horizontal: bool | None) -> np.ndarray:
    """Coarse pixels of the wall lines: rows (or columns) dark across the whole field."""
    walls = np.zeros(dark.shape, bool)
    if axis_horizontal in (True, None):
        walls |= _spanning_bands(dark.mean(axis=1))[:, None]
    if axis_horizontal in (False, None):
        walls |= _spanning_bands(dark.mean(axis=0))[None, :]
    return walls


def _wall_lines(
    stats: np.ndarray, cents: np.ndarray, shape: tuple[int, ...], axis_horizontal: bool | None
) -> list[int]:
    """Labels of the components that are wall lines: across the field along the axis and thin
    (at most :data:`WALL_LINE_THICKNESS_FRACTION` of the field across it, on average); of more
    than two, the outermost two (the others are the rim of a drop longer than the field)."""
    found: dict[int, float] = {}
    for horizontal in (True, False) if axis_horizontal is None else (axis_horizontal,):
        along, across = (cv2.CC_STAT_WIDTH, 0) if horizontal else (cv2.CC_STAT_HEIGHT, 1)
        length, width = (shape[1], shape[0]) if horizontal else (shape[0], shape[1])
        for k in range(1, stats.shape[0]):
            span = stats[k, along]
            thin = stats[k, cv2.CC_STAT_AREA] / max(span, 1) <= WALL_LINE_THICKNESS_FRACTION * width
            if span >= WALL_ROW_FRACTION * length and thin:
                found[k] = float(cents[k, 1 - across])  # OpenCV centroids are (x, y)
    if len(found) > 2:
        order = sorted(found, key=found.get)
        return [order[0], order[-1]]
    return list(found)


def segment_silhouette(
    image: np.ndarray,
    *,
    factor: int | None = None,
    axis_horizontal: bool | None = None,
    residual: CoarseResidual | None = None,
) -> Silhouette:
    """Find the dark silhouette of a backlit drop in one frame.

    Parameters
    ----------
    image : ndarray
        2-D ``(row, col)`` frame, any numeric dtype.
    factor : int, keyword-only, optional
        Block size of the coarse image.
    axis_horizontal : bool, keyword-only, optional
        The axis direction when known (which way wall lines run; both are tried when None).
    residual : CoarseResidual, keyword-only, optional
        The frame's :func:`coarse_residual`, when already computed.

    Returns
    -------
    Silhouette
        Its segmentation's ``found`` is false when no dark object large enough stands out.
    """
    res = residual if residual is not None else coarse_residual(image, factor=factor)
    coarse, factor, resid, noise_c = res.coarse, res.factor, res.resid, res.noise
    darkness = -resid
    noise = max(noise_c * np.sqrt(pixels_per_coarse(factor)), 1e-12)
    core_level = max(otsu(darkness), MIN_SNR * noise_c)
    empty = Segmentation(factor, np.zeros(coarse.shape, bool), False, float(np.median(coarse)),
                         noise, 0.0)  # fmt: skip
    if not (darkness > core_level).any():
        return Silhouette(empty, False, False)
    depth = float(np.percentile(darkness[darkness > core_level], 99.0))
    dark = darkness > max(OUTLINE_LEVEL * depth, MIN_SNR * noise_c)
    walls = _wall_rows(dark, axis_horizontal)
    walls = cv2.dilate(walls.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    dark &= ~walls
    closed = cv2.morphologyEx(dark.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    n_lab, labels, stats, cents = cv2.connectedComponentsWithStats(closed, connectivity=8)
    # tilted walls (when no whole row is dark): thin dark lines across the field
    lines = [] if walls.any() else _wall_lines(stats, cents, coarse.shape, axis_horizontal)
    if lines:
        walls |= cv2.dilate(np.isin(labels, lines).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    min_area = MIN_BEAD_AREA_FRACTION * coarse.size
    # a component's filled area is at most its box's: fill only those that may be large enough
    big = [
        k for k in range(1, n_lab)
        if stats[k, cv2.CC_STAT_WIDTH] * stats[k, cv2.CC_STAT_HEIGHT] >= min_area
        and k not in lines
    ]  # fmt: skip
    filled = [fill_holes(labels == k) for k in big]
    cands = [(m, float(darkness[m].sum())) for m in filled if m.sum() >= min_area]
    if not cands:
        return Silhouette(empty, False, bool(walls.any()))
    cands.sort(key=lambda ms: -ms[1])
    mask, signal = cands[0]
    mask, others = cut_necks(mask)  # a satellite or dust merged with it at this resolution
    grown = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    centroid, orientation, elongation = mask_moments(mask, factor)
    seg = Segmentation(
        factor=factor,
        mask=mask,
        found=True,
        background=float(np.median(coarse[~grown & ~walls])) if (~grown & ~walls).any() else 0.0,
        noise=noise,
        peak=float(np.percentile(darkness[mask], 99.0)),
        centroid_rc=centroid,
        orientation_rad=orientation,
        elongation=elongation,
        n_candidates=len(cands),
        multiple=any(s >= SIMILAR_SIGNAL_FRACTION * signal for _, s in cands[1:]),
        clipped=bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any()),
    )
    return Silhouette(seg, bool((grown & walls).any()), bool(walls.any()), others)


# --- the outer step edge ----------------------------------------------------------------------

# Profile extents (px) outside and (at most) inside the coarse edge; inside also at most a
# quarter of the local chord. Outside covers the blur and the coarse outline's error.
STEP_PROFILE_OUT_PX, STEP_PROFILE_IN_MAX_PX = 14, 24
# Bounds and start of the blur (px) and the rim width (px); LM iterations and tolerances.
STEP_SIGMA_MIN_PX, STEP_SIGMA_MAX_PX, STEP_SIGMA_START_PX = 0.3, 8.0, 1.2
STEP_RIM_MIN_PX = 0.5
STEP_LM_ITERATIONS, STEP_LM_TOLERANCE_PX, STEP_LM_GIVE_UP = 15, 2e-3, 1e6
# The step (background minus rim) must stand this many noise levels above the noise.
STEP_MIN_SNR = 4.0
_N_STEP_PARAMS = 6  # B, D, C, e, w, sigma
# With this many fitted profiles, the PSF's blur is taken from them and held in a second pass.
MIN_PSF_PROFILES = 16
# The recovering rim's fit may move a flat-model edge by at most this much (px), and replaces it
# only with a residual at most this factor of the flat model's.
RIM_MAX_SHIFT_PX, RIM_RESIDUAL_MARGIN = 0.75, 1.02


def _step_model(params: np.ndarray, t: np.ndarray, *, jacobian: bool):
    """Model values ``(m, n_t)`` of the dark-band profile and its Jacobian ``(m, n_t, 6)``."""
    b, d, c, e, w, sig = (params[:, k : k + 1] for k in range(_N_STEP_PARAMS))
    s1, ds1, dsig1 = blurred_step(e - t, sig, derivatives=True)
    s2, ds2, dsig2 = blurred_step(e - w - t, sig, derivatives=True)
    model = b + (d - b) * s1 + (c - d) * s2
    if not jacobian:
        return model, None
    jac = np.stack(
        [
            1.0 - s1,
            s1 - s2,
            s2,
            (d - b) * ds1 + (c - d) * ds2,
            -(c - d) * ds2,
            (d - b) * dsig1 + (c - d) * dsig2,
        ],
        axis=-1,
    )
    return model, jac


def _step_start(t: np.ndarray, vals: np.ndarray, wts: np.ndarray) -> np.ndarray:
    """Start parameters per profile: levels from the ends and the minimum, crossings."""
    n_end = 4
    valid = wts > 0
    outer = (vals[:, -n_end:] * wts[:, -n_end:]).sum(1) / np.maximum(wts[:, -n_end:].sum(1), 1)
    masked = np.where(valid, vals, np.inf)
    k_min = np.argmin(masked, axis=1)
    rim = np.take_along_axis(vals, k_min[:, None], axis=1)[:, 0]
    first = np.argmax(valid, axis=1)
    idx = np.minimum(first[:, None] + np.arange(n_end), vals.shape[1] - 1)
    core = np.take_along_axis(vals, idx, axis=1).mean(axis=1)
    # outer edge: the outermost sample darker than halfway between background and rim
    below = (vals < 0.5 * (outer + rim)[:, None]) & valid
    last = vals.shape[1] - 1 - np.argmax(below[:, ::-1], axis=1)
    last = np.where(below.any(axis=1), last, k_min)
    nxt = np.minimum(last + 1, vals.shape[1] - 1)
    v0 = np.take_along_axis(vals, last[:, None], axis=1)[:, 0]
    v1 = np.take_along_axis(vals, nxt[:, None], axis=1)[:, 0]
    half = 0.5 * (outer + rim)
    frac = np.clip((half - v0) / np.where(v1 > v0, v1 - v0, 1.0), 0.0, 1.0)
    edge = t[last] + frac * (t[nxt] - t[last])
    # rim width: from the minimum inward to where the profile is back halfway to the core
    rises = (vals > 0.5 * (rim + core)[:, None]) & valid & (np.arange(t.size) < k_min[:, None])
    inner = np.where(rises.any(axis=1), t.size - 1 - np.argmax(rises[:, ::-1], axis=1), first)
    width = np.maximum(edge - t[inner], 2.0)
    sigma = np.full(edge.shape, STEP_SIGMA_START_PX)
    return np.column_stack([outer, rim, core, edge, width, sigma])


def _fit_step_profiles(t, vals, wts, w_in, *, start=None, sigma=None):
    """Batched Levenberg–Marquardt of the dark-band model on each row of ``vals`` (from
    ``start`` when given; with ``sigma``, the blur of each profile is held at it)."""
    m = vals.shape[0]
    params = _step_start(t, vals, wts) if start is None else np.array(start, dtype=float)
    if sigma is not None:
        params[:, 5] = sigma
    lo = np.array([-np.inf, -np.inf, -np.inf, t[0], STEP_RIM_MIN_PX, STEP_SIGMA_MIN_PX])
    hi_w = w_in + 4.0

    def residuals(p, idx):
        model, jac = _step_model(p, t, jacobian=True)
        if sigma is not None:
            jac[..., 5] = 0.0  # held: the step then never moves it
        return (vals[idx] - model) * wts[idx], jac

    r, jac = residuals(params, slice(None))
    cost = (r**2).sum(axis=1)
    damping = np.full(m, 1e-3)
    active = np.ones(m, bool)
    eye = np.eye(_N_STEP_PARAMS)
    for _ in range(STEP_LM_ITERATIONS):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        jw = jac[idx] * wts[idx, :, None]
        jtj = np.matmul(jw.transpose(0, 2, 1), jac[idx])
        g = np.matmul(jw.transpose(0, 2, 1), r[idx, :, None])[..., 0]
        diag = np.einsum("mjj->mj", jtj)
        a = jtj + (damping[idx, None] * (diag + 1e-12))[:, :, None] * eye
        try:
            delta = np.linalg.solve(a, g[..., None])[..., 0]
        except np.linalg.LinAlgError:
            break
        trial = params[idx] + delta
        trial = np.maximum(trial, lo)
        trial[:, 3] = np.minimum(trial[:, 3], t[-1])
        trial[:, 4] = np.minimum(trial[:, 4], hi_w[idx])
        trial[:, 5] = np.minimum(trial[:, 5], STEP_SIGMA_MAX_PX)
        r_t, jac_t = residuals(trial, idx)
        cost_t = (r_t**2).sum(axis=1)
        better = cost_t < cost[idx]
        bi = idx[better]
        params[bi], r[bi], jac[bi], cost[bi] = (
            trial[better],
            r_t[better],
            jac_t[better],
            cost_t[better],
        )
        damping[idx] = np.where(better, damping[idx] * 0.3, damping[idx] * 10.0)
        done = (better & (np.abs(delta[:, 3]) < STEP_LM_TOLERANCE_PX)) | (
            damping[idx] > STEP_LM_GIVE_UP
        )
        active[idx[done]] = False
    resid = np.sqrt(cost / np.maximum(wts.sum(axis=1) - _N_STEP_PARAMS, 1))
    ok = np.isfinite(params).all(axis=1) & (params[:, 0] > params[:, 1])
    return params, resid, ok


def _samples(image, base, direction, w_in, saturation):
    """The profiles' samples (integer pixels along a row or column): positions ``t``, values,
    weights (0 off the frame, beyond ``w_in`` inside, saturated), the in-frame weights and the
    saturated samples."""
    t = np.arange(-STEP_PROFILE_IN_MAX_PX, STEP_PROFILE_OUT_PX + 1)
    rows = base[:, :1] + direction[:, :1] * t[None, :]
    cols = base[:, 1:] + direction[:, 1:] * t[None, :]
    inside = (rows >= 0) & (rows < image.shape[0]) & (cols >= 0) & (cols < image.shape[1])
    vals = image[np.clip(rows, 0, image.shape[0] - 1), np.clip(cols, 0, image.shape[1] - 1)]
    vals = vals.astype(float)
    wts = (inside & (t[None, :] >= -w_in[:, None])).astype(float)
    in_frame = wts.copy()
    sat = np.zeros(vals.shape, bool) if saturation is None else vals >= saturation
    wts[sat] = 0.0
    return t.astype(float), vals, wts, in_frame, sat


def _sample_and_fit_steps(image, base, direction, w_in, saturation, noise, **fixed):
    """Sample the profiles and fit the step model (``fixed``: the ``start`` and ``sigma`` of
    :func:`_fit_step_profiles`)."""
    t, vals, wts, in_frame, sat = _samples(image, base, direction, w_in, saturation)
    used = in_frame > 0
    in_frame = in_frame.sum(axis=1)
    params, resid, ok = _fit_step_profiles(t, vals, wts, w_in, **fixed)
    e = params[:, 3]
    # saturation that matters is the background's, beyond the edge (it clips the step's top);
    # a saturated core (common: the drop focuses the light) leaves the outer step intact
    outer = used & (t[None, :] > e[:, None])
    n_sat, n_valid = float((sat & outer).sum()), float(outer.sum())
    ok &= (e > -w_in + 2) & (e < STEP_PROFILE_OUT_PX - 3)
    ok &= in_frame > MIN_PROFILE_FILL * (w_in + STEP_PROFILE_OUT_PX)
    ok &= wts.sum(axis=1) >= 2 * _N_STEP_PARAMS
    ok &= params[:, 0] - params[:, 1] > STEP_MIN_SNR * noise
    return params, resid, ok, n_sat, n_valid


def _recovering_rim(image, lines, saturation, params, ok, cos, flat_resid):
    """The edges and residuals of the rim recovering inward (:mod:`~.backlit_rim`, from the flat
    model's fit); the flat model's where that fit is no better (the common shape does not suit
    the profile) or moves the edge by more than :data:`RIM_MAX_SHIFT_PX`."""
    t, vals, wts, _, _ = _samples(image, *lines, saturation)
    rim, resid = fit_rim_profiles(t, vals, wts, params, ok, cos)
    e0 = params[:, 3]
    good = np.isfinite(rim[:, 3]) & (resid <= flat_resid * RIM_RESIDUAL_MARGIN)
    good &= np.abs(rim[:, 3] - e0) < RIM_MAX_SHIFT_PX
    return np.where(good, rim[:, 3], e0), np.where(good, resid, flat_resid)


def fit_step_edges(
    image: np.ndarray, seg: Segmentation, *, saturation: float | None = None
) -> EdgeFit:
    """Fit the blurred dark-band step on profiles all around a backlit drop's silhouette.

    The profiles are placed as by :func:`~sdt_pipeline.image.edges.fit_edges` (evenly along the
    coarse outline in arc length plus turning angle, each along the row or column nearest the
    outline's normal); profiles whose edge falls near an end of their window are re-centred and
    fitted again, outliers in residual are dropped.

    Parameters
    ----------
    image : ndarray
        The full-resolution 2-D ``(row, col)`` frame.
    seg : Segmentation
        The silhouette (:func:`segment_silhouette`; ``found`` must be true).
    saturation : float, keyword-only, optional
        Sensor ceiling; samples at or above it are left out of the fits.

    Returns
    -------
    EdgeFit
        ``boundary_px_rc`` are the outer edge's points; ``sigma_px`` the blur along each profile;
        ``saturated_fraction`` that of the samples beyond the edge (the background's: a
        saturated core leaves the outer step intact).
    """
    normal, base, direction, along_row = profile_lines(seg)
    chord = profile_chords(seg, base, along_row)
    w_in = np.clip(chord / 4.0, PROFILE_IN_MIN_PX, STEP_PROFILE_IN_MAX_PX)
    params, resid, ok, n_sat, n_valid = _sample_and_fit_steps(
        image, base, direction, w_in, saturation, seg.noise
    )
    e = params[:, 3]
    for _ in range(RECENTRE_PASSES):
        redo = ~ok | (e > STEP_PROFILE_OUT_PX - EDGE_MARGIN_PX) | (e < -w_in + EDGE_MARGIN_PX)
        if not redo.any():
            break
        shift = np.rint(np.where(np.isfinite(e), e, 0.0)[redo]).astype(int)
        base2 = base[redo] + direction[redo] * shift[:, None]
        p2, r2, ok2, _, _ = _sample_and_fit_steps(
            image, base2, direction[redo], w_in[redo], saturation, seg.noise
        )
        idx = np.nonzero(redo)[0]
        base[idx], params[idx], resid[idx], ok[idx] = base2, p2, r2, ok2
        e = params[:, 3]
    if ok.sum() >= MIN_PSF_PROFILES:
        # the blur is the PSF's everywhere, widened by 1/cos along oblique profiles: held at
        # that, it no longer trades off against the edge where the rim is only ~2 blurs wide
        cos = np.maximum(np.abs((normal * direction).sum(axis=1)), 0.5)
        psf = float(np.median(params[ok, 5] * cos[ok]))
        params, resid, ok, _, _ = _sample_and_fit_steps(
            image, base, direction, w_in, saturation, seg.noise, start=params, sigma=psf / cos
        )
        e = params[:, 3]
        e, resid = _recovering_rim(image, (base, direction, w_in), saturation, params, ok, cos,
                                   resid)  # fmt: skip
    if ok.any():
        ok &= resid <= RESIDUAL_REJECT_FACTOR * np.median(resid[ok])
    boundary = base + direction * e[:, None]
    return EdgeFit(
        boundary_px_rc=boundary[ok],
        normal_rc=normal[ok],
        sigma_px=params[ok, 5],
        residual=resid[ok],
        saturated_fraction=n_sat / max(n_valid, 1.0),
        n_rejected=int((~ok).sum()),
    )
