"""The shipped model table, its interpolation, inverse and the a/b coefficients."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import solver
from solver.table import TableRangeError


def test_provenance_and_range(table):
    prov = table.provenance
    for key in ("law", "mesh", "date_utc", "git_revision", "dolfinx_version", "build_seconds"):
        assert key in prov
    assert prov["law"] == "neo-hookean" and prov["negative_modes"] == 0
    assert prov["max_volume_error"] < 1e-6
    assert table.beta_max >= 12.0 and table.d_max >= 8.0


def test_loading_and_lookups_need_no_dolfinx():
    code = (
        "import sys, solver\n"
        "t = solver.load_table()\n"
        "t.aspect_ratio(10.0, 1.0); t.contour(10.0, 1.0); solver.ab_coefficients('fe')\n"
        "assert not {'dolfinx', 'petsc4py', 'mpi4py', 'ufl'} & set(sys.modules)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_reproduces_grid_nodes(table):
    d = table._d
    t, beta, s_end = table._t, table.beta_nodes, table._s_end
    j = 5
    alpha = (t[1:] * s_end[j]) ** 2
    assert table.aspect_ratio(alpha, beta[j]) == pytest.approx(d[1:, j], rel=1e-12)


def test_vectorised_monotone_and_broadcast(table):
    alpha = np.linspace(0.0, 300.0, 61)[:, None]
    beta = np.array([0.0, 1.5, 6.0, 12.0])
    d = table.aspect_ratio(alpha, beta)
    assert d.shape == (61, 4)
    assert np.all(d[0] == 1.0)
    assert np.all(np.diff(d, axis=0) > 0)
    assert np.all(np.diff(d[1:], axis=1) < 0)


@pytest.mark.parametrize(("alpha", "beta"), [(0.0, 0.0), (3.7, 0.3), (42.0, 2.2), (600.0, 11.1)])
def test_gradient_matches_finite_differences(table, alpha, beta):
    da, db = table.gradient(alpha, beta)
    h = 1e-5
    fa = (table.aspect_ratio(alpha + h, beta) - table.aspect_ratio(max(alpha - h, 0), beta)) / (
        alpha + h - max(alpha - h, 0)
    )
    fb = (table.aspect_ratio(alpha, beta + h) - table.aspect_ratio(alpha, max(beta - h, 0))) / (
        beta + h - max(beta - h, 0)
    )
    assert da == pytest.approx(fa, rel=1e-4)
    assert db == pytest.approx(fb, rel=1e-4, abs=1e-9)


@pytest.mark.parametrize("beta", [0.0, 1.0, 4.0])
def test_slope_at_rest_is_the_exact_small_strain_law(table, beta):
    dd_da, _ = table.gradient(0.0, beta)
    assert dd_da == pytest.approx(1.0 / (38.0 / 5.0 + 8.0 * beta), rel=1e-3)


def test_inverse(table):
    beta = np.array([0.0, 0.7, 5.0, 12.0])
    alpha = np.array([1.0, 30.0, 200.0, 700.0])
    d = table.aspect_ratio(alpha, beta)
    assert table.alpha_for_aspect_ratio(d, beta) == pytest.approx(alpha, rel=1e-10)


def test_out_of_range(table):
    with pytest.raises(TableRangeError, match="beta"):
        table.aspect_ratio(10.0, 13.0)
    with pytest.raises(TableRangeError, match="outside the model table"):
        table.aspect_ratio(1e5, 1.0)
    with pytest.raises(TableRangeError, match="aspect ratio"):
        table.alpha_for_aspect_ratio(50.0, 1.0)
    d = table.aspect_ratio([10.0, 1e5], 1.0, out_of_range="nan")
    assert np.isfinite(d[0]) and np.isnan(d[1])


def test_contour_is_a_consistent_shape(table):
    alpha, beta = 123.4, 3.3
    c = table.contour(alpha, beta)
    r, z = c[:, 0], c[:, 1]
    assert (r[0], z[-1]) == (0.0, 0.0)
    assert 2 * z[0] / (2 * r[-1]) == pytest.approx(float(table.aspect_ratio(alpha, beta)), rel=1e-3)
    # volume of revolution of the interpolated contour (trapezoid in z; rule error ~1e-4)
    volume = 2 * np.trapezoid(np.pi * r**2, -z)
    assert volume == pytest.approx(4 * math.pi / 3, rel=2e-3)


def test_ab_coefficients():
    paper = solver.ab_coefficients("paper")
    assert float(paper.a(0.0)) == 0.4422 and float(paper.b(0.0)) == 0.3327
    assert float(paper.beta_for_b(paper.b(3.0))) == pytest.approx(3.0)
    fe = solver.ab_coefficients("fe")
    beta = np.array([0.0, 2.5, 7.0])
    assert fe.a(beta).shape == (3,)
    assert fe.beta_for_b(fe.b(beta)) == pytest.approx(beta, abs=1e-9)
    assert np.all(np.diff(fe.b(np.linspace(0, 12, 50))) < 0)
    with pytest.raises(ValueError, match="beta"):
        fe.a(13.0)
    with pytest.raises(ValueError, match="source"):
        solver.ab_coefficients("guess")


def test_linear_law_fits_the_table_in_the_fit_range(table):
    fe = solver.ab_coefficients("fe")
    for beta in (0.0, 4.0, 12.0):
        a_lo, a_hi = table.alpha_for_aspect_ratio([2.5, 6.0], beta)
        s = np.linspace(np.sqrt(a_lo), np.sqrt(a_hi), 201)  # as the fit: uniform in sqrt(alpha)
        d = table.aspect_ratio(s**2, beta)
        lin = fe.a(beta) * s + fe.b(beta)
        # least squares: residuals average out; the line is an approximation (d is concave
        # in sqrt(alpha) at large beta): up to ~4 % at the ends of the range at beta = 12
        assert abs(np.mean(lin - d)) < 1e-3
        assert np.max(np.abs(lin / d - 1)) < 0.05


@pytest.mark.fem
@pytest.mark.parametrize(("alpha", "beta"), [(37.3, 0.37), (412.0, 9.1)])
def test_table_agrees_with_fresh_fe_solves(table, alpha, beta):
    st = solver.solve_state(alpha, beta, mesh=table.provenance["mesh"])
    assert st.negative_modes == 0
    assert float(table.aspect_ratio(alpha, beta)) == pytest.approx(st.aspect_ratio, rel=1e-3)
    c = table.contour(alpha, beta)
    fe_c = st.contour_rz[:: (st.contour_rz.shape[0] - 1) // (c.shape[0] - 1)]
    assert np.max(np.abs(c - fe_c)) < 2e-3 * st.d_max


@pytest.mark.fem
def test_build_small_table_round_trip(tmp_path):
    from sdt_pipeline import __version__
    from sdt_pipeline.io import atomic_write
    from solver.build import build_table
    from solver.table import load_table

    path = build_table(
        tmp_path / "t.npz",
        writer=atomic_write,
        version=__version__,
        mesh=16,
        betas=np.array([0.0, 0.5, 1.0, 1.5]),
        n_t=8,
    )
    small = load_table(path)
    assert small.provenance["mesh"] == 16 and small.provenance["negative_modes"] == 0
    assert small.provenance["law"] == "neo-hookean" and small.provenance["law_params"] == {}
    assert small.provenance["sdt_pipeline_version"] == __version__
    assert small.d_max == pytest.approx(8.5, rel=1e-3)
    st = solver.solve_state(60.0, 0.75, mesh=16)
    # a coarse 8 x 4 grid: a loose check of the whole build -> load -> interpolate chain
    assert float(small.aspect_ratio(60.0, 0.75)) == pytest.approx(st.aspect_ratio, rel=1e-2)


@pytest.mark.fem
def test_build_passes_the_law_and_its_parameters_to_the_sweeps(tmp_path):
    from sdt_pipeline.io import atomic_write
    from solver.build import build_table
    from solver.table import load_table

    grid = {"mesh": 16, "betas": np.array([0.0, 0.5, 1.0, 1.5]), "n_t": 4}
    nh = build_table(tmp_path / "nh.npz", writer=atomic_write, version="test", **grid)
    # c2 = 0 is neo-Hookean (the default c2 = 0.1 is not): the same table only if passed through
    mr = build_table(
        tmp_path / "mr.npz",
        writer=atomic_write,
        version="test",
        law="mooney-rivlin",
        law_params={"c2": 0.0},
        **grid,
    )
    t_nh, t_mr = load_table(nh), load_table(mr)
    assert t_mr.provenance["law"] == "mooney-rivlin"
    assert t_mr.provenance["law_params"] == {"c2": 0.0}
    assert t_mr.aspect_ratio(40.0, 0.7) == pytest.approx(t_nh.aspect_ratio(40.0, 0.7), rel=1e-9)
