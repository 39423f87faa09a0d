"""The one-parameter family of rotating-drop shapes: parametrisation, quadrature, lookup table.

Shared by :mod:`solver.drop`, :mod:`solver.drop_model` and the pipeline's Young–Laplace fit of
a drop's frame; numpy/scipy only. The family is held as ``p = rho - 1`` and ``t = 3/2 - rho``
(``rho = r / b``; ``p + t = 1/2``, each to full relative precision) or as
``lam = log(p / t)`` (-inf: sphere, +inf: cylinder). With them

    alpha = p / rho**3,   4/27 - alpha = (4/27) t**2 (9/2 - t) / rho**3,

and the first integral ``sin(phi) = R - alpha R**3`` of the Young–Laplace ODE turns the profile
into quadratures (:func:`integrals`) that stay exact however close the drop is to the cylinder.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from scipy.interpolate import BSpline

#: Upper end of closed drops: at ``alpha = 4/27`` the drop is an infinite cylinder of radius 3b/2.
ALPHA_MAX = 4.0 / 27.0

# Gauss–Legendre rule of the quadrature: 96 nodes on the last _TAIL_SPAN of the variable tau
# (the caps: all the variation), 16 on the rest (the cylinder: constant to 1e-10 there).
_TAIL_SPAN = 24.0
_GL_BODY = np.polynomial.legendre.leggauss(16)
_GL_TAIL = np.polynomial.legendre.leggauss(96)
# Lookup table: quintic splines over lam from -19 (L/D - 1 ~ 3e-9) to 600 (L/D ~ 347; t ~ 1e-261),
# nodes 0.09 apart up to lam = 40 (L/D ~ 24) and 4 apart beyond, where every tabulated curve is
# linear to exp(-40); ~1e-9 relative, tested against direct solves.
_TABLE_LAM = np.concatenate([np.linspace(-19.0, 40.0, 656), np.linspace(40.0, 600.0, 141)[1:]])

# --- the one-parameter family: (p, t) = (rho - 1, 3/2 - rho) ---------------------------------


def pt_from_lam(lam):
    """``(p, t)`` from ``lam = log(p/t)`` (vectorised, both to full relative precision)."""
    from scipy.special import expit  # lazy: scipy is slow to import (see solver.law_table)

    return 0.5 * expit(lam), 0.5 * expit(-np.asarray(lam, dtype=float))


def rho_alpha_gap(p, t):
    """``rho``, ``alpha = p / rho**3`` and ``4/27 - alpha = (4/27) t**2 (9/2 - t) / rho**3``."""
    rho = np.where(p < 0.25, 1.0 + p, 1.5 - t)
    return rho, p / rho**3, (4.0 / 27.0) * t**2 * (4.5 - t) / rho**3


def pt_from_alpha(alpha: float) -> tuple[float, float]:
    if alpha >= 0.5 * ALPHA_MAX:  # 4/27 - alpha is exact here (Sterbenz)
        return pt_from_gap(ALPHA_MAX - alpha)
    if alpha == 0.0:
        return 0.0, 0.5
    from scipy.optimize import brentq  # lazy: scipy is slow to import (see solver.law_table)

    # rho = 1 + p is the root of alpha rho**3 - rho + 1 = 0 in (1, 3/2)
    p = brentq(lambda q: alpha * (1.0 + q) ** 3 - q, 0.0, 0.5, xtol=1e-300, maxiter=500)
    return p, 0.5 - p


def pt_from_gap(gap: float) -> tuple[float, float]:
    if gap > 0.5 * ALPHA_MAX:
        return pt_from_alpha(ALPHA_MAX - gap)
    from scipy.optimize import brentq  # lazy: scipy is slow to import (see solver.law_table)

    # the cubic factorised at the double root 3/2 of alpha = 4/27: no cancellation for tiny gaps
    t = brentq(
        lambda u: (4.0 / 27.0) * u * u * (4.5 - u) - gap * (1.5 - u) ** 3,
        0.0,
        0.5,
        xtol=1e-300,
        maxiter=500,
    )
    return 0.5 - t, t


# --- the first integral as a quadrature --------------------------------------------------------


def first_integral(p, t, tau):
    """R, sin(phi) and ds/dtau along the meridian at ``tau`` (0: equator, tau_max: pole).

    With ``w = rho - R = 2 k sinh(tau/2)**2``, ``1 - sin(phi) = c w (w + 2k) F(w)`` and
    ``ds = dtau / sqrt(c F (1 + sin(phi)))``: smooth in tau however close to the cylinder.
    """
    rho, alpha, _ = rho_alpha_gap(p, t)
    c = 3.0 * p / rho**2
    k = t * rho / (3.0 * p)
    w = 2.0 * k * np.sinh(0.5 * tau) ** 2
    r = rho - w
    h = r - alpha * r**3
    big_f = 1.0 - w * w / (3.0 * rho * (w + 2.0 * k))
    return r, h, 1.0 / np.sqrt(c * big_f * (1.0 + h))


def tau_max(p, t):
    """``tau`` at the pole, where ``w = rho``: ``rho / (2k) = 3p / (2t)``."""
    return 2.0 * np.arcsinh(np.sqrt(1.5 * p / t))


def integrals(lam) -> tuple[np.ndarray, ...]:
    """Vectorised (over ``lam``) half-length, volume, half arc length and rho by Gauss–Legendre."""
    lam = np.atleast_1d(np.asarray(lam, dtype=float))[:, None]
    p, t = pt_from_lam(lam)
    tmax = tau_max(p, t)
    split = np.maximum(tmax - _TAIL_SPAN, 0.0)
    (xb, wb), (xt, wt) = _GL_BODY, _GL_TAIL
    tau = np.concatenate([split * (xb + 1) / 2, split + (tmax - split) * (xt + 1) / 2], axis=1)
    weight = np.concatenate([split * wb / 2, (tmax - split) * wt / 2], axis=1)
    r, h, g = first_integral(p, t, tau)
    ds = weight * g
    rho = rho_alpha_gap(p, t)[0][:, 0]
    half_length = (ds * h).sum(axis=1)
    volume = 2.0 * np.pi * (ds * h * r * r).sum(axis=1)
    return half_length, volume, ds.sum(axis=1), rho


def solve_lam(target: float, quantity: Callable[[float], float], guess: float) -> float:
    """``lam`` with ``quantity(lam) == target`` (increasing), bracketed outward from ``guess``."""

    def residual(lam: float) -> float:
        return quantity(lam) - target

    lo, hi, step = guess - 0.01, guess + 0.01, 0.01
    while residual(lo) > 0.0:
        step *= 4.0
        lo -= step
    step = 0.01
    while residual(hi) < 0.0:
        step *= 4.0
        hi += step
    from scipy.optimize import brentq  # lazy: scipy is slow to import (see solver.law_table)

    return brentq(residual, lo, hi, xtol=1e-14, rtol=1e-15, maxiter=200)


def aspect_ratio_of_lam(lam: float) -> float:
    """L/D at one ``lam`` (direct quadrature)."""
    half_length, _, _, rho = integrals(lam)
    return float(half_length[0] / rho[0])


def bond_of_lam(lam: float) -> float:
    """Rotational Bond number ``8 alpha (a/b)**3 = 6 alpha V / pi`` at one ``lam`` (direct)."""
    _, volume, _, _ = integrals(lam)
    alpha = rho_alpha_gap(*pt_from_lam(lam))[1]
    return float(6.0 * alpha * volume[0] / np.pi)


def zeta(y):
    """Spline coordinate ``log(y) + y``: like log(y) near 0 (spheres), like y far out."""
    return np.log(y) + y


@dataclass(frozen=True)
class _Spline:
    """A quintic interpolating spline, continued linearly beyond its upper end and, below its
    lower end, linearly (``lam`` against zeta(L/D - 1) or zeta(Bond), log(L/D - 1) against lam:
    all linear toward the sphere) or by its end value (volumes: constant toward the sphere)."""

    spline: BSpline
    ends: tuple[float, float]
    values: tuple[float, float]
    slopes: tuple[float, float]

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray, *, linear_below: bool = True) -> _Spline:
        from scipy.interpolate import make_interp_spline  # lazy: see solver.law_table

        s = make_interp_spline(x, y, k=5)
        d = s.derivative()
        ends = (float(x[0]), float(x[-1]))
        slopes = (float(d(ends[0])) if linear_below else 0.0, float(d(ends[1])))
        return cls(s, ends, (float(y[0]), float(y[-1])), slopes)

    def __call__(self, x, nu: int = 0) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        (lo, hi), (vlo, vhi), (slo, shi) = self.ends, self.values, self.slopes
        inside = self.spline(np.clip(x, lo, hi), nu)
        with np.errstate(invalid="ignore"):  # x = -inf (a sphere): slope 0 gives the end value
            below = (vlo + slo * (x - lo) if slo else np.full_like(x, vlo)) if nu == 0 else slo
            above = vhi + shi * (x - hi) if nu == 0 else shi
        return np.where(x < lo, below, np.where(x > hi, above, inside))


@dataclass(frozen=True)
class DropTable:
    """Splines of the family over ``lam`` and their inverses (``zx``: zeta(L/D - 1), ``zb``:
    zeta(Bond number)); :attr:`aspect_ratio_top`, :attr:`bond_top`: the table's far end."""

    lam_of_zx: _Spline
    logv_of_zx: _Spline
    lam_of_zb: _Spline
    logxm1_of_lam: _Spline
    logv_of_lam: _Spline
    aspect_ratio_top: float
    bond_top: float


