"""The bead's shape as a body of revolution: length, width, volume and centroid.

The silhouette of a body of revolution is mirror-symmetric about its axis; the edge points
(:mod:`sdt_pipeline.image.edges`) are taken to the axis frame (:mod:`sdt_pipeline.image.axis`),
the poles found from the caps, the top and bottom outlines joined by a smooth closed curve, and
the true radius profile (apparent heights divided by the refractive index) revolved about the
axis for the volume.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdt_pipeline.image.axis import axis_vectors
from sdt_pipeline.image.edges import EdgeFit
from sdt_pipeline.image.spline import periodic_cubic
from sdt_pipeline.physics import median

__all__ = [
    "BeadShape",
    "bead_shape",
    "symmetry_axis",
]

# Edge points whose normal is within this angle of the axis belong to a pole cap.
CAP_HALF_ANGLE_DEG = 35.0
# Below this relative difference of its principal moments the outline is round: any direction
# is a symmetry axis, and the given one is kept.
ROUND_MOMENT_TOLERANCE = 0.01
# Points of the dense outline the volume is integrated on.
OUTLINE_DENSE_POINTS = 2000
# The width is fitted within this fraction of the half-length of the equator, by an even
# polynomial with this many terms (1, u², u⁴, u⁶: exact to ~1e-4 for a spheroid there).
EQUATOR_WINDOW, EQUATOR_POLY_TERMS = 0.5, 4
# Points of the grid along the axis the radius profile is sampled on.
PROFILE_GRID_POINTS = 801
# At least this many edge points, and this many on each side of the axis, make a shape.
MIN_SHAPE_POINTS, MIN_SIDE_POINTS = 12, 4
# Points of the window the equator's polynomials are evaluated on (for their maximum).
EQUATOR_FINE_POINTS = 201

_EQUATOR_POWERS = 2 * np.arange(EQUATOR_POLY_TERMS)
# the equator's basis on its window, once
_EQUATOR_FINE = (
    np.linspace(-EQUATOR_WINDOW, EQUATOR_WINDOW, EQUATOR_FINE_POINTS)[:, None] ** _EQUATOR_POWERS
)
_EQUATOR_FINE.flags.writeable = False


@dataclass(frozen=True)
class BeadShape:
    """The bead's shape from its edge points, in full-resolution pixels.

    Lengths along the axis are in px; across it ``_app`` means apparent (magnified by ``n``)
    and ``_true`` divided by ``n``; volumes in true px³.

    Attributes
    ----------
    length_px : float
        Pole-to-pole length ``d_max``.
    width_app_px, width_true_px : float
        Largest width across the axis, ``d_min`` apparent and true.
    volume_px3 : float
        Volume of the solid of revolution of the true radius profile.
    area_true_px2 : float
        Area of the true (unmagnified) silhouette.
    centroid_rc : tuple[float, float]
        Volume centroid, image ``(row, col)`` px.
    axis_angle_rad : float
        Direction of the bead's symmetry axis used (see module docstring).
    ellipse_residual : float
        Rms deviation of the half-width profile from the ellipse with the same length and width,
        as a fraction of the half-width.
    z_px, radius_true_px : ndarray
        The radius profile ``r(z)`` (true), ``z`` from the volume centroid along ``e_z``.
    """

    length_px: float
    width_app_px: float
    width_true_px: float
    volume_px3: float
    area_true_px2: float
    centroid_rc: tuple[float, float]
    axis_angle_rad: float
    ellipse_residual: float
    z_px: np.ndarray
    radius_true_px: np.ndarray


def symmetry_axis(pts: np.ndarray, start: float) -> float:
    """Principal axis of the outline polygon's area moments nearest ``start`` (angle from the
    columns, toward increasing row). The image of a body of revolution is mirror-symmetric about
    its axis, which is therefore a principal axis of the silhouette."""
    centre = pts.mean(axis=0)
    order = np.argsort(np.arctan2(pts[:, 0] - centre[0], pts[:, 1] - centre[1]))
    y, x = (pts[order] - centre).T  # rows, cols
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = cross.sum() / 2
    if abs(area) < 1e-9:
        return start
    cx = ((x + x1) * cross).sum() / (6 * area)
    cy = ((y + y1) * cross).sum() / (6 * area)
    ixx = ((x**2 + x * x1 + x1**2) * cross).sum() / (12 * area) - cx**2
    iyy = ((y**2 + y * y1 + y1**2) * cross).sum() / (12 * area) - cy**2
    ixy = ((x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y) * cross).sum() / (24 * area) - cx * cy
    spread = np.hypot((ixx - iyy) / 2, ixy)
    if spread < ROUND_MOMENT_TOLERANCE * (ixx + iyy) / 2:
        return start
    theta = 0.5 * np.arctan2(2 * ixy, ixx - iyy)
    # the two principal axes: take the one nearest the start (angles modulo π)
    cands = np.array([theta, theta + np.pi / 2])
    dist = np.abs((cands - start + np.pi / 2) % np.pi - np.pi / 2)
    best = cands[np.argmin(dist)]
    return float(start + ((best - start + np.pi / 2) % np.pi - np.pi / 2))


def _smooth_outline(z: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dense points of the periodic cubic spline through the outline points (ordered by angle)."""
    order = np.argsort(np.arctan2(y, z - 0.5 * (z.max() + z.min())))
    pts = np.column_stack([z[order], y[order]])
    chord = np.diff(pts, axis=0, append=pts[:1])
    step = np.sqrt(np.add.reduce(chord * chord, axis=1))  # as np.linalg.norm(chord, axis=1)
    keep = step > 1e-6  # no repeated points
    pts, step = pts[keep], step[keep]
    param = np.concatenate([[0.0], np.cumsum(step)])
    closed = np.vstack([pts, pts[:1]])
    dense = periodic_cubic(
        param, closed, np.linspace(0.0, param[-1], OUTLINE_DENSE_POINTS, endpoint=False)
    )
    return dense[:, 0], dense[:, 1]


