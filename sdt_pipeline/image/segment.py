"""Find the bright bead in a frame: background model, automatic threshold, connected components.

Everything here works on a block-averaged copy of the frame (a few hundred pixels a side): it is
fast, averages the noise down, and is precise enough to tell the sub-pixel stage
(:mod:`sdt_pipeline.image.edges`) where the edges are. Arrays are indexed ``(row, col)``; a coarse
pixel ``(i, j)`` covers the full-resolution pixels ``[i f, (i+1) f) x [j f, (j+1) f)``, ``f``
being :attr:`Segmentation.factor`; :func:`coarse_to_full` maps coarse to full coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from sdt_pipeline.physics import robust_sigma

__all__ = [
    "Segmentation",
    "coarse_to_full",
    "downsample",
    "fit_background",
    "saturation_level",
    "segment_bead",
]

# Long side of the coarse image: enough pixels for a bead of ~1/10 of the field to be ~50 px
# wide, few enough for the whole segmentation to cost ~1 ms.
COARSE_LONG_SIDE_PX = 325
# From this (even) block size on, every other row is enough for the coarse image.
ROW_SUBSAMPLE_MIN_FACTOR = 4
# Background pixels used for the fit: plenty for a handful of coefficients.
BACKGROUND_SAMPLES = 4000
# Degree of the 2-D polynomial background: the lamp's glow varies smoothly across the field.
BACKGROUND_DEGREE = 2
# Background pixels are those this many coarse pixels away from anything bright, so the bead's
# blurred skirt does not leak into the background fit.
BACKGROUND_MARGIN_PX = 4
# A threshold must stand this many noise standard deviations above the background to be a bead.
MIN_SNR = 6.0
# Smallest bead, as a fraction of the frame area: smaller bright things are dust.
MIN_BEAD_AREA_FRACTION = 2e-3
# A second candidate carrying this fraction of the chosen one's signal makes the choice doubtful.
SIMILAR_SIGNAL_FRACTION = 0.5
# Candidates with less than this fraction of the brightest one's signal are not considered.
CANDIDATE_SIGNAL_FRACTION = 0.25
# Wall reflections: thin bright streaks spanning most of the field along the axis.
WALL_SPAN_FRACTION, WALL_THICKNESS_FRACTION = 0.8, 0.06
# The coarse outline is drawn at this fraction of the bead's peak signal: low, so that it sits
# close to the true edge (a projected sphere reaches 15 % of its peak within ~1 % of its radius),
# yet well above the noise.
OUTLINE_LEVEL = 0.15
# Percentile of the bead's pixels taken as its peak signal (robust to hot pixels).
PEAK_PERCENTILE = 99.0


@dataclass(frozen=True)
class Segmentation:
    """The bead found in one frame, at coarse resolution.

    Attributes
    ----------
    factor : int
        Block size of the coarse image (full pixels per coarse pixel).
    mask : ndarray of bool
        Coarse ``(row, col)`` mask of the bead drawn at :data:`OUTLINE_LEVEL` of its peak, holes
        filled; all false when no bead was found.
    found : bool
        A bead was found.
    background : float
        Mean background level under the bead (frame units).
    noise : float
        Standard deviation of the full-resolution background noise (frame units).
    peak : float
        Bead peak signal above the background (frame units).
    centroid_rc : tuple[float, float]
        Centroid of the mask in full-resolution ``(row, col)`` pixels.
    orientation_rad : float
        Angle of the mask's major axis from the column direction (image x), in ``(-π/2, π/2]``,
        positive toward increasing row.
    elongation : float
        Ratio of the mask's major to minor second moments (1 for a disk).
    n_candidates : int
        Bright components large enough to be a bead.
    multiple : bool
        Another candidate carries at least :data:`SIMILAR_SIGNAL_FRACTION` of the chosen one's
        signal.
    clipped : bool
        The bead touches the frame edge.
    """

    factor: int
    mask: np.ndarray
    found: bool
    background: float
    noise: float
    peak: float
    centroid_rc: tuple[float, float] = (np.nan, np.nan)
    orientation_rad: float = np.nan
    elongation: float = np.nan
    n_candidates: int = 0
    multiple: bool = False
    clipped: bool = False

    @property
    def snr(self) -> float:
        """Peak signal over background noise."""
        return self.peak / self.noise if self.noise > 0 else np.inf


def coarse_to_full(coarse: np.ndarray | float, factor: int) -> np.ndarray | float:
    """Full-resolution coordinate of the centre of coarse pixel coordinate(s) ``coarse``."""
    return np.asarray(coarse) * factor + (factor - 1) / 2.0


def downsample(image: np.ndarray, *, factor: int | None = None) -> tuple[np.ndarray, int]:
    """Block-average ``image`` (2-D, any dtype) by an integer factor.

    For an even factor >= :data:`ROW_SUBSAMPLE_MIN_FACTOR` only every other row enters the mean
    (a third of the cost; the coarse image only guides the sub-pixel stage): a coarse row is then
    centred half a full pixel above :func:`coarse_to_full`'s value, well below its own size.

    Parameters
    ----------
    image : ndarray
        2-D ``(row, col)`` frame.
    factor : int, optional
        Block size; by default chosen so the long side is about :data:`COARSE_LONG_SIDE_PX`.

    Returns
    -------
    coarse : ndarray of float32
        ``(rows // factor, cols // factor)`` block means (trailing partial blocks dropped).
    factor : int
    """
    if factor is None:
        factor = max(1, round(max(image.shape) / COARSE_LONG_SIDE_PX))
    rows, cols = image.shape[0] // factor, image.shape[1] // factor
    src = image[: rows * factor, : cols * factor]
    if src.dtype not in (np.uint8, np.uint16, np.float32):
        src = src.astype(np.float32)
    if factor == 1:
        return np.ascontiguousarray(src, dtype=np.float32), 1
    if factor % 2 == 0 and factor >= ROW_SUBSAMPLE_MIN_FACTOR:
        src = src[::2]
    # OpenCV reads the cropped view in place (rows may be strided): no full-frame copy
    coarse = cv2.resize(src, (cols, rows), interpolation=cv2.INTER_AREA)
    return coarse.astype(np.float32, copy=False), factor


def _pixels_per_coarse(factor: int) -> int:
    """Full-resolution pixels averaged into one coarse pixel by :func:`downsample`."""
    if factor > 1 and factor % 2 == 0 and factor >= ROW_SUBSAMPLE_MIN_FACTOR:
        return factor * factor // 2
    return factor * factor


def _powers(degree: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(degree + 1) for j in range(degree + 1 - i)]


def _poly_terms(rows: np.ndarray, cols: np.ndarray, shape, degree: int) -> np.ndarray:
    y = rows / max(shape[0], 1) - 0.5
    x = cols / max(shape[1], 1) - 0.5
    return np.stack([x**i * y**j for i, j in _powers(degree)], -1)


def _poly_grid(coef: np.ndarray, shape, degree: int) -> np.ndarray:
    """The polynomial of :func:`_poly_terms` evaluated on the whole grid (separably)."""
    y = np.arange(shape[0]) / max(shape[0], 1) - 0.5
    x = np.arange(shape[1]) / max(shape[1], 1) - 0.5
    cmat = np.zeros((degree + 1, degree + 1))
    for c, (i, j) in zip(coef, _powers(degree), strict=True):
        cmat[j, i] = c
    vy = y[:, None] ** np.arange(degree + 1)[None, :]
    vx = x[:, None] ** np.arange(degree + 1)[None, :]
    return (vy @ cmat @ vx.T).astype(np.float32)


def _lstsq(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # normal equations: a handful of well-scaled terms (coordinates in [-0.5, 0.5])
    return np.linalg.solve(a.T @ a + 1e-12 * np.eye(a.shape[1]), a.T @ b)


def fit_background(coarse: np.ndarray, exclude: np.ndarray, *, degree: int = BACKGROUND_DEGREE):
    """Smooth polynomial background of a coarse image, fitted outside ``exclude``.

    Parameters
    ----------
    coarse : ndarray
        2-D ``(row, col)`` image.
    exclude : ndarray of bool
        Pixels not to use (bright objects and their surroundings).
    degree : int, keyword-only
        Total degree of the polynomial in ``(row, col)``.

    Returns
    -------
    background : ndarray of float32
        The fitted surface, same shape as ``coarse``.
    noise : float
        Robust standard deviation (:func:`~sdt_pipeline.physics.robust_sigma`) of the residual
        at the fitted pixels.
    """
    keep = ~exclude
    n_terms = (degree + 1) * (degree + 2) // 2
    if keep.sum() < 4 * n_terms:  # nothing left to fit: a flat background at a low percentile
        level = float(np.percentile(coarse, 5))
        return np.full(coarse.shape, level, np.float32), float(np.std(coarse))
    # a regular sub-grid of about BACKGROUND_SAMPLES pixels (before looking for the kept ones)
    stride = max(1, int(np.sqrt(keep.sum() / BACKGROUND_SAMPLES)))
    rr, cc = np.nonzero(keep[::stride, ::stride])
    rr, cc = rr * stride, cc * stride
    vals = coarse[rr, cc].astype(np.float64)
    terms = _poly_terms(rr, cc, coarse.shape, degree)
    coef = _lstsq(terms, vals)
    resid = vals - terms @ coef
    # one robust re-fit: drop dust and reflections that survived the exclusion
    mad = robust_sigma(resid)
    good = np.abs(resid) < 4 * max(mad, 1e-12)
    if good.sum() > 4 * n_terms:
        coef = _lstsq(terms[good], vals[good])
        resid = vals[good] - terms[good] @ coef
        mad = robust_sigma(resid)
    return _poly_grid(coef, coarse.shape, degree), float(mad)


def saturation_level(max_value: float) -> float:
    """The sensor ceiling for data whose largest value is ``max_value``: the smallest
    ``2**k - 1`` (k = 8, 10, 12, 14, 16) not below it (12-bit cameras store in 16-bit files)."""
    for bits in (8, 10, 12, 14, 16):
        if max_value <= 2**bits - 1:
            return float(2**bits - 1)
    return float(max_value)


def _otsu(values: np.ndarray) -> float:
    """Otsu's threshold (OpenCV's, on the values scaled to 8 bits)."""
    lo, hi = float(values.min()), float(values.max())
    if hi <= lo:
        return hi
    scaled = ((values - lo) * (255.0 / (hi - lo))).astype(np.uint8)
    level, _ = cv2.threshold(scaled, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return lo + (level + 0.5) * (hi - lo) / 255.0


def _fill_holes(mask: np.ndarray) -> np.ndarray:
    """``mask`` with its holes filled (outer contours drawn filled)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    out = np.zeros(mask.shape, np.uint8)
    cv2.drawContours(out, contours, -1, 1, thickness=cv2.FILLED)
    return out.astype(bool)


