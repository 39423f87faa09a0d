"""The HTML report and its figures, on a measurement table and model curves made here."""

from __future__ import annotations

import base64
import dataclasses
import io
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread
from matplotlib.layout_engine import ConstrainedLayoutEngine

from sdt_pipeline.config import Experiment, Optics, Sample
from sdt_pipeline.figures import default_style, figure_formats, figure_png
from sdt_pipeline.measure import BeadR0
from sdt_pipeline.report import BeadReport, bead_figures, fit_details, fit_headline, render_html
from sdt_pipeline.report_plots import (
    ModelCurves,
    plot_aspect_ratio,
    plot_collapse,
    plot_offset_R0,
)

A_SLOPE, B_OFFSET = 0.004, -0.8  # a made-up linear model d = A omega + B


def _measurements() -> pd.DataFrame:
    rpm = np.array([6000.0, 9000.0, 12000.0, 15000.0])
    omega = 2 * np.pi * rpm / 60
    d = A_SLOPE * omega + B_OFFSET + np.array([0.02, -0.01, 0.015, -0.02])
    return pd.DataFrame(
        {
            "rpm": rpm,
            "omega_rad_s": omega,
            "aspect_ratio": d,
            "aspect_ratio_err": np.full(4, 0.03),
            "d_max_um": 1500.0 * d ** (2 / 3),
            "d_min_um": 1500.0 * d ** (-1 / 3),
            "R0_um": [750.0, 751.0, 749.5, 750.5],
            "R0_err_um": np.full(4, 2.0),
            "offset_um": [3.0, 1.5, 0.9, 0.6],
            "delta0_um": 0.47 * 9.81 / omega**2 * 1e6,
            "n_frames": [20, 20, 20, 20],
            "flags": ["", "", "", "unsteady"],
        }
    )


def _model(m: pd.DataFrame) -> ModelCurves:
    grid = np.linspace(500, 1700, 50)
    at = A_SLOPE * m["omega_rad_s"].to_numpy() + B_OFFSET
    return ModelCurves(
        omega_rad_s=grid,
        aspect_ratio=A_SLOPE * grid + B_OFFSET,
        aspect_ratio_at_data=at,
        collapse_at_data=at,
        collapse_curve_x=A_SLOPE * grid + B_OFFSET,
        collapse_curve_d=A_SLOPE * grid + B_OFFSET,
        label="model (test)",
        R0_um=750.0,
    )


def _texts(fig) -> str:
    parts = [fig.texts and t.get_text() for t in fig.texts]
    for ax in fig.axes:
        parts += [ax.get_xlabel(), ax.get_ylabel(), ax.get_title()]
        legend = ax.get_legend()
        if legend is not None:
            parts += [t.get_text() for t in legend.get_texts()]
    return " | ".join(p for p in parts if p)


def test_figures_have_labelled_axes_with_units():
    m = _measurements()
    model = _model(m)
    d_fig = plot_aspect_ratio(m, model)
    text = _texts(d_fig)
    assert "(rad/s)" in text and "d_{fit}" in text and "model (test)" in text
    assert "flagged" in text  # the 15000 rpm row is flagged: drawn apart
    assert "a(\\beta)" in _texts(plot_collapse(m, model))
    offset_text = _texts(plot_offset_R0(m, model))
    assert "(µm)" in offset_text and "delta_0" in offset_text and "750.0 µm" in offset_text
    for fig in (d_fig, plot_collapse(m, model), plot_offset_R0(m, None)):
        image = imread(io.BytesIO(figure_png(fig)))
        assert image.shape[0] > 300 and image.shape[1] > 400


def test_each_format_drawn_once_with_the_first_drawings_layout():
    # the PNG is drawn first with the constrained layout (the same bytes as figure_png), the
    # other formats keep its positions: the labels stay inside every picture
    m = _measurements()
    fig = plot_aspect_ratio(m, _model(m))
    with default_style():
        got = figure_formats(fig, ("svg", "png", "svg"))
        boxes = [ax.get_position().bounds for ax in fig.axes]
        assert got["png"] == figure_png(plot_aspect_ratio(m, _model(m)))
    assert list(got) == ["png", "svg"] and got["svg"].lstrip().startswith(b"<?xml")
    assert not isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine)  # laid out once
    assert boxes[0] != (0.125, 0.11, 0.775, 0.77)  # the layout's, not matplotlib's default
    assert all(0 < x0 < x0 + w < 1 and 0 < y0 < y0 + h < 1 for x0, y0, w, h in boxes)


