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
    "ClampedSpline",
    "PolarOutline",
    "apparent_outline",
    "distances_and_obliqueness",
    "grid_obliqueness",
    "normal_distances_px",
    "polar_points",
    "pose_derivatives",
]


class ClampedSpline:
    """The cubic interpolating spline with zero slope at both ends (as
    ``scipy.interpolate.CubicSpline(x, y, bc_type="clamped")``), built and evaluated with
    less overhead: the contour fit builds one per speed and evaluation of its parameters.

    Parameters
    ----------
    x, y : ndarray
        Strictly increasing knots and the values there.
    """

    def __init__(self, x: np.ndarray, y: np.ndarray) -> None:
        from scipy.linalg import solve_banded  # lazy: the fit's other users need no scipy

        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        h = np.diff(x)
        slope = np.diff(y) / h
        # second derivatives m: the tridiagonal system of continuity, zero slope at the ends
        diag = np.empty(x.size)
        diag[0], diag[-1] = 2.0 * h[0], 2.0 * h[-1]
        diag[1:-1] = 2.0 * (h[:-1] + h[1:])
        rhs = np.empty(x.size)
        rhs[0], rhs[-1] = 6.0 * slope[0], -6.0 * slope[-1]
        rhs[1:-1] = 6.0 * np.diff(slope)
        bands = np.zeros((3, x.size))
        bands[0, 1:], bands[1], bands[2, :-1] = h, diag, h
        m = solve_banded((1, 1), bands, rhs, check_finite=False)
        # per interval, the cubic in t - x[i] (highest power first)
        self.x = x
        self.coefs = np.stack(
            [np.diff(m) / (6.0 * h), 0.5 * m[:-1], slope - h * (2.0 * m[:-1] + m[1:]) / 6.0, y[:-1]]
        )

    def value_and_slope(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The spline and its first derivative at ``t``."""
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(self.x, t) - 1, 0, self.x.size - 2)
        b = t - self.x[i]
        c3, c2, c1, c0 = self.coefs[:, i]
        return ((c3 * b + c2) * b + c1) * b + c0, (3.0 * c3 * b + 2.0 * c2) * b + c1

    def derivatives(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The spline and its first and second derivatives at ``t``."""
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(self.x, t) - 1, 0, self.x.size - 2)
        b = t - self.x[i]
        c3, c2, c1, c0 = self.coefs[:, i]
        value = ((c3 * b + c2) * b + c1) * b + c0
        return value, (3.0 * c3 * b + 2.0 * c2) * b + c1, 6.0 * c3 * b + 2.0 * c2

    def __call__(self, t: np.ndarray, nu: int = 0) -> np.ndarray:
        """The spline (``nu`` = 0) or its first derivative (``nu`` = 1) at ``t``."""
        if nu not in (0, 1):
            raise ValueError(f"ClampedSpline: derivative order {nu} not supported (0 or 1)")
        return self.value_and_slope(t)[nu]