def _is_wall_like(stat, shape, axis_horizontal: bool | None) -> bool:
    w, h = stat[cv2.CC_STAT_WIDTH], stat[cv2.CC_STAT_HEIGHT]
    horiz = w >= WALL_SPAN_FRACTION * shape[1] and h <= WALL_THICKNESS_FRACTION * shape[0]
    vert = h >= WALL_SPAN_FRACTION * shape[0] and w <= WALL_THICKNESS_FRACTION * shape[1]
    if axis_horizontal is None:
        return horiz or vert
    return horiz if axis_horizontal else vert


def _subtract_background(coarse: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Background outside a first guess of the bright regions: ``(background, residual,
    coarse noise)``."""
    kernel = cv2.getStructuringElement(
        cv2.MORPH_ELLIPSE, (2 * BACKGROUND_MARGIN_PX + 1, 2 * BACKGROUND_MARGIN_PX + 1)
    )
    exclude = cv2.dilate((coarse > _otsu(coarse)).astype(np.uint8), kernel).astype(bool)
    bg, noise_coarse = fit_background(coarse, exclude)
    return bg, coarse - bg, noise_coarse


def _candidates(
    resid: np.ndarray, bright: np.ndarray, axis_horizontal: bool | None
) -> tuple[np.ndarray, np.ndarray, list[tuple[int, float]]]:
    """Bright components that may be the bead: ``(labels, centroids, [(label, signal)])``.

    Kept: large enough, not shaped like a wall reflection, and carrying at least
    :data:`CANDIDATE_SIGNAL_FRACTION` of the strongest one's signal. Centroids are OpenCV's
    coarse ``(x, y) = (col, row)``.
    """
    shape = resid.shape
    n_lab, labels, stats, cents = cv2.connectedComponentsWithStats(bright.astype(np.uint8), 8)
    min_area = MIN_BEAD_AREA_FRACTION * shape[0] * shape[1]
    signals = np.bincount(labels.ravel(), weights=resid.ravel(), minlength=n_lab)
    cands = [
        (k, float(signals[k]))
        for k in range(1, n_lab)
        if stats[k, cv2.CC_STAT_AREA] >= min_area
        and not _is_wall_like(stats[k], shape, axis_horizontal)
    ]
    if cands:
        top_signal = max(s for _, s in cands)
        cands = [(k, s) for k, s in cands if s >= CANDIDATE_SIGNAL_FRACTION * top_signal]
    return labels, cents, cands


def _rank_candidates(
    cands: list[tuple[int, float]],
    cents: np.ndarray,
    factor: int,
    axis_line: tuple[tuple[float, float], float] | None,
) -> list[tuple[int, float]]:
    """The candidates, best first: nearest the capillary axis when it is known, else brightest."""
    if axis_line is None:
        return sorted(cands, key=lambda ks: -ks[1])
    (r0, c0), ang = axis_line
    normal = np.array([np.cos(ang), -np.sin(ang)])  # (row, col) unit normal of the axis

    def dist(k):
        cc_full = coarse_to_full(cents[k], factor)  # cents are (x, y) = (col, row)
        return abs((cc_full[1] - r0) * normal[0] + (cc_full[0] - c0) * normal[1])

    return sorted(cands, key=lambda ks: dist(ks[0]))


def _outline_mask(resid: np.ndarray, core: np.ndarray) -> tuple[np.ndarray, float]:
    """The bead's mask redrawn at :data:`OUTLINE_LEVEL` of its peak, holes filled, and the peak.

    The low-level components that overlap the thresholded ``core`` make up the mask.
    """
    peak = float(np.percentile(resid[core], PEAK_PERCENTILE))
    low = resid > OUTLINE_LEVEL * peak
    _, low_labels = cv2.connectedComponents(low.astype(np.uint8), connectivity=8)
    keep = np.unique(low_labels[core])
    keep = keep[keep > 0]
    mask = _fill_holes(low_labels == keep[0] if keep.size == 1 else np.isin(low_labels, keep))
    return mask, peak


def _mask_moments(mask: np.ndarray, factor: int) -> tuple[tuple[float, float], float, float]:
    """Centroid (full-resolution ``(row, col)``), major-axis angle and elongation of a mask."""
    m = cv2.moments(mask.astype(np.uint8), binaryImage=True)
    cy, cx = m["m01"] / m["m00"], m["m10"] / m["m00"]
    mu20, mu02, mu11 = m["mu20"] / m["m00"], m["mu02"] / m["m00"], m["mu11"] / m["m00"]
    orientation = 0.5 * np.arctan2(2 * mu11, mu20 - mu02)
    spread = np.sqrt(((mu20 - mu02) / 2) ** 2 + mu11**2)
    lam1, lam2 = (mu20 + mu02) / 2 + spread, (mu20 + mu02) / 2 - spread
    centroid = (float(coarse_to_full(cy, factor)), float(coarse_to_full(cx, factor)))
    return centroid, float(orientation), float(lam1 / max(lam2, 1e-12))


def segment_bead(
    image: np.ndarray,
    *,
    factor: int | None = None,
    axis_line: tuple[tuple[float, float], float] | None = None,
    axis_horizontal: bool | None = None,
) -> Segmentation:
    """Find the bead in one frame.

    Steps: block-average; fit a smooth background outside the bright regions and subtract it;
    Otsu threshold (required to stand :data:`MIN_SNR` noise levels above the background); keep
    the connected components big enough to be a bead and not shaped like a wall reflection;
    choose the one nearest the capillary axis (when ``axis_line`` is given) among the bright
    ones, else the brightest; redraw its outline at :data:`OUTLINE_LEVEL` of its peak and fill
    its holes.

    Parameters
    ----------
    image : ndarray
        2-D ``(row, col)`` frame, any numeric dtype.
    factor : int, keyword-only, optional
        Block size of the coarse image (default: see :func:`downsample`).
    axis_line : ((row, col), angle_rad), keyword-only, optional
        A point of the capillary axis in full-resolution pixels and its angle from the column
        direction; used to prefer the candidate on the axis.
    axis_horizontal : bool, keyword-only, optional
        The axis direction when known (for telling wall reflections from beads).

    Returns
    -------
    Segmentation
        ``found`` is false when nothing in the frame can be a bead.
    """
    coarse, factor = downsample(image, factor=factor)
    bg, resid, noise_coarse = _subtract_background(coarse)
    thr = _otsu(resid)
    # block averaging divides white noise by √(pixels averaged); report the full-res noise
    noise = max(noise_coarse * np.sqrt(_pixels_per_coarse(factor)), 1e-12)

    def empty() -> Segmentation:  # built only when nothing is found (the median costs)
        return Segmentation(
            factor=factor,
            mask=np.zeros(coarse.shape, bool),
            found=False,
            background=float(np.median(bg)),
            noise=noise,
            peak=0.0,
        )

    if thr < MIN_SNR * noise_coarse:
        return empty()
    labels, cents, cands = _candidates(resid, resid > thr, axis_horizontal)
    if not cands:
        return empty()
    cands = _rank_candidates(cands, cents, factor, axis_line)
    chosen, signal = cands[0]
    multiple = any(s >= SIMILAR_SIGNAL_FRACTION * signal for _, s in cands[1:])
    mask, peak = _outline_mask(resid, labels == chosen)
    clipped = bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())
    centroid, orientation, elongation = _mask_moments(mask, factor)
    return Segmentation(
        factor=factor,
        mask=mask,
        found=True,
        background=float(bg[mask].mean()),  # the background is smooth under the bead
        noise=noise,
        peak=peak,
        centroid_rc=centroid,
        orientation_rad=orientation,
        elongation=elongation,
        n_candidates=len(cands),
        multiple=bool(multiple),
        clipped=clipped,
    )
