"""Every stated input error is a systematic part of G0 and Γ (sdt_pipeline.fit.systematics):
the sensitivities are checked against refits with the input perturbed, the parts are listed
with their shares in fit.json and on the reports, and the settings reach them."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import solver
from sdt_pipeline.fit import fit_series, omega_from_rpm
from sdt_pipeline.fit.systematics import R0_VOLUME_INDEX_EXPONENT

R0, DRHO, G0_TRUE, GAMMA_TRUE = 0.8e-3, 903.0, 6.0, 0.028
OMEGA = omega_from_rpm(np.array([6000.0, 7500, 9000, 10000, 11000, 12000, 13500, 15000]))


def _d(G0=G0_TRUE, Gamma=GAMMA_TRUE, R0_m=R0):
    table = solver.load_table()
    return table.aspect_ratio(DRHO * R0_m**2 * OMEGA**2 / G0, Gamma / (G0 * R0_m))


def _fit(d, R0_m=R0, **kw):
    err = np.full(d.size, 1e-3)
    return fit_series(OMEGA, d, err, R0_m=R0_m, delta_rho_kg_m3=DRHO, fe_check=False, **kw)


def _part(result, source):
    return next(p for p in result.to_dict()["systematic"] if p["source"] == source)


@pytest.mark.parametrize("from_images", [False, True])
def test_refractive_index_part_matches_a_refit_with_n_changed(from_images):
    """n divides the across-axis sizes: d scales as n, a volume R0 as n^(-2/3). The part's
    sensitivities are the refit's (finite difference of 0.5 %)."""
    d = _d()
    base = _fit(d, refractive_index_rel_err=0.01, R0_from_images=from_images)
    eps = 0.005
    R0_moved = R0 * (1 + eps) ** (R0_VOLUME_INDEX_EXPONENT if from_images else 0.0)
    moved = _fit(d * (1 + eps), R0_m=R0_moved)
    sG = math.log(moved.G0_Pa / base.G0_Pa) / math.log(1 + eps)
    sGam = math.log(moved.Gamma_N_m / base.Gamma_N_m) / math.log(1 + eps)
    part = _part(base, "refractive_index")
    assert part["G0_sensitivity"] == pytest.approx(sG, abs=0.05 + 0.05 * abs(sG))
    assert part["Gamma_sensitivity"] == pytest.approx(sGam, abs=0.05 + 0.05 * abs(sGam))
    assert part["G0_rel_err"] == pytest.approx(0.01 * abs(sG), rel=0.1, abs=1e-4)


def test_pixel_size_one_percent_with_R0_from_the_volume():
    """The bar: R0 from the volume and a 1 % pixel size error put 2 % into G0's error and
    3 % into Γ's; with R0 given, none (d is a ratio of lengths). Checked by a refit."""
    d = _d()
    vol = _fit(d, pixel_size_rel_err=0.01, R0_from_images=True, rpm_rel_err=0.0)
    part = _part(vol, "pixel_size")
    assert part["G0_rel_err"] == pytest.approx(0.02)
    assert part["Gamma_rel_err"] == pytest.approx(0.03)
    assert vol.G0_sys_err_Pa >= 0.02 * vol.G0_Pa
    assert vol.Gamma_sys_err_N_m >= 0.03 * vol.Gamma_N_m
    moved = _fit(d, R0_m=R0 * 1.01, rpm_rel_err=0.0)  # a pixel 1 % larger: R0 1 % larger
    assert moved.G0_Pa / vol.G0_Pa - 1 == pytest.approx(0.02, rel=0.02)
    assert moved.Gamma_N_m / vol.Gamma_N_m - 1 == pytest.approx(0.0303, rel=0.02)
    given = _fit(d, pixel_size_rel_err=0.01, R0_from_images=False)
    assert _part(given, "pixel_size")["G0_rel_err"] == 0.0


def test_parts_add_up_and_shares_say_what_the_error_is_made_of():
    d = _d()
    r = _fit(d, R0_err_m=0.01 * R0, delta_rho_err_kg_m3=9.03, rpm_rel_err=0.01,
             pixel_size_rel_err=0.005, refractive_index_rel_err=0.002, R0_from_images=True,
             aspect_ratio_rel_sys=5e-4)  # fmt: skip
    parts = r.to_dict()["systematic"]
    assert [p["source"] for p in parts] == [
        "R0", "delta_rho", "rpm", "pixel_size", "refractive_index", "shape"
    ]  # fmt: skip
    assert math.hypot(*(p["G0_rel_err"] for p in parts)) * r.G0_Pa == pytest.approx(r.G0_sys_err_Pa)
    assert math.hypot(*(p["Gamma_rel_err"] for p in parts)) * r.Gamma_N_m == pytest.approx(
        r.Gamma_sys_err_N_m
    )
    stat_share = (r.G0_stat_err_Pa / r.G0_err_Pa) ** 2
    assert sum(p["G0_share"] for p in parts) + stat_share == pytest.approx(1.0)
    assert _part(r, "delta_rho")["G0_rel_err"] == pytest.approx(0.01)
    text = r.report()
    assert "systematic parts: R0 1 %: G0 2 %, Γ 3 %" in text and "rpm 1 %: G0 2 %" in text


