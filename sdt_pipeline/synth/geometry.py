"""Bodies of revolution: meridian contours, their radius profile, volume and projection."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import PchipInterpolator

from sdt_pipeline.errors import SDTError

__all__ = [
    "ContourProfile",
    "SynthInputError",
    "contour_aspect_ratio",
    "contour_profile",
    "contour_volume_um3",
    "projected_thickness_um",
    "spheroid_contour_rz",
]


# A contour's pole may sit this close to the axis (as a fraction of its largest radius) and still
# be taken as touching it; FE contours end exactly on the axis, sampled ones nearly so.
POLE_RADIUS_TOLERANCE = 0.02


class SynthInputError(SDTError, ValueError):
    """An invalid input to the renderer (contour, settings or recording parameters)."""


def spheroid_contour_rz(r_eq: float, z_pole: float, *, n_points: int = 2001) -> NDArray:
    """Meridian contour of a spheroid, from the pole ``(0, z_pole)`` to the equator ``(r_eq, 0)``.

    Parameters
    ----------
    r_eq, z_pole : float
        Equatorial radius and polar half-length (any length unit; the contour has the same).
    n_points : int, optional
        Number of points, spaced evenly in the polar angle (dense near the pole).

    Returns
    -------
    ndarray, shape (n_points, 2)
        ``contour_rz``: columns ``r, z``.
    """
    if not (r_eq > 0 and z_pole > 0):
        raise SynthInputError(f"spheroid_contour_rz: radii must be > 0, got {r_eq}, {z_pole}")
    if n_points < 3:
        raise SynthInputError(f"spheroid_contour_rz: n_points must be >= 3, got {n_points}")
    theta = np.linspace(0.0, 0.5 * np.pi, n_points)
    r = r_eq * np.sin(theta)
    r[0] = 0.0
    z = z_pole * np.cos(theta)
    z[-1] = 0.0
    return np.column_stack([r, z])


@dataclass(frozen=True)
class ContourProfile:
    """``r²`` as a function of the distance ``s = |z − z_eq|`` from the equator (µm)."""

    r2: PchipInterpolator
    half_length_um: float
    r_max_um: float
    volume_um3: float

    def r2_at(self, s: NDArray) -> NDArray:
        s = np.abs(s)
        out = np.zeros_like(s, dtype=float)
        inside = s < self.half_length_um
        out[inside] = np.maximum(self.r2(s[inside]), 0.0)
        return out


def contour_profile(contour_rz_um: ArrayLike) -> ContourProfile:
    """Validate a meridian contour and build its ``r²(s)`` interpolant (monotone cubic in ``s``,
    which is smooth through the pole where ``r`` itself has a square-root behaviour)."""
    c = np.asarray(contour_rz_um, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2 or c.shape[0] < 3:
        raise SynthInputError(f"contour_rz_um: expected an (N >= 3, 2) array, got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise SynthInputError("contour_rz_um: contains NaN or infinite values")
    r, z = c[:, 0], c[:, 1]
    if np.any(r < 0):
        raise SynthInputError("contour_rz_um: radii r must be >= 0")
    if r[0] > r[-1]:  # given from the equator to the pole: turn it round
        r, z = r[::-1], z[::-1]
    s = np.abs(z - z[-1])
    order = np.argsort(s)
    s, r = s[order], r[order]
    keep = np.concatenate([[True], np.diff(s) > 0])
    s, r = s[keep], r[keep]
    if s.size < 3 or not np.all(np.diff(np.abs(z - z[-1])) < 0):
        raise SynthInputError(
            "contour_rz_um: z must run monotonically from the pole to the equator"
        )
    r_max = float(r.max())
    if r[-1] > POLE_RADIUS_TOLERANCE * r_max:
        raise SynthInputError(
            f"contour_rz_um: the pole end has r = {r[-1]:.4g}, off the axis (r_max = {r_max:.4g})"
        )
    r2 = r**2
    r2[-1] = 0.0
    interp = PchipInterpolator(s, r2, extrapolate=False)
    half_length = float(s[-1])
    volume = 2.0 * np.pi * float(interp.integrate(0.0, half_length))
    return ContourProfile(r2=interp, half_length_um=half_length, r_max_um=r_max, volume_um3=volume)


def contour_aspect_ratio(contour_rz: ArrayLike) -> float:
    """Full length over full width of the body of revolution of a meridian contour."""
    prof = contour_profile(contour_rz)
    return prof.half_length_um / prof.r_max_um


def contour_volume_um3(contour_rz_um: ArrayLike) -> float:
    """Volume of a body of revolution.

    Parameters
    ----------
    contour_rz_um : (N, 2) array_like
        Meridian contour (``r, z``, pole to equator; mirrored about the equator).

    Returns
    -------
    float
        Volume in the cube of the contour's unit (µm³ for µm).
    """
    return contour_profile(contour_rz_um).volume_um3


def projected_thickness_um(contour_rz_um: ArrayLike, z_um: ArrayLike, y_um: ArrayLike) -> NDArray:
    """Path length ``2 sqrt(r(z)² − y²)`` through the body along the line of sight (0 outside).

    Parameters
    ----------
    contour_rz_um : (N, 2) array_like
        Meridian contour, columns ``r, z`` (µm), from the pole to the equator.
    z_um, y_um : array_like
        Position along the axis (from the equator) and *true* (unmagnified) height across it.

    Returns
    -------
    ndarray
        Path length in µm, broadcast over ``z_um`` and ``y_um``.
    """
    prof = contour_profile(contour_rz_um)
    z, y = np.broadcast_arrays(np.asarray(z_um, float), np.asarray(y_um, float))
    return 2.0 * np.sqrt(np.maximum(prof.r2_at(z.ravel()).reshape(z.shape) - y**2, 0.0))
