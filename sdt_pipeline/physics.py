"""Physical constants and conversion formulas, each written once.

Everything here is a pure function of numbers or arrays, in SI units unless a name says
otherwise (``_um``). Imported by the measurement, the fit, the synthetic renderer and the
reports; it imports nothing of the package.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "G_M_S2",
    "MAD_TO_SIGMA",
    "RPM_RELATIVE_ACCURACY",
    "buoyancy_bound_m",
    "density_difference_err",
    "median",
    "omega_from_rpm",
    "percentile",
    "robust_sigma",
    "rpm_from_omega",
]

#: Standard gravity (m/s²).
G_M_S2 = 9.80665
#: σ of a normal distribution over its median absolute deviation (1 / Φ⁻¹(3/4)).
MAD_TO_SIGMA = 1.4826
#: Relative accuracy of an SDT's rotation rate (paper, Sec. IV A: "accurate to 1 %"): the
#: default of ``[instrument] rpm_rel_err`` and of ``sdt-fit --rpm-rel-err``.
RPM_RELATIVE_ACCURACY = 0.01


def omega_from_rpm(rpm: ArrayLike) -> NDArray:
    """Angular velocity ``2 π rpm / 60`` (rad/s) of a rotation rate in revolutions per minute."""
    return 2.0 * np.pi * np.asarray(rpm, dtype=float) / 60.0


def density_difference_err(rho_err_kg_m3: float) -> float:
    """1-sigma error of ``rho_fluid - rho_sample`` when each density has the independent error
    ``rho_err_kg_m3``: ``sqrt(2)`` times it."""
    return math.sqrt(2.0) * rho_err_kg_m3


def rpm_from_omega(omega_rad_s: ArrayLike) -> NDArray:
    """Rotation rate in revolutions per minute of an angular velocity (rad/s)."""
    return np.asarray(omega_rad_s, dtype=float) * 60.0 / (2.0 * np.pi)


def buoyancy_bound_m(
    omega_rad_s: ArrayLike, *, delta_rho_kg_m3: float, rho_fluid_kg_m3: float
) -> NDArray:
    """Largest buoyancy offset ``Δρ g / (ρ_fluid ω²)`` (m) of a light object from the axis.

    The inviscid limit (Currie & Van Nieuwkoop 1982); viscous drag only reduces the offset.
    """
    omega = np.asarray(omega_rad_s, dtype=float)
    return delta_rho_kg_m3 * G_M_S2 / (rho_fluid_kg_m3 * omega**2)


def median(values: ArrayLike):
    """``np.median(values)`` (of all the values; NaN when one is NaN), to the bit.

    For a float array one partition at the middle (a second order statistic costs as much
    again): the value just below it is the largest of the lower part.
    """
    values = np.asarray(values).ravel()
    n = values.size
    if n < 2 or values.dtype.kind != "f":
        return np.median(values)
    h = n // 2
    part = np.partition(values, h)
    upper = part[h:].max()  # NaN when there is one: NaNs sort last, max propagates them
    if np.isnan(upper):
        return upper
    # numpy's mean of the two middle values: their sum, halved, in the array's precision
    return part[h] if n % 2 else (part[:h].max() + part[h]) / 2


def percentile(values: ArrayLike, q: float) -> float:
    """``float(np.percentile(values, q))`` (linear interpolation), to the bit.

    For a float array the two order statistics around ``q`` from one partition, interpolated
    as numpy does (in the array's precision, from the nearer one).
    """
    values = np.asarray(values).ravel()
    n = values.size
    virtual = (n - 1) * (q / 100)
    if values.dtype.kind != "f" or not 0 <= virtual < n - 1:
        return float(np.percentile(values, q))
    lo = int(virtual)
    part = np.partition(values, lo)
    a, b = part[lo], part[lo + 1 :].min()  # NaNs sort last, min propagates them
    if np.isnan(a) or np.isnan(b):
        return math.nan
    t = virtual - lo
    diff = b - a
    return float(b - diff * (1 - t) if t >= 0.5 else a + diff * t)


def robust_sigma(values: ArrayLike, *, centre: float | None = None) -> float:
    """Robust standard deviation ``1.4826 × median |x − centre|`` (centre: the median)."""
    x = np.asarray(values, dtype=float)
    ref = median(x) if centre is None else centre
    return float(MAD_TO_SIGMA * median(np.abs(x - ref)))