def test_residuals_are_data_minus_model():
    m = _measurements()
    fig = plot_aspect_ratio(m, _model(m))
    residual_axes = fig.axes[1]
    # the data markers of each errorbar call are Line2D objects of the residual axes
    ys = np.concatenate([np.asarray(line.get_ydata(), float) for line in residual_axes.get_lines()])
    expected = m["aspect_ratio"] - (A_SLOPE * m["omega_rad_s"] + B_OFFSET)
    for value in expected:
        assert np.isclose(ys, value, atol=1e-12).any()


def test_report_is_self_contained_and_complete():
    m = _measurements()
    overlay = figure_png(plot_offset_R0(m, None))
    page = render_html(
        BeadReport(
            bead="B1",
            status="fitted",
            headline=(("G0", "12.3 ± 0.4 Pa"), ("Γ", "31 ± 3 mN/m")),
            details=(("R0", "750 µm"),),
            warnings=("skipped B1_bad.avi: <truncated>",),
            measurements=m,
            model=_model(m),
            overlays=(("B1_9000rpm", overlay),),
            fit_text="chi2 < 1 & all fine",
            footer="sdt-pipeline test",
        )
    )
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    assert "12.3 ± 0.4 Pa" in page and "31 ± 3 mN/m" in page
    assert "&lt;truncated&gt;" in page  # user text is escaped
    sources = re.findall(r'src="([^"]*)"', page)
    assert len(sources) == 4  # d(ω), collapse, offset/R0, one overlay
    for src in sources:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:4] == b"\x89PNG"
    assert "http://" not in page and "https://" not in page
    assert "unsteady" in page and "B1_9000rpm" in page
    assert "<pre>chi2 &lt; 1 &amp; all fine</pre>" in page


def test_errors_in_the_table_have_two_significant_digits():
    m = _measurements()
    m["R0_err_um"] = [0.02, 0.0234, 2.0, 123.4]
    m["aspect_ratio_err"] = [0.0996, 0.0031, 0.0, 1.5e-4]
    page = render_html(BeadReport(bead="B1", status="fitted", measurements=m))
    rows = re.findall(r"<tr>(<td>.*?</td>)</tr>", page)
    cells = [re.findall(r"<td>(.*?)</td>", row) for row in rows]
    columns = re.findall(r'<th title="(\w+)">', page.split('<table class="data">')[1])
    r0_err = [row[columns.index("R0_err_um")] for row in cells]
    d_err = [row[columns.index("aspect_ratio_err")] for row in cells]
    assert r0_err == ["0.020", "0.023", "2.0", "120"]
    assert d_err == ["0.10", "0.0031", "0", "0.00015"]
    # each value to the decimal place of its error (no error: four significant digits)
    r0 = [row[columns.index("R0_um")] for row in cells]
    d = [row[columns.index("aspect_ratio")] for row in cells]
    assert r0 == ["750.000", "751.000", "749.5", "750"]
    assert d[0] == f"{m['aspect_ratio'][0]:.2f}" and d[2] == f"{m['aspect_ratio'][2]:.4g}"


def test_failed_bead_report_without_data():
    page = render_html(BeadReport(bead="B2", status="failed", headline=(("error", "bad toml"),)))
    assert "failed" in page and "bad toml" in page and "<img" not in page


def test_missing_columns_are_refused():
    with pytest.raises(ValueError, match="offset_um"):
        plot_offset_R0(_measurements().drop(columns="offset_um"), None)


def test_report_ignores_the_users_matplotlib_style():
    import matplotlib

    m = _measurements()
    report = BeadReport(bead="B1", status="fitted", measurements=m, model=_model(m))
    plain = render_html(report)
    with matplotlib.rc_context({"lines.linewidth": 7.0, "font.size": 30.0, "axes.grid": True}):
        styled = render_html(report)
    assert styled == plain


