"""Fits with a strain-energy law: its parameter fitted or fixed, law="auto" (AIC), the
neo-Hookean inadequacy warning, the errors of bad law options, fit.json's law keys, the CLI.

Synthetic series come from the model tables themselves (the round trip of the fit, not of the
image analysis), with Gaussian noise of known size."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import solver
from sdt_pipeline.cli import fit as fit_cli
from sdt_pipeline.errors import FitInputError
from sdt_pipeline.fit import LAW_CHOICES, diagnostics, fit_series, omega_from_rpm

R0_M = 0.8e-3
DRHO = 1900.0 - 997.0
RPM = np.linspace(5000.0, 15000.0, 12)
SIGMA_D = 0.005
KW = {"R0_m": R0_M, "delta_rho_kg_m3": DRHO, "fe_check": False, "rpm_rel_err": 0.0}


def series(law="neo-hookean", params=None, *, G0=8.0, Gamma=0.02, seed=0, sigma=SIGMA_D):
    """omega, noisy d and errors of a bead of ``law`` (its table), G0 in Pa, Gamma in N/m."""
    omega = omega_from_rpm(RPM)
    alpha = DRHO * R0_M**2 * omega**2 / G0
    beta = Gamma / (G0 * R0_M)
    if law == "neo-hookean":
        d = solver.load_table().aspect_ratio(alpha, beta)
    else:
        d = solver.load_law_table(law).at(params).aspect_ratio(alpha, beta)
    rng = np.random.default_rng(seed)
    return omega, d + rng.normal(0.0, sigma, d.size), np.full(d.size, sigma)


def within(value, truth, err, k=3.0):
    return abs(value - truth) <= k * err


@pytest.mark.parametrize("Jm", [10.0, 30.0])
def test_gent_bead_round_trip_with_the_parameter_fitted(Jm):
    omega, d, err = series("gent", {"Jm": Jm}, seed=int(Jm))
    r = fit_series(omega, d, err, law="gent", **KW)
    assert r.law == "gent" and set(r.law_params) == {"Jm"}
    assert within(r.law_params["Jm"], Jm, r.law_params_err["Jm"])
    lo, hi = r.law_params_interval["Jm"]
    assert lo < r.law_params["Jm"] < hi
    assert within(r.G0_Pa, 8.0, r.G0_err_Pa) and within(r.Gamma_N_m, 0.02, r.Gamma_err_N_m)
    assert r.dof == RPM.size - 3


def test_fixed_law_parameter_is_reported_as_fixed():
    omega, d, err = series("gent", {"Jm": 15.0}, seed=3)
    free = fit_series(omega, d, err, law="gent", **KW)
    fixed = fit_series(omega, d, err, law="gent", law_params={"Jm": 15.0}, **KW)
    assert fixed.law_params == {"Jm": 15.0} and math.isnan(fixed.law_params_err["Jm"])
    assert fixed.dof == RPM.size - 2
    assert fixed.G0_stat_err_Pa < free.G0_stat_err_Pa  # one parameter fewer to fit
    assert within(fixed.G0_Pa, 8.0, fixed.G0_err_Pa)
    assert "Jm = 15 (fixed)" in fixed.report()


@pytest.mark.parametrize("Jm", [10.0, 30.0])
def test_auto_chooses_gent_for_a_stiffening_bead(Jm):
    omega, d, err = series("gent", {"Jm": Jm}, seed=7)
    r = fit_series(omega, d, err, law="auto", **KW)
    assert r.law == "gent" and r.law_comparison.chosen == "gent"
    assert within(r.law_params["Jm"], Jm, r.law_params_err["Jm"])
    entries = r.to_dict()["law_comparison"]
    assert [e["law"] for e in entries] == ["neo-hookean", "mooney-rivlin", "gent"]
    best = next(e for e in entries if e["chosen"])
    assert best["delta_aic"] == 0.0 and best["law"] == "gent"
    assert any("law comparison (AIC): gent is preferred" in w for w in r.warnings)


@pytest.mark.parametrize("c2", [0.1, 0.3])
def test_mooney_rivlin_bead_round_trip(c2):
    omega, d, err = series("mooney-rivlin", {"c2": c2}, seed=11)
    r = fit_series(omega, d, err, law="mooney-rivlin", **KW)
    assert within(r.law_params["c2"], c2, r.law_params_err["c2"])
    assert within(r.G0_Pa, 8.0, r.G0_err_Pa) and within(r.Gamma_N_m, 0.02, r.Gamma_err_N_m)
    auto = fit_series(omega, d, err, law="auto", **KW)
    assert "mooney-rivlin" in auto.law_comparison.indistinguishable or auto.law == "mooney-rivlin"


def test_neo_hookean_data_auto_chooses_neo_hookean_or_says_indistinguishable():
    omega, d, err = series(seed=5)
    r = fit_series(omega, d, err, law="auto", **KW)
    cmp = r.law_comparison
    assert r.law == "neo-hookean" == cmp.chosen
    if len(cmp.indistinguishable) > 1:
        found = next(f for f in r.findings if f.kind == "laws_indistinguishable")
        assert "the simplest, neo-hookean, is reported" in found.message
        assert r.G0_sys_err_Pa >= cmp.G0_spread_Pa > 0  # the spread is in the errors
        assert found.severity == "info"
    nh = fit_series(omega, d, err, **KW)
    assert r.G0_Pa == pytest.approx(nh.G0_Pa, rel=1e-9)


def test_neo_hookean_fit_of_a_stiffening_bead_warns_and_suggests_auto():
    omega, d, err = series("gent", {"Jm": 6.0}, seed=2)
    r = fit_series(omega, d, err, **KW)
    found = next(f for f in r.findings if f.kind == "law_inadequate")
    assert "neo-Hookean law does not describe" in found.message and 'law="auto"' in found.message
    assert found.severity == "warning"
    # the misfit is in the errors: the best law's G0 and Γ within them
    misfit = next(f for f in r.findings if f.kind == "law_misfit")
    assert misfit.severity == "warning" and "--law auto" in misfit.message
    assert within(r.G0_Pa, 8.0, r.G0_err_Pa) and within(r.Gamma_N_m, 0.02, r.Gamma_err_N_m)
    auto = fit_series(omega, d, err, law="auto", **KW)
    assert not any(f.kind in ("law_inadequate", "law_misfit") for f in auto.findings)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"law": "gent", "law_params": {"Jm": 2.0}}, r"Jm = 2 is outside the gent model table"),
        ({"law": "mooney-rivlin", "law_params": {"c2": 0.7}}, r"c2 must be in \[0, 0.5\]"),
        ({"law": "gent", "law_params": {"c2": 0.1}}, "gent has no parameter 'c2'"),
        ({"law": "hooke"}, "law must be one of"),
        ({"law_params": {"Jm": 10.0}}, "law_params needs law"),
        ({"law": "gent", "method": "paper"}, "neo-Hookean only"),
    ],
)
def test_bad_law_options_are_clear_errors(options, match):
    omega, d, err = series()
    kw = {**KW, "fe_check": None} if options.get("method") == "paper" else KW
    with pytest.raises(FitInputError, match=match):
        fit_series(omega, d, err, **{**kw, **options})


def test_fit_json_has_the_law_keys():
    omega, d, err = series()
    out = fit_series(omega, d, err, **KW).to_dict()
    assert out["law"] == "neo-hookean" and out["law_params"] == {}
    assert out["law_params_err"] == {} and out["law_comparison"] is None
    omega, d, err = series("gent", {"Jm": 12.0})
    out = json.loads(json.dumps(fit_series(omega, d, err, law="auto", **KW).to_dict()))
    for entry in out["law_comparison"]:
        for key in ("law", "law_params", "chi2", "aic", "delta_aic", "G0_Pa", "Gamma_mN_m"):
            assert key in entry
    assert set(out["law_params_interval"]) == {"Jm"}


def test_cli_takes_law_and_law_param(tmp_path, capsys):
    omega, d, err = series("gent", {"Jm": 15.0})
    csv = tmp_path / "m.csv"
    csv.write_text(
        "omega_rad_s,aspect_ratio,aspect_ratio_err\n"
        + "".join(f"{w},{x},{e}\n" for w, x, e in zip(omega, d, err, strict=True))
    )
    base = [str(csv), "--R0-um", "800", "--rho-bead", "997", "--rho-fluid", "1900"]
    assert fit_cli.main([*base, "--no-fe-check", "--law", "gent", "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["law"] == "gent" and out["law_params"]["Jm"] > 3
    code = fit_cli.main([*base, "--no-fe-check", "--law", "gent", "--law-param", "Jm=2"])
    assert code == 2
    assert "Jm = 2 is outside the gent model table (Jm >= 3)" in capsys.readouterr().err
    assert fit_cli.main([*base, "--no-fe-check", "--law", "auto"]) == 0
    assert "law comparison (AIC" in capsys.readouterr().out
    assert tuple(LAW_CHOICES) == ("neo-hookean", "mooney-rivlin", "gent", "auto")


@pytest.mark.slow
def test_coverage_of_the_law_parameter_error_over_seeds():
    """The 1-sigma errors of Jm, G0 and Gamma cover the truth about 68 % of the time."""
    n = 120
    hits = np.zeros(3)
    for seed in range(n):
        omega, d, err = series("gent", {"Jm": 15.0}, seed=1000 + seed)
        r = fit_series(omega, d, err, law="gent", **KW)
        hits += [
            abs(r.law_params["Jm"] - 15.0) <= r.law_params_err["Jm"],
            abs(r.G0_Pa - 8.0) <= r.G0_err_Pa,
            abs(r.Gamma_N_m - 0.02) <= r.Gamma_err_N_m,
        ]
    half = 3.0 * math.sqrt(0.683 * 0.317 / n)  # three standard deviations of the rate
    assert np.all(np.abs(hits / n - 0.683) < half), hits / n


def test_a_bend_in_the_residuals_is_a_trend_the_runs_test_misses():
    x = np.linspace(5000.0, 15000.0, 8)
    bend = np.array([-399.0, 195.0, 369.0, 428.0, 299.0, 125.0, -182.0, -389.0])
    assert diagnostics.runs_test_p(bend) > 0.1  # -,+,+,+,+,+,-,-: three runs
    assert diagnostics.quadratic_trend_p(x, bend) < diagnostics.TREND_P_VALUE
    noise = np.random.default_rng(0).normal(size=(200, 8))
    rate = np.mean([diagnostics.quadratic_trend_p(x, r) < diagnostics.TREND_P_VALUE for r in noise])
    assert rate < 0.05


@pytest.mark.parametrize(
    ("law", "params", "sigma"),
    [
        ("mooney-rivlin", {"c2": 0.3}, 0.005),
        ("mooney-rivlin", {"c2": 0.3}, 0.02),  # the error bars of ~4 frames per speed
        ("mooney-rivlin", {"c2": 0.1}, 0.001),  # chi² fine, the law comparison tells
        ("gent", {"Jm": 10.0}, 0.005),
        ("neo-hookean", None, 0.002),
    ],
)
def test_misfit_of_the_default_law_is_loud_and_in_the_errors(law, params, sigma):
    """Whatever the true law and its parameter, the fit without a stated law either holds G0
    within 2 σ of the truth, or warns that its law does not describe the data (suggesting
    --law auto); and the misfit or the laws' spread is in its errors: never a 3 σ miss."""
    omega, d, err = series(law, params, seed=7, sigma=sigma)
    r = fit_series(omega, d, err, **KW, law_systematic=True)  # as sdt-analyze fits
    kinds = {f.kind: f for f in r.findings}
    if not within(r.G0_Pa, 8.0, r.G0_err_Pa, k=2.0):
        loud = kinds.get("law_inadequate") or kinds["law_misfit"]
        assert loud.severity == "warning" and "--law auto" in loud.message
    assert within(r.G0_Pa, 8.0, r.G0_err_Pa, k=3.0), (r.G0_Pa, r.G0_err_Pa, sorted(kinds))
