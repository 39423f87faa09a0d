"""The fit's machinery against independent analytic references (no model table needed).

The reference model here is the paper's large-deformation law d = a(beta) sqrt(alpha) + b(beta)
with its Table I cubics, written out in this file from the paper.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from helpers import FIT_RESULT_KEYS
from numpy.polynomial import polynomial as P
from scipy import optimize

from sdt_pipeline.errors import FitError, FitInputError, InputTableError, SDTError
from sdt_pipeline.fit import (
    DEFAULT_METHOD,
    METHODS,
    ElasticModel,
    ForwardModel,
    fit_measurements,
    fit_series,
    omega_from_rpm,
    validate_table,
)
from sdt_pipeline.io import dumps_json

# Table I of Carbonaro et al.: a(beta), b(beta) = K1 + K2 beta + K3 beta² + K4 beta³.
KA = (0.4422, -0.02848, 1.69e-3, -6.65e-5)
KB = (0.3327, -0.3467, 3.12e-2, -1.23e-3)
DRHO = 1900.0 - 997.0


class PaperCubics:
    """The paper's cubics, inverted by bracketing (b decreases monotonically on [0, 10])."""

    source = "paper-table-I"
    beta_max = 10.0

    def a(self, beta):
        return P.polyval(np.asarray(beta, dtype=float), KA)

    def b(self, beta):
        return P.polyval(np.asarray(beta, dtype=float), KB)

    def beta_for_b(self, B):
        return optimize.brentq(lambda x: float(self.b(x)) - B, 0.0, self.beta_max, xtol=1e-14)


CUBICS = PaperCubics()


def asymptote(alpha, beta):
    return CUBICS.a(beta) * np.sqrt(alpha) + CUBICS.b(beta)


def series(G0, Gamma_N_m, R0_m, rpm):
    omega = omega_from_rpm(rpm)
    beta = Gamma_N_m / (G0 * R0_m)
    A = CUBICS.a(beta) * R0_m * math.sqrt(DRHO / G0)
    return omega, A * omega + CUBICS.b(beta)


RPM = np.linspace(6000, 15000, 10)


@pytest.mark.parametrize(
    ("G0", "Gamma", "R0"), [(10.0, 0.030, 0.8e-3), (5.0, 0.025, 1.0e-3), (20.0, 0.035, 0.9e-3)]
)
def test_paper_method_inverts_its_own_formulas(G0, Gamma, R0):
    omega, d = series(G0, Gamma, R0, RPM)
    r = fit_series(
        omega,
        d,
        np.full(d.size, 0.02),
        R0_m=R0,
        delta_rho_kg_m3=DRHO,
        method="paper",
        coefficients=CUBICS,
        model=asymptote,
        paper_min_aspect_ratio=0.0 + 1e-9,
    )
    assert r.G0_Pa == pytest.approx(G0, rel=1e-9)
    assert r.Gamma_N_m == pytest.approx(Gamma, rel=1e-8)
    assert r.beta == pytest.approx(Gamma / (G0 * R0), rel=1e-8)
    assert r.A_s == pytest.approx(CUBICS.a(r.beta) * R0 * math.sqrt(DRHO / G0), rel=1e-9)
    assert r.chi2 == pytest.approx(0.0, abs=1e-12)


def test_paper_method_uses_only_large_deformations_and_errors_match_profile():
    rng = np.random.default_rng(3)
    omega, d = series(10.0, 0.030, 0.8e-3, RPM)
    sig = np.full(d.size, 0.01)
    r = fit_series(
        omega,
        d + rng.normal(0, sig),
        sig,
        R0_m=0.8e-3,
        delta_rho_kg_m3=DRHO,
        method="paper",
        coefficients=CUBICS,
        model=asymptote,
        rpm_rel_err=0.0,
    )
    assert r.n_used == int(r.used.sum()) >= 3
    assert np.all(r.aspect_ratio[r.used] >= 2.5)
    assert np.all(r.aspect_ratio[~r.used] < 2.5)
    # The algebraic propagation and the profile likelihood of the same model agree
    # (nearly linear problem): the half-width of the interval is close to the standard error.
    lo, hi = r.G0_interval_Pa
    assert (hi - lo) / 2 == pytest.approx(r.G0_stat_err_Pa, rel=0.1)
    lo, hi = r.Gamma_interval_N_m
    assert (hi - lo) / 2 == pytest.approx(r.Gamma_stat_err_N_m, rel=0.1)
    # The paper's line is the same fit as the asymptote model through the same points.
    f = fit_series(
        r.omega_rad_s[r.used],
        r.aspect_ratio[r.used],
        sig[r.used],
        R0_m=0.8e-3,
        delta_rho_kg_m3=DRHO,
        model=asymptote,
        fe_check=False,
        rpm_rel_err=0.0,
    )
    assert f.G0_Pa == pytest.approx(r.G0_Pa, rel=1e-6)
    assert f.Gamma_N_m == pytest.approx(r.Gamma_N_m, rel=1e-5)
    assert f.G0_err_Pa == pytest.approx(r.G0_err_Pa, rel=1e-3)
    assert f.Gamma_err_N_m == pytest.approx(r.Gamma_err_N_m, rel=1e-3)
    assert f.correlation == pytest.approx(r.correlation, abs=1e-3)


