"""The fit against the shipped FE model table and one direct DOLFINx series.

Truth series are computed from the forward model at known (G0, Gamma) for realistic beads
(G0 5–30 Pa, Gamma 25–35 mN/m, R0 0.7–1 mm, 6000–15000 rpm, Fomblin Y around water).
"""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

import solver
from sdt_pipeline.errors import FitInputError
from sdt_pipeline.fit import ElasticModel, fit_series, omega_from_rpm
from sdt_pipeline.io import dumps_json

DRHO = 1900.0 - 997.0
RPM = np.linspace(6000.0, 15000.0, 10)
SIGMA_D = 0.02
# Table I of Carbonaro et al., written out here as the independent reference.
KA = (0.4422, -0.02848, 1.69e-3, -6.65e-5)
KB = (0.3327, -0.3467, 3.12e-2, -1.23e-3)

BEADS = [  # G0 [Pa], Gamma [N/m], R0 [m]
    (5.0, 0.030, 1.0e-3),
    (10.0, 0.030, 0.8e-3),
    (20.0, 0.025, 0.9e-3),
    (30.0, 0.035, 0.7e-3),
]


def truth(table, G0, Gamma, R0, rpm=RPM):
    omega = omega_from_rpm(rpm)
    return omega, table.aspect_ratio(DRHO * R0**2 * omega**2 / G0, Gamma / (G0 * R0))


@pytest.mark.parametrize(("G0", "Gamma", "R0"), BEADS)
def test_noisy_series_recovered_within_reported_uncertainty(table, G0, Gamma, R0):
    omega, d = truth(table, G0, Gamma, R0)
    rng = np.random.default_rng(int(G0 * 1000 + R0 * 1e6))
    r = fit_series(
        omega,
        d + rng.normal(0.0, SIGMA_D, d.size),
        np.full(d.size, SIGMA_D),
        R0_m=R0,
        delta_rho_kg_m3=DRHO,
        fe_check=False,
    )
    # 3 sigma: a single seed; the 1-sigma claim is tested by the coverage test below.
    assert abs(r.G0_Pa - G0) < 3 * r.G0_stat_err_Pa
    assert abs(r.Gamma_N_m - Gamma) < 3 * r.Gamma_stat_err_N_m
    assert r.G0_interval_Pa[0] < r.G0_Pa < r.G0_interval_Pa[1]
    assert r.Gamma_interval_N_m[0] < r.Gamma_N_m < r.Gamma_interval_N_m[1]
    assert r.method == "forward" and r.n_points == 10 and r.dof == 8
    assert np.allclose(r.predict_aspect_ratio(omega), r.aspect_ratio_fit)
    assert json.loads(dumps_json(r.to_dict()))["G0_Pa"] == pytest.approx(r.G0_Pa)
    pts = r.points()
    assert np.allclose(pts["alpha"], DRHO * R0**2 * omega**2 / r.G0_Pa)
    assert np.all(pts["beta"] == r.beta)
    # Without the FE check the predicted shapes come from the table's stored contours.
    c = r.predicted_contour_rz_um(omega[-1])
    assert c.shape[1] == 2 and c[0, 0] == 0.0 and c[-1, 1] == 0.0
    assert c[0, 1] / c[-1, 0] == pytest.approx(r.aspect_ratio_fit[-1], rel=2e-3)


def test_noise_free_table_series_is_recovered_exactly(table):
    for G0, Gamma, R0 in BEADS:
        omega, d = truth(table, G0, Gamma, R0)
        r = fit_series(omega, d, R0_m=R0, delta_rho_kg_m3=DRHO, fe_check=False)
        assert r.G0_Pa == pytest.approx(G0, rel=1e-6)
        assert r.Gamma_N_m == pytest.approx(Gamma, rel=1e-5)


N_SEEDS = 150


