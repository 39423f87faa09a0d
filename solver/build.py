"""Building the model tables with the FE solver, in parallel with MPI.

The neo-Hookean table (:mod:`solver.table`): for each node ``beta_j`` a first sweep in steps of
:data:`DS_PROBE` in ``sqrt(alpha)`` finds ``s_end(beta_j)``, where the aspect ratio reaches
:data:`D_TOP`; a second sweep solves on the grid ``sqrt(alpha) = t_i s_end`` (``t_0 = 0`` stands
for the load :data:`ALPHA_LINEAR`). A law table (:mod:`solver.law_table`) does the same for
each node ``(beta_j, q_k)`` of its parameter, the probe being the law itself or the
neo-Hookean bead (the grid's ``top``), and is then checked against fresh FE solves at random
off-grid points (:func:`solver.build_law.check_accuracy`, recorded in the provenance).

Parallel: every column is one job; under ``mpirun -n N`` rank ``r`` solves jobs ``r, r + N,
...`` on ``MPI.COMM_SELF`` (serial DOLFINx problems), the columns are gathered on every rank
(the accuracy check shares its points the same way) and rank 0 writes the file. Without
mpirun it is one process. Every state is checked for spurious modes.

This package imports nothing of the application around it: the caller passes the file writer
(an atomic write, e.g. ``sdt_pipeline.io.atomic_write``) and the version string recorded in
the provenance. Importing this module does not import DOLFINx or MPI; building does.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.interpolate import CubicSpline

from solver._dolfinx import import_dolfinx
from solver.laws import check_law
from solver.mesh import mesh_divisions
from solver.state import reference_angles
from solver.table import TABLE_PATH, load_table

if TYPE_CHECKING:
    from mpi4py import MPI

__all__ = [
    "ALPHA_LINEAR",
    "BETA_NODES",
    "DS_PROBE",
    "D_TOP",
    "N_CONTOUR",
    "N_T",
    "ColumnJob",
    "FileWriter",
    "build_table",
    "run_jobs",
    "world",
]

#: Aspect ratio up to which each beta sweep runs (the issue asks for d up to at least 8; the
#: margin keeps the fit's d <= 8 away from the edge of the grid).
D_TOP = 8.5
#: Elasto-capillary numbers of the grid (the issue's range [0, 12]).
BETA_NODES = np.linspace(0.0, 12.0, 25)
#: Points of the normalised sqrt(alpha) axis t = sqrt(alpha) / s_end(beta).
N_T = 41
#: Contour points per grid node (uniform in reference polar angle, pole to equator).
N_CONTOUR = 65
#: Step in sqrt(alpha) of the first pass that locates s_end(beta).
DS_PROBE = 1.0
#: Load standing in for alpha -> 0 at t = 0: second-order effects are ~1e-5 relative there.
ALPHA_LINEAR = 1e-4

#: ``writer(path, write) -> path``: calls ``write(tmp)`` on a temporary file and moves it to
#: ``path`` (the signature of ``sdt_pipeline.io.atomic_write``).
FileWriter = Callable[[str | os.PathLike, Callable[[Path], None]], Path]


def world() -> MPI.Comm:
    """``MPI.COMM_WORLD`` (importing MPI the way DOLFINx needs it)."""
    import_dolfinx("building model tables")
    from mpi4py import MPI

    return MPI.COMM_WORLD


@dataclass(frozen=True)
class ColumnJob:
    """One column of a table: the sweeps at one beta for one law and its parameters.

    ``probe_law``/``probe_params``: the law whose sweep to ``d_top`` (default :data:`D_TOP`)
    fixes the column's top ``s_end`` (the column's own law, or neo-Hookean for a law table
    with ``top="neo-hookean"``).
    """

    beta: float
    mesh: str | int | tuple[int, int]
    law: str
    law_params: dict[str, float]
    probe_law: str
    probe_params: dict[str, float]
    n_t: int
    n_contour: int
    d_top: float = D_TOP


@dataclass(frozen=True)
class Column:
    """One column of a table and its figures for the provenance."""

    beta: float
    s_end: float
    g: np.ndarray
    d: np.ndarray
    contours: np.ndarray
    max_volume_error: float
    newton_iterations: int
    seconds: float
    num_dofs: int
    dolfinx_version: str


def _git_revision() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
        status = subprocess.run(
            ["git", "status", "--porcelain", "--", "."],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
        # "+dirty": the solver sources differ from the recorded commit
        return out.stdout.strip() + ("+dirty" if status.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def build_column(job: ColumnJob, comm: MPI.Comm) -> Column:
    """FE sweeps of one column: the probe to find s_end, then the t grid (on ``comm``)."""
    from solver import fem  # DOLFINx: when building only

    t0 = time.perf_counter()
    beta, mesh = job.beta, job.mesh
    probe_kw = {"law": job.probe_law, "law_params": job.probe_params, "mesh": mesh, "comm": comm}
    probe = fem.sweep_until(beta, job.d_top, ds=DS_PROBE, **probe_kw)
    s = np.sqrt([st.alpha for st in probe])
    d = np.array([st.aspect_ratio for st in probe])
    # s where d = d_top: cubic through the last four probe points (d is smooth, monotone).
    k = slice(max(0, len(s) - 4), len(s))
    s_end = float(CubicSpline(d[k], s[k])(job.d_top)) if len(s) >= 4 else float(s[-1])
    t = np.linspace(0.0, 1.0, job.n_t)
    alphas = np.concatenate([[ALPHA_LINEAR], (t[1:] * s_end) ** 2])
    states = fem.sweep(beta, alphas, law=job.law, mesh=mesh, law_params=job.law_params, comm=comm)
    prob = fem.get_problem(
        mesh_divisions(mesh), job.law, tuple(sorted(job.law_params.items())), comm=comm
    )
    theta = reference_angles(job.n_contour)
    unstable = [st.alpha for st in [*probe, *states] if st.negative_modes > 0]
    if unstable:
        raise RuntimeError(
            f"mesh {mesh!r} is unstable (spurious boundary oscillation modes) at beta = {beta:g}"
            f" ({job.law} {job.law_params}) from alpha = {min(unstable):g}: use a finer mesh"
            " for the table"
        )
    d_grid = np.array([st.aspect_ratio for st in states])
    g = (d_grid - 1.0) * s_end**2 / alphas
    contours = np.array([_resample(st.contour_rz, theta) for st in states])
    contours[0] = np.column_stack([np.sin(theta), np.cos(theta)])  # the sphere at alpha = 0
    d_grid[0] = 1.0
    vol = np.array([st.volume for st in states]) / prob.reference_volume - 1.0
    return Column(
        beta=beta,
        s_end=s_end,
        g=g,
        d=d_grid,
        contours=contours,
        max_volume_error=float(np.max(np.abs(vol))),
        newton_iterations=int(sum(st.newton_iterations for st in states)),
        seconds=time.perf_counter() - t0,
        num_dofs=int(prob.num_dofs),
        dolfinx_version=fem.dolfinx.__version__,
    )


def column_cost(job: ColumnJob) -> float:
    """A column's relative cost: its probe and sweep are longer at large beta (the top's
    sqrt(alpha) grows from ~18 at beta = 0 to ~31 at 12)."""
    return 18.0 + job.beta


def _resample(contour_rz: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Contour at reference angles ``theta`` from one sampled uniformly in reference angle."""
    theta_src = np.linspace(0.0, 0.5 * np.pi, contour_rz.shape[0])
    return np.column_stack(
        [CubicSpline(theta_src, contour_rz[:, c])(theta) for c in range(contour_rz.shape[1])]
    )


