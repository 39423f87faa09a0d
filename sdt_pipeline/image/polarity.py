"""Is a frame fluorescence or brightfield? The polarity of the object against its background.

A fluorescent object is a bright blob on a dark background; a backlit (brightfield) one is a
silhouette on a bright background, with a dark rim inside its outline and often a brighter
core. :func:`detect_polarity` decides by the sign of the residual (frame minus a smooth
background) in the object's outermost band: a bright core inside a dark rim does not fool it,
nor do walls of either sign (thin lines spanning the field are left out) or dust (the object
is the strongest component). :func:`coarse_residual` is the block-averaged frame minus its
background, shared with :func:`~sdt_pipeline.image.brightfield.segment_silhouette`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from sdt_pipeline.image.background import fit_background
from sdt_pipeline.image.segment import (
    MIN_SNR,
    coarse_of,
    downsample,
    fill_holes,
    wall_like,
)
from sdt_pipeline.physics import median, percentile, robust_sigma

__all__ = ["POLARITY_MIN_SCORE", "CoarseResidual", "Polarity", "coarse_residual", "detect_polarity"]

#: The object's outer band must differ from the background by this many (coarse) noise levels
#: for the polarity to be decided.
POLARITY_MIN_SCORE = 5.0
# Pixels further than this many robust sigmas from the frame's median are left out of the
# background fit (the object, walls, dust), after dilation by BACKGROUND_MARGIN (coarse px).
POLARITY_EXCLUDE_NSIGMA, BACKGROUND_MARGIN_PX = 3.0, 4
# The object is where the residual exceeds max(MIN_SNR noise, this fraction of its 99.9th
# percentile); its outer band is this many coarse pixels deep.
OBJECT_LEVEL_FRACTION, OUTER_BAND_PX = 0.2, 1


@dataclass(frozen=True)
class Polarity:
    """What kind of image a frame is.

    Attributes
    ----------
    kind : {"bright", "dark"} or None
        ``"bright"``: a bright object on a dark background (fluorescence); ``"dark"``: a
        dark-rimmed silhouette on a bright background (brightfield); None: no object stands out.
    score : float
        Mean residual of the object's outer band over the coarse noise (signed: > 0 bright).
    """

    kind: Literal["bright", "dark"] | None
    score: float


@dataclass(frozen=True)
class CoarseResidual:
    """A frame's block-averaged copy minus its smooth background (shared by the polarity check
    and the silhouette's segmentation).

    Attributes
    ----------
    coarse : ndarray
        The block-averaged frame (:func:`~sdt_pipeline.image.downsample`).
    factor : int
        Its block size.
    resid : ndarray
        ``coarse`` minus a smooth polynomial background fitted away from outliers of either
        sign (the object, walls, dust).
    noise : float
        Robust standard deviation of the background residual (coarse pixels).
    """

    coarse: np.ndarray
    factor: int
    resid: np.ndarray
    noise: float


def _level_spread(coarse: np.ndarray) -> tuple[float, float]:
    """The coarse image's median and robust spread (on every other pixel: enough)."""
    sample = coarse[::2, ::2].ravel()
    med = float(median(sample))
    return med, robust_sigma(sample, centre=med)


def coarse_residual(
    image: np.ndarray, *, factor: int | None = None, coarse: tuple[np.ndarray, int] | None = None
) -> CoarseResidual:
    """The :class:`CoarseResidual` of a frame.

    Parameters
    ----------
    image : ndarray
        2-D ``(row, col)`` frame, any numeric dtype.
    factor : int, keyword-only, optional
        Block size of the coarse image (default: see :func:`~sdt_pipeline.image.downsample`).
    coarse : (ndarray, int), keyword-only, optional
        ``downsample(image, factor=factor)`` when already computed (kept, not modified, as
        :attr:`CoarseResidual.coarse`): the frame is then not read again.

    Returns
    -------
    CoarseResidual
    """
    coarse, factor = coarse_of(image, factor, coarse)
    med, spread = _level_spread(coarse)
    if spread == 0 and factor > 1 and np.issubdtype(image.dtype, np.integer):
        # an integer frame's block means come rounded: a background flat to within a level
        # then has no spread left (everything would be an outlier): the means unrounded
        coarse, factor = downsample(image.astype(np.float32), factor=factor)
        med, spread = _level_spread(coarse)
    spread = max(spread, 1e-9)
    kernel = np.ones((2 * BACKGROUND_MARGIN_PX + 1,) * 2, np.uint8)
    outlier = (np.abs(coarse - med) > POLARITY_EXCLUDE_NSIGMA * spread).astype(np.uint8)
    bg, noise = fit_background(coarse, cv2.dilate(outlier, kernel).astype(bool))
    return CoarseResidual(coarse, factor, coarse - bg, max(noise, 1e-9))


def detect_polarity(
    image: np.ndarray,
    *,
    factor: int | None = None,
    residual: CoarseResidual | None = None,
    coarse: tuple[np.ndarray, int] | None = None,
) -> Polarity:
    """Decide whether a frame shows a bright object on dark or a dark silhouette on bright.

    Parameters
    ----------
    image : ndarray
        2-D ``(row, col)`` frame, any numeric dtype.
    factor : int, keyword-only, optional
        Block size of the coarse image (default: see :func:`~sdt_pipeline.image.downsample`).
    residual : CoarseResidual, keyword-only, optional
        The frame's :func:`coarse_residual`, when already computed.
    coarse : (ndarray, int), keyword-only, optional
        ``downsample(image, factor=factor)`` when already computed (used when ``residual`` is
        not given).

    Returns
    -------
    Polarity
    """
    res = residual
    if res is None:
        res = coarse_residual(image, factor=factor, coarse=coarse)
    resid, noise = res.resid, res.noise
    magnitude = np.abs(resid)
    level = max(MIN_SNR * noise, OBJECT_LEVEL_FRACTION * percentile(magnitude.ravel(), 99.9))
    strong = (magnitude > level).view(np.uint8)
    strong = cv2.morphologyEx(strong, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    n_lab, labels, stats, _ = cv2.connectedComponentsWithStats(strong, connectivity=8)
    # each component's weight from its own pixels (the labelled ones), in raster order
    where = np.flatnonzero(strong)
    weight = np.bincount(labels.ravel()[where], weights=magnitude.ravel()[where], minlength=n_lab)
    width, height = stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
    cands = [k for k in range(1, n_lab) if not wall_like(width[k], height[k], resid.shape, None)]
    if not cands:
        return Polarity(None, 0.0)
    mask = fill_holes(labels == max(cands, key=lambda k: weight[k]))
    inner = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=OUTER_BAND_PX)
    band = mask & ~inner.astype(bool)
    if not band.any():
        return Polarity(None, 0.0)
    score = float(resid[band].mean() / noise)
    if abs(score) < POLARITY_MIN_SCORE:
        return Polarity(None, score)
    return Polarity("bright" if score > 0 else "dark", score)
