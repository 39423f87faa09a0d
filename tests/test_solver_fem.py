"""Real DOLFINx solves of the spinning bead on coarse meshes."""

from __future__ import annotations

import math

import numpy as np
import pytest

import solver

pytestmark = pytest.mark.fem


def exact_small_strain_slope(beta: float) -> float:
    """(d - 1) / alpha of the incompressible neo-Hookean sphere to first order in alpha.

    Kelvin's tidal response (Love number h2 = 5 rho g R / (19 mu) without self-gravity) to the
    P2 part of the centrifugal potential, plus the surface-energy stiffness (n-1)(n+2) beta = 4
    beta of the P2 mode: d - 1 = alpha / (38/5 + 8 beta).
    """
    return 1.0 / (38.0 / 5.0 + 8.0 * beta)


@pytest.mark.parametrize("beta", [0.0, 1.0, 4.0])
def test_small_strain_limit_matches_kelvin(beta):
    alpha = 0.01
    st = solver.solve_state(alpha, beta, mesh="coarse")
    slope = (st.aspect_ratio - 1.0) / alpha
    assert slope == pytest.approx(exact_small_strain_slope(beta), rel=5e-3)
    # the paper's biaxial law is measurably different (stiffer elastic mode 10 vs 38/5)
    assert abs(slope * (10.0 + 8.0 * beta) - 1.0) > 0.05


def test_volume_conserved_and_d_monotonic():
    alphas = [0.0, 2.0, 8.0, 20.0, 50.0, 100.0]
    states = solver.sweep(1.0, alphas, mesh="coarse")
    v_ref = states[0].volume
    assert v_ref == pytest.approx(4.0 * math.pi / 3.0, rel=1e-5)
    for st in states:
        assert st.volume == pytest.approx(v_ref, rel=1e-6)
    d = np.array([st.aspect_ratio for st in states])
    assert np.all(np.diff(d) > 0)
    assert d[0] == pytest.approx(1.0, abs=1e-6)
    st = states[-1]
    assert st.aspect_ratio == pytest.approx(st.d_max / st.d_min)
    assert st.contour_rz[0, 0] == 0.0 and st.contour_rz[0, 1] == pytest.approx(st.d_max / 2)
    assert st.contour_rz[-1, 1] == pytest.approx(0.0, abs=1e-14)
    assert st.contour_rz[-1, 0] == pytest.approx(st.d_min / 2)


def test_sweep_keeps_input_order_and_matches_single_solve():
    states = solver.sweep(2.0, [30.0, 5.0], mesh="coarse")
    assert [st.alpha for st in states] == [30.0, 5.0]
    single = solver.solve_state(5.0, 2.0, mesh="coarse")
    assert single.aspect_ratio == pytest.approx(states[1].aspect_ratio, rel=1e-9)


def test_invalid_inputs_raise():
    with pytest.raises(ValueError, match="alpha"):
        solver.sweep(1.0, [-1.0], mesh="coarse")
    with pytest.raises(ValueError, match="mesh"):
        solver.solve_state(1.0, 1.0, mesh="huge")
    with pytest.raises(ValueError, match="law"):
        solver.solve_state(1.0, 1.0, law="hooke", mesh="coarse")


@pytest.mark.parametrize("beta", [0.0, 1.0, 4.0, 8.0])
def test_energy_never_above_biaxial_minimum(beta):
    # the homogeneous spheroid is an admissible field of the FE problem
    fe = solver.solve_state(20.0, beta, mesh="coarse")
    bi = solver.biaxial_state(20.0, beta)
    assert fe.energy_total <= bi.energy_total
    assert fe.aspect_ratio > bi.aspect_ratio


def test_fe_and_biaxial_approach_each_other_as_beta_grows():
    betas = [0.0, 1.0, 4.0, 8.0]
    gaps = []
    for beta in betas:
        fe = solver.solve_state(20.0, beta, mesh="coarse")
        gaps.append(abs(fe.aspect_ratio / float(solver.biaxial_aspect_ratio(20.0, beta)) - 1))
    assert np.all(np.diff(gaps) < 0)
    assert gaps[-1] < 0.2 * gaps[0]


@pytest.mark.parametrize(
    ("law", "params", "rel"),
    [("mooney-rivlin", {"c2": 0.0}, 1e-12), ("gent", {"Jm": 1e7}, 1e-6)],
)
def test_laws_reduce_to_neo_hookean(law, params, rel):
    nh = solver.solve_state(30.0, 1.0, mesh="coarse")
    other = solver.solve_state(30.0, 1.0, mesh="coarse", law=law, law_params=params)
    assert other.law == law and other.law_params == params
    assert other.aspect_ratio == pytest.approx(nh.aspect_ratio, rel=rel)


def test_gent_is_stiffer_and_mooney_rivlin_softer_in_extension():
    nh = solver.solve_state(30.0, 1.0, mesh="coarse").aspect_ratio
    gent = solver.solve_state(30.0, 1.0, mesh="coarse", law="gent", law_params={"Jm": 5.0})
    mr = solver.solve_state(30.0, 1.0, mesh="coarse", law="mooney-rivlin", law_params={"c2": 0.2})
    assert gent.aspect_ratio < nh < mr.aspect_ratio


