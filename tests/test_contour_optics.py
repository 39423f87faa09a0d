"""The contour fit on optics it does not model, the automatic method at one speed, a wrong law.

The independent renderer is ``tools/contour_hidden.py`` (a silhouette, a saturating emitter or
a stained shell; defocus disk and Moffat blur, gamma, vignetting, hot pixels, satellites): its
edges sit 3-4 px outside the outline and 0.4-0.6 px less so where the edge is diagonal to the
pixel grid, which the fit's common and obliqueness offsets take up. The bar figures (FE shapes
on the fine mesh) come from ``PYTHONPATH=. python tools/contour_hidden.py OUT``; here the
table's contours keep the test free of DOLFINx.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import solver
from sdt_pipeline.fit import fit_series
from sdt_pipeline.fit.contour import OFFSET_AIC_GAIN, SpeedOutlines, fit_outlines
from sdt_pipeline.fit.contour_method import ContourData
from sdt_pipeline.fit.contour_model import apparent_outline, grid_obliqueness

ROOT = Path(__file__).resolve().parents[1]
TABLE = solver.load_table()
PX_UM, N, R0_UM, DRHO = 2.3, 1.299, 800.0, 903.0


def _tool():
    spec = importlib.util.spec_from_file_location(
        "contour_hidden", ROOT / "tools/contour_hidden.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("contour_hidden", module)  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _outline_points(contour, *, offset_px, oblique_px, rng, frames=3, noise_px=0.15):
    """Edge points on ``contour`` (R0 units) moved outward by offset + oblique * |sin 2 eta|."""
    out = apparent_outline(contour, R0_um=R0_UM, pixel_size_um=PX_UM, refractive_index=N)
    pts, poses = [], []
    for _ in range(frames):
        centre = np.array([400.0, 800.0]) + rng.normal(0, 1.0, 2)
        phi = np.linspace(0, 2 * np.pi, 240, endpoint=False)
        folded = np.abs(np.arctan2(np.abs(np.sin(phi)), np.cos(phi)))
        folded = np.where(folded > np.pi / 2, np.pi - folded, folded)
        rho = out.spline(folded)
        along, across = rho * np.cos(phi), rho * np.sin(phi)
        p = np.column_stack([centre[0] - across, centre[1] + along])
        o = grid_obliqueness(out, p, centre, 0.0)
        _, cos_psi = out.radius_and_cos(folded)
        shift = (offset_px + oblique_px * o) / cos_psi + rng.normal(0, noise_px, phi.size)
        rho2 = rho + shift
        pts.append(
            np.column_stack([centre[0] - rho2 * np.sin(phi), centre[1] + rho2 * np.cos(phi)])
        )
        poses.append((*centre, 0.0))
    return tuple(pts), np.array(poses)


def test_a_common_and_a_grid_oblique_edge_offset_do_not_bias_G0():
    rng = np.random.default_rng(7)
    omega, G0, beta = 1256.6, 8.3, 4.5
    alpha = DRHO * (R0_UM * 1e-6) ** 2 * omega**2 / G0
    pts, poses = _outline_points(
        TABLE.contour(alpha, beta), offset_px=3.0, oblique_px=-0.5, rng=rng
    )
    d = float(TABLE.aspect_ratio(alpha, beta))
    f = fit_outlines(
        [SpeedOutlines("s", omega, pts, poses, d)],
        source=TABLE,
        pixel_size_um=PX_UM,
        refractive_index=N,
        R0_m=790e-6,
        delta_rho_kg_m3=DRHO,
    )
    assert abs(f.G0_Pa / G0 - 1) < 0.03 and abs(f.beta / beta - 1) < 0.06
    assert f.misfit_px[0] < 0.03  # the offsets are taken up, no shape left over
    assert f.edge_offsets_fitted and f.edge_offset_aic_gain > OFFSET_AIC_GAIN  # data ask


def test_a_calibrated_edge_offset_takes_the_common_offset_off_beta():
    """Points 3.5 px outside the outline (a silhouette's, tools/contour_hidden.py): with the
    offset's prior at 0 one speed's outline held it at ~0.5 px and beta took up the rest (Gamma
    +4.4 %); centred on the edge profiles' calibration (3.3 ± 0.5 px, its error weighted as
    stated) the fit finds the offset and Gamma."""
    rng = np.random.default_rng(5)
    omega, G0, beta = 1256.6, 8.3, 4.5
    alpha = DRHO * (R0_UM * 1e-6) ** 2 * omega**2 / G0
    pts, poses = _outline_points(
        TABLE.contour(alpha, beta), offset_px=3.5, oblique_px=-0.8, rng=rng, frames=6
    )
    speed = SpeedOutlines("s", omega, pts, poses, float(TABLE.aspect_ratio(alpha, beta)))
    kw = dict(source=TABLE, pixel_size_um=PX_UM, refractive_index=N, R0_m=790e-6)
    kw["delta_rho_kg_m3"] = DRHO
    plain = fit_outlines([speed], **kw)
    cal = fit_outlines([replace(speed, edge_offset_px=3.3, edge_offset_err_px=0.5)], **kw)
    assert plain.edge_offset_calibrated is None and plain.beta / beta - 1 > 0.02
    assert cal.edge_offset_calibrated == (3.3, 0.5) and abs(cal.edge_offset_px[0] - 3.5) < 0.3
    assert abs(cal.beta / beta - 1) < 0.01 and abs(cal.G0_Pa / G0 - 1) < 0.005


@pytest.mark.parametrize("offset_px", [0.0, 3.5])
def test_a_mooney_rivlin_outline_without_a_stated_law_is_not_a_confident_neo_hookean(offset_px):
    """Ideal edges, and edges 3.5 px out (a silhouette's) with the offset's prior calibrated
    at 3.3 ± 0.5 px: the calibrated prior must not let the neo-Hookean fit hide the law."""
    rng = np.random.default_rng(8)
    from sdt_pipeline.fit import law_options
    from solver.law_table import LawTableSlice

    table = law_options.law_table("mooney-rivlin")
    source = LawTableSlice(table, table.coordinate(0.3))
    omega, G0, beta = 1256.6, 8.0, 4.5
    alpha = DRHO * (R0_UM * 1e-6) ** 2 * omega**2 / G0
    pts, poses = _outline_points(
        source.contour(alpha, beta), offset_px=offset_px, oblique_px=-0.8 * bool(offset_px), rng=rng
    )
    d = float(source.aspect_ratio(alpha, beta))
    speed = SpeedOutlines("s", omega, pts, poses, d)
    if offset_px:
        speed = replace(speed, edge_offset_px=3.3, edge_offset_err_px=0.5)
    data = ContourData(speeds=(speed,), pixel_size_um=PX_UM, refractive_index=N)
    kw = dict(method="contour", contours=data, R0_m=800e-6, delta_rho_kg_m3=DRHO, fe_check=False)
    res = fit_series([omega], [d], law_systematic=True, **kw)
    assert abs(res.G0_Pa - G0) < 2.5 * res.G0_err_Pa  # the misfit is in the error
    assert any(f.kind == "law_misfit" for f in res.findings)
    auto = fit_series([omega], [d], law="auto", **kw)
    assert auto.law == "mooney-rivlin" and abs(auto.G0_Pa - G0) < 2.5 * auto.G0_err_Pa


@pytest.mark.slow
def test_one_speed_bead_on_independent_optics_is_fitted_by_its_outline(tmp_path):
    """A plain sdt-analyze on a one-speed bead: the contour method chosen by itself."""
    from sdt_pipeline.cli.analyze import main

    tool = _tool()
    case = replace(tool.CASES["H1"], frames=4, look=replace(tool.CASES["H1"].look, fmt="tiff16"))
    folder = tool.write_case(case, tmp_path / "in", "table")
    assert main([str(folder), "--out", str(tmp_path / "out"), "--no-fem", "--quiet"]) == 0
    fit = json.loads((tmp_path / "out" / "H1" / "fit.json").read_text())
    assert fit["method"] == "contour" and fit["status"].startswith("fitted")
    assert any(w["kind"] == "method_chosen" for w in fit["sample_warnings"])
    for key, err, truth in (("G0_Pa", "G0_err_Pa", 8.3), ("Gamma_mN_m", "Gamma_err_mN_m", 30.0)):
        assert abs(fit[key] - truth) < 2.5 * fit[err], key
    assert math.isclose(fit["G0_Pa"], 8.3, rel_tol=0.05)
    # the silhouette's edge points lie ~3.6 px out; calibrated on the profiles, Gamma is not
    # taken up by beta (the offset's prior at 0: +5.7 % on the bar's H1)
    offsets = fit["contour"]["edge_offsets"]
    assert offsets["fitted"] and 3.0 < offsets["calibrated_px"] < 4.2
    assert math.isclose(fit["Gamma_mN_m"], 30.0, rel_tol=0.04)


def test_sdt_fit_says_the_contour_method_needs_the_outlines(tmp_path, capsys):
    from sdt_pipeline.cli.fit import main

    table = tmp_path / "d.csv"
    table.write_text("rpm,aspect_ratio\n12000,3.1\n")
    args = [str(table), "--method", "contour", "--R0-um", "800", "--rho-bead", "997"]
    assert main([*args, "--rho-fluid", "1900"]) != 0
    assert "run sdt-analyze on the recordings" in capsys.readouterr().err


def test_one_speed_of_our_own_render_does_not_pick_a_law_it_cannot_tell(tmp_path):
    """A neo-Hookean bead at one speed, rendered by sdt-synth: the edge model's own residual
    pattern (~0.01 px) once let a free Mooney-Rivlin c2 absorb it, and ``--law auto`` gave G0
    +38 % at 4.6 sigma, status fitted."""
    from sdt_pipeline.cli.analyze import main as analyze
    from sdt_pipeline.cli.synth import main as synth

    args = "--name B1 --G0-Pa 8 --Gamma-mN-m 30 --R0-um 800 --rpm 12000 --frames 8"
    assert synth([str(tmp_path / "in"), *args.split(), "--binning", "2", "--format", "tiff"]) == 0
    opts = ["--law", "auto", "--no-fem", "--overlays", "none", "--quiet"]
    analyze([str(tmp_path / "in"), "--out", str(tmp_path / "out"), *opts])
    fit = json.loads((tmp_path / "out" / "B1" / "fit.json").read_text())
    assert fit["method"] == "contour" and fit["status"].startswith("fitted")
    assert abs(fit["G0_Pa"] - 8.0) < 2.5 * fit["G0_err_Pa"]
    assert abs(fit["Gamma_mN_m"] - 30.0) < 2.5 * fit["Gamma_err_mN_m"]


def test_one_coarse_speed_that_cannot_separate_G0_and_Gamma_gives_no_number(tmp_path):
    """One speed at small d (6000 rpm, d ~1.5) on coarse pixels (9.2 um/px): the outline's
    varying edge parts leave G0 undetermined (+-200 %); it was reported `fitted`, 12 +- 26
    Pa, with no word: now the bead fails, saying to spin faster or fit a d series."""
    from sdt_pipeline.cli.analyze import main as analyze
    from sdt_pipeline.cli.synth import main as synth

    args = "--name NH --G0-Pa 10 --Gamma-mN-m 30 --R0-um 800 --rpm 6000 --frames 5"
    extra = ["--transient", "1", "--source", "table", "--seed", "3", "--binning", "4"]
    assert synth([str(tmp_path / "in"), *args.split(), *extra]) == 0
    opts = ["--law", "neo-hookean", "--no-fem", "--overlays", "none", "--quiet"]
    analyze([str(tmp_path / "in"), "--out", str(tmp_path / "out"), *opts])
    summary = (tmp_path / "out" / "summary.csv").read_text()
    assert "failed" in summary and "does not separate G0 and Gamma" in summary
    assert not (tmp_path / "out" / "NH" / "fit.json").exists()
