"""Forward models of a spinning incompressible elastic bead.

This package's top level imports neither DOLFINx, PETSc nor MPI: the biaxial model and the
precomputed model table work everywhere; finite-element features import DOLFINx lazily
(through :func:`solver._dolfinx.import_dolfinx`) and raise :class:`FEMUnavailableError`
naming the ``fem`` extra when it is missing.

All quantities are dimensionless: G0 = 1, R0 = 1, Gamma = beta, delta_rho * omega**2 = alpha.

Modules: :mod:`~solver.laws` (the strain-energy laws, :data:`LAWS`), :mod:`~solver.mesh` (the
quarter-disk mesh), :mod:`~solver.problem` (the DOLFINx problem), :mod:`~solver.fem` (the
continuation in the load, on cached problems),
:mod:`~solver.state` (:class:`State`), :mod:`~solver.biaxial` (the homogeneous model),
:mod:`~solver.table` (loading and interpolating the model table), :mod:`~solver.build`
(building it; the caller passes the file writer and its version), :mod:`~solver.ab` (the
a(beta), b(beta) coefficients), :mod:`~solver.drop` and :mod:`~solver.drop_model` (the
rotating liquid drop: exact shapes, the Vonnegut correction, its forward model; in SI or
units of the apex radius, not the bead's). Nothing here imports ``sdt_pipeline``.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from solver._dolfinx import fem_available, import_dolfinx
from solver.errors import FEMUnavailableError, SolverConvergenceError, SpuriousModeWarning
from solver.laws import LAWS
from solver.state import State

if TYPE_CHECKING:
    from solver.ab import ABCoefficients, ab_coefficients
    from solver.biaxial import biaxial_aspect_ratio, biaxial_state
    from solver.drop import (
        DropShape,
        alpha_for_aspect_ratio,
        aspect_ratio_for_bond,
        drop_for_aspect_ratio,
        drop_profile,
        gamma_from_shape,
        volume_over_r3,
        vonnegut_factor,
        vonnegut_gamma,
    )
    from solver.drop_model import DropModel, DropPrediction
    from solver.law_table import LawTable, load_law_table
    from solver.table import ModelTable, TableRangeError, load_table

#: Public names imported on first use (scipy's interpolation and integration cost ~0.3 s of
#: start-up that an FE sweep does not need): name -> module.
_LAZY: dict[str, str] = {
    "ABCoefficients": "solver.ab",
    "ab_coefficients": "solver.ab",
    "biaxial_aspect_ratio": "solver.biaxial",
    "biaxial_state": "solver.biaxial",
    **dict.fromkeys(
        (
            "DropShape",
            "alpha_for_aspect_ratio",
            "aspect_ratio_for_bond",
            "drop_for_aspect_ratio",
            "drop_profile",
            "gamma_from_shape",
            "volume_over_r3",
            "vonnegut_factor",
            "vonnegut_gamma",
        ),
        "solver.drop",
    ),
    "DropModel": "solver.drop_model",
    "DropPrediction": "solver.drop_model",
    "LawTable": "solver.law_table",
    "load_law_table": "solver.law_table",
    "ModelTable": "solver.table",
    "TableRangeError": "solver.table",
    "load_table": "solver.table",
}


def __getattr__(name: str) -> object:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'solver' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "LAWS",
    "ABCoefficients",
    "DropModel",
    "DropPrediction",
    "DropShape",
    "FEMUnavailableError",
    "LawTable",
    "ModelTable",
    "SolverConvergenceError",
    "SpuriousModeWarning",
    "State",
    "TableRangeError",
    "ab_coefficients",
    "alpha_for_aspect_ratio",
    "aspect_ratio_for_bond",
    "biaxial_aspect_ratio",
    "biaxial_state",
    "drop_for_aspect_ratio",
    "drop_profile",
    "fem_available",
    "gamma_from_shape",
    "load_law_table",
    "load_table",
    "solve_state",
    "sweep",
    "volume_over_r3",
    "vonnegut_factor",
    "vonnegut_gamma",
]


def _fem():
    import_dolfinx("the finite-element solver (solver.sweep / solver.solve_state)")
    from solver import fem

    return fem


def sweep(
    beta: float,
    alphas: Sequence[float] | np.ndarray,
    *,
    law: str = "neo-hookean",
    mesh: str | int | tuple[int, int] = "default",
    law_params: Mapping[str, float] | None = None,
) -> list[State]:
    """FE equilibria at fixed ``beta`` for each of ``alphas`` (continuation from the sphere).

    Parameters
    ----------
    beta : float
        Elasto-capillary number Gamma / (G0 R0), >= 0.
    alphas : sequence of float
        Cauchy numbers delta_rho R0**2 omega**2 / G0, >= 0, any order (the continuation
        visits them in increasing order).
    law : str, optional
        Strain-energy law, a name of :data:`LAWS` (``"neo-hookean"``, ``"mooney-rivlin"``,
        ``"gent"``; see :mod:`solver.laws`).
    mesh : {"coarse", "default", "fine"}, int or (int, int), optional
        Named mesh, uniform divisions, or (core, surface) divisions (see :mod:`solver.mesh`).
    law_params : mapping, optional
        Parameters of the law (``{"c2": ...}`` for Mooney–Rivlin, ``{"Jm": ...}`` for Gent);
        defaults for the missing ones (``LAWS[law].parameters``).

    Returns
    -------
    list of State
        One converged state per alpha, in the order given.

    Raises
    ------
    FEMUnavailableError
        DOLFINx cannot be imported.
    ValueError
        Negative or non-finite loads, unknown law or mesh.
    SolverConvergenceError
        Newton failed even at the smallest continuation step (``.reason``: the SNES reason
        name, ``.last_alpha``: the last converged alpha).

    Warns
    -----
    SpuriousModeWarning
        A state has unstable directions (``State.negative_modes > 0``): mesh too coarse.
    """
    return _fem().sweep(beta, alphas, law=law, mesh=mesh, law_params=law_params)


def solve_state(
    alpha: float,
    beta: float,
    *,
    law: str = "neo-hookean",
    mesh: str | int | tuple[int, int] = "default",
    law_params: Mapping[str, float] | None = None,
) -> State:
    """FE equilibrium at one load ``(alpha, beta)``; see :func:`sweep` for parameters/errors.

    Parameters
    ----------
    alpha, beta : float
        Cauchy and elasto-capillary numbers (>= 0).
    law, mesh, law_params
        As in :func:`sweep`.

    Returns
    -------
    State
    """
    return _fem().solve_state(alpha, beta, law=law, mesh=mesh, law_params=law_params)
