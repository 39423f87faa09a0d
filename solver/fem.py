"""Equilibria of the spinning bead by continuation in the load, on cached FE problems.

The FE problem itself (mesh, spaces, energy, Newton solver) is :class:`solver.problem.BeadProblem`;
here :func:`get_problem` keeps one compiled problem per (mesh, law, communicator) — the law's
parameters are set on it, not compiled in — and :func:`sweep` follows the equilibrium from the
sphere in ``s = sqrt(alpha)`` with step cutting. The predictor is the cubic Hermite
extrapolation in ``s`` through the last two states and their load tangents (each tangent one
back-substitution with the last factorisation: ``J dw/dalpha = -dR/dalpha``), the first step
from the sphere the tangent alone: a Newton step then usually converges (see
:mod:`solver.newton`). The public entry points are :func:`solver.sweep` and
:func:`solver.solve_state`.

Importing this module imports DOLFINx; :mod:`solver` imports it lazily.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from solver.errors import SolverConvergenceError, SpuriousModeWarning
from solver.laws import check_law
from solver.mesh import mesh_divisions
from solver.problem import (  # noqa: F401  (re-exported: solver.fem.BeadProblem, ...)
    PETSC_OPTIONS,
    QUADRATURE_DEGREE,
    BeadProblem,
    dolfinx,
)
from solver.state import State

#: Continuation in s = sqrt(alpha): initial, largest and smallest step; growth after an easy
#: solve (<= EASY_ITERATIONS Newton steps), cut after a failed one.
DS_INITIAL = 0.5
DS_MAX = 1.5
DS_MIN = 1e-3
DS_GROW = 1.5
DS_CUT = 0.5
EASY_ITERATIONS = 4
#: A step that would stop short of a target by less than this fraction of the step goes all
#: the way instead (no sliver steps).
SLIVER = 0.2
#: The cubic Hermite predictor extrapolates at most this many times the last step; a longer
#: step (after a cut, or growing) predicts from the last state and its tangent only.
HERMITE_MAX_RATIO = 2.0
#: Compiled problems kept (per mesh, law and communicator).
PROBLEM_CACHE_SIZE = 8


def mesh_name(mesh: str | int | tuple[int, int]) -> str:
    """Canonical name of a mesh argument: names are kept, ``n`` becomes ``"n<n>"`` and a pair
    ``(n, m)`` becomes ``"n<n>s<m>"``."""
    if isinstance(mesh, str):
        return mesh
    n, m = mesh_divisions(mesh)
    return f"n{n}" if n == m else f"n{n}s{m}"


_PROBLEMS: dict[tuple[tuple[int, int], str, int], BeadProblem] = {}


def get_problem(
    divisions: tuple[int, int],
    law: str,
    params: tuple[tuple[str, float], ...],
    *,
    comm: MPI.Comm | None = None,
) -> BeadProblem:
    """The cached :class:`BeadProblem` of (mesh, law, communicator), set to ``params``.

    Forms are compiled once per law: the parameters are Constants, set here (so the problem
    returned reflects the last call's parameters). ``comm`` defaults to ``MPI.COMM_WORLD``;
    a table build gives each rank ``MPI.COMM_SELF``.
    """
    comm = MPI.COMM_WORLD if comm is None else comm
    key = (tuple(divisions), law, comm.py2f())
    prob = _PROBLEMS.get(key)
    if prob is None:
        if len(_PROBLEMS) >= PROBLEM_CACHE_SIZE:
            _PROBLEMS.pop(next(iter(_PROBLEMS)))  # the oldest
        prob = _PROBLEMS[key] = BeadProblem(divisions, law, dict(params), comm=comm)
    prob.set_law_params(dict(params))
    return prob


def _validate_load(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{name} must be finite and >= 0, got {value}")
    return value


def sweep(
    beta: float,
    alphas: Sequence[float] | np.ndarray,
    *,
    law: str = "neo-hookean",
    mesh: str | int | tuple[int, int] = "default",
    law_params: Mapping[str, float] | None = None,
    comm: MPI.Comm | None = None,
) -> list[State]:
    """Equilibria at fixed ``beta`` for each ``alpha``, by continuation from the sphere.

    The implementation behind :func:`solver.sweep`, where the parameters, the result, the
    errors and the warning are documented; ``comm`` is the communicator of the FE problem
    (default ``MPI.COMM_WORLD``).
    """
    prob, alpha_arr, name = _sweep_states(beta, alphas, law, mesh, law_params, comm)
    states = {st.alpha: st for st in _continuation(prob, float(beta), alpha_arr, name)}
    unstable = [st for st in states.values() if st.negative_modes > 0]
    if unstable:
        first = min(unstable, key=lambda st: st.alpha)
        warnings.warn(
            f"FE states at beta = {beta:g} from alpha = {first.alpha:g} on mesh {name!r} have "
            f"{first.negative_modes} unstable direction(s) (spurious mesh-scale modes): use a "
            "finer mesh",
            SpuriousModeWarning,
            stacklevel=2,
        )
    return [states[float(a)] for a in alpha_arr]


@dataclass(frozen=True, eq=False)
class _Point:
    """A converged state of the continuation: ``s = sqrt(alpha)``, the dofs ``w`` and the
    tangents ``dw/dalpha`` and ``dw/ds = 2 s dw/dalpha``."""

    s: float
    w: np.ndarray
    dw_dalpha: np.ndarray
    dw_ds: np.ndarray


def _point(prob: BeadProblem, s: float) -> _Point:
    dw_dalpha = prob.tangent()
    return _Point(s=s, w=prob.w.x.array.copy(), dw_dalpha=dw_dalpha, dw_ds=2.0 * s * dw_dalpha)


def _predict(before: _Point | None, last: _Point, s_new: float) -> np.ndarray:
    """The start of Newton at ``s_new``: cubic Hermite extrapolation in s through the last two
    points and their tangents, or the last point's tangent in alpha alone (the first step from
    the sphere, or a step much longer than the last)."""
    h = last.s - before.s if before is not None else 0.0
    if before is None or s_new - last.s > HERMITE_MAX_RATIO * h:
        return last.w + (s_new**2 - last.s**2) * last.dw_dalpha
    t = (s_new - before.s) / h
    h00 = 2 * t**3 - 3 * t**2 + 1
    h10 = t**3 - 2 * t**2 + t
    h01 = -2 * t**3 + 3 * t**2
    h11 = t**3 - t**2
    return h00 * before.w + (h10 * h) * before.dw_ds + h01 * last.w + (h11 * h) * last.dw_ds


def _continuation(prob: BeadProblem, beta: float, alphas: np.ndarray, name: str) -> Iterator[State]:
    """Yield the states at the sorted unique ``alphas``, continuing from the sphere."""
    unique_alphas = np.unique(alphas)
    w = prob.w
    w.x.array[:] = 0.0
    prob.set_load(0.0, beta)
    ok, reason, its = prob.newton()
    if not ok:
        raise SolverConvergenceError(
            f"FE solve of the sphere at beta = {beta:g} failed", reason=reason, last_alpha=0.0
        )
    if unique_alphas[0] == 0.0:
        yield prob.state(0.0, beta, its, name)
    before, last = None, _point(prob, 0.0)
    ds = DS_INITIAL
    for a_target in unique_alphas[unique_alphas > 0.0]:
        s_target = math.sqrt(a_target)
        while last.s < s_target:
            s_new = min(last.s + ds, s_target)
            if s_target - s_new < SLIVER * ds:
                s_new = s_target
            w.x.array[:] = _predict(before, last, s_new)
            prob.set_load(a_target if s_new == s_target else s_new**2, beta)
            ok, reason, its = prob.newton()
            if not ok:
                ds *= DS_CUT
                if ds < DS_MIN:
                    w.x.array[:] = last.w
                    raise SolverConvergenceError(
                        f"FE continuation at beta = {beta:g} failed near alpha = {s_new**2:g}",
                        reason=reason,
                        last_alpha=last.s**2,
                    )
                continue
            before, last = last, _point(prob, s_new)
            if its <= EASY_ITERATIONS:
                ds = min(ds * DS_GROW, DS_MAX)
        yield prob.state(a_target, beta, its, name)


def _sweep_states(beta, alphas, law, mesh, law_params, comm) -> tuple[BeadProblem, np.ndarray, str]:
    beta = _validate_load("beta", beta)
    alpha_arr = np.atleast_1d(np.asarray(alphas, dtype=float))
    if alpha_arr.ndim != 1 or alpha_arr.size == 0:
        raise ValueError("alphas must be a non-empty 1-D sequence")
    for a in alpha_arr:
        _validate_load("alpha", a)
    law, params = check_law(law, law_params)
    prob = get_problem(mesh_divisions(mesh), law, tuple(sorted(params.items())), comm=comm)
    return prob, alpha_arr, mesh_name(mesh)


def sweep_until(
    beta: float,
    d_stop: float,
    *,
    ds: float,
    law: str = "neo-hookean",
    mesh: str | int | tuple[int, int] = "default",
    law_params: Mapping[str, float] | None = None,
    s_limit: float = 200.0,
    comm: MPI.Comm | None = None,
) -> list[State]:
    """States at ``sqrt(alpha) = ds, 2 ds, ...`` until the aspect ratio reaches ``d_stop``.

    The last state returned is the first with ``aspect_ratio >= d_stop``. ``s_limit`` bounds
    ``sqrt(alpha)``; reaching it raises ``ValueError``. Other parameters as :func:`sweep`.
    """
    if not ds > 0.0 or not d_stop > 1.0:
        raise ValueError(f"need ds > 0 and d_stop > 1, got ds={ds}, d_stop={d_stop}")
    n = math.ceil(s_limit / ds)
    alphas = (ds * np.arange(1, n + 1)) ** 2
    prob, alphas, name = _sweep_states(beta, alphas, law, mesh, law_params, comm)
    out = []
    for st in _continuation(prob, float(beta), alphas, name):
        out.append(st)
        if st.aspect_ratio >= d_stop:
            return out
    raise ValueError(f"aspect ratio {d_stop} not reached below sqrt(alpha) = {s_limit}")


def solve_state(
    alpha: float,
    beta: float,
    *,
    law: str = "neo-hookean",
    mesh: str | int | tuple[int, int] = "default",
    law_params: Mapping[str, float] | None = None,
    comm: MPI.Comm | None = None,
) -> State:
    """Equilibrium at one load ``(alpha, beta)`` (continuation from the sphere).

    See :func:`sweep` for the parameters and errors.
    """
    return sweep(beta, [alpha], law=law, mesh=mesh, law_params=law_params, comm=comm)[0]
