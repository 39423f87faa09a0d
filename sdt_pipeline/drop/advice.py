"""Advice at small deformation: when the edge's position, not the data's scatter, sets Γ's
error, say so and name the speed that would deform the drop enough.

Near the sphere Γ goes as about ``1 / (L/D − 1)``: a drop at L/D 1.1 whose outline is off by a
tenth of a pixel gives Γ a few tenths of a percent off, whatever the number of frames
(:mod:`~sdt_pipeline.drop.edge_error`). Per speed, ``edge_err_fraction`` (the
measurement's) is the share of Γ's error variance that is the edge's; when it is above
:data:`EDGE_DOMINANT_FRACTION` at a speed whose L/D is below :data:`SMALL_DEFORMATION_ASPECT_RATIO`,
the advice names the rpm at which the drop, with the fitted Γ and its volume, reaches
:data:`TARGET_ASPECT_RATIO` (:meth:`solver.drop_model.DropModel.omega_for_aspect_ratio`).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from sdt_pipeline.physics import omega_from_rpm
from solver.drop_model import DropModel

__all__ = [
    "EDGE_DOMINANT_FRACTION",
    "SMALL_DEFORMATION_ASPECT_RATIO",
    "TARGET_ASPECT_RATIO",
    "rpm_for_aspect_ratio",
    "small_deformation_advice",
]

#: The edge dominates a speed's Γ error above this share of its variance.
EDGE_DOMINANT_FRACTION = 0.5
#: Below this L/D the drop is barely deformed (Γ ∝ ~1/(L/D − 1)).
SMALL_DEFORMATION_ASPECT_RATIO = 1.3
#: The L/D the advice aims at.
TARGET_ASPECT_RATIO = 1.5


def rpm_for_aspect_ratio(
    aspect_ratio: float, *, Gamma_N_m: float, delta_rho_kg_m3: float, radius_um: float
) -> float:
    """The rpm at which a drop of this Γ, Δρ and volume-equivalent radius has ``aspect_ratio``."""
    model = DropModel(Gamma_N_m=Gamma_N_m, delta_rho_kg_m3=delta_rho_kg_m3,
                      radius_m=radius_um * 1e-6)  # fmt: skip
    omega = model.omega_for_aspect_ratio(aspect_ratio)
    return omega / float(omega_from_rpm(1.0))


def small_deformation_advice(
    points: pd.DataFrame, *, Gamma_N_m: float, delta_rho_kg_m3: float
) -> str:
    """The advice for the used speeds (``rpm, aspect_ratio, edge_err_fraction, R0_um``), or ""
    when no speed is barely deformed with its error mostly the edge's."""
    need = ("rpm", "aspect_ratio", "edge_err_fraction", "R0_um")
    if any(c not in points.columns for c in need) or len(points) == 0:
        return ""
    frac = points["edge_err_fraction"].to_numpy(float)
    x = points["aspect_ratio"].to_numpy(float)
    hit = (frac > EDGE_DOMINANT_FRACTION) & (x < SMALL_DEFORMATION_ASPECT_RATIO)
    radius = float(np.nanmedian(points["R0_um"].to_numpy(float)))
    if not hit.any() or not (math.isfinite(radius) and Gamma_N_m > 0):
        return ""
    rpm = rpm_for_aspect_ratio(TARGET_ASPECT_RATIO, Gamma_N_m=Gamma_N_m,
                               delta_rho_kg_m3=delta_rho_kg_m3, radius_um=radius)  # fmt: skip
    speeds = ", ".join(
        f"{r:g} rpm (L/D {a:.3f}, {100 * f:.0f} %)"
        for r, a, f in zip(points["rpm"][hit], x[hit], frac[hit], strict=True)
    )
    return (
        f"small deformation: Γ's error is mostly the edge position's at {speeds} of the error "
        f"variance); spin at about {rpm:.0f} rpm or faster (L/D >= {TARGET_ASPECT_RATIO:g} at "
        f"the fitted Γ = {1e3 * Gamma_N_m:.4g} mN/m)"
    )
