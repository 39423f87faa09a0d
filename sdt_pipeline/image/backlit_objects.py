"""Other objects beside a backlit drop: a satellite droplet, a bubble, dust on the axis.

At coarse resolution a small object a few pixels from the drop merges with its silhouette (the
dark masks are closed, then filled), and its outline would be fitted as the drop's. The drop is
the largest object on the axis: :func:`cut_necks` opens the coarse mask with a disk of
:data:`NECK_FRACTIONS` of its inscribed radius (a drop's convex outline survives it, a neck to
another object does not), keeps the largest part with a border of a few coarse pixels (the
staircase of its outline); what was cut off is another object touching the drop.
:func:`near_others` tells the edge points that lie close to such an object (their profiles
cross it), so that they can be left out.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["NECK_FRACTIONS", "OTHER_MARGIN_PX", "cut_necks", "near_others"]

#: The opening disks' radii tried, as fractions of the mask's inscribed radius.
NECK_FRACTIONS = (0.3, 0.5, 0.7)
#: Edge points within this many image px of a cut-off object are left out.
OTHER_MARGIN_PX = 6.0
# A cut-off part smaller than this fraction of the drop's mask is the outline's own roughness.
MIN_OTHER_FRACTION = 0.01
# The border (coarse px) given back to the opened drop; an object holds a disk of this radius
# (coarse px).
KEEP_BORDER, MIN_OBJECT_RADIUS = 2, 1.5


def _disk(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def _cut(mask: np.ndarray, radius: int) -> np.ndarray:
    """What an opening of ``radius`` cuts off the mask's largest part (bool mask)."""
    opened = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, _disk(radius))
    n_lab, labels, stats, _ = cv2.connectedComponentsWithStats(opened, connectivity=8)
    if n_lab < 2:
        return np.zeros_like(mask)
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    # a convex outline is its own opening but for the staircase of its pixels: a small border
    keep = cv2.dilate((labels == largest).astype(np.uint8), _disk(KEEP_BORDER)).astype(bool)
    others = mask & ~keep
    # slivers shaved off the outline are no object: an object holds a disk of its own
    n_o, lab_o = cv2.connectedComponents(others.astype(np.uint8), connectivity=8)
    depth = cv2.distanceTransform(others.astype(np.uint8), cv2.DIST_L2, 5)
    real = [k for k in range(1, n_o) if depth[lab_o == k].max() >= MIN_OBJECT_RADIUS]
    return np.isin(lab_o, real) if real else np.zeros_like(mask)


def cut_necks(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The drop's part of a coarse mask, and the other objects cut off from it.

    Openings of :data:`NECK_FRACTIONS` of the mask's inscribed radius are tried in turn, the
    first that cuts off an object (a part of at least :data:`MIN_OTHER_FRACTION` of the mask,
    holding a disk of :data:`MIN_OBJECT_RADIUS`) wins.

    Parameters
    ----------
    mask : ndarray of bool
        Coarse mask of the silhouette (holes filled).

    Returns
    -------
    (ndarray, ndarray)
        The drop's mask and the cut-off objects' (both bool, ``mask``'s shape; the second all
        false when nothing touches the drop).
    """
    none = np.zeros_like(mask)
    box = _box(mask)
    if box is None:
        return mask, none
    part = mask[box]  # the same openings, on the mask's box (zeros all round it) only
    inscribed = float(cv2.distanceTransform(part.astype(np.uint8), cv2.DIST_L2, 5).max())
    for fraction in NECK_FRACTIONS:
        radius = int(fraction * inscribed)
        if radius < 1:
            continue
        cut = _cut(part, radius)
        if cut.sum() >= MIN_OTHER_FRACTION * part.sum():
            others = none.copy()
            others[box] = cut
            return mask & ~others, others
    return mask, none


def _box(mask: np.ndarray) -> tuple[slice, slice] | None:
    """The mask's bounding box with a margin of zeros (none where it is empty): an opening,
    the border given back and the distances are the whole mask's there."""
    rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    if rows.size == 0:
        return None
    pad = 2 + KEEP_BORDER
    return (slice(max(rows[0] - pad, 0), rows[-1] + pad + 1),
            slice(max(cols[0] - pad, 0), cols[-1] + pad + 1))  # fmt: skip


def near_others(points_rc: np.ndarray, others: np.ndarray, factor: int) -> np.ndarray:
    """Per edge point ``(row, col)`` (full-resolution px), whether it lies within
    :data:`OTHER_MARGIN_PX` of a cut-off object (a coarse mask of block ``factor``)."""
    if not others.any() or points_rc.shape[0] == 0:
        return np.zeros(points_rc.shape[0], bool)
    dist = cv2.distanceTransform((~others).astype(np.uint8), cv2.DIST_L2, 5) * factor
    idx = np.clip((points_rc // factor).astype(int), 0, np.array(others.shape) - 1)
    return dist[idx[:, 0], idx[:, 1]] <= OTHER_MARGIN_PX + factor
