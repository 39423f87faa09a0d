"""The model outline of a bead in image pixels and the distance of edge points to it.

A model contour ``contour_rz`` (r, z in R0 units, pole to equator, from the model table at
``(alpha, beta)``) is put on the image as a star-shaped curve about the bead's centre: the
apparent polar radius ``rho(phi)`` in pixels (across the axis magnified by the refractive index
``n``, along it not), ``phi`` the polar angle from the axis in the apparent plane, folded into
``[0, pi/2]`` (the bead is symmetric about its axis and its equator). An edge point at polar
``(phi_i, rho_i)`` about the frame's centre lies ``(rho_i - rho(phi_i)) cos psi`` from the curve
along its normal (``cos psi = rho / sqrt(rho² + rho'²)``, the angle between the radius and the
normal; exact to first order in the distance), in pixels: the edge detector's scatter is in
pixels, so these residuals have one scale everywhere on the outline.

The frame's pose (centre ``(row, col)`` and axis angle ``theta``: ``e_z = (sin theta, cos
theta)``, ``e_y = (-cos theta, sin theta)`` as in :mod:`sdt_pipeline.overlay`) is free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "PolarOutline",
    "apparent_outline",
    "grid_obliqueness",
    "normal_distances_px",
    "polar_points",
]


@dataclass(frozen=True, eq=False)
class PolarOutline:
    """A model outline as the apparent polar radius ``rho(phi)`` (px), ``phi`` in [0, pi/2].

    Attributes
    ----------
    phi, rho : ndarray
        Polar angle from the axis and radius of the outline's samples (pole first).
    spline : scipy.interpolate.CubicSpline
        ``rho(phi)``, clamped (zero slope) at the pole and the equator.
    """

    phi: np.ndarray
    rho: np.ndarray
    spline: object

    def radius_and_cos(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``rho(phi)`` and ``cos psi`` (the radius's angle to the normal) at ``phi``."""
        rho = self.spline(phi)
        slope = self.spline(phi, 1)
        return rho, rho / np.sqrt(rho * rho + slope * slope)


def apparent_outline(
    contour_rz: np.ndarray, *, R0_um: float, pixel_size_um: float, refractive_index: float
) -> PolarOutline:
    """The model contour on the image as :class:`PolarOutline`.

    Parameters
    ----------
    contour_rz : ndarray, shape (N, 2)
        (r, z) in R0 units from the pole (r = 0) to the equator (z = 0).
    R0_um, pixel_size_um, refractive_index : float
        The bead's radius at rest, the pixel size along the axis and the magnification across.

    Raises
    ------
    ValueError
        The contour is not star-shaped about its centre (its polar angle does not increase).
    """
    from scipy.interpolate import CubicSpline  # lazy: the fit's other users need no scipy

    c = np.asarray(contour_rz, dtype=float)
    across = np.abs(c[:, 0]) * R0_um * refractive_index / pixel_size_um
    along = np.abs(c[:, 1]) * R0_um / pixel_size_um
    phi = np.arctan2(across, along)
    rho = np.hypot(across, along)
    if np.any(np.diff(phi) <= 0):
        raise ValueError("model contour is not star-shaped about its centre")
    phi[0], phi[-1] = 0.0, 0.5 * np.pi
    spline = CubicSpline(phi, rho, bc_type="clamped")
    return PolarOutline(phi=phi, rho=rho, spline=spline)


def polar_points(
    points_rc: np.ndarray, centre_rc: tuple[float, float] | np.ndarray, theta_rad: float
) -> tuple[np.ndarray, np.ndarray]:
    """Folded polar coordinates ``(phi, rho)`` (px) of edge points about a pose."""
    d = np.asarray(points_rc, dtype=float) - np.asarray(centre_rc, dtype=float)
    s, c = np.sin(theta_rad), np.cos(theta_rad)
    along = d[:, 0] * s + d[:, 1] * c
    across = -d[:, 0] * c + d[:, 1] * s
    return np.arctan2(np.abs(across), np.abs(along)), np.hypot(across, along)


def normal_distances_px(
    outline: PolarOutline,
    points_rc: np.ndarray,
    centre_rc: tuple[float, float] | np.ndarray,
    theta_rad: float,
) -> np.ndarray:
    """Signed distances (px, outward positive) of edge points from the outline at a pose."""
    phi, rho = polar_points(points_rc, centre_rc, theta_rad)
    rho_m, cos_psi = outline.radius_and_cos(phi)
    return (rho - rho_m) * cos_psi


def grid_obliqueness(
    outline: PolarOutline,
    points_rc: np.ndarray,
    centre_rc: tuple[float, float] | np.ndarray,
    theta_rad: float,
) -> np.ndarray:
    """``|sin 2 eta|`` of the outline's normal at each edge point: 0 where the normal runs
    along a pixel row or column, 1 where it is diagonal to the grid (the edge detector fits
    profiles along rows or columns, and its offset on edges it does not describe depends on
    how oblique the edge is to them)."""
    phi, _ = polar_points(points_rc, centre_rc, theta_rad)
    rho = outline.spline(phi)
    eta = phi - np.arctan2(outline.spline(phi, 1), rho) + theta_rad
    return np.abs(np.sin(2.0 * eta))
