"""The contour fit (issue 27): G0 and Gamma from the outline of one speed.

Synthetic edge points on the model's outline check the fit's geometry, its recovery of
alpha, beta, R0 and the honesty of its errors; the table's contours are checked against a
direct DOLFINx solve off the grid; renders with known truth (sdt-synth, two optical models)
go through sdt-analyze --method contour. The calibration of the edge's shape systematic on
renders of independent optics (step silhouettes, bright rims, defocus disks, gamma) is in
docs/contour.md.
"""

from __future__ import annotations

import html
import json
import math

import numpy as np
import pandas as pd
import pytest

import solver
from sdt_pipeline.errors import FitError
from sdt_pipeline.fit import fit_series
from sdt_pipeline.fit.contour import (
    OFFSET_AIC_GAIN,
    TABLE_CONTOUR_ERROR_R0,
    SpeedOutlines,
    fit_outlines,
)
from sdt_pipeline.fit.contour_checks import outline_distance_px
from sdt_pipeline.fit.contour_method import ContourData

PX_UM, N, R0_UM, DRHO = 2.3, 1.299, 800.0, 903.0
TABLE = solver.load_table()


def outline_points(alpha, beta, *, centre, theta, noise_px, rng, n_points=160, n=N):
    """Edge points (row, col) px on the model outline at (alpha, beta), with noise."""
    from scipy.interpolate import CubicSpline

    # the table's contour, densified along its own parameter (independent of the fit's polar
    # spline), then sampled at polar angles
    c = TABLE.contour(alpha, beta)
    t = np.linspace(0, 1, len(c))
    dense = np.linspace(0, 1, 20 * len(c))
    c = np.column_stack([CubicSpline(t, c[:, 0])(dense), CubicSpline(t, c[:, 1])(dense)])
    phi = np.linspace(0, 2 * np.pi, n_points, endpoint=False) + rng.uniform(0, 0.03)
    # quarter contour as a polar curve in the apparent plane, mirrored
    across = c[:, 0] * R0_UM * n / PX_UM
    along = c[:, 1] * R0_UM / PX_UM
    q_phi, q_rho = np.arctan2(across, along), np.hypot(across, along)
    folded = np.abs(np.arctan2(np.abs(np.sin(phi)), np.cos(phi)))
    folded = np.where(folded > np.pi / 2, np.pi - folded, folded)
    rho = np.interp(folded, q_phi, q_rho) + rng.normal(0, noise_px, phi.size)
    a, y = rho * np.cos(phi), rho * np.sin(phi)  # along, across
    s, co = np.sin(theta), np.cos(theta)
    rows = centre[0] + a * s - y * co
    cols = centre[1] + a * co + y * s
    return np.column_stack([rows, cols])


def speed(omega, G0, beta, *, rng, frames=4, noise_px=0.15, n=N):
    alpha = DRHO * (R0_UM * 1e-6) ** 2 * omega**2 / G0
    pts, poses = [], []
    for _ in range(frames):
        centre = (500 + rng.normal(0, 2), 900 + rng.normal(0, 2))
        theta = rng.normal(0, 0.01)
        pts.append(
            outline_points(alpha, beta, centre=centre, theta=theta, noise_px=noise_px, rng=rng, n=n)
        )
        poses.append((centre[0] + 0.5, centre[1] - 0.5, theta + 0.002))
    d = float(TABLE.aspect_ratio(alpha, beta))
    return SpeedOutlines(f"{omega:.0f}", omega, tuple(pts), np.array(poses), d)


def fit(speeds, **kw):
    return fit_outlines(
        speeds,
        source=TABLE,
        pixel_size_um=PX_UM,
        refractive_index=N,
        R0_m=790e-6,
        delta_rho_kg_m3=DRHO,
        **kw,
    )


def test_one_speed_fixes_G0_beta_and_R0_with_honest_errors():
    rng = np.random.default_rng(1)
    G0, beta = 8.0, 4.5
    one = speed(1256.6, G0, beta, rng=rng)
    f = fit([one])
    err = np.sqrt(np.diag(f.cov))
    assert abs(math.log(f.G0_Pa / G0)) < 3 * err[0] and abs(f.beta - beta) < 3 * err[1]
    assert abs(f.R0_m * 1e6 - R0_UM) / R0_UM < 3 * err[2]
    assert err[0] < 0.01 and err[1] < 0.05  # one speed, 4 frames: well determined
    assert 0.09 < f.rms_px < 0.155 and f.n_outliers == 0  # radial noise 0.15 px, normal less
    assert f.misfit_px[0] < 0.02  # the right shape leaves no structure
    # the edge model's own edge: freeing the edge offsets gains nothing, they are held at 0
    assert not f.edge_offsets_fitted and f.edge_offset_aic_gain < OFFSET_AIC_GAIN
    free = fit([one], edge_offsets=True)  # forced free, the same optimum less precise
    assert free.edge_offsets_fitted and abs(free.edge_offset_px[0]) < 3 * free.edge_offset_err_px[0]
    assert math.sqrt(free.cov[0, 0]) > 1.5 * err[0]


