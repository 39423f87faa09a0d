"""chi² and the law checks judge a bead's residuals against the errors its points really have:
their frame-to-frame scatter and the shape measurement's part that differs from speed to speed
(sdt_pipeline.fit.inputs.point_sigma). Very precise data of a neo-Hookean bead are no "not
neo-Hookean" alarm; a bead of another law still is, and one bad point is still not a law.

The per-rpm tables are what sdt-analyze measured on renders (truth G0 12 Pa, Γ 30 mN/m,
R0 800 µm): the neo-Hookean one on a full-size render (benchmarks/pipeline_input.py:
2600x1950 px colour MJPG, 98 frames a speed), its d off the truth by 0, +2.7e-4, +1.9e-4 (the
edge model's bias, within its stated 5e-4) while its scatter is 2.5e-5, which the old chi²
(scatter only) read as chi²/dof = 34 and "not neo-Hookean"; the Mooney–Rivlin one on
``sdt-synth --law mooney-rivlin --law-param c2=0.3 --binning 4 --frames 4`` at six speeds, whose
misfit peaks at the fastest speed."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import solver
from sdt_pipeline.fit import fit_measurements, fit_series, omega_from_rpm
from sdt_pipeline.measure import ASPECT_RATIO_REL_ACCURACY

R0_UM, RHO_BEAD, RHO_FLUID = 800.0, 997.0, 1900.0
DRHO = RHO_FLUID - RHO_BEAD
#: As sdt-analyze fits a bead (pipeline/bead.py), without the FE check.
AS_ANALYZE = {
    "rpm_rel_err": 0.01,
    "aspect_ratio_rel_sys": ASPECT_RATIO_REL_ACCURACY,
    "law_systematic": True,
    "fe_check": False,
}
FULL_SIZE = pd.DataFrame(
    {
        "rpm": [6000.0, 9000.0, 12000.0],
        "aspect_ratio": [1.5482062496461717, 2.1589404270905344, 2.8948803898743902],
        "aspect_ratio_err": [3.7056327057302e-05, 5.016117880891124e-05, 8.495268173795264e-05],
    }
)


MOONEY_RIVLIN = pd.DataFrame(
    {
        "rpm": [5000.0, 7000.0, 9000.0, 11000.0, 13000.0, 15000.0],
        "aspect_ratio": [1.40026814, 1.77961914, 2.27225311, 2.85469494, 3.50432765, 4.20304427],
        "aspect_ratio_err": [7.94e-05, 1.009e-04, 1.289e-04, 2.355e-04, 4.447e-04, 5.727e-04],
    }
)
#: The sample bead B1 with the frames of 11000 rpm named 12000 (tests/test_speed_check.py).
WRONG_RPM = pd.DataFrame(
    {
        "rpm": [6000.0, 7500.0, 9000.0, 10000.0, 12000.0, 13500.0],
        "aspect_ratio": [1.68124795, 2.05076101, 2.48168267, 2.7953418, 3.12518401, 4.00278436],
        "aspect_ratio_err": [7.22e-05, 4.73e-05, 7.80e-05, 9.94e-05, 2.030e-04, 2.142e-04],
    }
)


def _fit(table: pd.DataFrame, **kw):
    return fit_measurements(
        table, R0_um=R0_UM, rho_bead_kg_m3=RHO_BEAD, rho_fluid_kg_m3=RHO_FLUID, **AS_ANALYZE, **kw
    )


def _warnings(result) -> list[str]:
    return sorted(f.kind for f in result.findings if f.severity == "warning")


def test_a_precise_neo_hookean_bead_is_plainly_fitted():
    r = _fit(FULL_SIZE, R0_err_um=10.0)
    assert _warnings(r) == [], [f.message for f in r.findings]
    assert r.stat_error_scale == 1.0 and r.aspect_ratio_rel_floor == 0.5 * ASPECT_RATIO_REL_ACCURACY
    assert abs(r.G0_Pa - 12.0) < r.G0_err_Pa and abs(r.Gamma_N_m - 0.030) < r.Gamma_err_N_m
    assert abs(r.G0_Pa / 12.0 - 1) < 0.005 and abs(r.Gamma_N_m / 0.030 - 1) < 0.005
    # the residuals are judged against the floored errors, not the scatter alone
    assert np.all(np.abs(r.normalized_residuals) < 1.0)


@pytest.mark.parametrize(
    ("law", "params"), [("gent", {"Jm": 10.0}), ("mooney-rivlin", {"c2": 0.3})]
)
def test_a_precise_bead_of_another_law_is_still_not_neo_hookean(law, params):
    """The same precision (errors 5e-5, the speeds of a law study: six) on a bead of a
    stiffening or softening law: the neo-Hookean fit says the law does not describe it."""
    rpm = np.linspace(5000.0, 15000.0, 6)
    omega = omega_from_rpm(rpm)
    G0, Gamma, R0 = 12.0, 0.030, R0_UM * 1e-6
    alpha = DRHO * R0**2 * omega**2 / G0
    d = solver.load_law_table(law).at(params).aspect_ratio(alpha, Gamma / (G0 * R0))
    err = np.full(d.size, 5e-5)
    d = d + np.random.default_rng(3).normal(0.0, err)
    r = fit_series(omega, d, err, R0_m=R0, delta_rho_kg_m3=DRHO, **AS_ANALYZE)
    found = next(f for f in r.findings if f.kind == "law_inadequate")
    assert (
        found.severity == "warning"
        and found.short == "not neo-Hookean: compare the laws (--law auto)"
    )


def test_a_misfit_peaking_at_the_fastest_speed_is_a_law_not_a_bad_point():
    """One point carries most of chi², but the others refitted without it are still far
    from the curve: not a bad point."""
    r = _fit(MOONEY_RIVLIN)
    norm = r.normalized_residuals
    assert np.max(norm**2) > 0.6 * np.sum(norm**2)  # the single-point guard's case
    assert "law_inadequate" in _warnings(r) and "law_misfit" in _warnings(r)


def test_one_bad_point_is_still_not_a_wrong_law():
    r = _fit(WRONG_RPM, R0_err_um=10.0)
    assert "chi2_large" in _warnings(r)
    assert not {"law_inadequate", "law_misfit"} & set(_warnings(r))
