"""Find the bright bead in a frame: background removed, automatic threshold, connected components.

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

from sdt_pipeline.image.background import fit_background
from sdt_pipeline.physics import percentile

__all__ = [
    "Segmentation",
    "box_ceiling",
    "box_saturation",
    "coarse_of",
    "coarse_to_full",
    "downsample",
    "fill_holes",
    "mask_moments",
    "otsu",
    "pixels_per_coarse",
    "saturation_level",
    "segment_bead",
    "sensor_ceiling",
    "wall_like",
]

# Long side of the coarse image: enough pixels for a bead of ~1/10 of the field to be ~50 px
# wide, few enough for the whole segmentation to cost ~1 ms.
COARSE_LONG_SIDE_PX = 325
# From this (even) block size on, every other row is enough for the coarse image.
ROW_SUBSAMPLE_MIN_FACTOR = 4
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


def pixels_per_coarse(factor: int) -> int:
    """Full-resolution pixels averaged into one coarse pixel by :func:`downsample`."""
    if factor > 1 and factor % 2 == 0 and factor >= ROW_SUBSAMPLE_MIN_FACTOR:
        return factor * factor // 2
    return factor * factor


def saturation_level(max_value: float) -> float:
    """The sensor ceiling for data whose largest value is ``max_value``: the smallest
    ``2**k - 1`` (k = 8, 10, 12, 14, 16) not below it (12-bit cameras store in 16-bit files)."""
    for bits in (8, 10, 12, 14, 16):
        if max_value <= 2**bits - 1:
            return float(2**bits - 1)
    return float(max_value)


def sensor_ceiling(values: np.ndarray) -> float:
    """:func:`saturation_level` of the largest of ``values``; for 8-bit data 255 without a pass
    over them (no 8-bit value lies above it)."""
    if values.dtype == np.uint8:
        return saturation_level(0.0)
    return saturation_level(float(values.max()))


def _box_rows(image: np.ndarray, seg: Segmentation) -> np.ndarray:
    """Every other row of the bead's box (``seg.mask``'s at full resolution), all columns."""
    x, y, w, h = cv2.boundingRect(seg.mask.view(np.uint8))
    f = seg.factor
    return image[y * f : (y + h) * f : 2, x * f : (x + w) * f]


def box_ceiling(image: np.ndarray, seg: Segmentation) -> float:
    """The sensor ceiling (:func:`sensor_ceiling`) of the bead's box, every other row and
    column (``seg``: a bead found in ``image``)."""
    return sensor_ceiling(_box_rows(image, seg)[:, ::2])


def box_saturation(image: np.ndarray, seg: Segmentation) -> tuple[float, int]:
    """The sensor ceiling (:func:`saturation_level`) and the samples at it in the bead's box
    (``seg.mask``'s at full resolution, every other row and column).

    Parameters
    ----------
    image : ndarray
        The full-resolution frame ``seg`` was found in.
    seg : Segmentation
        A bead found (``found`` true).

    Returns
    -------
    (float, int)
        The ceiling of the box's largest sample, and the samples at or above it.
    """
    rows = _box_rows(image, seg)
    box = rows[:, ::2]
    ceiling = sensor_ceiling(box)
    # 8 bits: none at the ceiling unless a pixel of the rows (all columns: one pass of
    # OpenCV's, not numpy's over every other one) reaches it
    if image.dtype == np.uint8 and cv2.minMaxLoc(rows)[1] < ceiling:
        return ceiling, 0
    return ceiling, int(np.count_nonzero(box >= ceiling))


def otsu(values: np.ndarray) -> float:
    """Otsu's threshold (OpenCV's, on the values scaled to 8 bits)."""
    if values.ndim == 2 and values.dtype == np.float32:
        lo, hi, _, _ = cv2.minMaxLoc(values)  # one pass for both
    else:
        lo, hi = float(values.min()), float(values.max())
    if hi <= lo:
        return hi
    scaled = values - lo
    np.multiply(scaled, 255.0 / (hi - lo), out=scaled)
    level, _ = cv2.threshold(scaled.astype(np.uint8), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return lo + (level + 0.5) * (hi - lo) / 255.0


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """``mask`` with its holes filled (outer contours drawn filled)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    out = np.zeros(mask.shape, np.uint8)
    cv2.drawContours(out, contours, -1, 1, thickness=cv2.FILLED)
    return out.astype(bool)


def wall_like(width: int, height: int, shape, axis_horizontal: bool | None) -> bool:
    """A component of this bounding box is shaped like a wall reflection."""
    horiz = width >= WALL_SPAN_FRACTION * shape[1] and height <= WALL_THICKNESS_FRACTION * shape[0]
    vert = height >= WALL_SPAN_FRACTION * shape[0] and width <= WALL_THICKNESS_FRACTION * shape[1]
    if axis_horizontal is None:
        return horiz or vert
    return horiz if axis_horizontal else vert