@dataclass(frozen=True, eq=False)
class PolarOutline:
    """A model outline as the apparent polar radius ``rho(phi)`` (px), ``phi`` in [0, pi/2].

    Attributes
    ----------
    phi, rho : ndarray
        Polar angle from the axis and radius of the outline's samples (pole first).
    spline : ClampedSpline
        ``rho(phi)``, clamped (zero slope) at the pole and the equator.
    """

    phi: np.ndarray
    rho: np.ndarray
    spline: object

    def radius_and_cos(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``rho(phi)`` and ``cos psi`` (the radius's angle to the normal) at ``phi``."""
        rho, slope = self.spline.value_and_slope(phi)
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
    c = np.asarray(contour_rz, dtype=float)
    across = np.abs(c[:, 0]) * R0_um * refractive_index / pixel_size_um
    along = np.abs(c[:, 1]) * R0_um / pixel_size_um
    phi = np.arctan2(across, along)
    rho = np.hypot(across, along)
    if np.any(np.diff(phi) <= 0):
        raise ValueError("model contour is not star-shaped about its centre")
    phi[0], phi[-1] = 0.0, 0.5 * np.pi
    return PolarOutline(phi=phi, rho=rho, spline=ClampedSpline(phi, rho))


def polar_points(
    points_rc: np.ndarray, centre_rc: tuple[float, float] | np.ndarray, theta_rad: float
) -> tuple[np.ndarray, np.ndarray]:
    """Folded polar coordinates ``(phi, rho)`` (px) of edge points about a pose."""
    d = np.asarray(points_rc, dtype=float) - np.asarray(centre_rc, dtype=float)
    s, c = np.sin(theta_rad), np.cos(theta_rad)
    along = d[:, 0] * s + d[:, 1] * c
    across = -d[:, 0] * c + d[:, 1] * s
    return np.arctan2(np.abs(across), np.abs(along)), np.hypot(across, along)


def distances_and_obliqueness(
    outline: PolarOutline, points_rc: np.ndarray, centre_rc, theta_rad
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distances (px, outward positive) of edge points from the outline at a pose, and
    ``|sin 2 eta|`` of the outline's normal there: 0 where the normal runs along a pixel row
    or column, 1 where it is diagonal to the grid (the edge detector fits profiles along rows
    or columns, and its offset on edges it does not describe depends on how oblique the edge
    is to them). ``centre_rc`` and ``theta_rad`` may be one pose or one per point."""
    phi, rho = polar_points(points_rc, centre_rc, theta_rad)
    rho_m, slope = outline.spline.value_and_slope(phi)
    distance = (rho - rho_m) * rho_m / np.sqrt(rho_m * rho_m + slope * slope)
    eta = phi - np.arctan2(slope, rho_m) + theta_rad
    return distance, np.abs(np.sin(2.0 * eta))


def normal_distances_px(
    outline: PolarOutline,
    points_rc: np.ndarray,
    centre_rc: tuple[float, float] | np.ndarray,
    theta_rad: float,
) -> np.ndarray:
    """Signed distances (px, outward positive) of edge points from the outline at a pose."""
    return distances_and_obliqueness(outline, points_rc, centre_rc, theta_rad)[0]


def grid_obliqueness(
    outline: PolarOutline,
    points_rc: np.ndarray,
    centre_rc: tuple[float, float] | np.ndarray,
    theta_rad: float,
) -> np.ndarray:
    """``|sin 2 eta|`` of the outline's normal at each edge point
    (:func:`distances_and_obliqueness`)."""
    return distances_and_obliqueness(outline, points_rc, centre_rc, theta_rad)[1]


def pose_derivatives(
    outline: PolarOutline, points_rc: np.ndarray, centre_rc, theta_rad, oblique_px=0.0
) -> np.ndarray:
    """The derivatives (N, 3) of each point's distance less ``oblique_px`` times its
    obliqueness (:func:`distances_and_obliqueness`) by the pose: the centre's row and column
    (px) and the axis angle (rad). ``centre_rc``, ``theta_rad`` and ``oblique_px`` may be one
    value or one per point."""
    d = np.asarray(points_rc, dtype=float) - np.asarray(centre_rc, dtype=float)
    s, c = np.sin(theta_rad), np.cos(theta_rad)
    along = d[:, 0] * s + d[:, 1] * c
    across = -d[:, 0] * c + d[:, 1] * s
    rho = np.hypot(along, across)
    phi = np.arctan2(np.abs(across), np.abs(along))
    r, r1, r2 = outline.spline.derivatives(phi)
    norm2 = r * r + r1 * r1
    cos_psi, sin_psi = r / np.sqrt(norm2), r1 / np.sqrt(norm2)
    dpsi = (r2 * r - r1 * r1) / norm2  # d psi / d phi, psi = atan2(rho', rho)
    two_eta = 2.0 * (phi - np.arctan2(r1, r) + theta_rad)
    dobl = 2.0 * np.sign(np.sin(two_eta)) * np.cos(two_eta)  # d |sin 2 eta| / d eta
    # the distance (rho - rho_m(phi)) cos psi less o |sin 2 eta|, by rho, phi and eta
    by_rho = cos_psi
    by_phi = -r1 * cos_psi - (rho - r) * sin_psi * dpsi - oblique_px * dobl * (1.0 - dpsi)
    by_eta = -oblique_px * dobl
    # rho and the folded phi by the pose (along, across by the centre: -e_z, -e_y)
    sa, sb = np.sign(along), np.sign(across)
    rho_safe = np.maximum(rho, 1e-12)
    out = np.empty((len(d), 3))
    for j, (da, db) in enumerate(((-s, c), (-c, -s))):
        drho = (along * da + across * db) / rho_safe
        dphi = (np.abs(along) * sb * db - np.abs(across) * sa * da) / rho_safe**2
        out[:, j] = by_rho * drho + by_phi * dphi
    out[:, 2] = by_phi * sa * sb + by_eta  # the angle turns the point about the centre
    return out