def test_paper_method_needs_large_deformation_points():
    omega, d = series(10.0, 0.030, 0.8e-3, RPM)
    # the library names its keyword argument first, then what each CLI's user can change
    with pytest.raises(FitError, match=r"d >= 4\.5.*only 0 of 10.*paper_min_aspect_ratio \(sdt"):
        fit_series(
            omega,
            d,
            R0_m=0.8e-3,
            delta_rho_kg_m3=DRHO,
            method="paper",
            coefficients=CUBICS,
            paper_min_aspect_ratio=4.5,
        )


def test_forward_machinery_recovers_exact_parameters():
    omega, d = series(15.0, 0.028, 0.75e-3, RPM)
    r = fit_series(omega, d, R0_m=0.75e-3, delta_rho_kg_m3=DRHO, model=asymptote, fe_check=False)
    assert r.G0_Pa == pytest.approx(15.0, rel=1e-7)
    assert r.Gamma_N_m == pytest.approx(0.028, rel=1e-6)
    assert not r.weighted
    assert np.allclose(r.predict_aspect_ratio(omega), d, atol=1e-9)
    assert np.allclose(r.alpha, DRHO * 0.75e-3**2 * omega**2 / 15.0, rtol=1e-7)


def test_systematic_propagation_is_the_exact_scaling():
    """Refitting with R0, delta_rho or every omega changed moves G0, Gamma as documented."""
    rng = np.random.default_rng(0)
    omega, d = series(10.0, 0.030, 0.8e-3, RPM)
    sig = np.full(d.size, 0.02)
    d = d + rng.normal(0, sig)
    kw = dict(model=asymptote, fe_check=False)
    base = fit_series(omega, d, sig, R0_m=0.8e-3, delta_rho_kg_m3=DRHO, **kw)
    eps = 1e-3
    r_R = fit_series(omega, d, sig, R0_m=0.8e-3 * (1 + eps), delta_rho_kg_m3=DRHO, **kw)
    r_rho = fit_series(omega, d, sig, R0_m=0.8e-3, delta_rho_kg_m3=DRHO * (1 + eps), **kw)
    r_w = fit_series(omega * (1 + eps), d, sig, R0_m=0.8e-3, delta_rho_kg_m3=DRHO, **kw)
    dl = lambda a, b: math.log(a / b) / math.log1p(eps)  # noqa: E731
    assert dl(r_R.G0_Pa, base.G0_Pa) == pytest.approx(2.0, abs=1e-3)
    assert dl(r_R.Gamma_N_m, base.Gamma_N_m) == pytest.approx(3.0, abs=1e-3)
    assert dl(r_rho.G0_Pa, base.G0_Pa) == pytest.approx(1.0, abs=1e-3)
    assert dl(r_rho.Gamma_N_m, base.Gamma_N_m) == pytest.approx(1.0, abs=1e-3)
    assert dl(r_w.G0_Pa, base.G0_Pa) == pytest.approx(2.0, abs=1e-3)
    assert r_w.beta == pytest.approx(base.beta, rel=1e-5)
    # ... and the reported systematic errors are those scalings times the input errors.
    withsys = fit_series(
        omega,
        d,
        sig,
        R0_m=0.8e-3,
        R0_err_m=10e-6,
        delta_rho_kg_m3=DRHO,
        delta_rho_err_kg_m3=20.0,
        rpm_rel_err=0.01,
        **kw,
    )
    rel_G = math.hypot(2 * 10e-6 / 0.8e-3, 20.0 / DRHO, 2 * 0.01)
    rel_Gam = math.hypot(3 * 10e-6 / 0.8e-3, 20.0 / DRHO, 2 * 0.01)
    assert withsys.G0_sys_err_Pa == pytest.approx(rel_G * withsys.G0_Pa, rel=1e-9)
    assert withsys.Gamma_sys_err_N_m == pytest.approx(rel_Gam * withsys.Gamma_N_m, rel=1e-9)
    assert withsys.G0_err_Pa == pytest.approx(
        math.hypot(withsys.G0_sys_err_Pa, base.G0_stat_err_Pa), rel=1e-6
    )
    assert withsys.beta_err == pytest.approx(base.beta_err, rel=1e-9)