def test_one_sigma_coverage_is_near_68_percent(table):
    """Over many noise seeds the truth lies within the 1-sigma errors / profile intervals in
    about 68.3 % of the fits. With 150 seeds the binomial spread is ±3.8 %; the bounds are
    ±4 of those (so the test fails for errors that are 25 % too small or too large).
    Measured over more seeds: benchmarks/bench_fit.py."""
    G0, Gamma, R0 = 10.0, 0.030, 0.8e-3
    omega, d = truth(table, G0, Gamma, R0)
    sig = np.full(d.size, SIGMA_D)
    hit = np.zeros((4, N_SEEDS), dtype=bool)
    pulls = np.zeros((2, N_SEEDS))
    for seed in range(N_SEEDS):
        rng = np.random.default_rng(1000 + seed)
        r = fit_series(
            omega,
            d + rng.normal(0.0, SIGMA_D, d.size),
            sig,
            R0_m=R0,
            delta_rho_kg_m3=DRHO,
            fe_check=False,
        )
        pulls[:, seed] = (
            (r.G0_Pa - G0) / r.G0_stat_err_Pa,
            (r.Gamma_N_m - Gamma) / r.Gamma_stat_err_N_m,
        )
        hit[0, seed] = abs(r.G0_Pa - G0) <= r.G0_stat_err_Pa
        hit[1, seed] = abs(r.Gamma_N_m - Gamma) <= r.Gamma_stat_err_N_m
        hit[2, seed] = r.G0_interval_Pa[0] <= G0 <= r.G0_interval_Pa[1]
        hit[3, seed] = r.Gamma_interval_N_m[0] <= Gamma <= r.Gamma_interval_N_m[1]
    coverage = hit.mean(axis=1)
    spread = math.sqrt(0.683 * 0.317 / N_SEEDS)
    assert np.all(np.abs(coverage - 0.683) < 4 * spread), coverage
    # The pulls (fit - truth) / error are unbiased with unit spread (std known to ±6 %).
    assert np.all(np.abs(pulls.mean(axis=1)) < 4 / math.sqrt(N_SEEDS)), pulls.mean(axis=1)
    assert np.all(np.abs(pulls.std(axis=1) - 1) < 4 / math.sqrt(2 * N_SEEDS)), pulls.std(axis=1)


def test_paper_coefficients_are_table_I_and_invert_their_own_formulas():
    coef = solver.ab_coefficients("paper")
    betas = np.linspace(0.0, 8.0, 17)
    assert np.allclose(coef.a(betas), P.polyval(betas, KA), rtol=1e-12)
    assert np.allclose(coef.b(betas), P.polyval(betas, KB), rtol=1e-12)
    for G0, Gamma, R0 in BEADS:
        beta = Gamma / (G0 * R0)
        A = P.polyval(beta, KA) * R0 * math.sqrt(DRHO / G0)
        B = P.polyval(beta, KB)
        omega = omega_from_rpm(RPM)
        d = A * omega + B
        r = fit_series(
            omega,
            d,
            np.full(d.size, SIGMA_D),
            R0_m=R0,
            delta_rho_kg_m3=DRHO,
            method="paper",
            coefficients="paper",
            paper_min_aspect_ratio=float(d.min()),
        )
        assert r.A_s == pytest.approx(A, rel=1e-9)
        assert abs(r.B - B) < 1e-9
        assert r.G0_Pa == pytest.approx(G0, rel=1e-7)
        assert r.Gamma_N_m == pytest.approx(Gamma, rel=1e-6)
        assert r.coefficients == "paper"


@pytest.mark.parametrize(("G0", "Gamma", "R0"), [(5.0, 0.030, 1.0e-3), (7.0, 0.030, 1.0e-3)])
def test_paper_method_with_fe_coefficients_reports_its_own_bias(table, G0, Gamma, R0):
    """On an exact FE series spanning d ~ 2.5-6 (the range of the a, b fits) the two-step
    method is off by several per cent: the curve is not yet straight in omega there. The
    fit says so, and its bias estimate (the method applied to the model's own curve at the
    fitted values) matches the actual error."""
    omega, d = truth(table, G0, Gamma, R0)
    r = fit_series(omega, d, R0_m=R0, delta_rho_kg_m3=DRHO, method="paper")
    assert r.method == "paper" and r.coefficients == "fe"
    assert np.all(r.aspect_ratio[r.used] >= 2.5) and np.all(r.aspect_ratio[~r.used] < 2.5)
    err_G0, err_Gamma = r.G0_Pa / G0 - 1, r.Gamma_N_m / Gamma - 1
    assert abs(err_G0) < 0.2 and abs(err_Gamma) < 0.2
    assert r.paper_bias_G0_rel == pytest.approx(err_G0, abs=0.3 * abs(err_G0) + 0.005)
    assert r.paper_bias_Gamma_rel == pytest.approx(err_Gamma, abs=0.3 * abs(err_Gamma) + 0.005)
    if abs(r.paper_bias_G0_rel) * G0 > r.G0_stat_err_Pa:
        assert any("straight line is only an approximation" in w for w in r.warnings)