def test_a_wrong_refractive_index_shows_as_a_trend_across_speeds():
    rng = np.random.default_rng(2)
    G0, beta = 8.0, 4.5
    speeds = tuple(speed(w, G0, beta, rng=rng, frames=2, n=1.33) for w in (900.0, 1100.0, 1300.0))
    data = ContourData(speeds=speeds, pixel_size_um=PX_UM, refractive_index=N)
    res = fit_series(
        [s.omega_rad_s for s in speeds],
        [s.aspect_ratio for s in speeds],
        method="contour",
        contours=data,
        R0_m=800e-6,
        delta_rho_kg_m3=DRHO,
        fe_check=False,
    )
    assert res.contour["consistency"]["p_value"] < 1e-3
    assert any("each speed alone disagree" in w for w in res.warnings)
    assert res.contour["consistency"]["cause"] == "refractive_index"
    # the same speeds with the right index agree
    data = ContourData(speeds=speeds, pixel_size_um=PX_UM, refractive_index=1.33)
    ok = fit_series(
        [s.omega_rad_s for s in speeds],
        [s.aspect_ratio for s in speeds],
        method="contour",
        contours=data,
        R0_m=800e-6,
        delta_rho_kg_m3=DRHO,
        fe_check=False,
    )
    assert ok.contour["consistency"]["p_value"] > 0.01
    assert abs(ok.G0_Pa / G0 - 1) < 2 * ok.G0_err_Pa / G0


def test_too_little_deformation_is_said_not_fitted():
    rng = np.random.default_rng(3)
    s = speed(80.0, 30.0, 1.0, rng=rng, frames=2, noise_px=0.3)
    assert s.aspect_ratio < 1.01
    data = ContourData(speeds=(s,), pixel_size_um=PX_UM, refractive_index=N)
    with pytest.raises(FitError, match="does not separate G0 and"):
        fit_series(
            [s.omega_rad_s],
            [s.aspect_ratio],
            method="contour",
            contours=data,
            R0_m=800e-6,
            delta_rho_kg_m3=DRHO,
            fe_check=False,
        )


def test_contour_method_needs_the_outlines():
    with pytest.raises(Exception, match="needs the edge points"):
        fit_series([1000.0], [2.0], method="contour", R0_m=800e-6, delta_rho_kg_m3=DRHO)


@pytest.mark.skipif(not solver.fem_available(), reason="needs DOLFINx")
def test_table_contours_match_direct_fe_off_the_grid():
    beta, alphas = 3.3, [40.0, 97.0]  # between the table's nodes
    states = solver.sweep(beta, alphas, mesh=TABLE.provenance.get("mesh", "default"))
    for a, s in zip(alphas, states, strict=True):
        dist = outline_distance_px(
            TABLE.contour(a, beta), s.contour_rz, R0_um=1.0, pixel_size_um=1.0, n=1.0
        )
        assert dist < TABLE_CONTOUR_ERROR_R0


RENDERS = {
    # name: (sdt-synth options, G0, Gamma mN/m, rpm): two optical models
    "T1": (["--format", "avi"], 8.3, 30.0, 12000),
    "T2": (
        [
            "--format",
            "tiff",
            "--bit-depth",
            "16",
            "--psf-sigma-um",
            "4",
            "--no-R0",
            "--binning",
            "2",
        ],
        16.0,
        25.0,
        12000,
    ),
}