def test_unweighted_fit_scales_errors_by_residual_scatter():
    rng = np.random.default_rng(5)
    omega, d = series(10.0, 0.030, 0.8e-3, RPM)
    noisy = d + rng.normal(0, 0.03, d.size)
    r1 = fit_series(
        omega, noisy, R0_m=0.8e-3, delta_rho_kg_m3=DRHO, model=asymptote, fe_check=False
    )
    # Equal weights scaled by the residuals equal a weighted fit with sigma = sqrt(chi2/dof).
    s = math.sqrt(r1.chi2 / r1.dof)
    r2 = fit_series(
        omega,
        noisy,
        np.full(d.size, s),
        R0_m=0.8e-3,
        delta_rho_kg_m3=DRHO,
        model=asymptote,
        fe_check=False,
    )
    assert r1.G0_stat_err_Pa == pytest.approx(r2.G0_stat_err_Pa, rel=1e-6)
    assert r1.G0_interval_Pa == pytest.approx(r2.G0_interval_Pa, rel=1e-5)
    assert r2.reduced_chi2 == pytest.approx(1.0, rel=1e-6)


def test_result_is_frozen_and_serialises():
    omega, d = series(10.0, 0.030, 0.8e-3, RPM)
    r = fit_series(
        omega,
        d + 0.01 * np.sin(np.arange(d.size)),
        np.full(d.size, 0.01),
        R0_m=0.8e-3,
        delta_rho_kg_m3=DRHO,
        model=asymptote,
        fe_check=False,
    )
    with pytest.raises(AttributeError):
        r.G0_Pa = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        r.residuals[0] = 1.0
    out = json.loads(dumps_json(r.to_dict()))
    for key in FIT_RESULT_KEYS:
        assert key in out, key
    assert out["Gamma_mN_m"] == pytest.approx(1e3 * r.Gamma_N_m)
    assert out["n_points"] == 10 and out["method"] == "forward"
    lo, hi = out["Gamma_interval_mN_m"]
    assert lo < out["Gamma_mN_m"] < hi
    assert len(out["points"]["residual"]) == 10
    text = r.report()
    assert "G0" in text and "Gamma" in text and "mN/m" in text
    assert list(r.points().columns[:3]) == ["rpm", "omega_rad_s", "aspect_ratio"]


def test_diagnostics_small_deformation_and_few_points():
    rpm = np.array([1500.0, 2000.0, 2500.0, 3000.0])
    omega, d = series(10.0, 0.030, 0.8e-3, rpm)
    # The asymptote law is not valid here, but as a model it still shows the diagnostics.
    d = 1.0 + 0.02 * (omega / omega[0]) ** 2
    r = fit_series(
        omega,
        d,
        np.full(4, 0.01),
        R0_m=0.8e-3,
        delta_rho_kg_m3=DRHO,
        model=lambda a, b: 1 + a / (10 + 8 * b),
        fe_check=False,
    )
    text = " ".join(r.warnings)
    assert "Gamma is poorly constrained" in text
    assert "only 4 points" in text


def test_diagnostics_trend_bound_and_chi2():
    omega = omega_from_rpm(np.linspace(6000, 15000, 12))
    # Data with curvature that a straight law cannot follow, and an intercept above b(0):
    # the fit runs to Gamma = 0 and leaves a trend in its residuals.
    d = 0.8 + 0.0017 * omega + 3e-7 * (omega - 1100.0) ** 2
    r = fit_series(
        omega,
        d,
        np.full(d.size, 0.01),
        R0_m=0.8e-3,
        delta_rho_kg_m3=DRHO,
        model=asymptote,
        fe_check=False,
    )
    text = " ".join(r.warnings)
    assert r.beta == 0.0
    assert "bound Gamma = 0" in text
    assert "trend" in text
    assert "chi²/dof" in text
    assert r.Gamma_interval_N_m[0] == 0.0