@pytest.mark.fem
def test_noise_free_fe_series_and_fe_check(table):
    """A series solved directly with DOLFINx (coarse mesh, for time) is fitted through the table
    to 0.5 % in G0 and 2 % in Gamma; the FE check at the optimum reproduces the table and gives
    contours in µm whose aspect ratio is the FE one."""
    G0, Gamma, R0 = 10.0, 0.030, 0.8e-3
    omega = omega_from_rpm(RPM)
    alpha = DRHO * R0**2 * omega**2 / G0
    states = solver.sweep(Gamma / (G0 * R0), alpha, mesh="coarse")
    d = np.array([s.aspect_ratio for s in states])
    r = fit_series(omega, d, R0_m=R0, delta_rho_kg_m3=DRHO, fe_check=True, fe_mesh="coarse")
    assert r.G0_Pa == pytest.approx(G0, rel=0.005)
    assert r.Gamma_N_m == pytest.approx(Gamma, rel=0.02)
    check = r.fe_check
    assert check is not None and check.mesh == "coarse"
    assert check.max_abs_diff < 0.01
    assert np.allclose(check.aspect_ratio_fe, d, atol=2e-3)
    for w, c, d_fe in zip(
        check.omega_rad_s, check.contours_rz_um, check.aspect_ratio_fe, strict=True
    ):
        assert c.ndim == 2 and c.shape[1] == 2
        assert c[0, 0] == pytest.approx(0.0, abs=1e-9) and c[-1, 1] == pytest.approx(0.0, abs=1e-9)
        assert c[0, 1] / c[-1, 0] == pytest.approx(d_fe, rel=1e-6)  # z_pole / r_equator
        assert np.array_equal(r.predicted_contour_rz_um(w), c)
    assert json.loads(dumps_json(r.to_dict()))["fe_check"]["max_abs_diff"] == pytest.approx(
        check.max_abs_diff
    )


def test_errors_inflated_by_the_birge_ratio_when_the_error_bars_are_too_small(table):
    G0, Gamma, R0 = BEADS[1]
    omega, d = truth(table, G0, Gamma, R0)
    noisy = d + np.random.default_rng(11).normal(0.0, SIGMA_D, d.size)
    kw = dict(R0_m=R0, delta_rho_kg_m3=DRHO, fe_check=False)
    honest = fit_series(omega, noisy, np.full(d.size, SIGMA_D), **kw)
    assert honest.stat_error_scale == 1.0
    # error bars ten times too small: chi² is a hundred times larger and improbable
    small = fit_series(omega, noisy, np.full(d.size, SIGMA_D / 10), **kw)
    ratio = math.sqrt(small.reduced_chi2)
    assert small.stat_error_scale == pytest.approx(ratio)
    assert small.G0_Pa == pytest.approx(honest.G0_Pa, rel=1e-6)
    # the inflated errors are those of the honest error bars rescaled to the observed scatter
    rescale = math.sqrt(honest.reduced_chi2)
    assert small.G0_stat_err_Pa == pytest.approx(honest.G0_stat_err_Pa * rescale, rel=1e-3)
    assert small.Gamma_stat_err_N_m == pytest.approx(honest.Gamma_stat_err_N_m * rescale, rel=1e-3)
    assert any("scaled up by sqrt(chi²/dof)" in w for w in small.warnings)
    assert small.to_dict()["stat_error_scale"] == pytest.approx(ratio)
    # the paper method's propagated errors are inflated the same way
    paper_honest = fit_series(omega, noisy, np.full(d.size, SIGMA_D), method="paper", **kw)
    paper_small = fit_series(omega, noisy, np.full(d.size, SIGMA_D / 10), method="paper", **kw)
    rescale = math.sqrt(paper_honest.reduced_chi2)
    assert paper_small.G0_stat_err_Pa == pytest.approx(
        paper_honest.G0_stat_err_Pa * rescale, rel=1e-3
    )


