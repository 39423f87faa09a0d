"""The law tables (solver.law_table): grid, interpolation, the shipped tables' accuracy, the
small-strain limit shared by every law, building with MPI."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import solver
from solver.law_table import LAW_GRIDS, load_law_table

TABULATED = tuple(LAW_GRIDS)


def exact_small_strain_slope(beta: float) -> float:
    """(d - 1) / alpha of an incompressible sphere of shear modulus 1 (any law)."""
    return 1.0 / (38.0 / 5.0 + 8.0 * beta)


def test_grids_convert_their_coordinates():
    gent = LAW_GRIDS["gent"]
    assert gent.coordinate == "1/Jm" and gent.inverse
    assert gent.to_coordinate(4.0) == 0.25 and gent.to_parameter(0.25) == 4.0
    assert gent.to_parameter(0.0) == math.inf and gent.to_coordinate(math.inf) == 0.0
    assert gent.solved_law(0.0) == ("neo-hookean", {})  # the limit Jm -> inf is a node
    assert gent.solved_law(0.1) == ("gent", {"Jm": 10.0})
    assert gent.parameter_range == (3.0, math.inf) and gent.range_text() == "Jm >= 3"
    mr = LAW_GRIDS["mooney-rivlin"]
    assert mr.parameter_range == (0.0, 0.5) and mr.range_text() == "c2 in [0, 0.5]"
    assert mr.d_top(0.0, 8.5) == 8.5 and mr.d_top(0.5, 8.5) == pytest.approx(5.8)


@pytest.mark.parametrize("law", TABULATED)
def test_shipped_table_records_its_accuracy(law):
    table = load_law_table(law)
    prov = table.provenance
    assert prov["law"] == law and prov["parameter"] == table.parameter
    acc = prov["accuracy"]
    assert acc["n_points"] >= 16 and acc["within_target"]
    assert acc["max_abs_d_error"] <= acc["target_max_abs_d_error"] == 1e-3
    assert prov["negative_modes"] == 0 and prov["mesh"] == "default"
    assert Path(prov["file"]).stat().st_size < 10e6


@pytest.mark.parametrize("law", TABULATED)
def test_neo_hookean_end_of_each_table_is_the_neo_hookean_table(law):
    # c2 = 0 and 1/Jm = 0 are neo-Hookean nodes, solved on the same mesh
    nh, table = solver.load_table(), load_law_table(law)
    beta = np.array([0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 12.0])
    alpha = 0.6 * np.minimum(nh.alpha_max(beta), table.alpha_max(beta, 0.0))
    d_law = table.aspect_ratio(alpha, beta, 0.0)
    assert np.max(np.abs(d_law - nh.aspect_ratio(alpha, beta))) < 2e-3


@pytest.mark.parametrize(("law", "value"), [("mooney-rivlin", 0.3), ("gent", 5.0)])
def test_small_strain_limit_is_the_same_for_every_law(law, value):
    """Every law has shear modulus G0 = 1: the same d - 1 ~ alpha / (38/5 + 8 beta)."""
    table = load_law_table(law).at({LAW_GRIDS[law].parameter: value})
    nh = solver.load_table()
    for beta in (0.0, 1.0, 4.0):
        alpha = 1e-3
        slope = (float(table.aspect_ratio(alpha, beta)) - 1.0) / alpha
        assert slope == pytest.approx(exact_small_strain_slope(beta), rel=3e-3)
        assert slope == pytest.approx((float(nh.aspect_ratio(alpha, beta)) - 1) / alpha, rel=1e-3)


@pytest.mark.fem
@pytest.mark.parametrize(("law", "params"), [("mooney-rivlin", {"c2": 0.3}), ("gent", {"Jm": 4.0})])
def test_small_strain_limit_of_the_fe_solver_is_law_independent(law, params):
    for beta in (0.0, 2.0):
        st = solver.solve_state(1e-3, beta, mesh="coarse", law=law, law_params=params)
        nh = solver.solve_state(1e-3, beta, mesh="coarse")
        assert (st.aspect_ratio - 1) == pytest.approx(nh.aspect_ratio - 1, rel=2e-3)


def test_gradient_is_the_derivative_of_the_interpolant():
    table = load_law_table("gent")
    a, b, q, h = np.array([3.0, 60.0, 250.0]), np.array([0.2, 1.7, 9.0]), 0.07, 1e-6
    ga, gb, gq = table.gradient(a, b, q)
    d = table.aspect_ratio
    np.testing.assert_allclose(ga, (d(a + h, b, q) - d(a - h, b, q)) / (2 * h), rtol=1e-5)
    np.testing.assert_allclose(gb, (d(a, b + h, q) - d(a, b - h, q)) / (2 * h), rtol=1e-5)
    np.testing.assert_allclose(gq, (d(a, b, q + h) - d(a, b, q - h)) / (2 * h), rtol=1e-5)
    # many distinct betas take the 2-D path: the same values
    bb = np.linspace(0.0, 12.0, 100)
    lines = np.array([float(d(40.0, x, q)) for x in bb])
    np.testing.assert_allclose(d(np.full(100, 40.0), bb, q), lines, rtol=1e-13)


def test_outside_the_table_is_a_clear_error():
    gent = load_law_table("gent")
    with pytest.raises(solver.TableRangeError, match=r"Jm = 2 is outside the gent model table"):
        gent.at({"Jm": 2.0})
    with pytest.raises(ValueError, match="gent takes 'Jm'"):
        gent.at({"c2": 0.1})
    with pytest.raises(solver.TableRangeError, match="outside the gent model table"):
        gent.aspect_ratio(1e5, 1.0, 0.1)


def test_slice_has_the_model_table_interface():
    sl = load_law_table("gent").at({"Jm": 15.0})
    assert sl.provenance["law"] == "gent" and sl.provenance["law_params"] == {"Jm": 15.0}
    alpha = float(sl.alpha_for_aspect_ratio(3.0, 2.0))
    assert float(sl.aspect_ratio(alpha, 2.0)) == pytest.approx(3.0, abs=1e-9)
    c = sl.contour(alpha, 2.0)
    assert c.shape == (sl.theta.size, 2) and c[0, 0] == 0.0 and c[-1, 1] == 0.0
    assert 2.0 * c[0, 1] / (2.0 * c[-1, 0]) == pytest.approx(3.0, rel=2e-3)
    # Gent stiffens: at the same load it is less deformed than neo-Hookean, and d saturates
    assert sl.d_max < solver.load_table().d_max
    stiff = load_law_table("gent").at({"Jm": 3.0})
    assert stiff.d_max < 3.5


@pytest.mark.fem
@pytest.mark.parametrize(
    ("law", "params", "alpha", "beta"),
    [("mooney-rivlin", {"c2": 0.23}, 120.0, 1.3), ("gent", {"Jm": 13.0}, 180.0, 3.3)],
)
def test_shipped_table_against_a_fresh_fe_solve(law, params, alpha, beta):
    table = load_law_table(law).at(params)
    st = solver.solve_state(alpha, beta, law=law, law_params=params)
    assert float(table.aspect_ratio(alpha, beta)) == pytest.approx(st.aspect_ratio, abs=1e-3)


@pytest.mark.slow
def test_mpirun_builds_a_small_law_table(tmp_path):
    """Two ranks share the columns (each on COMM_SELF), rank 0 writes; the table matches
    fresh FE solves on its mesh at off-grid points."""
    mpirun = Path(sys.executable).parent / "mpirun"
    if not mpirun.exists():
        pytest.skip("no mpirun next to the interpreter")
    out = tmp_path / "gent.npz"
    code = (
        "from sdt_pipeline.io import atomic_write\n"
        "from solver.build_law import build_law_table\n"
        f"build_law_table({str(out)!r}, law='gent', writer=atomic_write, version='test',"
        " mesh=16, betas=[0.0, 0.5, 1.0, 2.0], q_nodes=[0.0, 1/24, 1/12, 1/6, 1/3], n_t=13,"
        " n_check=4)\n"
    )
    subprocess.run(
        [str(mpirun), "-n", "2", sys.executable, "-c", code],
        check=True,
        capture_output=True,
        timeout=900,
    )
    table = load_law_table("gent", out)
    prov = table.provenance
    assert prov["processes"] == 2 and prov["mesh"] == 16
    assert prov["accuracy"]["n_points"] == 4
    assert prov["accuracy"]["max_abs_d_error"] < 5e-3  # a 13-point t axis
    json.dumps(prov)  # provenance stays plain JSON


def test_sdt_model_table_info_of_a_law_table(capsys):
    from sdt_pipeline.cli import model

    assert model.main(["table", "--law", "gent", "--info"]) == 0
    prov = json.loads(capsys.readouterr().out)
    assert prov["law"] == "gent" and prov["coordinate"] == "1/Jm"
    assert model.main(["table", "--check", "3"]) == 2  # the neo-Hookean table has no check
    assert "--check" in capsys.readouterr().err