@pytest.mark.parametrize(
    ("table", "message"),
    [
        (pd.DataFrame({"rpm": [1, 2, 3]}), "needs a column 'aspect_ratio'"),
        (pd.DataFrame({"speed": [1, 2, 3], "aspect_ratio": [1, 2, 3]}), "'rpm' or 'omega_rad_s'"),
        (pd.DataFrame({"rpm": [6000, 7000], "aspect_ratio": [1.5, 2.0]}), "2 row"),
        (pd.DataFrame({"rpm": [6000, 0, 8000], "aspect_ratio": [1.5, 2, 3]}), "row 2 .*> 0"),
        (
            pd.DataFrame({"rpm": [6000, 7e3, 8e3], "aspect_ratio": [1.5, np.nan, 3]}),
            "row 2 is empty",
        ),
        (pd.DataFrame({"rpm": [6e3, 7e3, 8e3], "aspect_ratio": [1.5, "x", 3]}), "not a finite"),
        (
            pd.DataFrame(
                {
                    "rpm": [6e3, 7e3, 8e3],
                    "aspect_ratio": [1, 2, 3],
                    "aspect_ratio_err": [0.1, 0.0, 0.1],
                }
            ),
            "aspect_ratio_err' row 2",
        ),
        (pd.DataFrame({"rpm": [6e3, 7e3, 8e3], "aspect_ratio": [1, -2, 3]}), "must be > 0"),
    ],
)
def test_bad_tables_give_clear_errors(table, message):
    with pytest.raises(InputTableError, match=message) as exc:
        validate_table(table, source="B1/measurements.csv")
    assert str(exc.value).startswith("B1/measurements.csv:")
    assert "\n" not in str(exc.value)


def test_bad_parameters_give_clear_errors():
    df = pd.DataFrame({"rpm": [6e3, 7e3, 8e3], "aspect_ratio": [1.5, 2.0, 2.5]})
    # Arguments that are not the table: FitInputError (a ValueError), naming the keyword.
    with pytest.raises(FitInputError, match=r"rho_fluid_kg_m3 .* must exceed"):
        fit_measurements(df, R0_um=800, rho_bead_kg_m3=1900, rho_fluid_kg_m3=997)
    with pytest.raises(FitInputError, match="R0_um must be > 0"):
        fit_measurements(df, R0_um=-1, rho_bead_kg_m3=997, rho_fluid_kg_m3=1900)
    with pytest.raises(FitInputError, match="method must be one of"):
        fit_measurements(df, R0_um=800, rho_bead_kg_m3=997, rho_fluid_kg_m3=1900, method="x")
    with pytest.raises(FitInputError, match="not_a_table: expected a table"):
        validate_table([[6e3, 1.5]], source="not_a_table")
    with pytest.raises(ValueError, match="paper_min_aspect_ratio must be > 0"):
        fit_measurements(
            df, R0_um=800, rho_bead_kg_m3=997, rho_fluid_kg_m3=1900, method="paper",
            paper_min_aspect_ratio=0,
        )  # fmt: skip
    assert issubclass(FitInputError, SDTError)
    # The arrays of a series are its table.
    with pytest.raises(InputTableError, match="one length"):
        fit_series([1, 2, 3], [1, 2], R0_m=1e-3, delta_rho_kg_m3=900)


def test_fit_measurements_converts_units_and_ignores_extra_columns():
    _, d = series(10.0, 0.030, 0.8e-3, RPM)
    df = pd.DataFrame(
        {"rpm": RPM, "aspect_ratio": d, "aspect_ratio_err": 0.02, "d_max_um": 1.0, "flags": ""}
    )
    r = fit_measurements(
        df,
        R0_um=800,
        R0_err_um=8,
        rho_bead_kg_m3=997,
        rho_fluid_kg_m3=1900,
        rho_err_kg_m3=1.0,
        model=asymptote,
        fe_check=False,
    )
    assert r.G0_Pa == pytest.approx(10.0, rel=1e-6)
    assert r.R0_err_m == pytest.approx(8e-6)
    assert r.delta_rho_err_kg_m3 == pytest.approx(math.sqrt(2.0))
    assert r.weighted


