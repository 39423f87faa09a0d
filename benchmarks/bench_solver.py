"""Forward-model figures: sweep speed, DOFs and timings, mesh convergence, limits, table
accuracy, a/b, MPI.

Run: ``.venv/bin/python benchmarks/bench_solver.py [--quick] [--speed] [--law-builds]``
(``--quick`` skips the fine-mesh, MPI and law-build parts; ``--speed`` runs only the sweep-speed
comparison, ``--law-builds`` only the law tables' build times). Prints plain-text figures;
nothing is asserted except that the solves run.

Law tables: the shipped tables' provenance (build time, processes, accuracy against
fresh FE solves), and the build time of a reduced grid (every law node at beta = 0, 2, 6, 12:
the columns are independent, so a full build's time is the reduced one's times the ratio of
columns, to the extent these four betas are typical) on 1 and 2 MPI processes.

Sweep speed: ``sdt-model sweep --beta 1`` over 57 alphas (sqrt(alpha) = 0.25,
0.5, ..., 14.25; d ~ 6 at the top) as a process, with the solver of :data:`BEFORE_COMMIT` (a
secant predictor and plain SNES Newton) and with the current one (Hermite predictor on load
tangents, chord steps, lazy imports), alternately, best of three each; against the 6.85 s of an
independent solver (7,657 DOFs) on the same sweep.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import solver
from solver import fem
from solver.mesh import mesh_divisions

ROOT = Path(__file__).resolve().parent.parent
LAW = "neo-hookean"
QUICK = "--quick" in sys.argv
#: The solver before the tangent predictor and chord steps.
BEFORE_COMMIT = "5b93461"
#: An independent solver's time for the same sweep, 7,657 DOFs (s).
REFERENCE_SECONDS = 6.85
#: The reference sweep: 57 alphas up to d ~ 6 at beta = 1.
SPEED_ALPHAS = (0.25 * np.arange(1, 58)) ** 2
SPEED_REPEATS = 3
#: The reduced grid of the law-table build timings.
BUILD_BETAS = (0.0, 2.0, 6.0, 12.0)


def problem(mesh):
    return fem.get_problem(mesh_divisions(mesh), LAW, ())


def timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def section(title: str) -> None:
    print(f"\n## {title}", flush=True)


def _sweep_process(env: dict[str, str]) -> tuple[float, dict]:
    """One ``sdt-model sweep`` process over :data:`SPEED_ALPHAS`: (wall seconds, its JSON)."""
    alphas = ",".join(repr(float(a)) for a in SPEED_ALPHAS)
    cmd = [str(Path(sys.executable).parent / "sdt-model"), "sweep", "--beta", "1"]
    t0 = time.perf_counter()
    out = subprocess.run(
        [*cmd, "--alpha", alphas, "--format", "json"],
        capture_output=True,
        text=True,
        check=True,
        env=env,
        cwd=ROOT,
    )
    return time.perf_counter() - t0, json.loads(out.stdout)


def sweep_speed() -> None:
    section(
        f"Sweep speed: sdt-model sweep --beta 1 over {SPEED_ALPHAS.size} alphas (d up to ~6), "
        f"as a process, best of {SPEED_REPEATS}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        # the solver package as it was, put first on the path of the "before" processes
        archive = subprocess.run(
            ["git", "archive", BEFORE_COMMIT, "solver"], cwd=ROOT, capture_output=True, check=True
        )
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        envs = {
            "before": {**os.environ, "PYTHONPATH": tmp},
            "after": {k: v for k, v in os.environ.items() if k != "PYTHONPATH"},
        }
        best: dict[str, float] = {}
        payload: dict[str, dict] = {}
        for _ in range(SPEED_REPEATS):
            for name, env in envs.items():  # alternately: both see the same machine load
                wall, payload[name] = _sweep_process(env)
                best[name] = min(best.get(name, float("inf")), wall)
    d_diff = np.max(
        np.abs(np.subtract(payload["after"]["aspect_ratio"], payload["before"]["aspect_ratio"]))
    )
    for name in envs:
        its = sum(payload[name]["newton_iterations"])
        print(
            f"{name:6s} ({BEFORE_COMMIT if name == 'before' else 'now'}): {best[name]:.2f} s,"
            f" {its} Newton(+chord) iterations; {best[name] / REFERENCE_SECONDS:.2f} x the"
            f" independent solver's {REFERENCE_SECONDS} s"
        )
    print(
        f"after / before = {best['after'] / best['before']:.2f}; largest |d_after - d_before| ="
        f" {d_diff:.1e} (target: after <= 0.5 x {REFERENCE_SECONDS} s, d within 1e-6)"
    )


def law_tables() -> None:
    section("Law tables: the shipped ones (provenance) and build times on 1 and 2 processes")
    from solver.law_table import LAW_BETA_NODES, LAW_GRIDS, law_table_path

    for law in LAW_GRIDS:
        try:
            prov = solver.load_law_table(law).provenance
        except FileNotFoundError:
            print(f"{law}: no shipped table")
            continue
        acc = prov["accuracy"]
        size = law_table_path(law).stat().st_size / 1e6
        print(
            f"{law}: {len(prov['q_nodes'])} {prov['coordinate']} nodes x {len(LAW_BETA_NODES)}"
            f" beta nodes, built in {prov['build_seconds']} s on {prov['processes']} processes"
            f" ({prov['cpu_seconds_columns']} s of columns); |d_table - d_FE| <="
            f" {acc['max_abs_d_error']:.1e} (rms {acc['rms_d_error']:.1e}) at"
            f" {acc['n_points']} random points; {size:.1f} MB"
        )
    mpirun = Path(sys.executable).parent / "mpirun"
    for law, grid in LAW_GRIDS.items():
        n_full = len(grid.nodes) * len(LAW_BETA_NODES)
        n_small = len(grid.nodes) * len(BUILD_BETAS)
        for n in (1, 2):
            with tempfile.TemporaryDirectory() as tmp:
                code = (
                    "from sdt_pipeline.io import atomic_write\n"
                    "from solver.build_law import build_law_table\n"
                    f"build_law_table({tmp!r} + '/t.npz', law={law!r}, writer=atomic_write,"
                    f" version='bench', betas={list(BUILD_BETAS)!r}, n_check=0)\n"
                )
                t0 = time.perf_counter()
                done = subprocess.run(
                    [str(mpirun), "-n", str(n), sys.executable, "-c", code],
                    capture_output=True,
                    text=True,
                    cwd=ROOT,
                )
                wall = time.perf_counter() - t0
            if done.returncode != 0:
                print(f"{law} on {n} process(es) FAILED: {done.stderr.strip()[-500:]}")
                continue
            print(
                f"{law}: {n_small} columns on {n} process(es): {wall:.0f} s; the full"
                f" {n_full} columns ~ {wall * n_full / n_small:.0f} s (without the accuracy check)"
            )


def timings() -> None:
    section("DOFs and timings (one core; forms compiled and cached before timing)")
    for mesh in ("coarse", "default") + (() if QUICK else ("fine",)):
        prob, t_setup = timed(problem, mesh)
        print(
            f"mesh {mesh:8s} divisions {prob.divisions} DOFs {prob.num_dofs:6d} "
            f"setup {t_setup:.2f} s"
        )
    table = solver.load_table()
    for beta in (1.0, 8.0):
        alpha6 = float(table.alpha_for_aspect_ratio(6.0, beta))
        solver.sweep(beta, [1.0], mesh="default")  # warm-up (JIT cache, MUMPS)
        states, wall = timed(solver.sweep, beta, [alpha6], mesh="default")
        prob = problem("default")
        # one load step: re-solve from the converged state after a small change of alpha
        prob.set_load(alpha6 * 1.01, beta)
        (ok, _reason, its), t_step = timed(prob.newton)
        print(
            f"beta {beta:g}: full sweep 0 -> alpha {alpha6:.1f} (d = "
            f"{states[0].aspect_ratio:.4f}) {wall:.2f} s; one load step (+1 % alpha) "
            f"{t_step * 1e3:.0f} ms, {its} Newton its, converged {ok}"
        )


def limits() -> None:
    section("Small-strain limit: (d-1)/alpha at alpha = 1e-3, default mesh")
    print(
        f"{'beta':>5} {'FE':>10} {'exact 1/(38/5+8b)':>18} {'paper 1/(10+8b)':>16} "
        f"{'FE/exact-1':>11} {'paper/FE-1':>11}"
    )
    for beta in (0.0, 1.0, 4.0, 8.0):
        st = solver.solve_state(1e-3, beta, mesh="default")
        slope = (st.aspect_ratio - 1) / 1e-3
        exact, paper = 1 / (7.6 + 8 * beta), 1 / (10 + 8 * beta)
        print(
            f"{beta:5g} {slope:10.6f} {exact:18.6f} {paper:16.6f} {slope / exact - 1:11.2e} "
            f"{paper / slope - 1:11.2%}"
        )


def convergence(quick: bool) -> None:
    section("Mesh convergence: d on coarse / default / fine (fine = twice finer each way)")
    table = solver.load_table()
    cases = [(1.0, 50.0)]
    for beta in (0.0, 8.0):
        cases.append((beta, float(table.alpha_for_aspect_ratio(6.0, beta))))
    meshes = ["coarse", "default"] + ([] if quick else ["fine"])
    for beta, alpha in cases:
        ds = {}
        for mesh in meshes:
            try:
                st, wall = timed(solver.solve_state, alpha, beta, mesh=mesh)
            except solver.SolverConvergenceError as exc:
                print(f"beta {beta:g} alpha {alpha:8.3f} mesh {mesh:8s} FAILED: {exc}")
                continue
            ds[mesh] = st
            print(
                f"beta {beta:g} alpha {alpha:8.3f} mesh {mesh:8s} d = {st.aspect_ratio:.8f} "
                f"negative modes {st.negative_modes} ({wall:.1f} s)"
            )
        if "fine" in ds:
            rel = ds["default"].aspect_ratio / ds["fine"].aspect_ratio - 1
            print(f"  default vs fine: {rel:+.2e} relative")
    if not quick:
        section("FE d at beta = 1 on the fine mesh")
        alphas = [5.0, 10.0, 20.0, 30.0, 50.0]
        states = solver.sweep(1.0, alphas, mesh="fine")
        for a, st in zip(alphas, states, strict=True):
            print(
                f"alpha {a:5g}: d = {st.aspect_ratio:.6f} (d_max {st.d_max:.5f}, d_min "
                f"{st.d_min:.5f}, volume error {st.volume / (4 * np.pi / 3) - 1:+.1e})"
            )


def spurious_modes() -> None:
    section("Spurious mesh-scale modes at beta = 12: first alpha with negative modes (inertia)")
    alphas = np.arange(15.0, 33.5, 1.0) ** 2
    for mesh in (16, 32, 48, (16, 80), "default"):
        onset, d_onset, last = None, None, None
        try:
            with warnings.catch_warnings():  # the modes are what this section measures
                warnings.simplefilter("ignore", solver.SpuriousModeWarning)
                states = solver.sweep(12.0, alphas, mesh=mesh)
            for st in states:
                last = st
                if st.negative_modes > 0:
                    onset, d_onset = st.alpha, st.aspect_ratio
                    break
        except solver.SolverConvergenceError as exc:
            print(
                f"mesh {fem.mesh_name(mesh):8s}: Newton failed ({exc.reason}) after alpha "
                f"{exc.last_alpha:.0f}"
            )
            continue
        dofs = problem(mesh).num_dofs
        if onset is None:
            print(
                f"mesh {fem.mesh_name(mesh):8s} ({dofs} DOFs): none up to alpha "
                f"{last.alpha:.0f} (d = {last.aspect_ratio:.2f})"
            )
        else:
            print(
                f"mesh {fem.mesh_name(mesh):8s} ({dofs} DOFs): from alpha {onset:.0f} "
                f"(d = {d_onset:.2f})"
            )


def table_accuracy() -> None:
    table = solver.load_table()
    prov = table.provenance
    section("Model table")
    print(
        f"built {prov['date_utc']} at git {prov['git_revision'][:10]} on mesh {prov['mesh']} "
        f"({prov['num_dofs']} DOFs) in {prov['build_seconds']} s with "
        f"{prov.get('processes', prov.get('workers'))} processes; beta in"
        f" [0, {table.beta_max:g}], d up to {table.d_max:.2f}"
    )
    rng = np.random.default_rng(3)
    betas = rng.uniform(0.0, table.beta_max, 8)
    errs = []
    for beta in betas:
        a_max = float(table.alpha_max(beta))
        alpha = float(rng.uniform(0.02, 1.0) ** 2 * a_max)
        st = solver.solve_state(alpha, beta, mesh=prov["mesh"])
        d_tab = float(table.aspect_ratio(alpha, beta))
        errs.append(d_tab / st.aspect_ratio - 1)
        c = table.contour(alpha, beta)
        step = (st.contour_rz.shape[0] - 1) // (c.shape[0] - 1)
        cerr = np.max(np.abs(c - st.contour_rz[::step])) / st.d_max
        print(
            f"beta {beta:6.3f} alpha {alpha:9.3f}: FE d {st.aspect_ratio:.6f} table "
            f"{d_tab:.6f} rel {errs[-1]:+.1e}; contour max err / d_max {cerr:.1e}"
        )
    print(f"max |relative error| of table d at off-grid points: {np.max(np.abs(errs)):.1e}")
    n = 100_000
    a = rng.uniform(0, 100, n)
    b = rng.uniform(0, 12, n)
    _, wall = timed(table.aspect_ratio, a, b)
    print(f"table.aspect_ratio on {n} points: {wall * 1e3:.1f} ms")


def ab() -> None:
    section("a(beta), b(beta): FE table fit over d in [2.5, 6] vs the paper's Table I cubics")
    fe, paper = solver.ab_coefficients("fe"), solver.ab_coefficients("paper")
    print(
        f"{'beta':>5} {'a_fe':>8} {'a_paper':>8} {'diff':>7} {'b_fe':>8} {'b_paper':>8} {'diff':>7}"
    )
    for beta in (0, 1, 2, 4, 6, 8, 10, 12):
        af, ap, bf, bp = fe.a(beta), paper.a(beta), fe.b(beta), paper.b(beta)
        print(
            f"{beta:5g} {af:8.4f} {ap:8.4f} {af / ap - 1:+7.1%} {bf:8.4f} {bp:8.4f} {bf - bp:+7.3f}"
        )


def mpi() -> None:
    section("mpirun -n 2 (DOLFINx distributed) vs serial, beta = 1, alpha = 50, default mesh")
    mpirun = Path(sys.executable).parent / "mpirun"
    code = (
        "import json, solver\n"
        "from mpi4py import MPI\n"
        "st = solver.solve_state(50.0, 1.0, mesh='default')\n"
        "if MPI.COMM_WORLD.rank == 0: print(json.dumps([st.aspect_ratio, st.volume]))\n"
    )
    t0 = time.perf_counter()
    out = subprocess.run(
        [str(mpirun), "-n", "2", sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    )
    wall = time.perf_counter() - t0
    d_par, v_par = json.loads(out.stdout.strip().splitlines()[-1])
    st = solver.solve_state(50.0, 1.0, mesh="default")
    print(
        f"serial d = {st.aspect_ratio:.12f}, 2 ranks d = {d_par:.12f} "
        f"(diff {d_par - st.aspect_ratio:+.1e}); volume diff {v_par - st.volume:+.1e}; "
        f"mpirun wall {wall:.1f} s incl. start-up"
    )


def main(argv: list[str]) -> int:
    quick = "--quick" in argv
    if "--law-builds" in argv:
        law_tables()
        return 0
    sweep_speed()
    if "--speed" in argv:
        return 0
    timings()
    limits()
    convergence(quick)
    if not quick:
        spurious_modes()
    table_accuracy()
    ab()
    if not quick:
        mpi()
        law_tables()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
