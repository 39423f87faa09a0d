"""Forward model of a spinning liquid drop: Gamma, delta_rho and volume -> shape at any omega.

The solver-side physics of the drop's forward model (numpy/scipy only; shapes from
:mod:`solver.drop`). The fit-side protocol lives in ``sdt_pipeline``; this module only predicts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solver.drop import CONTOUR_POINTS, DropShape, aspect_ratio_for_bond, shape_from_pt
from solver.drop_family import (
    bond_of_lam,
    drop_table,
    lam_of_bond,
    pt_from_lam,
    rho_alpha_gap,
    solve_lam,
)

__all__ = ["DropModel", "DropPrediction"]


@dataclass(frozen=True)
class DropPrediction:
    """A :class:`DropModel`'s predicted shape at each ``omega`` (arrays of one shape, SI).

    Attributes
    ----------
    omega_rad_s, bond : ndarray
        Angular velocity and rotational Bond number ``delta_rho omega**2 a**3 / Gamma``.
    alpha : ndarray
        ``delta_rho omega**2 b**3 / (8 Gamma)``.
    aspect_ratio : ndarray
        ``L / D`` (true lengths).
    d_aspect_ratio_d_log_bond : ndarray
        Its derivative in ``log(bond)``: ``d/dlog Gamma`` is minus it, ``d/dlog a`` three times it.
    apex_radius_m, diameter_m, length_m : ndarray
        ``b``, the true equatorial diameter ``D`` and the full length ``L``.
    vonnegut_factor : ndarray
        ``Gamma`` over Vonnegut's ``delta_rho omega**2 (D/2)**3 / 4`` for this shape (inf at rest).
    """

    omega_rad_s: np.ndarray
    bond: np.ndarray
    alpha: np.ndarray
    aspect_ratio: np.ndarray
    d_aspect_ratio_d_log_bond: np.ndarray
    apex_radius_m: np.ndarray
    diameter_m: np.ndarray
    length_m: np.ndarray
    vonnegut_factor: np.ndarray


@dataclass(frozen=True)
class DropModel:
    """Forward model of one liquid drop: its shape at any ``omega`` from Gamma, delta_rho, volume.

    The shape depends on one number, the rotational Bond number
    ``bond = delta_rho omega**2 a**3 / Gamma`` (``a``: volume-equivalent radius, fixed by the
    volume, which rotation conserves); lengths scale with ``a``. :meth:`predict` is vectorised
    (table, ~1e-9 relative) for fits over omega; :meth:`shape` and :meth:`contour_rz_m` solve
    exactly, for overlays.

    Attributes
    ----------
    Gamma_N_m : float
        Interfacial tension (N/m), > 0.
    delta_rho_kg_m3 : float
        ``rho_fluid - rho_drop`` (> 0: the drop is lighter than the outer fluid).
    radius_m : float
        Volume-equivalent radius ``a = (3 V / (4 pi))**(1/3)`` (m), > 0.
    """

    Gamma_N_m: float
    delta_rho_kg_m3: float
    radius_m: float

    def __post_init__(self) -> None:
        for name in ("Gamma_N_m", "delta_rho_kg_m3", "radius_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                hint = " (the drop must be lighter than the fluid)" if name[0] == "d" else ""
                raise ValueError(f"DropModel.{name} must be finite and > 0{hint}, got {value!r}")

    @classmethod
    def from_volume(
        cls, *, Gamma_N_m: float, delta_rho_kg_m3: float, volume_m3: float
    ) -> DropModel:
        """The model of a drop of volume ``volume_m3`` (m**3)."""
        radius = (0.75 * volume_m3 / math.pi) ** (1.0 / 3.0) if volume_m3 > 0 else float("nan")
        return cls(Gamma_N_m=Gamma_N_m, delta_rho_kg_m3=delta_rho_kg_m3, radius_m=radius)

    @property
    def volume_m3(self) -> float:
        """The drop's volume ``4 pi a**3 / 3``."""
        return 4.0 * math.pi * self.radius_m**3 / 3.0

    def bond(self, omega_rad_s: ArrayLike) -> NDArray:
        """Rotational Bond number ``delta_rho omega**2 a**3 / Gamma`` at each ``omega``."""
        omega = np.asarray(omega_rad_s, dtype=float)
        return self.delta_rho_kg_m3 * omega**2 * self.radius_m**3 / self.Gamma_N_m

    def predict(self, omega_rad_s: ArrayLike) -> DropPrediction:
        """The predicted shape at each ``omega`` (vectorised; raises beyond L/D ~ 350)."""
        omega = np.asarray(omega_rad_s, dtype=float)
        bond = self.bond(omega)
        lam, dlam = lam_of_bond(bond)
        table = drop_table()
        rho, alpha, _ = rho_alpha_gap(*pt_from_lam(lam))
        xm1 = np.exp(table.logxm1_of_lam(lam))
        volume_b3 = np.exp(table.logv_of_lam(lam)) * rho**3
        apex = self.radius_m / np.cbrt(0.75 * volume_b3 / np.pi)
        with np.errstate(divide="ignore"):
            factor = 1.0 / (2.0 * alpha * rho**3)
        return DropPrediction(
            omega_rad_s=omega,
            bond=bond,
            alpha=alpha,
            aspect_ratio=1.0 + xm1,
            d_aspect_ratio_d_log_bond=xm1 * table.logxm1_of_lam(lam, 1) * dlam,
            apex_radius_m=apex,
            diameter_m=2.0 * rho * apex,
            length_m=2.0 * rho * apex * (1.0 + xm1),
            vonnegut_factor=factor,
        )

    def aspect_ratio(self, omega_rad_s: ArrayLike) -> NDArray:
        """Predicted ``L / D`` at each ``omega`` (vectorised)."""
        return self.predict(omega_rad_s).aspect_ratio

    def omega_for_aspect_ratio(self, aspect_ratio: float) -> float:
        """The ``omega`` (rad/s) at which the drop's ``L / D`` is ``aspect_ratio`` (> 1):
        bisection in ``log bond`` on the table (L/D rises with the Bond number)."""
        if not (math.isfinite(aspect_ratio) and 1.0 < aspect_ratio < 300.0):
            raise ValueError(f"aspect_ratio must be in (1, 300), got {aspect_ratio!r}")
        lo, hi = math.log(1e-8), math.log(2000.0)
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if float(aspect_ratio_for_bond(math.exp(mid))) < aspect_ratio:
                lo = mid
            else:
                hi = mid
        bond = math.exp(0.5 * (lo + hi))
        return math.sqrt(bond * self.Gamma_N_m / (self.delta_rho_kg_m3 * self.radius_m**3))

    def shape(
        self, omega_rad_s: float, *, n_points: int = CONTOUR_POINTS, method: str = "auto"
    ) -> DropShape:
        """The exact shape (units of ``b``) at one ``omega`` > 0 (direct root-find on the Bond
        number); ``b`` in metres is ``radius_m / shape.equivalent_radius``."""
        bond = float(self.bond(omega_rad_s))
        if not bond > 0.0:
            raise ValueError(f"omega_rad_s must be != 0 for a solved shape, got {omega_rad_s!r}")
        guess = float(lam_of_bond(bond)[0])
        p, t = pt_from_lam(solve_lam(bond, bond_of_lam, guess))
        return shape_from_pt(float(p), float(t), n_points, method)

    def contour_rz_m(self, omega_rad_s: float, *, n_points: int = CONTOUR_POINTS) -> NDArray:
        """Predicted meridian ``(r, z)`` in metres, pole ``(0, L/2)`` to equator ``(D/2, 0)``."""
        shape = self.shape(omega_rad_s, n_points=n_points)
        return shape.contour_rz * (self.radius_m / shape.equivalent_radius)
