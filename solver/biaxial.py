"""The paper's biaxial (homogeneous-strain) model of the spinning bead; numpy/scipy only.

The bead is assumed to deform into a prolate spheroid ``X = lambda_b x, Y = lambda_b y,
Z = lambda_a z`` with ``lambda_a lambda_b**2 = 1``. The reduced energy per unit volume
(the paper's Eq. 7, G0 = R0 = 1) is

    eps(lambda_a) = alpha / (5 lambda_a) + (lambda_a**2 + 2 / lambda_a - 3) / 2
                    + (3 beta / 2) (1 / lambda_a + lambda_a**2 atan(sqrt(t)) / sqrt(t)),

``t = lambda_a**3 - 1`` (``arcsin(sqrt(t / (1 + t))) = atan(sqrt(t))``), minimised over
``lambda_a >= 1``; the aspect ratio is ``d = lambda_a**1.5``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from solver.state import CONTOUR_POINTS, State, reference_angles

VOLUME = 4.0 * math.pi / 3.0

# Below this |t| the series of atan(sqrt(t))/sqrt(t) is used (its 14 terms are exact to
# round-off there) to avoid 0/0 at the sphere.
_SERIES_T = 1e-2
_SERIES_TERMS = 14
# Step of the complex-step derivative (exact to round-off for analytic functions).
_CSTEP = 1e-30
# Root tolerance in lambda_a (relative); far below any use of d.
_XTOL = 1e-14


def _atan_ratio(t):
    """atan(sqrt(t)) / sqrt(t), analytic near t = 0 (complex-step safe)."""
    t = np.asarray(t)
    if abs(t) < _SERIES_T:
        return sum((-t) ** k / (2 * k + 1) for k in range(_SERIES_TERMS))
    q = np.sqrt(t)
    return np.arctan(q) / q


def reduced_energy(lam, alpha: float, beta: float):
    """Reduced energy ``eps = E / (G0 V0)`` of the spheroid of axial stretch ``lam``."""
    t = lam**3 - 1.0
    centrifugal = alpha / (5.0 * lam)
    elastic = 0.5 * (lam**2 + 2.0 / lam - 3.0)
    surface = 1.5 * beta * (1.0 / lam + lam**2 * _atan_ratio(t))
    return centrifugal + elastic + surface


def _denergy(lam: float, alpha: float, beta: float) -> float:
    return float(np.imag(reduced_energy(complex(lam, _CSTEP), alpha, beta)) / _CSTEP)


def _check(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} must be finite and >= 0")
    return arr


def axial_stretch(alpha, beta) -> np.ndarray:
    """Equilibrium axial stretch ``lambda_a`` (vectorised, broadcasting ``alpha``, ``beta``).

    Parameters
    ----------
    alpha, beta : array_like
        Cauchy and elasto-capillary numbers (>= 0).

    Returns
    -------
    ndarray
        ``lambda_a >= 1`` minimising :func:`reduced_energy`.
    """
    a, b = np.broadcast_arrays(_check("alpha", alpha), _check("beta", beta))
    out = np.ones(a.shape, dtype=float)
    for idx in np.ndindex(a.shape):
        ai, bi = float(a[idx]), float(b[idx])
        if ai == 0.0:
            continue
        hi = 2.0
        while _denergy(hi, ai, bi) <= 0.0:
            hi *= 2.0
        # d eps / d lambda = -alpha/5 < 0 at lambda = 1 and > 0 at hi: one root (eps convex
        # in practice there); it is the minimum.
        out[idx] = brentq(_denergy, 1.0, hi, args=(ai, bi), xtol=_XTOL, rtol=_XTOL)
    return out


def biaxial_aspect_ratio(alpha, beta) -> np.ndarray:
    """Aspect ratio ``d = lambda_a**1.5`` of the biaxial model (vectorised, broadcasting).

    Parameters
    ----------
    alpha, beta : array_like
        Cauchy and elasto-capillary numbers (>= 0).

    Returns
    -------
    ndarray
        ``d_max / d_min``, shape of the broadcast inputs.

    Raises
    ------
    ValueError
        Negative or non-finite inputs.
    """
    return axial_stretch(alpha, beta) ** 1.5


def biaxial_state(alpha: float, beta: float, *, n_points: int = CONTOUR_POINTS) -> State:
    """The biaxial equilibrium as a :class:`~solver.state.State` (spheroid contour).

    Parameters
    ----------
    alpha, beta : float
        Cauchy and elasto-capillary numbers (>= 0).
    n_points : int, optional
        Contour points, uniform in reference polar angle from the pole to the equator.

    Returns
    -------
    State
        ``mesh = "biaxial"``; energies are those of the whole bead.
    """
    lam = float(axial_stretch(float(alpha), float(beta)))
    lb = lam**-0.5
    theta = reference_angles(n_points)
    contour = np.column_stack([lb * np.sin(theta), lam * np.cos(theta)])
    contour[0, 0] = 0.0
    contour[-1, 1] = 0.0
    t = lam**3 - 1.0
    surf = 1.5 * float(beta) * (1.0 / lam + lam**2 * float(_atan_ratio(t))) * VOLUME
    return State(
        alpha=float(alpha),
        beta=float(beta),
        aspect_ratio=lam**1.5,
        d_max=2.0 * lam,
        d_min=2.0 * lb,
        contour_rz=contour,
        volume=VOLUME,
        energy_surface=surf,
        energy_elastic=0.5 * (lam**2 + 2.0 / lam - 3.0) * VOLUME,
        energy_centrifugal=float(alpha) / (5.0 * lam) * VOLUME,
        newton_iterations=0,
        negative_modes=0,
        law="neo-hookean",
        mesh="biaxial",
    )
