"""A result that looks better than it is: an undetermined G0 (fit/determined.py), and a law
with a fitted parameter whose bend a wrong refractive index explains as well
(fit/index_bend.py, the law warnings of fit/laws.py). Series from the model tables, no render."""

from __future__ import annotations

import numpy as np

import solver
from sdt_pipeline.fit import fit_series
from sdt_pipeline.pipeline.status import issue_of, status_of

RPM = np.array([6000.0, 8000.0, 10000.0, 12000.0, 14000.0])
OMEGA = RPM * 2 * np.pi / 60
#: The 5-speed bead of the trial: G0 10 Pa, Γ 30 mN/m, R0 800 µm, Δρ 903 kg/m³.
G0, GAMMA, R0, DRHO = 10.0, 0.030, 800e-6, 903.0
ALPHA, BETA = DRHO * OMEGA**2 * R0**2 / G0, GAMMA / (G0 * R0)
#: Errors as the binning-2 render's (measurements.csv) and its shape accuracy.
ERR, REL_SYS = 1.2e-4, 7e-4
#: n = 1.28 in the settings where the truth is 1.299: every d is 1.28 / 1.299 of the truth.
INDEX_OFF = 1.28 / 1.299


def _fit(d, law=None, **kw):
    kw = dict(R0_m=R0, delta_rho_kg_m3=DRHO, fe_check=False, law_systematic=True, **kw)
    return fit_series(OMEGA, d, np.full(d.size, ERR), aspect_ratio_rel_sys=REL_SYS, law=law, **kw)


def _kinds(result):
    return {f.kind: f for f in result.findings}


def _status(result):
    return status_of([issue_of(f, "fit") for f in result.findings])


def test_small_deformation_G0_spread_over_the_laws_is_undetermined():
    """d up to 2.19 (the trial's W1, R0 400 µm, G0 3 Pa): the laws give G0 ± 5.6 Pa, which
    is now a warning naming why and what to do; stating the law leaves G0 determined."""
    rpm = np.array([5000.0, 7000.0, 9000.0, 11000.0, 13000.0])
    d = np.array([1.17718, 1.34680, 1.57117, 1.84955, 2.18815])  # the W1 truth + noise 0.002
    omega = rpm * 2 * np.pi / 60
    kw = dict(R0_m=400e-6, delta_rho_kg_m3=DRHO, fe_check=False)
    r = fit_series(omega, d, np.full(5, 0.002), law_systematic=True, **kw)
    found = _kinds(r)["undetermined"]
    assert r.G0_err_Pa > 0.5 * r.G0_Pa and found.severity == "warning"
    assert "G0 is not determined" in found.message and "state the law" in found.message
    assert found.keys == ("model.law",) and _status(r) == "fitted_with_warnings"
    stated = fit_series(omega, d, np.full(5, 0.002), law="neo-hookean", **kw)
    assert abs(stated.G0_Pa - 3.0) < 2 * stated.G0_err_Pa < 0.5 * stated.G0_Pa
    assert "undetermined" not in _kinds(stated) and _status(stated) == "fitted"


def test_a_wrong_refractive_index_is_named_before_another_law():
    """n 1.5 % low: the misfit warning and --law auto's Gent (G0 off) say that neo-Hookean
    with d scaled by 1.015 (the index's error) fits as well, with the true G0."""
    d = INDEX_OFF * solver.load_table().aspect_ratio(ALPHA, BETA)
    default = _kinds(_fit(d))["law_misfit"]
    assert "refractive index" in default.message and "1.01" in default.message
    assert "optics.refractive_index" in default.keys
    auto = _fit(d, law="auto")
    assert auto.law != "neo-hookean"  # a law with a fitted parameter bends d(ω) so
    found = _kinds(auto)["law_or_index"]
    assert found.severity == "warning" and "optics.refractive_index" in found.keys
    scale = float(found.message.split("multiplied by ")[1].split()[0])
    assert abs(scale - 1 / INDEX_OFF) < 2e-3
    G0_bend = float(found.message.split("G0 = ")[-1].split()[0])
    assert abs(G0_bend - G0) < 0.02 * G0 < abs(auto.G0_Pa - G0)


def test_a_real_mooney_rivlin_bead_keeps_its_law_without_the_index_warning():
    """c2 = 0.3: its bend is not a scale on d; --law auto picks Mooney-Rivlin, no warning."""
    table = solver.load_law_table("mooney-rivlin")
    d = np.asarray(table.at({"c2": 0.3}).aspect_ratio(ALPHA, BETA))
    auto = _fit(d, law="auto")
    assert auto.law == "mooney-rivlin" and "law_or_index" not in _kinds(auto)
    assert abs(auto.G0_Pa - G0) < 2 * auto.G0_err_Pa
    # unstated, neo-Hookean's G0 half the truth: not determined, and the advice is the misfit's
    unstated = _kinds(_fit(d))
    assert "law_misfit" in unstated and "multiplied by" not in unstated["law_misfit"].message
    assert "--law auto" in unstated["undetermined"].message
