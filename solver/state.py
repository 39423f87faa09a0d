"""The equilibrium state of a spinning bead, shared by the FE and the biaxial models."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class State:
    """One converged equilibrium (dimensionless: R0 = G0 = 1).

    Attributes
    ----------
    alpha, beta : float
        Cauchy number and elasto-capillary number of the load.
    aspect_ratio : float
        ``d = d_max / d_min``.
    d_max, d_min : float
        Full length along the spin axis and full width across it, in R0 units.
    contour_rz : ndarray, shape (N, 2)
        Deformed boundary, columns ``(r, z)`` (``r`` across the axis, ``z`` along it), from the
        pole ``(0, d_max / 2)`` to the equator ``(d_min / 2, 0)``; row ``j`` is the material
        point at reference polar angle ``theta_j = j * (pi / 2) / (N - 1)`` from the pole.
    volume : float
        Deformed volume of the whole bead (4 pi / 3 up to discretisation).
    energy_surface, energy_elastic, energy_centrifugal : float
        ``beta * A``, ``int W dV0`` and ``int (alpha / 2) R**2 dV0`` over the whole bead.
    newton_iterations : int
        Newton iterations of the last (successful) solve of this state (0 for biaxial).
    negative_modes : int
        Unstable directions of the FE energy at fixed volume (0 for a stable, trustworthy
        state; > 0 flags the spurious boundary oscillations of a too-coarse mesh); 0 for
        biaxial.
    law : str
        Strain-energy law (``"neo-hookean"``, ...).
    mesh : str
        Mesh name (``"coarse"``, ``"default"``, ``"fine"``, ``"n<divisions>"``) or
        ``"biaxial"`` for the homogeneous model.
    law_params : dict
        Parameters of the law (empty for neo-Hookean).
    """

    alpha: float
    beta: float
    aspect_ratio: float
    d_max: float
    d_min: float
    contour_rz: np.ndarray = field(repr=False)
    volume: float
    energy_surface: float
    energy_elastic: float
    energy_centrifugal: float
    newton_iterations: int
    negative_modes: int
    law: str
    mesh: str
    law_params: dict[str, float] = field(default_factory=dict)

    @property
    def energy_total(self) -> float:
        """Total energy ``energy_surface + energy_elastic + energy_centrifugal``."""
        return self.energy_surface + self.energy_elastic + self.energy_centrifugal

    def to_dict(self, *, contour: bool = False) -> dict[str, Any]:
        """Plain-JSON-ready dict of the fields (the contour only when ``contour`` is true)."""
        out: dict[str, Any] = {
            "alpha": self.alpha,
            "beta": self.beta,
            "aspect_ratio": self.aspect_ratio,
            "d_max": self.d_max,
            "d_min": self.d_min,
            "volume": self.volume,
            "energy_surface": self.energy_surface,
            "energy_elastic": self.energy_elastic,
            "energy_centrifugal": self.energy_centrifugal,
            "energy_total": self.energy_total,
            "newton_iterations": self.newton_iterations,
            "negative_modes": self.negative_modes,
            "law": self.law,
            "mesh": self.mesh,
            "law_params": dict(self.law_params),
        }
        if contour:
            out["contour_rz"] = np.asarray(self.contour_rz).tolist()
        return out


def reference_angles(n_points: int) -> np.ndarray:
    """Reference polar angles (from the pole, radians) at which contours are sampled."""
    return np.linspace(0.0, 0.5 * np.pi, int(n_points))


#: Number of points of a state's contour (uniform in reference polar angle, pole to equator).
CONTOUR_POINTS = 129