def test_rpm_accuracy_is_shown_even_when_zero():
    r = _fit(_d(), rpm_rel_err=0.0)
    assert "rpm 0 %: G0 0 %" in r.systematic_text()


def test_settings_reach_the_bead_and_drop_fits(tmp_path):
    """[instrument] rpm_rel_err, rho_err_kg_m3 and the optics errors enter the bead's and the
    drop's systematic parts, fit.json and report.html (D1 with rpm_rel_err = 0.001: the rpm's
    part 0.2 % of Γ, and what is left of Γ's error the edge position's and the scatter's: the
    whole at most 0.5 % of Γ, the bar trust2's item, with D1's camera_gamma = 1.0 declared); a
    drop's short warning texts are not empty."""
    from sample_copies import SAMPLE, copy_bead, optics_line

    from sdt_pipeline.cli.analyze import main as analyze

    copy_bead(tmp_path / "in" / "D1", ("5000", "7000", "9000", "11000"), bead="D1",
              edit=lambda t: t + "[instrument]\nrpm_rel_err = 0.001\n")  # fmt: skip
    errors = optics_line("pixel_size_err_um = 0.046")
    edit = lambda t: errors(t).replace("[sample]", "[sample]\nrho_err_kg_m3 = 4.5")  # noqa: E731
    copy_bead(tmp_path / "in" / "B2", ("6000", "10000", "15000"), bead="B2", edit=edit)
    assert SAMPLE.is_dir()
    code = analyze([str(tmp_path / "in"), "--out", str(tmp_path / "out"), "--no-fem"])
    assert code == 0
    drop = json.loads((tmp_path / "out" / "D1" / "fit.json").read_text())
    drop = drop.get("fit", drop)
    rpm = next(p for p in drop["systematic"] if p["source"] == "rpm")
    assert rpm["input_rel_err"] == 0.001 and 0 < rpm["share"] < 1
    assert rpm["rel_err"] == pytest.approx(0.002)
    # the error is what its parts make, the edge's (0.1 px, camera_gamma declared) the largest
    assert abs(drop["Gamma_mN_m"] - 1.5) < drop["Gamma_err_mN_m"] <= 0.005 * drop["Gamma_mN_m"]
    rel = {p["source"]: p["rel_err"] for p in drop["systematic"]}
    stat = drop["Gamma_stat_err_mN_m"] / drop["Gamma_mN_m"]
    total = np.sqrt(stat**2 + sum(r**2 for r in rel.values()))
    assert drop["Gamma_err_mN_m"] / drop["Gamma_mN_m"] == pytest.approx(total, rel=0.02)
    assert max(rel, key=rel.get) == "edge"
    shorts = [w["short"] for w in json.loads((tmp_path / "out" / "D1" / "fit.json").read_text())[
        "sample_warnings"]]  # fmt: skip
    assert "5000 rpm flagged buoyancy" in shorts  # not "5000 rpm flagged "
    page = (tmp_path / "out" / "D1" / "report.html").read_text()
    assert "0.1 % ([instrument] rpm_rel_err)" in page and "rotation speed 0.1 %: Γ 0.2 %" in page
    bead = json.loads((tmp_path / "out" / "B2" / "fit.json").read_text())
    bead = bead.get("fit", bead)
    parts = {p["source"]: p for p in bead["systematic"]}
    assert parts["pixel_size"]["G0_rel_err"] == pytest.approx(0.02)  # R0 from the volume
    assert parts["pixel_size"]["Gamma_rel_err"] == pytest.approx(0.03)
    assert parts["delta_rho"]["input_rel_err"] == pytest.approx(4.5 * 2**0.5 / 903)
    page = (tmp_path / "out" / "B2" / "report.html").read_text()
    assert "pixel_size 1 %: G0 2 %, Γ 3 %" in page and "1 % ([instrument] rpm_rel_err)" in page