def _pole(z: np.ndarray, y: np.ndarray, sign: int, centre: float) -> float:
    """Pole position from cap points: ``(z − centre)²`` as an even quadratic in ``y`` (exact for
    an ellipse, whose cap a polynomial ``z(y)`` only approximates), vertex at ``y = 0``."""
    if z.size >= 5:
        basis = np.column_stack([np.ones_like(y), y**2, y**4])
        coef = np.linalg.lstsq(basis, (z - centre) ** 2, rcond=None)[0]
        if coef[0] > 0:
            return float(centre + sign * np.sqrt(coef[0]))
    return float(z.max() if sign > 0 else z.min())


def _side_profiles(
    z: np.ndarray, y: np.ndarray
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Top (y > 0) and bottom boundary points as ``(z, y)``, sorted by z."""
    out = []
    top = y > 0
    for half in (top, ~top):
        zh, yh = z[half], y[half]
        if zh.size > 1 and (zh[1:] < zh[:-1]).all():  # a dense outline's side runs backward:
            out.append((zh[::-1], yh[::-1]))  # the same order as argsort's (no ties), faster
            continue
        order = np.argsort(zh)
        out.append((zh[order], yh[order]))
    return out[0], out[1]


def _centre_between_sides(
    pts: np.ndarray, origin: np.ndarray, cap: np.ndarray, e_z: np.ndarray, e_y: np.ndarray
) -> np.ndarray | None:
    """``origin`` moved across the axis to midway between the top and bottom outlines (the
    median over the side points where both are seen); None when a side has too few points."""
    rel = pts - origin
    z, y = rel @ e_z, rel @ e_y
    (zt, yt), (zb, yb) = _side_profiles(z, y)
    if zt.size < MIN_SIDE_POINTS or zb.size < MIN_SIDE_POINTS:
        return None
    z_lo, z_hi = max(zt[0], zb[0]), min(zt[-1], zb[-1])
    side = (~cap) & (z > z_lo) & (z < z_hi)
    if np.count_nonzero(side) >= MIN_SIDE_POINTS:
        zs = z[side]
        mid = 0.5 * (np.interp(zs, zt, yt) + np.interp(zs, zb, yb))
        origin = origin + median(mid) * e_y
    return origin


def _poles(z: np.ndarray, y: np.ndarray, cap: np.ndarray) -> tuple[float, float]:
    """``(z_left, z_right)``: each pole from its cap's points (all points of its side when the
    cap has none)."""
    ends = []
    sign_z = np.sign(z)
    centre = 0.5 * (z.max() + z.min())
    for sign in (-1, 1):
        sel = cap & (sign_z == sign)
        if not sel.any():
            sel = sign_z == sign
        ends.append(_pole(z[sel], y[sel], sign, centre))
    return ends[0], ends[1]


def _dense_sides(
    z: np.ndarray, y: np.ndarray, z_left: float, z_right: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Top and bottom outline ``(zt, yt, zb, yb)`` of the smooth closed curve through the points
    and the poles, each running from pole to pole.

    A smooth curve and not a polygon: a polygon through the points would cut the convex outline
    short between them and bias the volume.
    """
    zd, yd = _smooth_outline(np.append(z, [z_left, z_right]), np.append(y, [0.0, 0.0]))
    inside = (zd >= z_left) & (zd <= z_right)
    (zt, yt), (zb, yb) = _side_profiles(zd[inside], yd[inside])
    zt, yt = np.concatenate([[z_left], zt, [z_right]]), np.concatenate([[0.0], yt, [0.0]])
    zb, yb = np.concatenate([[z_left], zb, [z_right]]), np.concatenate([[0.0], yb, [0.0]])
    return zt, yt, zb, yb


def _trapezoid(values: np.ndarray, step: np.ndarray) -> np.float64:
    """``np.trapezoid(values, x)`` with ``step = np.diff(x)`` (numpy's own sum, to the bit)."""
    return (step * (values[1:] + values[:-1]) / 2.0).sum()


