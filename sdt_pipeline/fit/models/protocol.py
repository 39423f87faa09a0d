"""The forward-model protocol: :class:`ForwardModel` and its :class:`Parameter`.

Everything is in SI units at this interface (omega in rad/s, R0 in m, delta_rho in kg/m³);
a model converts to its own units inside.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["ForwardModel", "Parameter", "cauchy_number", "fitted_parameters"]


def cauchy_number(
    omega_rad_s: np.ndarray | float, *, G0_Pa: float, R0_m: float, delta_rho_kg_m3: float
) -> np.ndarray | float:
    """Cauchy number ``alpha = delta_rho R0² omega² / G0`` (dimensionless).

    Works on floats and arrays alike (a float stays a float: no numpy round trip).
    """
    return delta_rho_kg_m3 * R0_m**2 * omega_rad_s**2 / G0_Pa


@dataclass(frozen=True)
class Parameter:
    """One parameter of a forward model.

    Attributes
    ----------
    name, unit : str
        E.g. ``"ln_G0"`` in ``"ln(Pa)"``, ``"beta"`` in ``"1"``.
    lower, upper : float
        Physical bounds (``-inf``/``inf`` when none). A fit may end on a physical bound (e.g.
        beta = 0: no interfacial energy) and is then reported there.
    fitted : bool
        Whether the fit adjusts it; a fixed parameter has its ``value``.
    value : float
        The value of a fixed parameter (nan for a fitted one).
    """

    name: str
    unit: str
    lower: float = -math.inf
    upper: float = math.inf
    fitted: bool = True
    value: float = math.nan


def fitted_parameters(model: ForwardModel) -> tuple[Parameter, ...]:
    """The parameters of ``model`` that a fit adjusts, in the order of ``params``."""
    return tuple(p for p in model.parameters if p.fitted)


@runtime_checkable
class ForwardModel(Protocol):
    """What the fit needs of a forward model (SI units in, the aspect ratio out).

    ``params`` is always the sequence of the *fitted* parameters' values, in the order of
    :func:`fitted_parameters`; fixed parameters are the model's own. ``omega_rad_s`` is a 1-D
    array of angular velocities (rad/s) unless said otherwise.

    Attributes
    ----------
    name : str
        Short name of the model (``"fe-table"``, ``"asymptote-fe"``...), reported with the fit.
    parameters : tuple of Parameter
        All parameters, fitted and fixed, with units and physical bounds.
    provenance : mapping
        Where the model comes from (for a table: law, law parameters, mesh, solver, version).
    """

    name: str
    parameters: tuple[Parameter, ...]
    provenance: Mapping[str, object]

    def predict(
        self,
        params: Sequence[float],
        omega_rad_s: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> np.ndarray:
        """Predicted aspect ratio at each omega, shape ``omega_rad_s.shape``."""
        ...

    def jacobian(
        self,
        params: Sequence[float],
        omega_rad_s: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> np.ndarray:
        """Derivatives of :meth:`predict` by the fitted parameters, shape ``(N, n_fitted)``."""
        ...

    def contour_rz_um(
        self, params: Sequence[float], omega_rad_s: float, *, R0_m: float, delta_rho_kg_m3: float
    ) -> np.ndarray:
        """Predicted contour ``(N, 2)`` at one omega: r, z in µm (true scale), from the pole
        (r = 0) to the equator (z = 0), for the overlays."""
        ...

    def search_bounds(
        self, omega_rad_s: np.ndarray, *, R0_m: float, delta_rho_kg_m3: float
    ) -> tuple[tuple[float, float], ...]:
        """Per fitted parameter, the interval the optimiser may explore for this series: the
        physical bounds, narrowed to where the model is defined (plus a guard rail)."""
        ...

    def initial_guess(
        self,
        omega_rad_s: np.ndarray,
        aspect_ratio: np.ndarray,
        sigma: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> tuple[float, ...]:
        """A start for the local optimiser (a global search over the model's range)."""
        ...