def run_jobs[T, R](
    jobs: Sequence[T],
    work: Callable[[T, MPI.Comm], R],
    comm: MPI.Comm,
    *,
    cost: Callable[[T], float] | None = None,
) -> list[R]:
    """``[work(job, COMM_SELF) for job in jobs]``, shared among the ranks of ``comm``.

    The jobs are dealt to the ranks in turn, the most expensive first when ``cost`` estimates
    it (so that each rank gets a like share); the results are gathered, in the jobs' order, on
    every rank. A job that raises makes every rank raise (no rank waits for a dead one).
    """
    from mpi4py import MPI

    order = list(range(len(jobs)))
    if cost is not None:
        order.sort(key=lambda i: -cost(jobs[i]))
    mine: list[tuple[int, R | None, str | None]] = []
    for i in order[comm.rank :: comm.size]:
        try:
            mine.append((i, work(jobs[i], MPI.COMM_SELF), None))
        except Exception as exc:  # reported on every rank below
            mine.append((i, None, f"{exc}\n{traceback.format_exc(limit=3)}"))
            break
    gathered = [item for part in comm.allgather(mine) for item in part]
    failed = [msg for _, _, msg in gathered if msg is not None]
    if failed:
        raise RuntimeError(f"table build failed: {failed[0]}")
    results = {i: r for i, r, _ in gathered}
    return [results[i] for i in range(len(jobs))]


