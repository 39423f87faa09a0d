"""The one place that imports DOLFINx; everything FE-related goes through :func:`import_dolfinx`."""

from __future__ import annotations

import contextlib
import importlib
from types import ModuleType

from solver.errors import FEMUnavailableError


def import_dolfinx(feature: str = "the finite-element solver") -> ModuleType:
    """Import and return ``dolfinx`` (with ``dolfinx.fem.petsc`` loaded).

    The PyPI wheel ships ``dolfinx_solver``, which must be imported first because it
    sets up MPI; a conda-installed DOLFINx has no such module and works without it.

    Raises
    ------
    FEMUnavailableError
        If DOLFINx or its PETSc bindings cannot be imported; the message names the
        ``fem`` extra and ``feature``.
    """
    with contextlib.suppress(ImportError):
        importlib.import_module("dolfinx_solver")
    try:
        dolfinx = importlib.import_module("dolfinx")
        importlib.import_module("dolfinx.fem.petsc")
    except ImportError as exc:
        raise FEMUnavailableError(feature, exc) from exc
    return dolfinx


def fem_available() -> bool:
    """Return True if DOLFINx imports here (without raising)."""
    try:
        import_dolfinx()
    except FEMUnavailableError:
        return False
    return True