@pytest.mark.parametrize("method", ["forward", "paper"])
def test_shape_measurement_accuracy_propagates_like_refits_with_biased_d(table, method):
    G0, Gamma, R0 = BEADS[0]
    omega, d = truth(table, G0, Gamma, R0)
    err = np.full(d.size, SIGMA_D)
    rel = 1e-3
    kw = dict(R0_m=R0, delta_rho_kg_m3=DRHO, rpm_rel_err=0.0, fe_check=False, method=method)
    base = fit_series(omega, d, err, **kw)
    assert base.G0_sys_err_Pa == 0.0 and base.aspect_ratio_rel_sys == 0.0
    with_sys = fit_series(omega, d, err, aspect_ratio_rel_sys=rel, **kw)
    assert with_sys.G0_Pa == base.G0_Pa  # the optimum weighs the points by their bars
    # its speed-to-speed part only judges chi² (the Birge ratio): never larger stat. errors
    assert with_sys.stat_error_scale <= base.stat_error_scale
    rescale = with_sys.stat_error_scale / base.stat_error_scale
    assert with_sys.G0_stat_err_Pa == pytest.approx(base.G0_stat_err_Pa * rescale, rel=1e-9)
    assert with_sys.to_dict()["aspect_ratio_rel_sys"] == rel
    # the two documented bias patterns, applied to the data and refitted
    used = base.used
    lo, hi = d[used].min(), d[used].max()
    ramp = 2 * (d - lo) / (hi - lo) - 1
    shifts_G0, shifts_Gamma, shifts_beta = [], [], []
    for pattern in (np.ones_like(d), ramp):
        r = fit_series(omega, d * (1 + rel * pattern), err, **kw)
        shifts_G0.append(r.G0_Pa - base.G0_Pa)
        shifts_Gamma.append(r.Gamma_N_m - base.Gamma_N_m)
        shifts_beta.append(r.beta - base.beta)
    assert with_sys.G0_sys_err_Pa == pytest.approx(math.hypot(*shifts_G0), rel=0.05)
    assert with_sys.Gamma_sys_err_N_m == pytest.approx(math.hypot(*shifts_Gamma), rel=0.05)
    beta_shape = math.sqrt(with_sys.beta_err**2 - (base.beta_err * rescale) ** 2)
    assert beta_shape == pytest.approx(math.hypot(*shifts_beta), rel=0.05)
    with pytest.raises(FitInputError, match="aspect_ratio_rel_sys"):
        fit_series(omega, d, err, aspect_ratio_rel_sys=-1e-3, **kw)


class _OtherLawTable:
    """The shipped table presented as the table of another law (its provenance says so)."""

    def __init__(self, table):
        self._table = table
        self.provenance = {"law": "mooney-rivlin", "law_params": {"c2": 0.2}, "mesh": "coarse"}

    def __getattr__(self, name):
        return getattr(self._table, name)


def test_fe_check_solves_the_law_of_the_table(table, monkeypatch):
    """The direct FE check solves the law, law parameters and mesh the table was built with
    (not always neo-Hookean); here the sweep is replaced by the table itself."""
    calls = []

    def fake_sweep(beta, alphas, *, law, mesh, law_params):
        calls.append({"law": law, "mesh": mesh, "law_params": law_params})
        return [
            SimpleNamespace(
                aspect_ratio=float(table.aspect_ratio(a, beta)), contour_rz=table.contour(a, beta)
            )
            for a in alphas
        ]

    monkeypatch.setattr(solver, "sweep", fake_sweep)
    G0, Gamma, R0 = BEADS[1]
    omega, d = truth(table, G0, Gamma, R0)
    model = _OtherLawTable(table)
    fixed = [(p.name, p.value) for p in ElasticModel(model, name="x").parameters if not p.fitted]
    assert fixed == [("c2", 0.2)]
    r = fit_series(
        omega,
        d,
        np.full(d.size, SIGMA_D),
        R0_m=R0,
        delta_rho_kg_m3=DRHO,
        model=model,
        fe_check=True,
    )
    assert calls == [{"law": "mooney-rivlin", "mesh": "coarse", "law_params": {"c2": 0.2}}]
    assert r.fe_check is not None and r.fe_check.mesh == "coarse"
    assert r.fe_check.max_abs_diff < 1e-9
    # the shipped table says neo-Hookean (and no law parameters)
    calls.clear()
    fit_series(omega, d, R0_m=R0, delta_rho_kg_m3=DRHO, fe_check=True, fe_mesh=8)
    assert calls == [{"law": "neo-hookean", "mesh": 8, "law_params": None}]