def provenance(
    rows: Sequence[Column],
    *,
    law: str,
    law_params: Mapping[str, float],
    mesh: str | int | tuple[int, int],
    version: str,
    wall_seconds: float,
    processes: int,
) -> dict[str, object]:
    """The provenance every table records."""
    return {
        "what": "FE aspect ratio d(alpha, beta) and contours of a spinning incompressible bead",
        "law": law,
        "law_params": dict(law_params),
        "mesh": mesh,
        "mesh_divisions": mesh_divisions(mesh),
        "num_dofs": rows[0].num_dofs,
        "solver": "solver.fem (P2/P1 Taylor-Hood, quadratic geometry, Newton + MUMPS LDL^T)",
        "sdt_pipeline_version": version,
        "dolfinx_version": rows[0].dolfinx_version,
        "python": platform.python_version(),
        "git_revision": _git_revision(),
        "date_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "build_seconds": round(wall_seconds, 1),
        "processes": int(processes),
        "cpu_seconds_columns": round(sum(r.seconds for r in rows), 1),
        "d_top": D_TOP,
        "alpha_linear": ALPHA_LINEAR,
        "max_volume_error": max(r.max_volume_error for r in rows),
        "negative_modes": 0,  # checked at every state (Hessian inertia); the build fails otherwise
        "newton_iterations": sum(r.newton_iterations for r in rows),
        "grid": "t = sqrt(alpha)/s_end(beta) uniform in [0, 1]; g = (d-1) s_end^2 / alpha",
    }


def write_npz(
    path: str | os.PathLike, arrays: Mapping[str, np.ndarray], writer: FileWriter
) -> Path:
    """``np.savez_compressed`` of ``arrays`` to ``path`` through ``writer``."""

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    return writer(path, write)


def build_table(
    path: str | os.PathLike = TABLE_PATH,
    *,
    writer: FileWriter,
    version: str,
    mesh: str | int | tuple[int, int] = "default",
    law: str = "neo-hookean",
    law_params: Mapping[str, float] | None = None,
    betas: np.ndarray | None = None,
    n_t: int = N_T,
    n_contour: int = N_CONTOUR,
    comm: MPI.Comm | None = None,
) -> Path:
    """Build the model table with the FE solver and write it to ``path`` through ``writer``.

    Under ``mpirun -n N`` the beta columns are shared among the ranks of ``comm`` (default
    ``MPI.COMM_WORLD``); rank 0 writes. For a table over a law's parameter see
    :func:`solver.build_law.build_law_table`.

    Parameters
    ----------
    path : path-like, optional
        Output ``.npz`` (default: the shipped ``solver/data/model_table.npz``).
    writer : callable
        ``writer(path, write) -> Path`` (:data:`FileWriter`), e.g. ``sdt_pipeline.io.atomic_write``.
    version : str
        Version of the calling application, recorded as ``sdt_pipeline_version``.
    mesh : str, int or (int, int), optional
        FE mesh (the shipped table is on the default mesh).
    law : str, optional
        Strain-energy law (a name of :data:`solver.laws.LAWS`).
    law_params : mapping, optional
        Its parameters (defaults for the missing ones), fixed; recorded in the provenance.
    betas : array_like, optional
        Grid of beta (default :data:`BETA_NODES`), increasing, >= 0.
    n_t, n_contour : int, optional
        Points of the normalised sqrt(alpha) axis and of each contour.
    comm : MPI communicator, optional
        The ranks that share the columns.

    Returns
    -------
    Path
        The written file (the same path on every rank).

    Raises
    ------
    ValueError
        A bad grid, or an unknown law or parameter.
    RuntimeError
        A column failed (spurious modes, no convergence), on every rank.
    """
    betas = np.asarray(BETA_NODES if betas is None else betas, dtype=float)
    check_grid(betas, n_t, n_contour)
    law, params = check_law(law, law_params)
    comm = world() if comm is None else comm
    t0 = time.perf_counter()
    jobs = [
        ColumnJob(float(b), mesh, law, params, law, params, int(n_t), int(n_contour)) for b in betas
    ]
    rows = run_jobs(jobs, build_column, comm, cost=column_cost)
    prov = provenance(
        rows,
        law=law,
        law_params=params,
        mesh=mesh,
        version=version,
        wall_seconds=time.perf_counter() - t0,
        processes=comm.size,
    )
    arrays = {
        "beta": betas,
        "t": np.linspace(0.0, 1.0, n_t),
        "s_end": np.array([r.s_end for r in rows]),
        "g": np.array([r.g for r in rows]).T,
        "d": np.array([r.d for r in rows]).T,
        "contours": np.array([r.contours for r in rows]).transpose(1, 0, 2, 3),
        "theta": np.linspace(0.0, 0.5 * np.pi, n_contour),
        "provenance": np.array(json.dumps(prov)),
    }
    out = Path(path)
    if comm.rank == 0:
        write_npz(out, arrays, writer)
    comm.barrier()
    load_table.cache_clear()
    return out


def check_grid(betas: np.ndarray, n_t: int, n_contour: int) -> None:
    """ValueError unless ``betas`` has >= 4 increasing values >= 0 and n_t, n_contour >= 4."""
    if betas.ndim != 1 or betas.size < 4 or np.any(np.diff(betas) <= 0) or betas[0] < 0:
        raise ValueError("betas must be >= 4 increasing values >= 0")
    if n_t < 4 or n_contour < 4:
        raise ValueError("n_t and n_contour must be >= 4")
