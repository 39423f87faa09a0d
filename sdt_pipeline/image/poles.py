"""Whether a frame's edge points reach the bead's two poles.

The bead's length ``d_max`` comes from the points of its caps (:func:`~sdt_pipeline.image.shape.
bead_shape` fits each cap's vertex). When the profiles at a pole give no point (they failed or
were dropped as outliers in residual: at coarse pixels, where the bead spans few pixels, the
edge model can misfit a cap), the vertex is extrapolated from the cap's flanks and the length
comes out short with a scatter that says nothing of it: a confident wrong ``d``. The profiles
are spread around the outline so that the caps get their share (evenly in arc length plus
turning angle, :mod:`~sdt_pipeline.image.profiles`), so a cap that was found has a point whose
outline normal lies within a few degrees of the axis; :func:`poles_missing` says when either
pole has none within :data:`POLE_GAP_DEG` (the frame flag ``poles_missing``).
"""

from __future__ import annotations

import numpy as np

from sdt_pipeline.image.axis import axis_vectors

__all__ = ["POLE_GAP_DEG", "pole_gaps_deg", "poles_missing"]

# The largest angle (deg) between the axis and the outline normal of the edge point nearest
# each pole's direction for the pole to count as reached: the profiles' normals step by ~2-5°
# around a cap (N_PROFILES = 160, half spread by turning angle), so this leaves room for a few
# profiles lost at the pole, and far less than the cap's half angle (shape.CAP_HALF_ANGLE_DEG).
POLE_GAP_DEG = 10.0


def pole_gaps_deg(normal_rc: np.ndarray, axis_angle_rad: float) -> tuple[float, float]:
    """For each pole (toward ``+e_z``, toward ``−e_z``), the smallest angle (deg) between the
    axis direction and the outline normals ``normal_rc`` (``(N, 2)`` unit vectors, ``(row,
    col)``) of the edge points; 180 where there is no point at all."""
    normal = np.asarray(normal_rc, dtype=float).reshape(-1, 2)
    if normal.shape[0] == 0:
        return 180.0, 180.0
    e_z, _ = axis_vectors(axis_angle_rad)
    cos_z = np.clip(normal @ e_z, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos_z.max()))), float(np.degrees(np.arccos(-cos_z.min())))


def poles_missing(normal_rc: np.ndarray, axis_angle_rad: float) -> bool:
    """Whether the edge points miss a pole: no outline normal within :data:`POLE_GAP_DEG` of
    the axis at one end or the other (see :func:`pole_gaps_deg`)."""
    return max(pole_gaps_deg(normal_rc, axis_angle_rad)) > POLE_GAP_DEG