def _equator_half_width(
    z: np.ndarray,
    y: np.ndarray,
    side: np.ndarray,
    sides: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    z_left: float,
    z_right: float,
) -> float:
    """Largest apparent half-width: an even polynomial near the equator, else the outline's max.

    The bead is symmetric about its equator, so near it the top and the bottom outline are each
    fitted with an even polynomial in the distance from the equator (separately: their sum does
    not depend on where the axis is drawn between them, nor on how many points each has).
    """
    u = (z - 0.5 * (z_left + z_right)) / (0.5 * (z_right - z_left))
    near = side & (np.abs(u) < EQUATOR_WINDOW)
    halves = []
    for win in (near & (y > 0), near & (y < 0)):
        if np.count_nonzero(win) < 2 * EQUATOR_POLY_TERMS:
            break
        coef = np.linalg.lstsq(u[win, None] ** _EQUATOR_POWERS, np.abs(y[win]), rcond=None)[0]
        halves.append(_EQUATOR_FINE @ coef)
    if len(halves) == 2:
        return float(np.max(0.5 * (halves[0] + halves[1])))
    zt, yt, zb, yb = sides  # too few points near the equator: the outline's widest
    zs = z[side]
    return float((0.5 * (np.interp(zs, zt, yt) - np.interp(zs, zb, yb))).max())


def bead_shape(
    edges: EdgeFit, *, refractive_index: float, axis_angle_rad: float, refine_tilt: bool = True
) -> BeadShape | None:
    """The bead's length, width, volume and centroid from its edge points.

    With ``refine_tilt`` the axis direction is the principal axis of the outline's area moments
    nearest ``axis_angle_rad`` (the silhouette of a body of revolution is symmetric about its
    axis). The points are taken to the axis frame; the top and bottom outlines are interpolated
    on a common ``z`` grid; the axis is centred between them, and their half-distance is the
    apparent radius profile. Each
    pole is the vertex of a conic-like curve fitted to its cap's points; the width is the
    maximum of an even polynomial fitted to the half-width around the equator.

    Parameters
    ----------
    edges : EdgeFit
        Sub-pixel edge points.
    refractive_index : float, keyword-only
        ``n``: apparent heights are divided by it.
    axis_angle_rad : float, keyword-only
        Starting axis direction (from the walls, or the bead's moments).
    refine_tilt : bool, keyword-only
        Correct the direction from the outline's symmetry (leave false when the walls gave it).

    Returns
    -------
    BeadShape or None
        None when too few points are left on either side of the axis.
    """
    pts = edges.boundary_px_rc
    if pts.shape[0] < MIN_SHAPE_POINTS:
        return None
    angle = symmetry_axis(pts, axis_angle_rad) if refine_tilt else axis_angle_rad
    e_z, e_y = axis_vectors(angle)
    cap = np.abs(edges.normal_rc @ e_z) > np.cos(np.radians(CAP_HALF_ANGLE_DEG))
    origin = _centre_between_sides(pts, pts.mean(axis=0), cap, e_z, e_y)
    if origin is None:
        return None
    rel = pts - origin
    z, y = rel @ e_z, rel @ e_y
    z_left, z_right = _poles(z, y, cap)
    if not z_right > z_left:
        return None
    sides = _dense_sides(z, y, z_left, z_right)
    zt, yt, zb, yb = sides
    # the radius profile, revolved about the axis
    grid = np.linspace(z_left, z_right, PROFILE_GRID_POINTS)
    half_app = 0.5 * np.clip(np.interp(grid, zt, yt) - np.interp(grid, zb, yb), 0.0, None)
    r_true = half_app / refractive_index
    r2 = r_true**2
    step = np.diff(grid)
    r2_integral = _trapezoid(r2, step)
    volume = float(np.pi * r2_integral)
    area = float(_trapezoid(2 * r_true, step))
    z_c = float(_trapezoid(grid * r2, step) / r2_integral)
    y_max = _equator_half_width(z, y, ~cap, sides, z_left, z_right)
    # on the dense outline, evenly in z (independent of where the profiles happened to fall)
    length = z_right - z_left
    z_mid = 0.5 * (z_left + z_right)
    ell = y_max * np.sqrt(np.clip(1 - ((grid - z_mid) / (0.5 * length)) ** 2, 0, None))
    ellipse_residual = float(np.sqrt(np.mean((half_app - ell) ** 2)) / y_max)
    centroid = origin + z_c * e_z
    return BeadShape(
        length_px=float(length),
        width_app_px=2 * y_max,
        width_true_px=2 * y_max / refractive_index,
        volume_px3=volume,
        area_true_px2=area,
        centroid_rc=(float(centroid[0]), float(centroid[1])),
        axis_angle_rad=float(angle),
        ellipse_residual=ellipse_residual,
        z_px=grid - z_c,
        radius_true_px=r_true,
    )
