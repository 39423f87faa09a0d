"""How far a backlit drop's rim stands out of the noise, measured at full resolution.

The segmentation's figures (:attr:`~sdt_pipeline.image.segment.Segmentation.snr`: the coarse
image's deepest darkness over a noise scaled up from the coarse image's) under-read a backlit
drop's rim: a thin or ramp rim (a couple of pixels dark) is averaged with the brighter core and
background in each coarse block, and a coarse image of an integer frame whose noise is below
one grey level per block is mostly one value (its median absolute deviation zero, the
background fit then falls back to the spread of the whole frame, drop included), which happens
with a linear camera response, where the bright background is flat to within a grey level.
Here both are measured on the frame itself, along the edge fit's own profiles:

- the **rim's depth**: on each profile (the outward normal through a fitted edge point) the
  darkness below that profile's background (the mean of its samples :data:`OUTSIDE_PX` beyond
  the edge), interpolated at whole-pixel steps from the edge; the median over the profiles at
  each step; the deepest of those inside the edge (within :data:`INSIDE_PX`);
- the **noise** per pixel: the spread of each profile's background samples (whole pixels, as
  recorded), the median over the profiles of their variance, corrected to a variance
  (Wilson–Hilferty: the median of χ²ₖ/k is ``(1 − 2/(9k))³``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdt_pipeline.image import EdgeFit
from sdt_pipeline.measure.frame import LOW_SNR

__all__ = ["INSIDE_PX", "OUTSIDE_PX", "RimContrast", "rim_contrast", "rim_quality"]

#: Whole-pixel steps beyond the edge where a profile's background is sampled (past the blur).
OUTSIDE_PX = (4, 5, 6, 7, 8, 9, 10)
#: The rim is looked for this far inside the edge (px; the thick rim of a large drop included).
INSIDE_PX = 12
# Fewer profiles than this give no figure (the segmentation's stands).
MIN_PROFILES = 8


@dataclass(frozen=True)
class RimContrast:
    """A backlit rim's depth and the frame's noise, at full resolution (frame units).

    Attributes
    ----------
    depth : float
        The rim's darkness below the background next to it.
    background : float
        The background's level next to the drop (median over the profiles).
    noise : float
        One pixel's noise in the background (1 σ).
    """

    depth: float
    background: float
    noise: float

    @property
    def snr(self) -> float:
        """The rim's depth over one pixel's noise."""
        return self.depth / self.noise if self.noise > 0 else np.inf

    @property
    def contrast(self) -> float:
        """The rim's depth over the background's level."""
        return self.depth / self.background if self.background > 0 else np.nan


def _bilinear(image: np.ndarray, rr: np.ndarray, cc: np.ndarray) -> np.ndarray:
    """``image`` at fractional ``(rr, cc)`` (NaN outside the frame)."""
    rows, cols = image.shape
    inside = (rr >= 0) & (rr <= rows - 1) & (cc >= 0) & (cc <= cols - 1)
    r0 = np.clip(np.floor(rr).astype(int), 0, rows - 2)
    c0 = np.clip(np.floor(cc).astype(int), 0, cols - 2)
    fr, fc = np.clip(rr - r0, 0, 1), np.clip(cc - c0, 0, 1)
    img = image.astype(np.float64, copy=False)
    top = img[r0, c0] * (1 - fc) + img[r0, c0 + 1] * fc
    bottom = img[r0 + 1, c0] * (1 - fc) + img[r0 + 1, c0 + 1] * fc
    return np.where(inside, top * (1 - fr) + bottom * fr, np.nan)


def _nearest(image: np.ndarray, rr: np.ndarray, cc: np.ndarray) -> np.ndarray:
    """The pixels nearest ``(rr, cc)``, as recorded (NaN outside the frame)."""
    ri, ci = np.rint(rr).astype(int), np.rint(cc).astype(int)
    inside = (ri >= 0) & (ri < image.shape[0]) & (ci >= 0) & (ci < image.shape[1])
    vals = image[np.clip(ri, 0, image.shape[0] - 1), np.clip(ci, 0, image.shape[1] - 1)]
    return np.where(inside, vals.astype(np.float64), np.nan)


def rim_contrast(image: np.ndarray, edges: EdgeFit) -> RimContrast | None:
    """The rim's depth, the background and the noise along the edge fit's profiles.

    Parameters
    ----------
    image : ndarray
        The full-resolution 2-D frame the edges were fitted on.
    edges : EdgeFit
        The backlit edge (:func:`~sdt_pipeline.image.brightfield.fit_step_edges`): its points
        and outward normals.

    Returns
    -------
    RimContrast or None
        None with fewer than :data:`MIN_PROFILES` profiles inside the frame.
    """
    pts, nrm = edges.boundary_px_rc, edges.normal_rc
    out = np.asarray(OUTSIDE_PX, float)
    r_out, c_out = (pts[:, k, None] + nrm[:, k, None] * out for k in (0, 1))
    bg = _nearest(image, r_out, c_out)
    ok = np.isfinite(bg).all(axis=1)
    if ok.sum() < MIN_PROFILES:
        return None
    bg, pts, nrm = bg[ok], pts[ok], nrm[ok]
    level = bg.mean(axis=1)
    t = -np.arange(INSIDE_PX + 1, dtype=float)
    darkness = level[:, None] - _bilinear(
        image, pts[:, 0, None] + nrm[:, 0, None] * t, pts[:, 1, None] + nrm[:, 1, None] * t
    )
    profile = np.nanmedian(darkness, axis=0) if np.isfinite(darkness).any(axis=0).all() else None
    if profile is None:  # a step inside the edge off the frame on every profile
        return None
    depth = profile.max()
    k = out.size - 1
    variance = float(np.median(bg.var(axis=1, ddof=1))) / (1 - 2 / (9 * k)) ** 3
    return RimContrast(float(depth), float(np.median(level)), float(np.sqrt(variance)))


def rim_quality(image: np.ndarray, edges: EdgeFit) -> dict:
    """A backlit frame row's ``snr``, ``contrast`` and ``low_contrast`` (``snr`` below
    :data:`~sdt_pipeline.measure.frame.LOW_SNR`) from :func:`rim_contrast`; empty when it
    gives no figure (the segmentation's stand)."""
    rim = rim_contrast(image, edges)
    if rim is None:
        return {}
    return {"snr": rim.snr, "contrast": rim.contrast, "low_contrast": bool(rim.snr < LOW_SNR)}
