"""Equilibrium shapes of a bead at a series of rotation speeds, from the forward model."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

import solver
from sdt_pipeline.physics import buoyancy_bound_m, omega_from_rpm
from sdt_pipeline.synth.geometry import SynthInputError, contour_aspect_ratio, contour_profile
from solver.law_table import LawTableSlice
from solver.laws import check_law

__all__ = [
    "SHAPE_SOURCES",
    "BeadShapes",
    "bead_shapes",
    "buoyancy_offset_um",
    "dimensionless_load",
    "omega_rad_s",
    "stretched_contour",
]


# Where bead_shapes takes its contours from; "auto" = the first of the others available here.
SHAPE_SOURCES = ("auto", "fe", "table", "biaxial")

#: Angular velocity (rad/s) of rotation speeds (rpm), ``2 π rpm / 60``: the physics module's
#: formula under the name this package has always exported.
omega_rad_s = omega_from_rpm


def buoyancy_offset_um(
    rpm: ArrayLike,
    *,
    rho_bead_kg_m3: float,
    rho_fluid_kg_m3: float,
    R0_um: float | None = None,
    viscosity_Pa_s: float | None = None,
) -> NDArray:
    """Vertical (camera-visible) off-axis offset of a lighter bead in a horizontal SDT (µm, true).

    Inviscid limit (Currie & Van Nieuwkoop 1982): ``δ0 = Δρ g / (ρ_fluid ω²)``, upwards. With a
    viscosity, the Stokes-sphere drag reduces the offset to ``δ0 / sqrt(1 + x²)`` and turns it
    by ``atan x`` towards the rotation, ``x = 9 μ / (2 ρ_fluid ω R0²)``; the camera sees its
    vertical component ``δ0 / (1 + x²)``.

    Parameters
    ----------
    rpm : array_like
        Rotation speeds.
    rho_bead_kg_m3, rho_fluid_kg_m3 : float
        Densities (the fluid denser than the bead).
    R0_um : float, optional
        Bead radius at rest, needed with ``viscosity_Pa_s``.
    viscosity_Pa_s : float, optional
        Dynamic viscosity of the outer fluid; ``None`` = inviscid limit (the largest offset).

    Returns
    -------
    ndarray
        Offset in µm (positive = up, against gravity), one per rpm.
    """
    omega = omega_rad_s(rpm)
    if np.any(omega <= 0):
        raise SynthInputError(f"rpm: must be > 0, got {np.asarray(rpm).tolist()}")
    delta0 = buoyancy_bound_m(
        omega, delta_rho_kg_m3=rho_fluid_kg_m3 - rho_bead_kg_m3, rho_fluid_kg_m3=rho_fluid_kg_m3
    )
    if viscosity_Pa_s is not None:
        if R0_um is None or R0_um <= 0 or viscosity_Pa_s < 0:
            raise SynthInputError("buoyancy_offset_um: a viscosity needs R0_um > 0 and mu >= 0")
        x = 9.0 * viscosity_Pa_s / (2.0 * rho_fluid_kg_m3 * omega * (R0_um * 1e-6) ** 2)
        delta0 = delta0 / (1.0 + x**2)
    return delta0 * 1e6


@dataclass(frozen=True)
class BeadShapes:
    """Equilibrium contours of one bead, one per rotation speed.

    Attributes
    ----------
    rpm : tuple of float
        Rotation speeds, in the order of the contours.
    contours_rz_um : tuple of ndarray
        ``(N, 2)`` meridian contours (``r, z`` in µm, pole to equator).
    source : str
        ``"fe"`` (DOLFINx solve), ``"table"`` (the model table's stored contours), ``"biaxial"``
        (the homogeneous spheroid) or ``"explicit"`` (given by the caller).
    alpha : tuple of float or None
        Cauchy number per rpm (``None`` for explicit shapes without parameters).
    beta : float or None
        Elasto-capillary number.
    detail : dict
        How the shapes were made (mesh, law, ...), for ``truth.json``.
    """

    rpm: tuple[float, ...]
    contours_rz_um: tuple[NDArray, ...]
    source: str
    alpha: tuple[float, ...] | None = None
    beta: float | None = None
    detail: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if len(self.rpm) != len(self.contours_rz_um) or not self.rpm:
            raise SynthInputError("BeadShapes: need one contour per rpm (and at least one)")
        if len(set(self.rpm)) != len(self.rpm):
            raise SynthInputError(f"BeadShapes: rpm values repeat: {list(self.rpm)}")
        for rpm, contour in zip(self.rpm, self.contours_rz_um, strict=True):
            if not rpm > 0:
                raise SynthInputError(f"BeadShapes: rpm must be > 0, got {rpm}")
            contour_profile(contour)

    @property
    def aspect_ratio(self) -> NDArray:
        """True ``d = d_max / d_min`` of each contour."""
        return np.array([contour_aspect_ratio(c) for c in self.contours_rz_um])


def dimensionless_load(
    rpm: ArrayLike,
    *,
    G0_Pa: float,
    Gamma_N_m: float,
    R0_um: float,
    rho_bead_kg_m3: float,
    rho_fluid_kg_m3: float,
) -> tuple[NDArray, float]:
    """Cauchy and elasto-capillary numbers of a bead at each rotation speed.

    Parameters
    ----------
    rpm : array_like
        Rotation speeds.
    G0_Pa, Gamma_N_m, R0_um, rho_bead_kg_m3, rho_fluid_kg_m3 : float
        Shear modulus, interfacial energy, rest radius and densities (SI but R0 in µm).

    Returns
    -------
    alpha : ndarray
        ``Δρ R0² ω² / G0`` per rpm.
    beta : float
        ``Γ / (G0 R0)``.

    Raises
    ------
    SynthInputError
        A non-positive input, or an outer fluid not denser than the bead.
    """
    checks = {
        "G0_Pa": G0_Pa,
        "R0_um": R0_um,
        "rho_bead_kg_m3": rho_bead_kg_m3,
        "rho_fluid_kg_m3": rho_fluid_kg_m3,
    }
    for key, value in checks.items():
        if not (value is not None and math.isfinite(value) and value > 0):
            raise SynthInputError(f"{key}: must be a positive number, got {value!r}")
    if not (Gamma_N_m is not None and math.isfinite(Gamma_N_m) and Gamma_N_m >= 0):
        raise SynthInputError(f"Gamma_N_m: must be a number >= 0, got {Gamma_N_m!r}")
    if rho_fluid_kg_m3 <= rho_bead_kg_m3:
        raise SynthInputError(
            f"rho_fluid_kg_m3 = {rho_fluid_kg_m3} must exceed rho_bead_kg_m3 = {rho_bead_kg_m3} "
            "(the outer fluid must be denser to centre the bead)"
        )
    r0_m = R0_um * 1e-6
    alpha = (rho_fluid_kg_m3 - rho_bead_kg_m3) * r0_m**2 * omega_rad_s(rpm) ** 2 / G0_Pa
    return alpha, Gamma_N_m / (G0_Pa * r0_m)


def bead_shapes(
    rpm: ArrayLike,
    *,
    G0_Pa: float,
    Gamma_N_m: float,
    R0_um: float,
    rho_bead_kg_m3: float,
    rho_fluid_kg_m3: float,
    source: str = "auto",
    mesh: str | int = "default",
    law: str = "neo-hookean",
    law_params: Mapping[str, float] | None = None,
) -> BeadShapes:
    """Equilibrium contours of a bead at each rpm from the forward model.

    Parameters
    ----------
    rpm : array_like
        Rotation speeds (> 0).
    G0_Pa, Gamma_N_m, R0_um, rho_bead_kg_m3, rho_fluid_kg_m3 : float
        The bead and the fluid.
    source : {"auto", "fe", "table", "biaxial"}, optional
        ``"fe"``: DOLFINx continuation (:func:`solver.sweep`); ``"table"``: the shipped model
        table's interpolated contours (a law's table at its parameters); ``"biaxial"``: the
        homogeneous spheroid (neo-Hookean only). ``"auto"`` takes the first available in that
        order.
    mesh : str or int, optional
        FE mesh (for ``"fe"``).
    law, law_params : optional
        The strain-energy law and its parameters (:data:`solver.LAWS`; defaults for missing
        parameters). The small-strain limit is the same for every law (the same shear
        modulus G0).

    Returns
    -------
    BeadShapes
        Contours in µm (the solver's R0 = 1 units times ``R0_um``).
    """
    if source not in SHAPE_SOURCES:
        raise SynthInputError(f"source: expected one of {SHAPE_SOURCES}, got {source!r}")
    rpm_arr = np.asarray(rpm, dtype=float).ravel()
    if rpm_arr.size == 0 or not np.all(np.isfinite(rpm_arr)) or np.any(rpm_arr <= 0):
        raise SynthInputError(f"rpm: expected positive numbers, got {rpm_arr.tolist()}")
    alpha, beta = dimensionless_load(
        rpm_arr,
        G0_Pa=G0_Pa,
        Gamma_N_m=Gamma_N_m,
        R0_um=R0_um,
        rho_bead_kg_m3=rho_bead_kg_m3,
        rho_fluid_kg_m3=rho_fluid_kg_m3,
    )
    try:
        law, params = check_law(law, law_params)
    except ValueError as exc:
        raise SynthInputError(f"law: {exc}") from None
    chosen = source
    if source == "auto":
        chosen = (
            "fe" if solver.fem_available() else ("table" if _table_available(law) else "biaxial")
        )
    if chosen == "biaxial" and law != "neo-hookean":
        raise SynthInputError(f"the biaxial model is neo-Hookean only, not {law}")
    law_detail = {"law": law, "law_params": params}
    if chosen == "fe":
        try:
            states = solver.sweep(beta, alpha, mesh=mesh, law=law, law_params=params)
        except solver.SolverConvergenceError as exc:
            raise SynthInputError(
                f"FE shapes for beta = {beta:.4g}, alpha up to {alpha.max():.4g}: {exc}"
            ) from exc
        contours = [s.contour_rz for s in states]
        detail = {"mesh": states[0].mesh, **law_detail, "function": "solver.sweep"}
    elif chosen == "table":
        try:
            table = _table(law, params)
            contours = [table.contour(a, beta) for a in alpha]
        except (solver.TableRangeError, FileNotFoundError) as exc:
            raise SynthInputError(f"model-table shapes: {exc}") from exc
        function = "solver.load_table().contour"
        if law != "neo-hookean":
            function = f"solver.load_law_table({law!r}).at({params}).contour"
        detail = {**law_detail, "function": function, "provenance": table.provenance}
    else:
        states = [solver.biaxial_state(a, beta) for a in alpha]
        contours = [s.contour_rz for s in states]
        detail = {**law_detail, "function": "solver.biaxial_state"}
    return BeadShapes(
        rpm=tuple(float(r) for r in rpm_arr),
        contours_rz_um=tuple(np.asarray(c, dtype=float) * R0_um for c in contours),
        source=chosen,
        alpha=tuple(float(a) for a in alpha),
        beta=float(beta),
        detail=detail,
    )


def _table(law: str, params: Mapping[str, float]) -> solver.ModelTable | LawTableSlice:
    """The shipped table of ``law`` at ``params`` (neo-Hookean: the 2-D table)."""
    if law == "neo-hookean":
        return solver.load_table()
    return solver.load_law_table(law).at(params)


def _table_available(law: str = "neo-hookean") -> bool:
    try:
        if law == "neo-hookean":
            solver.load_table()
        else:
            solver.load_law_table(law)
    except (OSError, ValueError, AttributeError):
        return False
    return True


def stretched_contour(contour_rz_um: ArrayLike, aspect_ratio: float) -> NDArray:
    """The contour stretched along its axis (volume kept) to a given aspect ratio.

    ``z → λ z``, ``r → r / sqrt(λ)`` multiplies ``d`` by ``λ^{3/2}``; used for the transient
    frames at the start of a recording, where the bead is still elongating.

    Parameters
    ----------
    contour_rz_um : (N, 2) array_like
        Meridian contour (``r, z``, pole to equator).
    aspect_ratio : float
        Target ``d = d_max / d_min``.

    Returns
    -------
    ndarray, shape (N, 2)
        The stretched contour.
    """
    c = np.asarray(contour_rz_um, dtype=float)
    lam = (aspect_ratio / contour_aspect_ratio(c)) ** (2.0 / 3.0)
    return np.column_stack([c[:, 0] / math.sqrt(lam), c[:, 1] * lam])