def test_spurious_boundary_modes_detected_and_move_with_refinement():
    # At large beta * alpha a too-coarse mesh has extra negative directions of the energy
    # (Hessian inertia) that a finer mesh does not have: a discretisation artefact.
    with pytest.warns(solver.SpuriousModeWarning, match="unstable direction"):
        coarse = solver.solve_state(150.0, 8.0, mesh="coarse")
    finer = solver.solve_state(150.0, 8.0, mesh=16)
    assert coarse.negative_modes > 0
    assert finer.negative_modes == 0
    assert solver.solve_state(50.0, 1.0, mesh="coarse").negative_modes == 0


@pytest.mark.slow
def test_mpirun_two_ranks_gives_the_same_state():
    import json
    import subprocess
    import sys
    from pathlib import Path

    mpirun = Path(sys.executable).parent / "mpirun"
    if not mpirun.exists():
        pytest.skip("no mpirun next to the interpreter")
    code = (
        "import json, solver\n"
        "from mpi4py import MPI\n"
        "st = solver.solve_state(30.0, 2.0, mesh=16)\n"
        "out = [st.aspect_ratio, st.volume, st.energy_total, st.negative_modes]\n"
        "if MPI.COMM_WORLD.rank == 0: print(json.dumps(out))\n"
    )
    done = subprocess.run(
        [str(mpirun), "-n", "2", sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    d, volume, energy, modes = json.loads(done.stdout.strip().splitlines()[-1])
    st = solver.solve_state(30.0, 2.0, mesh=16)
    assert d == pytest.approx(st.aspect_ratio, rel=1e-10)
    assert volume == pytest.approx(st.volume, rel=1e-10)
    assert energy == pytest.approx(st.energy_total, rel=1e-10)
    assert modes == st.negative_modes == 0


def test_inertia_count_matches_the_constrained_hessian_spectrum():
    """negative_modes (MUMPS LDL^T inertia) equals the number of negative eigenvalues of the
    Hessian restricted to volume-preserving (B u = 0), BC-respecting displacements."""
    import warnings

    import scipy.linalg

    from solver import fem

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", solver.SpuriousModeWarning)
        st = fem.sweep(8.0, [150.0], mesh="coarse")[0]
    prob = fem.get_problem((8, 8), "neo-hookean", ())
    K = prob.solver.A.copy().convert("dense").getDenseArray().copy()  # convert is in place
    assert np.max(np.abs(K - K.T)) < 1e-9 * np.max(np.abs(K))

    def dofs(space):
        m = space.collapse()[1]
        return np.asarray(m[0] if isinstance(m, list) else m).ravel()

    fixed = np.concatenate([bc.dof_indices()[0] for bc in prob.bcs])
    u = np.setdiff1d(dofs(prob.W.sub(0)), fixed)
    p = dofs(prob.W.sub(1))
    Z = scipy.linalg.null_space(K[np.ix_(p, u)])
    eig = np.linalg.eigvalsh(Z.T @ K[np.ix_(u, u)] @ Z)
    assert st.negative_modes == int(np.sum(eig < 0)) > 0


@pytest.mark.slow
@pytest.mark.parametrize(
    ("beta", "d_target", "rel"), [(1.0, None, 1e-4), (0.0, 6.0, 3e-4), (8.0, 6.0, 3e-4)]
)
def test_default_mesh_is_converged(beta, d_target, rel):
    """default vs a mesh twice finer each way ("fine"): beta = 1 at alpha = 50, and d ~ 6."""
    alpha = (
        50.0
        if d_target is None
        else float(solver.load_table().alpha_for_aspect_ratio(d_target, beta))
    )
    default = solver.solve_state(alpha, beta, mesh="default")
    fine = solver.solve_state(alpha, beta, mesh="fine")
    assert default.negative_modes == fine.negative_modes == 0
    assert default.aspect_ratio == pytest.approx(fine.aspect_ratio, rel=rel)


def test_continuation_needs_about_one_factorisation_per_state():
    # the Hermite predictor on load tangents starts Newton close; chord steps finish
    from solver import fem

    prob = fem.get_problem((8, 8), "neo-hookean", ())
    counts = []
    newton = prob.newton

    def counting():
        out = newton()
        counts.append(prob.last_outcome.factorisations)
        return out

    prob.newton = counting
    try:
        fem.sweep(1.0, (0.25 * np.arange(1, 41)) ** 2, mesh="coarse")
    finally:
        del prob.newton
    assert len(counts) == 41  # the sphere and 40 states, no step cut
    assert sum(counts[1:]) <= 42


def test_law_parameters_are_set_on_one_compiled_problem():
    from solver import fem

    a = fem.get_problem((8, 8), "gent", (("Jm", 5.0),))
    b = fem.get_problem((8, 8), "gent", (("Jm", 20.0),))
    assert a is b and b.law_params == {"Jm": 20.0}
    d20 = solver.solve_state(30.0, 1.0, mesh="coarse", law="gent", law_params={"Jm": 20.0})
    d5 = solver.solve_state(30.0, 1.0, mesh="coarse", law="gent", law_params={"Jm": 5.0})
    assert d5.law_params == {"Jm": 5.0} and d5.aspect_ratio < d20.aspect_ratio
    again = solver.solve_state(30.0, 1.0, mesh="coarse", law="gent", law_params={"Jm": 20.0})
    assert again.aspect_ratio == pytest.approx(d20.aspect_ratio, rel=1e-12)