@pytest.mark.parametrize(
    "name",
    [pytest.param("T1", marks=pytest.mark.slow), "T2"],  # full frames take ~40 s
)
def test_single_speed_render_through_sdt_analyze(tmp_path, name):
    from sdt_pipeline.cli.analyze import main as analyze
    from sdt_pipeline.cli.synth import main as synth

    opts, G0, Gamma, rpm = RENDERS[name]
    video = tmp_path / "video"
    assert (
        synth(
            [
                str(video),
                "--name",
                name,
                "--G0-Pa",
                str(G0),
                "--Gamma-mN-m",
                str(Gamma),
                "--R0-um",
                "800",
                "--rpm",
                str(rpm),
                "--frames",
                "3",
                "--transient",
                "0",
                "--source",
                "table",
                "--seed",
                "5",
                *opts,
            ]
        )
        == 0
    )
    out = tmp_path / "out"
    analyze(
        [
            str(video),
            "--out",
            str(out),
            "--method",
            "contour",
            "--no-fem",
            "--overlays",
            "none",
            "--quiet",
        ]
    )
    res = json.loads((out / name / "fit.json").read_text())
    assert res["status"].startswith("fitted") and res["method"] == "contour"
    assert abs(res["G0_Pa"] / G0 - 1) < 0.05 and abs(res["Gamma_mN_m"] / Gamma - 1) < 0.10
    assert abs(res["G0_Pa"] - G0) < 2.5 * res["G0_err_Pa"]
    assert abs(res["Gamma_mN_m"] - Gamma) < 2.5 * res["Gamma_err_mN_m"]
    assert (out / name / "contour_edges.npz").is_file()
    # the model named is the one fitted: the table's contours, not the d model a(β)√α + b(β)
    (solver_column,) = pd.read_csv(out / "summary.csv")["solver"]
    assert res["solver"]["model"] == "FE model table's contours"
    assert solver_column.startswith("FE table contours"), solver_column
    assert f"<th>model</th><td>{html.escape(solver_column)}</td>" in (
        out / name / "report.html"
    ).read_text(encoding="utf-8")


def test_G0_per_time_window_follows_a_setting_gel():
    from sdt_pipeline.fit.contour_windows import fit_windows

    rng = np.random.default_rng(4)
    omega = 1256.6  # Gamma fixed at 30 mN/m, G0 rising
    G0s = (8.0, 8.0, 9.0, 9.0, 10.0, 10.0)  # two frames each: 3 windows of 4
    parts = [speed(omega, G0, 30e-3 / (G0 * R0_UM * 1e-6), rng=rng, frames=2) for G0 in G0s]
    joined = SpeedOutlines(
        "run",
        omega,
        tuple(p for s in parts for p in s.points_px_rc),
        np.concatenate([s.poses for s in parts]),
        parts[0].aspect_ratio,
    )
    table = fit_windows(
        joined,
        range(12),
        source=TABLE,
        fps=2.0,
        window=4,
        pixel_size_um=PX_UM,
        refractive_index=N,
        R0_m=790e-6,
        delta_rho_kg_m3=DRHO,
    )
    assert list(table["n_frames"]) == [4, 4, 4] and list(table["t_s"]) == [0.75, 2.75, 4.75]
    for G0, row in zip((8.0, 9.0, 10.0), table.itertuples(), strict=True):
        # the error holds the edge's varying offset (its 0.15 px floor): about 2 %
        assert abs(row.G0_Pa - G0) < 3 * row.G0_err_Pa and row.G0_err_Pa / G0 < 0.03
        assert abs(row.Gamma_mN_m - 30.0) < 3 * row.Gamma_err_mN_m


def test_the_laws_untold_reason_is_the_rule_that_applied():
    """``--law auto`` at one speed once said "its shape misfit exceeds 0.04 px" where the
    misfit was 0.0146 px and the rule that stopped it was the misfit gain (< 0.02 px)."""
    from types import SimpleNamespace

    from sdt_pipeline.fit.contour_laws import laws_untold_why, shape_tells_laws

    def cand(law, misfit, rss, n):
        fit = SimpleNamespace(misfit_px=np.array([misfit]), rss_px2=rss)
        return SimpleNamespace(law=law, fit=fit, n_aic=n)

    small_gain = [cand("neo-hookean", 0.0146, 10.0, 3), cand("mooney-rivlin", 0.0049, 8.0, 4)]
    why = laws_untold_why(small_gain)
    assert "0.0097 px only" in why and "0.02 px" in why and "exceeds" not in why
    assert not shape_tells_laws(small_gain)
    pattern = [cand("neo-hookean", 0.09, 10.0, 3), cand("mooney-rivlin", 0.06, 8.0, 4)]
    assert "0.06 px exceeds 0.04 px" in laws_untold_why(pattern)
    told = [cand("neo-hookean", 0.03, 10.0, 3), cand("mooney-rivlin", 0.005, 8.0, 4)]
    assert laws_untold_why(told) == "" and shape_tells_laws(told)
