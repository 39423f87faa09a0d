"""Building a law table (:mod:`solver.law_table`) with MPI, and checking it against fresh FE.

:func:`build_law_table` runs one column job per node ``(beta_j, q_k)`` (:mod:`solver.build`:
``mpirun -n N`` shares them among the ranks, each solving on ``MPI.COMM_SELF``), assembles the
3-D arrays, then :func:`check_accuracy` solves the FE problem afresh at random off-grid points
``(alpha, beta, q)`` (shared among the ranks the same way) and compares the table there. The
result goes into the provenance (``accuracy``: the points, the largest and rms error, the
target :data:`ACCURACY_TARGET`); rank 0 writes the file. Importing this module does not import
DOLFINx or MPI.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from solver.build import (
    D_TOP,
    N_CONTOUR,
    N_T,
    Column,
    ColumnJob,
    FileWriter,
    build_column,
    check_grid,
    column_cost,
    provenance,
    run_jobs,
    world,
    write_npz,
)
from solver.law_table import LAW_BETA_NODES, LAW_GRIDS, LawTable, law_table_path, load_law_table

if TYPE_CHECKING:
    from mpi4py import MPI

__all__ = ["ACCURACY_TARGET", "N_CHECK", "CheckPoint", "build_law_table", "check_accuracy"]

#: Largest |d_table - d_FE| the law tables are built for (the neo-Hookean table's accuracy).
ACCURACY_TARGET = 1e-3
#: Random off-grid points of the accuracy check.
N_CHECK = 32
#: Smallest t = sqrt(alpha)/s_end of a check point (below it d - 1 is tiny and exact anyway).
_T_CHECK_MIN = 0.1


@dataclass(frozen=True)
class CheckPoint:
    """One point of the accuracy check: the load, the coordinate q, d from FE and table."""

    alpha: float
    beta: float
    q: float
    d_fe: float
    d_table: float

    @property
    def error(self) -> float:
        """``d_table - d_fe``."""
        return self.d_table - self.d_fe


def _law_jobs(
    law: str, betas: np.ndarray, q_nodes: np.ndarray, mesh, n_t: int, n_contour: int
) -> list[ColumnJob]:
    grid = LAW_GRIDS[law]
    jobs = []
    for q in q_nodes:
        solved, params = grid.solved_law(float(q))
        own = grid.top == "d"
        probe_law, probe_params = (solved, params) if own else ("neo-hookean", {})
        d_top = grid.d_top(q, D_TOP) if own else D_TOP
        for b in betas:
            job = ColumnJob(float(b), mesh, solved, params, probe_law, probe_params, n_t, n_contour)
            jobs.append(replace(job, d_top=d_top))
    return jobs


def check_accuracy(
    table: LawTable,
    *,
    mesh: str | int | tuple[int, int],
    n_points: int = N_CHECK,
    seed: int = 0,
    comm: MPI.Comm | None = None,
) -> list[CheckPoint]:
    """``table`` against fresh FE solves at ``n_points`` random points (beta and q uniform over
    the table, ``t = sqrt(alpha)/s_end`` uniform in [0.1, 1)), shared among the ranks."""
    comm = world() if comm is None else comm
    rng = np.random.default_rng(seed)
    lo, hi = table.q_range
    pts = []
    for _ in range(int(n_points)):
        beta = float(rng.uniform(0.0, table.beta_max))
        q = float(rng.uniform(lo, hi))
        t = float(rng.uniform(_T_CHECK_MIN, 1.0))
        pts.append((float(table.alpha_max(beta, q)) * t**2, beta, q))

    def solve(point: tuple[float, float, float], self_comm: MPI.Comm) -> CheckPoint:
        from solver import fem  # DOLFINx: when building only

        alpha, beta, q = point
        law, params = table.grid.solved_law(q)
        st = fem.solve_state(alpha, beta, law=law, law_params=params, mesh=mesh, comm=self_comm)
        d_table = float(table.aspect_ratio(alpha, beta, q))
        return CheckPoint(alpha, beta, q, float(st.aspect_ratio), d_table)

    return run_jobs(pts, solve, comm)


def build_law_table(
    path: str | os.PathLike | None = None,
    *,
    law: str,
    writer: FileWriter,
    version: str,
    mesh: str | int | tuple[int, int] = "default",
    betas: Sequence[float] | None = None,
    q_nodes: Sequence[float] | None = None,
    n_t: int = N_T,
    n_contour: int = N_CONTOUR,
    n_check: int = N_CHECK,
    seed: int = 0,
    comm: MPI.Comm | None = None,
) -> Path:
    """Build the table of ``law`` over its parameter, check it, write it (rank 0).

    Parameters
    ----------
    path : path-like, optional
        Output ``.npz`` (default: the shipped ``solver/data/model_table_<law>.npz``).
    law : str
        A law of :data:`solver.law_table.LAW_GRIDS` (``"mooney-rivlin"``, ``"gent"``).
    writer, version
        As :func:`solver.build.build_table`.
    mesh : str, int or (int, int), optional
        FE mesh of the columns and of the check.
    betas, q_nodes : sequence of float, optional
        The beta nodes (default :data:`solver.law_table.LAW_BETA_NODES`) and the nodes of the
        parameter's coordinate (default: the law's grid).
    n_t, n_contour : int, optional
        Points of the t axis and of each contour.
    n_check, seed : int, optional
        Random off-grid FE solves of the accuracy check (0: none) and their seed.
    comm : MPI communicator, optional
        The ranks that share the work (default ``MPI.COMM_WORLD``).

    Returns
    -------
    Path
        The written file (the same path on every rank).

    Raises
    ------
    ValueError
        An unknown law or a bad grid.
    RuntimeError
        A column failed (spurious modes, no convergence), on every rank.
    """
    if law not in LAW_GRIDS:
        raise ValueError(f"no law table for {law!r}: tabulated laws are {sorted(LAW_GRIDS)}")
    grid = LAW_GRIDS[law]
    b = np.asarray(LAW_BETA_NODES if betas is None else betas, dtype=float)
    q = np.asarray(grid.nodes if q_nodes is None else q_nodes, dtype=float)
    check_grid(b, n_t, n_contour)
    if q.ndim != 1 or q.size < 4 or np.any(np.diff(q) <= 0):
        raise ValueError("q_nodes must be >= 4 increasing values")
    comm = world() if comm is None else comm
    t0 = time.perf_counter()
    jobs = _law_jobs(law, b, q, mesh, int(n_t), int(n_contour))
    rows = run_jobs(jobs, build_column, comm, cost=column_cost)
    seconds_columns = time.perf_counter() - t0
    prov = provenance(
        rows,
        law=law,
        law_params={},
        mesh=mesh,
        version=version,
        wall_seconds=seconds_columns,
        processes=comm.size,
    )
    prov.update(
        {
            "parameter": grid.parameter,
            "coordinate": grid.coordinate,
            "q_nodes": q.tolist(),
            "parameter_range": list(grid.parameter_range),
            "top": grid.top,
            "d_top": (
                f"{D_TOP:g} - {grid.top_drop:g} (q / {grid.nodes[-1]:g})^4"
                if grid.top == "d"
                else f"d of the law where the neo-Hookean bead reaches d = {D_TOP:g}"
            ),
            "interpolation": "tensor cubic not-a-knot splines of 1/g in (t, ln(1+beta), q);"
            " s_end in (ln(1+beta), q)",
        }
    )
    arrays = _law_arrays(rows, b, q, int(n_t), int(n_contour), prov)
    table = LawTable(arrays)
    t1 = time.perf_counter()
    points = check_accuracy(table, mesh=mesh, n_points=n_check, seed=seed, comm=comm)
    prov["accuracy"] = _accuracy(points, seconds=time.perf_counter() - t1)
    prov["build_seconds"] = round(time.perf_counter() - t0, 1)
    arrays["provenance"] = np.array(json.dumps(prov))
    out = Path(law_table_path(law) if path is None else path)
    if comm.rank == 0:
        write_npz(out, arrays, writer)
    comm.barrier()
    load_law_table.cache_clear()
    return out


def _law_arrays(
    rows: list[Column], b: np.ndarray, q: np.ndarray, n_t: int, n_contour: int, prov: dict
) -> dict[str, np.ndarray]:
    """The (t, beta, q) arrays from the columns (jobs ordered q outer, beta inner)."""
    nb, nq = b.size, q.size

    def grid3(name: str) -> np.ndarray:  # columns (q outer, beta inner) -> (n_t, nb, nq)
        return np.array([getattr(r, name) for r in rows]).reshape(nq, nb, n_t).transpose(2, 1, 0)

    return {
        "beta": b,
        "t": np.linspace(0.0, 1.0, n_t),
        "q": q,
        "s_end": np.array([r.s_end for r in rows]).reshape(nq, nb).T,
        "g": grid3("g"),
        "d": grid3("d"),
        "contours": np.array([r.contours for r in rows])
        .reshape(nq, nb, n_t, n_contour, 2)
        .transpose(2, 1, 0, 3, 4),
        "theta": np.linspace(0.0, 0.5 * np.pi, n_contour),
        "provenance": np.array(json.dumps(prov)),
    }


def _accuracy(points: list[CheckPoint], *, seconds: float) -> dict[str, object]:
    err = np.array([p.error for p in points])
    return {
        "target_max_abs_d_error": ACCURACY_TARGET,
        "n_points": len(points),
        "max_abs_d_error": float(np.max(np.abs(err))) if err.size else None,
        "rms_d_error": float(np.sqrt(np.mean(err**2))) if err.size else None,
        "within_target": bool(err.size and np.max(np.abs(err)) <= ACCURACY_TARGET),
        "seconds": round(seconds, 1),
        "points": [
            {"alpha": p.alpha, "beta": p.beta, "q": p.q, "d_fe": p.d_fe, "d_table": p.d_table}
            for p in points
        ],
    }