@cache
def drop_table() -> DropTable:
    """The lookup table over ``lam`` (built once, ~10 ms): L/D, V/r**3 and the Bond number."""
    lam = _TABLE_LAM
    half_length, volume, _, rho = integrals(lam)
    alpha = rho_alpha_gap(*pt_from_lam(lam))[1]
    xm1 = half_length / rho - 1.0
    logv = np.log(volume / rho**3)
    bond = 6.0 * alpha * volume / np.pi
    zx, zb = zeta(xm1), zeta(bond)
    if not (np.all(np.diff(zx) > 0) and np.all(np.diff(zb) > 0)):  # pragma: no cover
        raise RuntimeError("drop table: L/D or the Bond number not monotone in lam")
    return DropTable(
        lam_of_zx=_Spline.fit(zx, lam),
        logv_of_zx=_Spline.fit(zx, logv, linear_below=False),
        lam_of_zb=_Spline.fit(zb, lam),
        logxm1_of_lam=_Spline.fit(lam, np.log(xm1)),
        logv_of_lam=_Spline.fit(lam, logv, linear_below=False),
        aspect_ratio_top=float(1.0 + xm1[-1]),
        bond_top=float(bond[-1]),
    )


def lam_of_bond(bond) -> tuple[np.ndarray, np.ndarray]:
    """``lam`` and ``d lam / d log(bond)`` from the table."""
    b = np.asarray(bond, dtype=float)
    table = drop_table()
    if not np.all((b >= 0.0) & (b <= table.bond_top)):
        raise ValueError(
            "the Bond number delta_rho omega**2 a**3 / Gamma must be in "
            f"[0, {table.bond_top:.4g}] (L/D up to {table.aspect_ratio_top:.4g})"
        )
    with np.errstate(divide="ignore"):
        z = zeta(b)
    return table.lam_of_zb(z), table.lam_of_zb(z, 1) * (1.0 + b)
