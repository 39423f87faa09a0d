"""Newton's method on the compiled bead problem, with chord steps and the load tangent.

One factorisation of the Jacobian costs about ten back-substitutions (MUMPS LDL^T of the
saddle-point matrix plus the assembly), and in a continuation with a good predictor a state
typically needs one Newton step and then a little more: the residual goes from ~1e-5 to
~1e-9, just above the tolerance. :class:`Newton` therefore follows a Newton step that has
reached the quadratic regime with *chord* steps (the last factorisation reused), and takes a
fresh Jacobian only when a chord step does not cut the residual enough. The tolerances are
those of a plain Newton solve (:data:`ATOL`, :data:`RTOL` on the residual norm), so the states
are the same to round-off; only the work to reach them changes. The last factorisation also
gives the load tangent ``dw/dalpha`` (:meth:`Newton.tangent`, one back-substitution) for the
continuation's predictor, and the inertia behind the stability check.

PETSc's own SNES lags Jacobians by iteration counts, not by convergence; this loop is small and
says what it does. The linear solver is a PETSc KSP under its own options prefix.

Importing this module imports DOLFINx; :mod:`solver` imports it lazily.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from solver._dolfinx import import_dolfinx

dolfinx = import_dolfinx()

from petsc4py import PETSc  # noqa: E402  (after import_dolfinx, which sets up MPI)

__all__ = [
    "ATOL",
    "CHORD_AFTER_CUT",
    "CHORD_MIN_CUT",
    "MAX_IT",
    "RTOL",
    "Newton",
    "NewtonOutcome",
]

#: Convergence: residual norm below ATOL, or below RTOL times the first residual norm. The
#: residual is O(alpha) in size.
ATOL = 1e-10
RTOL = 1e-10
#: Iterations (Newton and chord together) before giving up.
MAX_IT = 25
#: A step that cut the residual norm by this factor or more was in the quadratic regime: the
#: next step reuses its factorisation (a chord step).
CHORD_AFTER_CUT = 1e-3
#: A chord step must cut the residual norm by this factor; otherwise the next step factorises
#: afresh.
CHORD_MIN_CUT = 0.1
#: A residual this many times the first one means divergence.
DIVERGENCE_FACTOR = 1e4


@dataclass(frozen=True)
class NewtonOutcome:
    """How a solve ended: ``converged``, the ``reason`` (``"CONVERGED_FNORM_ABS"``,
    ``"DIVERGED_MAX_IT"``, ...), ``iterations`` (Newton and chord steps) and
    ``factorisations`` (Jacobians assembled and factorised)."""

    converged: bool
    reason: str
    iterations: int
    factorisations: int


class Newton:
    """Newton with chord steps for ``residual(w) = 0`` (homogeneous Dirichlet conditions).

    Parameters
    ----------
    residual, jacobian : dolfinx.fem.Form
        Compiled residual (linear form) and its Jacobian (bilinear form) in ``w``.
    w : dolfinx.fem.Function
        The unknown; solves start from its current value and leave the solution in it.
    bcs : sequence of DirichletBC
        Homogeneous conditions (the iterate is kept on them: the residual's rows there are the
        iterate's values).
    prefix : str
        PETSc options prefix of the linear solver.
    ksp_options : mapping
        PETSc options of the KSP/PC (set under ``prefix``, then removed from the database).
    """

    def __init__(
        self,
        residual: dolfinx.fem.Form,
        jacobian: dolfinx.fem.Form,
        w: dolfinx.fem.Function,
        bcs: Sequence[dolfinx.fem.DirichletBC],
        *,
        prefix: str,
        ksp_options: Mapping[str, str | float | int | bool],
    ) -> None:
        self.residual, self.jacobian, self.w, self.bcs = residual, jacobian, w, list(bcs)
        space = w.function_space
        self.A = dolfinx.fem.petsc.create_matrix(jacobian)
        self.b = dolfinx.fem.petsc.create_vector(space)
        self.dx = dolfinx.fem.petsc.create_vector(space)
        self.ksp = PETSc.KSP().create(space.mesh.comm)
        self.ksp.setOperators(self.A)
        self.ksp.setOptionsPrefix(prefix)
        opts = PETSc.Options()
        for key, value in ksp_options.items():
            opts[prefix + key] = value
        self.ksp.setFromOptions()
        for key in ksp_options:
            del opts[prefix + key]
        self.factorised = False

    # ------------------------------------------------------------------ pieces

    def _residual_norm(self) -> float:
        """Assemble the residual at ``w`` into ``b``; its norm (nan when not finite)."""
        x = self.w.x.petsc_vec
        with self.b.localForm() as local:
            local.set(0.0)
        dolfinx.fem.petsc.assemble_vector(self.b, self.residual)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        # Rows of the constrained dofs: the iterate's value there (zero once on the conditions;
        # no lifting needed, the conditions being homogeneous).
        dolfinx.fem.petsc.set_bc(self.b, self.bcs, x0=x, alpha=-1.0)
        norm = self.b.norm()
        return norm if math.isfinite(norm) else math.nan

    def _factorise(self) -> None:
        """Assemble the Jacobian at ``w`` and factorise it (the symbolic analysis is kept)."""
        self.A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(self.A, self.jacobian, self.bcs, diag=1.0)
        self.A.assemble()
        self.ksp.setOperators(self.A)
        self.ksp.setUp()
        self.factorised = True

    def _step(self) -> bool:
        """``w -= J^-1 b`` with the current factorisation; False when the solve failed."""
        self.ksp.solve(self.b, self.dx)
        if self.ksp.getConvergedReason() < 0:
            return False
        x = self.w.x.petsc_vec
        x.axpy(-1.0, self.dx)
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        return True

    # ------------------------------------------------------------------ solving

    def solve(self) -> NewtonOutcome:
        """Solve from the current ``w``; the iterate is left in ``w`` (also on failure)."""
        try:
            return self._solve()
        except PETSc.Error as exc:  # e.g. a MUMPS failure on a singular Jacobian
            return NewtonOutcome(False, f"PETSC_ERROR_{exc.ierr}", 0, 0)

    def _solve(self) -> NewtonOutcome:
        f0 = self._residual_norm()
        its = facts = 0
        if math.isnan(f0):
            return NewtonOutcome(False, "DIVERGED_FNORM_NAN", its, facts)
        if f0 <= ATOL:
            return NewtonOutcome(True, "CONVERGED_FNORM_ABS", its, facts)
        f_prev, chord = f0, False
        while its < MAX_IT:
            if not chord:
                self._factorise()
                facts += 1
            if not self._step():
                return NewtonOutcome(False, "DIVERGED_LINEAR_SOLVE", its, facts)
            its += 1
            f = self._residual_norm()
            if math.isnan(f):
                return NewtonOutcome(False, "DIVERGED_FNORM_NAN", its, facts)
            if f <= ATOL:
                return NewtonOutcome(True, "CONVERGED_FNORM_ABS", its, facts)
            if f <= RTOL * f0:
                return NewtonOutcome(True, "CONVERGED_FNORM_RELATIVE", its, facts)
            if f > DIVERGENCE_FACTOR * f0:
                return NewtonOutcome(False, "DIVERGED_DTOL", its, facts)
            cut = f / f_prev
            chord = cut <= CHORD_MIN_CUT if chord else cut <= CHORD_AFTER_CUT
            f_prev = f
        return NewtonOutcome(False, "DIVERGED_MAX_IT", its, facts)

    def tangent(self, load_derivative: dolfinx.fem.Form) -> np.ndarray:
        """``dw/dload`` at the solution: ``J dw = -dR/dload`` with the last factorisation.

        ``load_derivative`` is the compiled derivative of the residual by the load (a linear
        form). Returns the local dof values (owned and ghosts), zero on the conditions.
        """
        if not self.factorised:
            self._factorise()
        with self.b.localForm() as local:
            local.set(0.0)
        dolfinx.fem.petsc.assemble_vector(self.b, load_derivative)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        dolfinx.fem.petsc.set_bc(self.b, self.bcs, alpha=0.0)
        self.b.scale(-1.0)
        self.ksp.solve(self.b, self.dx)
        self.dx.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        with self.dx.localForm() as local:
            return local.array_r.copy()

    def inertia_negative(self) -> int:
        """Negative pivots of the last LDL^T factorisation (MUMPS INFOG(12), global)."""
        if not self.factorised:
            self._factorise()
        return int(self.ksp.getPC().getFactorMatrix().getMumpsInfog(12))

    def destroy(self) -> None:
        """Free the PETSc objects."""
        for obj in (self.ksp, self.A, self.b, self.dx):
            obj.destroy()
