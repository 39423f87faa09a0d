"""The capillary axis from the images of the capillary's two walls.

The walls of the capillary show as two thin bright lines along the axis, one on each side of the
bead (dark lines in backlit, brightfield frames: ``dark_lines``). Finding them gives the axis
(midway between them) independently of the bead, hence the bead's offset from it, and their
apparent separation (``n`` × the inner diameter) checks the optics. Coordinates as in
:mod:`sdt_pipeline.image.axis`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from sdt_pipeline.image.segment import Segmentation, coarse_to_full
from sdt_pipeline.physics import robust_sigma

__all__ = ["WallAxis", "find_walls"]

# Rows within this margin (px) of the bead are not searched for walls.
WALL_BEAD_CLEARANCE_PX = 20
# High-pass window (px) of the across-axis profile: wider than a wall line, narrower than the glow.
WALL_HIGHPASS_PX = 41
# A wall line must stand this many noise levels above its surroundings.
WALL_MIN_SNR = 5.0
# Strip length along the axis (px): short enough that a tilt of a few degrees moves a wall by
# only a few px within it.
WALL_STRIP_PX = 128
# Strips whose wall separation differs from the median by more than this (px) saw something else.
WALL_CONSISTENCY_PX = 6.0
# The bead sits near the axis: the walls' midpoint must be within this fraction of their
# separation of the bead's centre.
WALL_AXIS_TOLERANCE = 0.1
# A wall's image is a thin line: wider peaks (px at half height) are something else.
WALL_MAX_WIDTH_PX = 16
# With the capillary diameter known, the walls must be this close (fraction) to n × diameter.
WALL_SEPARATION_TOLERANCE = 0.05


@dataclass(frozen=True)
class WallAxis:
    """The capillary axis found from the two walls' images.

    Attributes
    ----------
    point_rc : tuple[float, float]
        A point of the axis (midway between the walls), full-resolution ``(row, col)`` px.
    angle_rad : float
        Axis angle from the column direction (positive toward increasing row); NaN when the
        walls were seen in one strip only (no direction).
    separation_px : float
        Apparent distance between the walls (``n`` × the capillary's inner diameter).
    """

    point_rc: tuple[float, float]
    angle_rad: float
    separation_px: float


def _peak_width(hp: np.ndarray, i: int) -> int:
    """Full width (px) of the peak of ``hp`` at ``i`` where it stays above half its height."""
    above = hp > 0.5 * hp[i]
    lo = i
    while lo > 0 and above[lo - 1]:
        lo -= 1
    hi = i
    while hi < hp.size - 1 and above[hi + 1]:
        hi += 1
    return hi - lo + 1


def _highpass(profiles: np.ndarray) -> np.ndarray:
    """Each column of ``profiles`` minus its running median over :data:`WALL_HIGHPASS_PX`
    samples (the ends extended by their value): all the strips at once, exactly as
    ``scipy.ndimage.median_filter(..., mode="nearest")`` (an odd window's median is one of its
    samples), without importing scipy into the frame stage; in double precision, the medians
    taken in the profiles' own dtype (single precision: a quarter less time, the same samples)."""
    half = WALL_HIGHPASS_PX // 2
    padded = np.pad(profiles, ((half, half), (0, 0)), mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, WALL_HIGHPASS_PX, axis=0)
    median = np.partition(windows, half, axis=-1)[..., half]
    return profiles.astype(np.float64) - median


def _wall_pair(
    hp: np.ndarray, centre: float, noise: float, exclude: tuple[float, float] | None
) -> tuple[float, float] | None:
    """The strongest thin line on each side of ``centre`` (outside ``exclude``) in a high-passed
    profile (:func:`_highpass`), sub-pixel."""
    mad = robust_sigma(hp)
    level = WALL_MIN_SNR * max(mad, noise, 1e-9)
    idx = np.arange(1, hp.size - 1)
    peaks = idx[(hp[idx] > hp[idx - 1]) & (hp[idx] >= hp[idx + 1]) & (hp[idx] > level)]
    if exclude is not None:
        peaks = peaks[(peaks < exclude[0]) | (peaks > exclude[1])]
    peaks = np.array([i for i in peaks if _peak_width(hp, i) <= WALL_MAX_WIDTH_PX], dtype=int)
    above, below = peaks[peaks < centre], peaks[peaks > centre]
    if above.size == 0 or below.size == 0:
        return None
    # the strongest line on each side of the bead
    a = above[np.argmax(hp[above])]
    b = below[np.argmax(hp[below])]

    def sub(i):  # parabolic sub-pixel peak
        y0, y1, y2 = hp[i - 1], hp[i], hp[i + 1]
        den = y0 - 2 * y1 + y2
        return i + (0.5 * (y0 - y2) / den if den < 0 else 0.0)

    return sub(a), sub(b)


def _strip_walls(
    image: np.ndarray,
    seg: Segmentation,
    *,
    vertical: bool,
    expected_separation_px: float | None,
    dark_lines: bool = False,
) -> list[tuple[float, float, float]]:
    """``(along, upper, lower)`` of the walls seen in each strip along the axis (px).

    ``along`` is the strip's centre along the axis, ``upper`` and ``lower`` the two walls across
    it; strips whose walls are not centred on the bead or not at the expected separation are
    left out.
    """
    img = image.T if vertical else image
    mask = seg.mask.T if vertical else seg.mask
    centre = seg.centroid_rc[1] if vertical else seg.centroid_rc[0]
    margin = WALL_BEAD_CLEARANCE_PX + WALL_HIGHPASS_PX // 2  # the bead's edges upset the high-pass
    found = []
    n_strips = img.shape[1] // WALL_STRIP_PX
    if n_strips == 0:
        return found
    # float32: OpenCV rounds an integer image's strip means to integers, and those steps of
    # one grey level would pass for thin lines where the noise is below a grey level
    src = img[:, : n_strips * WALL_STRIP_PX].astype(np.float32, copy=False)
    # all strip means in one pass (OpenCV reads the transposed or cropped view in place)
    means = cv2.resize(src, (n_strips, img.shape[0]), interpolation=cv2.INTER_AREA)
    noise = seg.noise / np.sqrt(WALL_STRIP_PX)
    profiles = -means if dark_lines else means  # backlit: the walls are dark lines, found
    hp_all = _highpass(profiles)  # as peaks of the negative
    for n_s in range(n_strips):
        s0 = n_s * WALL_STRIP_PX
        c0, c1 = s0 // seg.factor, (s0 + WALL_STRIP_PX) // seg.factor + 1
        bead_rows = np.nonzero(mask[:, c0:c1].any(axis=1))[0]
        exclude = None
        if bead_rows.size:
            exclude = (
                coarse_to_full(bead_rows[0], seg.factor) - margin,
                coarse_to_full(bead_rows[-1], seg.factor) + margin,
            )
        pair = _wall_pair(hp_all[:, n_s], centre, noise, exclude)
        if pair is None:
            continue
        sep = pair[1] - pair[0]
        if abs(0.5 * (pair[0] + pair[1]) - centre) > WALL_AXIS_TOLERANCE * sep:
            continue
        if expected_separation_px is not None and (
            abs(sep / expected_separation_px - 1) > WALL_SEPARATION_TOLERANCE
        ):
            continue
        found.append((s0 + 0.5 * WALL_STRIP_PX, pair[0], pair[1]))
    return found


def _axis_from_strips(found: list[tuple[float, float, float]], *, vertical: bool) -> WallAxis:
    """The axis through the midpoints of the strips that agree on the walls' separation."""
    along, upper, lower = (np.array(v) for v in zip(*found, strict=True))
    sep = lower - upper
    keep = np.abs(sep - np.median(sep)) <= WALL_CONSISTENCY_PX  # strips that saw the same walls
    if not keep.any():
        # two groups of strips that disagree: the median falls between them; keep the strips
        # agreeing with the one nearest it (an actual separation)
        nearest = sep[np.argmin(np.abs(sep - np.median(sep)))]
        keep = np.abs(sep - nearest) <= WALL_CONSISTENCY_PX
    along, upper, lower = along[keep], upper[keep], lower[keep]
    mid = 0.5 * (upper + lower)
    if along.size >= 2 and np.ptp(along) > 0:
        slope, intercept = np.polyfit(along, mid, 1)
        a_mid = float(along.mean())
        c_mid = float(intercept + slope * a_mid)
        angle = float(np.arctan(slope))
    else:
        a_mid, c_mid, angle = float(along.mean()), float(mid.mean()), np.nan
    sep_px = float(np.mean(lower - upper))
    if vertical:
        # transposed: 'along' is the row, 'across' the column; angle measured from the columns
        return WallAxis(point_rc=(a_mid, c_mid), angle_rad=np.pi / 2 - angle, separation_px=sep_px)
    return WallAxis(point_rc=(c_mid, a_mid), angle_rad=angle, separation_px=sep_px)


def find_walls(
    image: np.ndarray,
    seg: Segmentation,
    *,
    vertical: bool = False,
    expected_separation_px: float | None = None,
    dark_lines: bool = False,
) -> WallAxis | None:
    """The capillary axis midway between the walls' images, if both walls are visible.

    The frame is cut into strips along the axis; in each, it is averaged along the axis and
    high-pass filtered, and the strongest thin line on each side of the bead (away from the
    bead's own rows) is taken as a wall. Strips that agree on the separation give the axis: a
    line fitted through their midpoints (its direction too when two or more strips agree).

    Parameters
    ----------
    image : ndarray
        Full-resolution ``(row, col)`` frame.
    seg : Segmentation
        The bead (its mask tells where the strips may be).
    vertical : bool, keyword-only
        The axis runs along the rows (else along the columns).
    expected_separation_px : float, keyword-only, optional
        Apparent wall separation expected from the capillary's diameter (``n D`` in px); walls
        further than :data:`WALL_SEPARATION_TOLERANCE` from it are rejected.
    dark_lines : bool, keyword-only
        The walls are dark lines on a bright background (backlit, brightfield imaging) rather
        than bright ones.

    Returns
    -------
    WallAxis or None
    """
    if not seg.mask.any():
        return None
    found = _strip_walls(
        image,
        seg,
        vertical=vertical,
        expected_separation_px=expected_separation_px,
        dark_lines=dark_lines,
    )
    if not found:
        return None
    return _axis_from_strips(found, vertical=vertical)
