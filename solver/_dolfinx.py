"""The one place that imports DOLFINx; everything FE-related goes through :func:`import_dolfinx`."""

from __future__ import annotations

import contextlib
import importlib
import os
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
    # PETSc's own signal handlers would end the whole program through MPI_Abort on a signal
    # Python handles (a closed pipe after `| head`: exit 15, nothing written, the lock left)
    options = os.environ.get("PETSC_OPTIONS", "")
    if "-no_signal_handler" not in options.split():
        os.environ["PETSC_OPTIONS"] = f"{options} -no_signal_handler".strip()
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
