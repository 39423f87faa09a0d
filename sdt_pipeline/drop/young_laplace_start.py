"""Where a Young–Laplace fit (:func:`~sdt_pipeline.drop.young_laplace.fit_young_laplace`)
starts: the family member and apex radius of a drop's measured length and width, from a
model-free shape (:func:`start_from_size`) or from the edge points' box (:func:`start_from_points`).
Each returns the fit's starting keywords."""

from __future__ import annotations

import numpy as np

from sdt_pipeline.drop.young_laplace import lam_for_aspect_ratio
from sdt_pipeline.image.axis import axis_vectors
from solver.drop_family import pt_from_lam

__all__ = ["start_from_points", "start_from_size"]


def start_from_size(
    *, centre_rc: tuple[float, float], axis_angle_rad: float, length_px: float, width_px: float
) -> dict[str, object]:
    """The keywords ``centre_rc, axis_angle_rad, apex_radius_px, lam`` that start
    :func:`fit_young_laplace` on a drop of length ``L`` and true width ``D`` (px): the family
    member of that ``L/D`` and the apex radius that gives it that width."""
    lam = lam_for_aspect_ratio(length_px / width_px)
    apex = 0.5 * width_px / (1.0 + float(pt_from_lam(lam)[0]))
    start = {"centre_rc": centre_rc, "axis_angle_rad": axis_angle_rad}
    return {**start, "apex_radius_px": apex, "lam": lam}


def start_from_points(
    points_rc: np.ndarray, *, refractive_index: float, axis_angle_rad: float
) -> dict[str, object]:
    """The keywords ``centre_rc, axis_angle_rad, apex_radius_px, lam`` that start
    :func:`fit_young_laplace` on edge points ``(N, 2)`` (image ``(row, col)`` px, apparent) from
    their box about the axis ``axis_angle_rad``: its centre, ``L`` and ``n D`` (cheaper than the
    model-free shape, and as good a start)."""
    pts = np.asarray(points_rc, dtype=float)
    e_z, e_y = axis_vectors(axis_angle_rad)
    z, y = pts @ e_z, pts @ e_y
    length = float(z.max() - z.min())
    width = float(y.max() - y.min()) / float(refractive_index)
    mid_z, mid_y = 0.5 * float(z.max() + z.min()), 0.5 * float(y.max() + y.min())
    centre = mid_z * e_z + mid_y * e_y
    return start_from_size(
        centre_rc=(float(centre[0]), float(centre[1])),
        axis_angle_rad=axis_angle_rad,
        length_px=length,
        width_px=width,
    )
