"""Where the edge profiles lie: lines of pixels across the coarse outline of the object.

:func:`profile_lines` spreads the profiles around the outline of a :class:`Segmentation`'s mask
(evenly in arc length plus turning angle, so the sharp poles of a long bead get their share),
each along the pixel row or column closest to the outline's normal; :func:`profile_chords`
gives the mask's extent along each. The fits on them are :mod:`~sdt_pipeline.image.edges`'
(fluorescence), :mod:`~sdt_pipeline.image.brightfield`'s and
:mod:`~sdt_pipeline.drop.edges`'.
"""

from __future__ import annotations

import cv2
import numpy as np

from sdt_pipeline.image.segment import Segmentation, coarse_to_full

__all__ = ["N_PROFILES", "across_half_chord", "profile_chords", "profile_lines"]

# Number of edge profiles around the bead: ~one per 10-25 px of outline for a millimetre bead,
# half spread by arc length, half by turning angle (the caps get their share).
N_PROFILES = 160
# Fewer profiles for a small bead: at least this spacing (px) along its outline, and never fewer
# than MIN_PROFILES.
MIN_PROFILE_SPACING_PX, MIN_PROFILES = 2.0, 16
# Outline smoothing (coarse px): removes the staircase of the mask's pixels; the turning angle
# that spreads the profiles is taken on a smoother copy still.
OUTLINE_SMOOTH_PX, TURNING_SMOOTH_PX = 5, 9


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


def profile_lines(seg: Segmentation) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The edge profiles around the coarse outline: ``(normal, base, direction, along_row)``.

    Through each outline point (:func:`_coarse_outline`; ``normal`` its outward normal), the
    profile is the row (``along_row``) or column of pixels closest to the normal: from its
    ``base`` pixel, outward by the unit step ``direction``.
    """
    pts, normal = _coarse_outline(seg)
    along_row = np.abs(normal[:, 1]) >= np.abs(normal[:, 0])
    step = np.where(along_row, np.sign(normal[:, 1]), np.sign(normal[:, 0])).astype(int)
    base = np.rint(pts).astype(int)
    direction = np.where(along_row[:, None], [[0, 1]], [[1, 0]]) * step[:, None]
    return normal, base, direction, along_row


def profile_chords(seg: Segmentation, base: np.ndarray, along_row: np.ndarray) -> np.ndarray:
    """The mask's extent (full px, float) along each profile's coarse row or column."""
    ci = np.clip(base // seg.factor, 0, np.array(seg.mask.shape) - 1)
    return _chords_at(seg.mask, seg.factor, np.where(along_row, ci[:, 0], ci[:, 1]), along_row)


def across_half_chord(seg: Segmentation, axis_angle_rad: float) -> float:
    """Half the mask's widest chord across the axis (full px, apparent): along the coarse
    columns for an axis nearer the rows' direction (``axis_angle_rad`` from the column
    direction), else along the coarse rows.

    The depth over which a body of revolution's projected thickness saturates along its axis
    (at its poles) is about its radius, not its half length: a profile along the axis takes
    the smaller as its thickness scale (see :func:`~sdt_pipeline.image.edges.fit_edges`).
    """
    horizontal = abs(np.cos(axis_angle_rad)) >= abs(np.sin(axis_angle_rad))
    m = seg.mask if horizontal else seg.mask.T
    lines = np.arange(m.shape[1])
    chords = _chords_at(m.T, seg.factor, lines, np.ones(lines.size, bool))
    return 0.5 * float(chords.max(initial=0.0))


def _chords_at(mask: np.ndarray, factor: int, line: np.ndarray, along_row: np.ndarray):
    """The mask's extent (full px) along the coarse rows ``line[along_row]`` and the coarse
    columns ``line[~along_row]``, in that one order (float): only the lines asked for."""
    out = np.zeros(line.size)
    for sel, m in ((along_row, mask), (~along_row, mask.T)):
        if sel.any():
            fwd, rev = m[line[sel]], m[line[sel], ::-1]  # gathered: contiguous either way
            span = m.shape[1] - np.argmax(rev, axis=1) - np.argmax(fwd, axis=1)
            out[sel] = np.where(fwd.any(axis=1), span * factor, 0)
    return out
