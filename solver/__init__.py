"""Forward models of a spinning incompressible elastic bead.

This package's top level imports neither DOLFINx, PETSc nor MPI: the biaxial model and the
precomputed model table work everywhere; finite-element features import DOLFINx lazily
(through :func:`solver._dolfinx.import_dolfinx`) and raise :class:`FEMUnavailableError`
naming the ``fem`` extra when it is missing.

All quantities are dimensionless: G0 = 1, R0 = 1, Gamma = beta, delta_rho * omega**2 = alpha.
"""

from __future__ import annotations

from solver._dolfinx import fem_available
from solver.errors import FEMUnavailableError, SolverConvergenceError

__all__ = ["FEMUnavailableError", "SolverConvergenceError", "fem_available"]