def _fit_result(**fields) -> SimpleNamespace:
    """The attributes of a FitResult that the headline and details read."""
    values = {
        "G0_Pa": 12.34,
        "G0_err_Pa": 0.41,
        "G0_stat_err_Pa": 0.3,
        "G0_sys_err_Pa": 0.28,
        "Gamma_mN_m": 31.2,
        "Gamma_err_mN_m": 3.1,
        "Gamma_stat_err_N_m": 2e-3,
        "Gamma_sys_err_N_m": 2.4e-3,
        "beta": 3.3,
        "beta_err": 0.21,
        "correlation": 0.5,
        "method": "forward",
        "coefficients": "fe",
        "R0_err_m": 2e-6,
        "n_used": 4,
        "n_points": 5,
        "chi2": 3.0,
        "dof": 2,
        "reduced_chi2": 1.5,
    }
    return SimpleNamespace(**(values | fields))


def test_fit_headline_and_details():
    parts = "rpm 1 %: G0 2 %, Γ 2 % (share 50 %, 40 %)"
    result = _fit_result(systematic_text=lambda: parts)
    assert fit_headline(result) == (
        ("G0", "12.34 ± 0.41 Pa"),
        ("Γ", "31.2 ± 3.1 mN/m"),
        ("β = Γ/(G0 R0)", "3.30 ± 0.21"),
    )
    experiment = Experiment(
        optics=Optics(pixel_size_um=2.3, refractive_index=1.299),
        sample=Sample(rho_bead_kg_m3=997.0, rho_fluid_kg_m3=1900.0),
        sources=(Path("a/experiment.toml"),),
    )
    omega = 2 * math.pi * 6000 / 60
    r0 = BeadR0(750.0, 2.0, "volume", 0.004, 4, omega)
    details = dict(
        fit_details(result, r0=r0, R0_source="volume", experiment=experiment, model="FE table")
    )
    assert details["R0"] == "750.0 ± 2.0 µm (volume)"
    assert details["optics"] == (
        "pixel size 2.3 µm/px (error not given), refractive index 1.299 (error not given), "
        "axis auto"
    )
    assert details["volume check"] == "R0 from the volume varies by 0.4 % across the rpms"
    assert details["buoyancy"] == "negligible above ω = 628 rad/s (6000 rpm)"
    assert details["model"] == "FE table" and details["points used"] == "4 of 5"
    assert details["settings"] == str(Path("a/experiment.toml"))
    assert details["systematic parts"] == parts
    assert details["rpm accuracy"] == "1 % ([instrument] rpm_rel_err)"
    unmeasured = dataclasses.replace(r0, spread_rel=math.nan)
    details = dict(
        fit_details(result, r0=unmeasured, R0_source="x", experiment=experiment, model="m")
    )
    assert details["volume check"] == "R0 from the volume not measured"


def test_notes_apart_from_warnings_with_a_legend_of_the_flags():
    m = _measurements()
    m.loc[0, "flags"] = "buoyancy;no_axis"
    page = render_html(
        BeadReport(
            bead="B1",
            status="fitted",
            warnings=("12000 rpm: flagged offset_large",),
            notes=("6000 rpm: flagged buoyancy, no_axis",),
            measurements=m,
        )
    )
    warnings = page.split("<h2>Warnings</h2>")[1].split("</ul>")[0]
    notes = page.split("<h2>Notes</h2>")[1].split("</ul>")[0]
    assert "offset_large" in warnings and "buoyancy" not in warnings
    assert "buoyancy" in notes
    legend = page.split('<dl class="legend">')[1].split("</dl>")[0]
    for word, meaning in (
        ("buoyancy", "negligible"),
        ("no_axis", "capillary walls"),
        ("offset_large", "large against the width"),
    ):
        assert f"<dt>{word}</dt>" in legend and meaning in legend
    assert "unsteady" not in legend  # a word flags.py does not know has no meaning to show


def test_figures_by_stable_name_with_rpm_beside_omega():
    m = _measurements()
    figures = bead_figures(BeadReport(bead="B1", status="fitted", measurements=m, model=_model(m)))
    assert list(figures) == ["aspect_ratio", "collapse", "offset_R0"]
    for name in ("aspect_ratio", "offset_R0"):
        top = [a for ax in figures[name].axes for a in ax.child_axes]
        assert any(a.get_xlabel() == "rotation speed (rpm)" for a in top), name
        # the top axis reads rpm where the bottom reads rad/s
        ax = next(ax for ax in figures[name].axes if ax.child_axes)
        forward = ax.child_axes[0]._functions[0]
        assert forward(2 * math.pi * 100 / 60) == pytest.approx(100.0)
    assert bead_figures(BeadReport(bead="B1", status="failed")) == {}