def test_missing_errors_fall_back_to_equal_weights_with_a_warning():
    _, d = series(10.0, 0.030, 0.8e-3, RPM)
    noisy = d + 0.02 * np.cos(np.arange(d.size) * 2.0)
    err = np.full(d.size, 0.02)
    err[[0, 4]] = np.nan
    df = pd.DataFrame({"rpm": RPM, "aspect_ratio": noisy, "aspect_ratio_err": err})
    kw = dict(R0_um=800, rho_bead_kg_m3=997, rho_fluid_kg_m3=1900, model=asymptote)
    r = fit_measurements(df, fe_check=False, **kw)
    unweighted = fit_measurements(df.drop(columns="aspect_ratio_err"), fe_check=False, **kw)
    assert not r.weighted
    assert any("missing for 2 of 10 points (rows 1, 5)" in w for w in r.warnings)
    assert r.G0_Pa == pytest.approx(unweighted.G0_Pa, rel=1e-9)
    assert r.G0_err_Pa == pytest.approx(unweighted.G0_err_Pa, rel=1e-9)
    assert np.isnan(r.aspect_ratio_err[0]) and r.aspect_ratio_err[1] == 0.02


def test_diagnostics_error_bars_far_too_large():
    omega, d = series(10.0, 0.030, 0.8e-3, RPM)
    noisy = d + 0.001 * np.cos(np.arange(d.size) * 2.0)
    r = fit_series(
        omega,
        noisy,
        np.full(d.size, 0.05),
        R0_m=0.8e-3,
        delta_rho_kg_m3=DRHO,
        model=asymptote,
        fe_check=False,
    )
    assert any("improbably small" in w for w in r.warnings)
    ok = fit_series(
        omega,
        noisy,
        np.full(d.size, 0.001),
        R0_m=0.8e-3,
        delta_rho_kg_m3=DRHO,
        model=asymptote,
        fe_check=False,
    )
    assert not any("chi²/dof" in w for w in ok.warnings)


def test_fit_methods_come_from_one_registry():
    assert tuple(METHODS) == ("forward", "paper", "contour") and DEFAULT_METHOD == "forward"
    for name, method in METHODS.items():
        assert method.name == name and method.summary and callable(method.fit)
    with pytest.raises(TypeError):
        METHODS["new"] = METHODS["forward"]  # type: ignore[index]  # read-only


def test_elastic_model_speaks_the_forward_model_protocol():
    model = ElasticModel(asymptote, name="asymptote", beta_max=CUBICS.beta_max)
    assert isinstance(model, ForwardModel)
    names = [(p.name, p.unit, p.fitted) for p in model.parameters]
    assert names == [("ln_G0", "ln(Pa)", True), ("beta", "1", True)]
    assert model.parameters[1].lower == 0.0 and model.parameters[1].upper == CUBICS.beta_max
    omega = omega_from_rpm(RPM)
    sample = dict(R0_m=0.8e-3, delta_rho_kg_m3=DRHO)
    params = (math.log(10.0), 3.0)
    alpha = DRHO * 0.8e-3**2 * omega**2 / 10.0
    assert np.allclose(model.predict(params, omega, **sample), asymptote(alpha, 3.0), rtol=1e-12)
    jac = model.jacobian(params, omega, **sample)
    assert jac.shape == (omega.size, 2)
    for i, h in enumerate(np.eye(2) * 1e-6):
        up = model.predict(np.add(params, h), omega, **sample)
        down = model.predict(np.subtract(params, h), omega, **sample)
        assert np.allclose(jac[:, i], (up - down) / 2e-6, rtol=1e-5)
    (u_lo, u_hi), (b_lo, b_hi) = model.search_bounds(omega, **sample)
    assert u_lo < params[0] < u_hi and (b_lo, b_hi) == (0.0, CUBICS.beta_max)
    # a fit through the protocol object is the fit through the callable
    omega, d = series(10.0, 0.030, 0.8e-3, RPM)
    kw = dict(R0_m=0.8e-3, delta_rho_kg_m3=DRHO, fe_check=False)
    plain = fit_series(omega, d, model=asymptote, **kw)
    wrapped = fit_series(omega, d, model=ElasticModel(asymptote, name="asymptote"), **kw)
    assert wrapped.G0_Pa == plain.G0_Pa and wrapped.coefficients == "asymptote"