_BACKGROUND_KERNEL = cv2.getStructuringElement(
    cv2.MORPH_ELLIPSE, (2 * BACKGROUND_MARGIN_PX + 1, 2 * BACKGROUND_MARGIN_PX + 1)
)


def _subtract_background(coarse: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Background outside a first guess of the bright regions: ``(background, residual,
    coarse noise)``."""
    bright = np.greater(coarse, otsu(coarse)).view(np.uint8)
    exclude = cv2.dilate(bright, _BACKGROUND_KERNEL).view(bool)
    bg, noise_coarse = fit_background(coarse, exclude)
    return bg, coarse - bg, noise_coarse


def _candidates(
    resid: np.ndarray, bright: np.ndarray, axis_horizontal: bool | None
) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray, list[tuple[int, float]]]:
    """Bright components that may be the bead: ``((pixels, labels), centroids, [(label,
    signal)])``, the pixels the bright ones' flat indices (in raster order).

    Kept: large enough, not shaped like a wall reflection, and carrying at least
    :data:`CANDIDATE_SIGNAL_FRACTION` of the strongest one's signal. Centroids are coarse
    ``(x, y) = (col, row)`` as OpenCV's (NaN but for the kept components).
    """
    shape = resid.shape
    n_lab, labels = cv2.connectedComponents(bright.view(np.uint8), connectivity=8)
    # statistics from the bright pixels only (the labelled ones), in raster order as OpenCV's
    where = np.flatnonzero(bright)
    lab = labels.ravel()[where]
    area = np.bincount(lab, minlength=n_lab)
    signals = np.bincount(lab, weights=resid.ravel()[where], minlength=n_lab)
    min_area = MIN_BEAD_AREA_FRACTION * shape[0] * shape[1]
    cents = np.full((n_lab, 2), np.nan)
    cands = []
    for k in np.flatnonzero(area[1:] >= min_area) + 1:
        rows, cols = np.divmod(where[lab == k], shape[1])
        width, height = cols.max() - cols.min() + 1, rows.max() - rows.min() + 1
        if wall_like(width, height, shape, axis_horizontal):
            continue
        cents[k] = cols.sum() / area[k], rows.sum() / area[k]
        cands.append((int(k), float(signals[k])))
    if cands:
        top_signal = max(s for _, s in cands)
        cands = [(k, s) for k, s in cands if s >= CANDIDATE_SIGNAL_FRACTION * top_signal]
    return (where, lab), cents, cands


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


def _outline_component(
    low: np.ndarray, core: np.ndarray, core_in_low: bool
) -> tuple[np.ndarray, tuple[int, ...]]:
    """The components of ``low`` that overlap the (connected) ``core`` (flat pixel indices),
    and their box ``(x, y, w, h)``."""
    if core_in_low:  # the core lies in one component: fill it from a core pixel
        row, col = divmod(int(core[0]), low.shape[1])
        filled = np.zeros((low.shape[0] + 2, low.shape[1] + 2), np.uint8)
        flags = 8 | cv2.FLOODFILL_MASK_ONLY | (1 << 8)  # 8-connected, mark the mask with 1
        _, _, _, box = cv2.floodFill(low.view(np.uint8), filled, (col, row), 1, 0, 0, flags)
        return filled[1:-1, 1:-1].view(bool), box
    _, low_labels = cv2.connectedComponents(low.view(np.uint8), connectivity=8)
    keep = np.unique(low_labels.ravel()[core])
    keep = keep[keep > 0]
    comp = low_labels == keep[0] if keep.size == 1 else np.isin(low_labels, keep)
    return comp, cv2.boundingRect(comp.view(np.uint8))


def _outline_mask(
    resid: np.ndarray, core: np.ndarray
) -> tuple[np.ndarray, float, tuple[int, int, int, int]]:
    """The bead's mask redrawn at :data:`OUTLINE_LEVEL` of its peak, holes filled, the peak, and
    the mask's box ``(row0, row1, col0, col1)`` (end exclusive).

    The low-level components that overlap the thresholded ``core`` (a component's flat pixel
    indices, in raster order) make up the mask.
    """
    core_values = resid.ravel()[core]
    peak = percentile(core_values, PEAK_PERCENTILE)
    level = OUTLINE_LEVEL * peak
    comp, (x, y, w, h) = _outline_component(resid > level, core, bool((core_values > level).all()))
    # holes filled within the box and a pixel of margin (the same contours as in the frame)
    r0, r1 = max(y - 1, 0), min(y + h + 1, comp.shape[0])
    c0, c1 = max(x - 1, 0), min(x + w + 1, comp.shape[1])
    mask = np.zeros(comp.shape, bool)
    mask[r0:r1, c0:c1] = fill_holes(comp[r0:r1, c0:c1])
    return mask, peak, (y, y + h, x, x + w)


def mask_moments(
    mask: np.ndarray, factor: int, *, origin_rc: tuple[int, int] | None = None
) -> tuple[tuple[float, float], float, float]:
    """Centroid (full-resolution ``(row, col)``), major-axis angle and elongation of a mask
    (``origin_rc``: the frame position of its corner when it is a crop of the frame's mask).

    The raw moments are sums of integers, exact in double precision as OpenCV's; the central
    ones follow from them by OpenCV's formulas, so that the results are OpenCV's to the bit.
    """
    if origin_rc is None:  # crop to its box: the rest adds nothing
        x, y, w, h = cv2.boundingRect(mask.view(np.uint8) if mask.dtype == bool else mask)
        mask, origin_rc = mask[y : y + h, x : x + w], (y, x)
    # (as floating-point matrix products: all integers well below 2**53, so exact)
    y = np.arange(origin_rc[0], origin_rc[0] + mask.shape[0], dtype=float)
    x = np.arange(origin_rc[1], origin_rc[1] + mask.shape[1], dtype=float)
    m = (mask if mask.dtype == bool else mask != 0).astype(float)  # as binaryImage=True
    per_row, per_col, row_x = m @ np.ones(m.shape[1]), np.ones(m.shape[0]) @ m, m @ x
    m00, m10, m01 = float(per_row.sum()), float(per_col @ x), float(per_row @ y)
    m20, m02, m11 = float(per_col @ (x * x)), float(per_row @ (y * y)), float(y @ row_x)
    inv_m00 = 1.0 / m00
    cx_cv, cy_cv = m10 * inv_m00, m01 * inv_m00  # as cv::moments
    mu20 = (m20 - m10 * cx_cv) / m00
    mu11 = (m11 - m10 * cy_cv) / m00
    mu02 = (m02 - m01 * cy_cv) / m00
    cy, cx = m01 / m00, m10 / m00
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
    coarse: tuple[np.ndarray, int] | None = None,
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
    coarse : (ndarray, int), keyword-only, optional
        ``downsample(image, factor=factor)`` when already computed (it is not modified): the
        same result without a second pass over the frame.

    Returns
    -------
    Segmentation
        ``found`` is false when nothing in the frame can be a bead.
    """
    coarse_img, factor = coarse_of(image, factor, coarse)
    bg, resid, noise_coarse = _subtract_background(coarse_img)
    thr = otsu(resid)
    # block averaging divides white noise by √(pixels averaged); report the full-res noise
    noise = max(noise_coarse * np.sqrt(pixels_per_coarse(factor)), 1e-12)

    def empty() -> Segmentation:  # built only when nothing is found (the median costs)
        return Segmentation(
            factor=factor,
            mask=np.zeros(coarse_img.shape, bool),
            found=False,
            background=float(np.median(bg)),
            noise=noise,
            peak=0.0,
        )

    if thr < MIN_SNR * noise_coarse:
        return empty()
    (pixels, labels), cents, cands = _candidates(resid, resid > thr, axis_horizontal)
    if not cands:
        return empty()
    cands = _rank_candidates(cands, cents, factor, axis_line)
    chosen, signal = cands[0]
    multiple = any(s >= SIMILAR_SIGNAL_FRACTION * signal for _, s in cands[1:])
    mask, peak, (r0, r1, c0, c1) = _outline_mask(resid, pixels[labels == chosen])
    crop = mask[r0:r1, c0:c1]
    centroid, orientation, elongation = mask_moments(crop, factor, origin_rc=(r0, c0))
    return Segmentation(
        factor=factor,
        mask=mask,
        found=True,
        background=float(bg[r0:r1, c0:c1][crop].mean()),  # the background is smooth under it
        noise=noise,
        peak=peak,
        centroid_rc=centroid,
        orientation_rad=orientation,
        elongation=elongation,
        n_candidates=len(cands),
        multiple=bool(multiple),
        clipped=r0 == 0 or c0 == 0 or r1 == mask.shape[0] or c1 == mask.shape[1],
    )


def coarse_of(
    image: np.ndarray, factor: int | None, coarse: tuple[np.ndarray, int] | None
) -> tuple[np.ndarray, int]:
    """The frame's :func:`downsample`, or the one given (checked against ``factor``)."""
    if coarse is None:
        return downsample(image, factor=factor)
    img, f = coarse
    if factor is not None and f != factor:
        raise ValueError(f"coarse image of block size {f} given with factor={factor}")
    if img.shape != (image.shape[0] // f, image.shape[1] // f):
        raise ValueError(f"coarse image {img.shape} is not the {image.shape} frame's by {f}")
    return img, f
