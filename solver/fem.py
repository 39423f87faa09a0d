"""Equilibria of the spinning bead by continuation in the load, on cached FE problems.

The FE problem itself (mesh, spaces, energy, Newton solver) is :class:`solver.problem.BeadProblem`;
here :func:`get_problem` keeps one compiled problem per (mesh, law, parameters) and
:func:`sweep` follows the equilibrium from the sphere in ``s = sqrt(alpha)`` with a secant
predictor and step cutting. The public entry points are :func:`solver.sweep` and
:func:`solver.solve_state`.

Importing this module imports DOLFINx; :mod:`solver` imports it lazily.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator, Mapping, Sequence
from functools import lru_cache

import numpy as np

from solver.errors import SolverConvergenceError, SpuriousModeWarning
from solver.laws import check_law
from solver.mesh import mesh_divisions
from solver.problem import (  # noqa: F401  (re-exported: solver.fem.BeadProblem, ...)
    PETSC_OPTIONS,
    QUADRATURE_DEGREE,
    SNES_ATOL,
    SNES_MAX_IT,
    SNES_RTOL,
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


def mesh_name(mesh: str | int | tuple[int, int]) -> str:
    """Canonical name of a mesh argument: names are kept, ``n`` becomes ``"n<n>"`` and a pair
    ``(n, m)`` becomes ``"n<n>s<m>"``."""
    if isinstance(mesh, str):
        return mesh
    n, m = mesh_divisions(mesh)
    return f"n{n}" if n == m else f"n{n}s{m}"


@lru_cache(maxsize=8)
def get_problem(
    divisions: tuple[int, int], law: str, params: tuple[tuple[str, float], ...]
) -> BeadProblem:
    """Cached :class:`BeadProblem` per (mesh, law, parameters): forms are compiled once."""
    return BeadProblem(divisions, law, dict(params))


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
) -> list[State]:
    """Equilibria at fixed ``beta`` for each ``alpha``, by continuation from the sphere.

    The implementation behind :func:`solver.sweep`, where the parameters, the result, the
    errors and the warning are documented.
    """
    prob, alpha_arr, name = _sweep_states(beta, alphas, law, mesh, law_params)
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
    s_prev, w_prev = 0.0, w.x.array.copy()
    s_prev2, w_prev2 = None, None
    ds = DS_INITIAL
    for a_target in unique_alphas[unique_alphas > 0.0]:
        s_target = math.sqrt(a_target)
        while s_prev < s_target:
            s_new = min(s_prev + ds, s_target)
            if s_target - s_new < SLIVER * ds:
                s_new = s_target
            if s_prev2 is not None:  # secant predictor in s
                slope = (s_new - s_prev) / (s_prev - s_prev2)
                w.x.array[:] = w_prev + slope * (w_prev - w_prev2)
            else:
                w.x.array[:] = w_prev
            prob.set_load(a_target if s_new == s_target else s_new**2, beta)
            ok, reason, its = prob.newton()
            if not ok:
                ds *= DS_CUT
                if ds < DS_MIN:
                    w.x.array[:] = w_prev
                    raise SolverConvergenceError(
                        f"FE continuation at beta = {beta:g} failed near alpha = {s_new**2:g}",
                        reason=reason,
                        last_alpha=s_prev**2,
                    )
                continue
            s_prev2, w_prev2 = s_prev, w_prev
            s_prev, w_prev = s_new, w.x.array.copy()
            if its <= EASY_ITERATIONS:
                ds = min(ds * DS_GROW, DS_MAX)
        yield prob.state(a_target, beta, its, name)


def _sweep_states(beta, alphas, law, mesh, law_params) -> tuple[BeadProblem, np.ndarray, str]:
    beta = _validate_load("beta", beta)
    alpha_arr = np.atleast_1d(np.asarray(alphas, dtype=float))
    if alpha_arr.ndim != 1 or alpha_arr.size == 0:
        raise ValueError("alphas must be a non-empty 1-D sequence")
    for a in alpha_arr:
        _validate_load("alpha", a)
    law, params = check_law(law, law_params)
    prob = get_problem(mesh_divisions(mesh), law, tuple(sorted(params.items())))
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
) -> list[State]:
    """States at ``sqrt(alpha) = ds, 2 ds, ...`` until the aspect ratio reaches ``d_stop``.

    The last state returned is the first with ``aspect_ratio >= d_stop``. ``s_limit`` bounds
    ``sqrt(alpha)``; reaching it raises ``ValueError``. Other parameters as :func:`sweep`.
    """
    if not ds > 0.0 or not d_stop > 1.0:
        raise ValueError(f"need ds > 0 and d_stop > 1, got ds={ds}, d_stop={d_stop}")
    n = math.ceil(s_limit / ds)
    alphas = (ds * np.arange(1, n + 1)) ** 2
    prob, alphas, name = _sweep_states(beta, alphas, law, mesh, law_params)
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
) -> State:
    """Equilibrium at one load ``(alpha, beta)`` (continuation from the sphere).

    See :func:`sweep` for the parameters and errors.
    """
    return sweep(beta, [alpha], law=law, mesh=mesh, law_params=law_params)[0]
