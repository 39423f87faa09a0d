"""Figures and the self-contained HTML report of one bead.

Everything here is a pure function of plain data (a :class:`BeadReport`): the figures are drawn
with matplotlib's object-oriented API (no global state, Agg backend), embedded as base64 PNG in
one HTML file that needs nothing else to be read, mailed or archived.

The per-rpm table follows ``measure.aggregate_recordings``: ``rpm, omega_rad_s, aspect_ratio,
aspect_ratio_err, R0_um, offset_um, flags`` and, when present, ``R0_err_um``, ``delta0_um`` and a
boolean ``used_in_fit``.
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from sdt_pipeline import __version__, flags
from sdt_pipeline.physics import rpm_from_omega

if TYPE_CHECKING:
    # Only the types: this module draws plain data and needs neither the fit nor the
    # measurement code at run time; matplotlib (slow to import) is imported where a figure
    # is drawn.
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from sdt_pipeline.config import Experiment
    from sdt_pipeline.fit import FitResult
    from sdt_pipeline.measure import BeadR0

FIGURE_DPI = 110
# Small print at the bottom of every report.
FOOTER = (
    f"sdt-pipeline {__version__}. Method of A. Carbonaro et al., Spinning elastic beads: a route "
    "for simultaneous measurements of shear modulus and interfacial energy of soft materials."
)
REQUIRED_COLUMNS = ("rpm", "omega_rad_s", "aspect_ratio", "aspect_ratio_err", "R0_um", "offset_um")


@dataclass(frozen=True)
class ModelCurves:
    """The fitted model, evaluated for the plots.

    Attributes
    ----------
    omega_rad_s, aspect_ratio : ndarray
        A dense curve d(ω) of the fitted model, rad/s and dimensionless.
    aspect_ratio_at_data : ndarray
        The model at each row of the measurements (for the residuals).
    collapse_at_data : ndarray
        ``a(β) sqrt(α) + b(β)`` at each row of the measurements, at the fitted G0 and Γ.
    collapse_curve_x, collapse_curve_d : ndarray
        The model curve in the same coordinates: ``a sqrt(α) + b`` and d.
    label : str
        Legend text of the model (method and solver).
    R0_um : float
        Radius used in the fit, µm (drawn on the R0 plot).
    """

    omega_rad_s: np.ndarray
    aspect_ratio: np.ndarray
    aspect_ratio_at_data: np.ndarray
    collapse_at_data: np.ndarray
    collapse_curve_x: np.ndarray
    collapse_curve_d: np.ndarray
    label: str
    R0_um: float


@dataclass(frozen=True)
class LawCurve:
    """One strain-energy law's fitted curve d(ω) (``law="auto"``), for the laws' figure:
    ``label`` (law, parameter, ΔAIC), the dense curve, the model at the data, ``chosen``."""

    label: str
    omega_rad_s: np.ndarray
    aspect_ratio: np.ndarray
    aspect_ratio_at_data: np.ndarray
    chosen: bool


@dataclass(frozen=True)
class BeadReport:
    """What the report of one bead shows.

    Attributes
    ----------
    bead : str
        Name of the bead (its folder).
    status : str
        ``"fitted"``, ``"fitted_with_warnings"``, ``"failed"`` or ``"skipped"`` (see
        :mod:`sdt_pipeline.pipeline.status`).
    status_notes : sequence of str
        The warnings that change what the numbers are worth, in a few words each (shown with
        the status).
    headline : sequence of (str, str)
        The results in large type, e.g. ``("G0", "12.3 ± 0.4 Pa")``.
    details : sequence of (str, str)
        Inputs and settings (R0, densities, method, solver, version...).
    warnings : sequence of str
        Warnings of the fit, skipped recordings, flagged rotation speeds.
    measurements : DataFrame or None
        The per-rpm table (see the module docstring); ``None`` when nothing was measured.
    model : ModelCurves or None
        The fitted model; ``None`` when the fit failed.
    overlays : sequence of (str, bytes)
        (recording name, PNG content) pairs.
    fit_text : str
        The fit's plain-text report (``FitResult.report()``), shown folded.
    footer : str
        Small print at the bottom (package version, how to cite).
    law_curves : sequence of LawCurve
        Every law's fit when the laws were compared (``law="auto"``), with ``law_verdict``
        (the comparison in words).
    frames : DataFrame or None
        The frame table; a run's is drawn on one time axis (:mod:`sdt_pipeline.report_run`).
    """

    bead: str
    status: str
    status_notes: Sequence[str] = ()
    headline: Sequence[tuple[str, str]] = ()
    details: Sequence[tuple[str, str]] = ()
    warnings: Sequence[str] = ()
    measurements: pd.DataFrame | None = None
    model: ModelCurves | None = None
    overlays: Sequence[tuple[str, bytes]] = field(default_factory=tuple)
    fit_text: str = ""
    footer: str = ""
    law_curves: Sequence[LawCurve] = ()
    law_verdict: str = ""
    frames: pd.DataFrame | None = None


def _figure(width_in: float, height_in: float) -> Figure:
    import matplotlib  # lazy: see the TYPE_CHECKING imports above

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    # constrained layout keeps long tick labels and axis labels inside the picture
    return Figure(figsize=(width_in, height_in), dpi=FIGURE_DPI, layout="constrained")


def default_style() -> AbstractContextManager:
    """Context manager: matplotlib's default style, so a user's matplotlibrc (fonts, usetex...)
    neither changes nor breaks the report's figures; figures must be drawn inside it."""
    import matplotlib.style  # lazy: see the TYPE_CHECKING imports above

    return matplotlib.style.context("default")


def figure_png(fig: Figure) -> bytes:
    """PNG content of a matplotlib figure (no timestamp metadata, so reruns are identical)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", metadata={"Software": None})
    return buffer.getvalue()


def _check_measurements(measurements: pd.DataFrame) -> None:
    missing = [c for c in REQUIRED_COLUMNS if c not in measurements.columns]
    if missing:
        raise ValueError(f"measurements table lacks columns {missing}")


def _used_mask(measurements: pd.DataFrame) -> np.ndarray:
    """Rows drawn as fitted: ``used_in_fit``, else those without a flag."""
    if "used_in_fit" in measurements.columns:
        return measurements["used_in_fit"].to_numpy(dtype=bool)
    if "flags" not in measurements.columns:
        return np.ones(len(measurements), dtype=bool)
    return np.array([not flags.split(cell) for cell in measurements["flags"]], dtype=bool)


def _data_points(ax, x, y, err, used, *, legend: bool) -> None:
    """Per-rpm points with error bars: used in the fit solid, the others open."""
    labels = ("measured", "flagged / not fitted") if legend else (None, None)
    ax.errorbar(x[used], y[used], yerr=err[used], fmt="o", color="C0", capsize=3, label=labels[0])
    if (~used).any():
        ax.errorbar(
            x[~used],
            y[~used],
            yerr=err[~used],
            fmt="o",
            mfc="none",
            color="C3",
            capsize=3,
            label=labels[1],
        )


@dataclass(frozen=True)
class _DataPanels:
    """d against ω above, its residuals below (a shared ω axis), with the measured points."""

    fig: Figure
    ax: Axes
    res_ax: Axes
    omega: np.ndarray
    d: np.ndarray
    err: np.ndarray
    used: np.ndarray


def _data_panels(measurements: pd.DataFrame, *, residual_height: float) -> _DataPanels:
    _check_measurements(measurements)
    used = _used_mask(measurements)
    omega = measurements["omega_rad_s"].to_numpy(float)
    d = measurements["aspect_ratio"].to_numpy(float)
    err = measurements["aspect_ratio_err"].to_numpy(float)
    fig = _figure(6.4, 5.2)
    grid = fig.add_gridspec(2, 1, height_ratios=(3, residual_height))
    ax = fig.add_subplot(grid[0])
    res_ax = fig.add_subplot(grid[1], sharex=ax)
    _data_points(ax, omega, d, err, used, legend=True)
    return _DataPanels(fig, ax, res_ax, omega, d, err, used)


def _finish_panels(panels: _DataPanels, *, legend_size: float, residual_label: str) -> Figure:
    ax, res_ax = panels.ax, panels.res_ax
    ax.set_ylabel(r"$d = d_{max}/d_{min}$ (–)")
    ax.legend(fontsize=legend_size, loc="upper left")
    ax.grid(alpha=0.3)
    ax.tick_params(labelbottom=False)
    res_ax.set_xlabel(r"angular velocity $\omega$ (rad/s)")
    res_ax.set_ylabel(residual_label)
    res_ax.grid(alpha=0.3)
    return panels.fig


def plot_aspect_ratio(measurements: pd.DataFrame, model: ModelCurves | None) -> Figure:
    """d = d_max/d_min against ω with the fitted model, and the residuals below.

    Rows not used in the fit (``used_in_fit`` false, or flagged) are drawn as open symbols.
    """
    p = _data_panels(measurements, residual_height=1.2)
    if model is not None:
        p.ax.plot(model.omega_rad_s, model.aspect_ratio, color="k", lw=1.3, label=model.label)
        residual = p.d - model.aspect_ratio_at_data
        p.res_ax.axhline(0.0, color="k", lw=0.8)
        _data_points(p.res_ax, p.omega, residual, p.err, p.used, legend=False)
    else:
        p.res_ax.text(0.5, 0.5, "no fit", transform=p.res_ax.transAxes, ha="center", va="center")
    return _finish_panels(p, legend_size=8, residual_label=r"$d - d_{fit}$ (–)")


def plot_laws(measurements: pd.DataFrame, curves: Sequence[LawCurve]) -> Figure:
    """d against ω with every law's fitted curve, and each law's residuals below (the chosen
    law solid, the others dashed)."""
    p = _data_panels(measurements, residual_height=1.6)
    p.res_ax.axhline(0.0, color="k", lw=0.8)
    for k, curve in enumerate(curves):
        style = {"color": f"C{k + 1}", "lw": 1.6 if curve.chosen else 1.1}
        style["ls"] = "-" if curve.chosen else "--"
        p.ax.plot(curve.omega_rad_s, curve.aspect_ratio, label=curve.label, **style)
        p.res_ax.plot(p.omega, p.d - curve.aspect_ratio_at_data, marker="o", ms=3, **style)
    return _finish_panels(p, legend_size=7, residual_label=r"$d - d_{law}$ (–)")


def plot_collapse(measurements: pd.DataFrame, model: ModelCurves) -> Figure:
    """d against ``a(β) sqrt(α) + b(β)`` at the fitted G0, Γ (the paper's Figs. 5 and 8)."""
    _check_measurements(measurements)
    used = _used_mask(measurements)
    x = np.asarray(model.collapse_at_data, dtype=float)
    d = measurements["aspect_ratio"].to_numpy(float)
    err = measurements["aspect_ratio_err"].to_numpy(float)
    fig = _figure(5.2, 4.4)
    ax = fig.add_subplot()
    finite = np.concatenate([x[np.isfinite(x)], d[np.isfinite(d)], model.collapse_curve_x])
    lo, hi = float(np.nanmin(finite)), float(np.nanmax(finite))
    pad = 0.05 * (hi - lo if hi > lo else 1.0)
    ax.plot(
        [lo - pad, hi + pad],
        [lo - pad, hi + pad],
        color="0.6",
        lw=1,
        ls="--",
        label=r"$d = a\sqrt{\alpha}+b$",
    )
    ax.plot(model.collapse_curve_x, model.collapse_curve_d, color="k", lw=1.3, label=model.label)
    _data_points(ax, x, d, err, used, legend=True)
    ax.set_xlabel(r"$a(\beta)\sqrt{\alpha} + b(\beta)$ (–)")
    ax.set_ylabel(r"$d = d_{max}/d_{min}$ (–)")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    return fig


def plot_offset_R0(measurements: pd.DataFrame, model: ModelCurves | None) -> Figure:
    """Off-axis offset (with the buoyancy bound δ0 when known) and R0 against ω."""
    _check_measurements(measurements)
    omega = measurements["omega_rad_s"].to_numpy(float)
    fig = _figure(6.4, 5.0)
    ax_off, ax_r0 = fig.subplots(2, 1, sharex=True)
    ax_off.plot(
        omega,
        measurements["offset_um"].to_numpy(float),
        "o",
        color="C0",
        label="measured offset (true, ÷n)",
    )
    if "delta0_um" in measurements.columns:
        ax_off.plot(
            omega,
            measurements["delta0_um"].to_numpy(float),
            "s--",
            color="C1",
            mfc="none",
            label=r"buoyancy bound $\delta_0$",
        )
    ax_off.set_ylabel("offset from axis (µm)")
    ax_off.legend(fontsize=8)
    ax_off.grid(alpha=0.3)
    r0 = measurements["R0_um"].to_numpy(float)
    r0_err = (
        measurements["R0_err_um"].to_numpy(float)
        if "R0_err_um" in measurements.columns
        else np.zeros_like(r0)
    )
    ax_r0.errorbar(
        omega, r0, yerr=r0_err, fmt="o", color="C0", capsize=3, label="volume-equivalent radius"
    )
    if model is not None and np.isfinite(model.R0_um):
        ax_r0.axhline(
            model.R0_um, color="k", lw=1, ls="--", label=f"R0 in fit = {model.R0_um:.1f} µm"
        )
    ax_r0.set_xlabel(r"angular velocity $\omega$ (rad/s)")
    ax_r0.set_ylabel(r"$R_0$ (µm)")
    ax_r0.ticklabel_format(axis="y", useOffset=False)  # absolute µm, not "+7.3e2"
    ax_r0.legend(fontsize=8)
    ax_r0.grid(alpha=0.3)
    return fig


def fit_headline(result: FitResult) -> tuple[tuple[str, str], ...]:
    """The results of a fit in large type: G0, Γ and β with their errors (and the law, unless
    it is the default neo-Hookean)."""
    rows = (
        ("G0", f"{result.G0_Pa:.4g} ± {result.G0_err_Pa:.2g} Pa"),
        ("Γ", f"{result.Gamma_mN_m:.4g} ± {result.Gamma_err_mN_m:.2g} mN/m"),
        ("β = Γ/(G0 R0)", f"{result.beta:.3g} ± {result.beta_err:.2g}"),
    )
    law = getattr(result, "law", "neo-hookean")  # a result of before the laws has none
    if law == "neo-hookean" and getattr(result, "law_comparison", None) is None:
        return rows
    params = ", ".join(
        f"{k} = {v:.4g}"
        + (f" ± {result.law_params_err[k]:.2g}" if math.isfinite(result.law_params_err[k]) else "")
        for k, v in result.law_params.items()
    )
    return (*rows, ("law", law + (f": {params}" if params else "")))


def fit_details(
    result: FitResult, *, r0: BeadR0, R0_source: str, experiment: Experiment, model: str
) -> tuple[tuple[str, str], ...]:
    """The inputs and settings of a fit, as the report's details table.

    Parameters
    ----------
    result : fit.FitResult
    r0 : measure.BeadR0
        The bead's radius as fitted, its volume check and buoyancy speed.
    R0_source : str
        Where the radius comes from, as a phrase.
    experiment : config.Experiment
        The bead's settings.
    model : str
        The forward model's short name.
    """
    sample, optics = experiment.sample, experiment.optics
    omega_buoyancy = r0.omega_buoyancy_rad_s
    return (
        ("G0 errors", f"stat {result.G0_stat_err_Pa:.2g} Pa, sys {result.G0_sys_err_Pa:.2g} Pa"),
        (
            "Γ errors",
            f"stat {1e3 * result.Gamma_stat_err_N_m:.2g} mN/m, "
            f"sys {1e3 * result.Gamma_sys_err_N_m:.2g} mN/m",
        ),
        ("correlation(G0, Γ)", f"{result.correlation:+.3f} (statistical)"),
        ("method", f"{result.method} ({result.coefficients})"),
        ("model", model),
        ("R0", f"{r0.R0_um:.1f} ± {1e6 * result.R0_err_m:.2g} µm ({R0_source})"),
        (
            "volume check",
            f"R0 from the volume varies by {100 * r0.spread_rel:.2g} % across the rpms"
            if math.isfinite(r0.spread_rel)
            else "R0 from the volume not measured",
        ),
        (
            "buoyancy",
            f"negligible above ω = {omega_buoyancy:.0f} rad/s "
            f"({float(rpm_from_omega(omega_buoyancy)):.0f} rpm)",
        ),
        ("ρ bead, ρ fluid", f"{sample.rho_bead_kg_m3:g}, {sample.rho_fluid_kg_m3:g} kg/m³"),
        (
            "optics",
            f"{optics.pixel_size_um:g} µm/px, n = {optics.refractive_index:g}, axis {optics.axis}",
        ),
        ("points used", f"{result.n_used} of {result.n_points}"),
        ("χ²/dof", f"{result.chi2:.3g} / {result.dof} = {result.reduced_chi2:.3g}"),
        ("settings", ", ".join(str(p) for p in experiment.sources)),
        ("sdt-pipeline", __version__),
    )


def _img(png: bytes, alt: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _rows(pairs: Sequence[tuple[str, str]]) -> str:
    return "\n".join(
        f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>" for k, v in pairs
    )


# Significant digits of the errors in the measurements table.
ERROR_DIGITS = 2


def _significant(value: float, digits: int = ERROR_DIGITS) -> str:
    """``value`` to ``digits`` significant digits in plain notation (0.020, 2.0, 120)."""
    if value == 0 or not np.isfinite(value):
        return f"{value:g}"
    rounded = float(f"{value:.{digits - 1}e}")  # rounding first: 0.0996 -> 0.10, not 0.100
    decimals = max(digits - 1 - int(np.floor(np.log10(abs(rounded)))), 0)
    return f"{rounded:.{decimals}f}"


def _measurements_table(measurements: pd.DataFrame) -> str:
    formats = {
        "rpm": "{:.0f}".format,
        "omega_rad_s": "{:.1f}".format,
        "aspect_ratio": "{:.4f}".format,
        "aspect_ratio_err": _significant,
        "d_max_um": "{:.1f}".format,
        "d_min_um": "{:.1f}".format,
        "R0_um": "{:.1f}".format,
        "R0_err_um": _significant,
        "offset_um": "{:.2f}".format,
        "delta0_um": "{:.2f}".format,
        "n_frames": "{:.0f}".format,
    }
    columns = [c for c in (*formats, "flags") if c in measurements.columns]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = []
    for _, row in measurements.iterrows():
        cells = []
        for c in columns:
            value = row[c]
            if c in formats and pd.notna(value):
                text = formats[c](float(value))
            else:
                text = "" if pd.isna(value) else str(value)
            cells.append(f"<td>{html.escape(text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f'<table class="data"><tr>{head}</tr>{"".join(body)}</table>'


# Colours of the statuses beyond those of _CSS (inline, so that the pages of fitted and failed
# beads stay as they were).
_STATUS_STYLE = {"fitted_with_warnings": "color: #9a6700", "skipped": "color: #555"}

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 1.5em auto; color: #222;
       padding: 0 1em; }
h1 { margin-bottom: 0.2em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
.status-fitted { color: #1a7f37; } .status-failed { color: #b42318; }
table.headline td { font-size: 1.5em; padding: 0.2em 1em 0.2em 0.3em; }
table.headline th { text-align: left; font-size: 1.2em; padding-right: 0.5em; }
table.details th { text-align: left; padding-right: 1em; font-weight: normal; color: #555; }
.scroll { overflow-x: auto; }
table.data { border-collapse: collapse; font-size: 0.85em; }
table.data td, table.data th { border: 1px solid #ddd; padding: 0.2em 0.5em; text-align: right; }
ul.warnings li { color: #9a6700; }
img { max-width: 100%; height: auto; }
.figs { display: flex; flex-wrap: wrap; gap: 1em; align-items: flex-start; }
.overlays { display: grid; grid-template-columns: repeat(auto-fill, minmax(480px, 1fr));
            gap: 1em; }
.overlay h3 { margin: 0.3em 0; font-size: 1em; }
footer { margin-top: 2em; font-size: 0.8em; color: #666; }
"""


def render_html(report: BeadReport) -> str:
    """The self-contained HTML report of one bead (figures embedded as base64 PNG).

    Parameters
    ----------
    report : BeadReport
        What to show.

    Returns
    -------
    str
        A complete HTML document.
    """
    with default_style():
        return _render_html(report)


def _status_line(report: BeadReport) -> str:
    """The status in words, and the warnings that set it."""
    status = html.escape(report.status)
    style = _STATUS_STYLE.get(report.status)
    if style is None:
        return f'<p class="status-{status}"><b>{status}</b></p>'
    notes = "; ".join(html.escape(n) for n in report.status_notes)
    words = html.escape(report.status.replace("_", " "))
    return (
        f'<p class="status-{status}" style="{style}"><b>{words}</b>'
        + (f": {notes}" if notes else "")
        + "</p>"
    )


def _render_html(report: BeadReport) -> str:
    title = f"SDT analysis of bead {report.bead}"
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        _status_line(report),
    ]
    if report.headline:
        parts.append(f'<table class="headline">{_rows(report.headline)}</table>')
    if report.warnings:
        items = "".join(f"<li>{html.escape(w)}</li>" for w in report.warnings)
        parts.append(f'<h2>Warnings</h2><ul class="warnings">{items}</ul>')
    if report.details:
        parts.append(
            f'<h2>Inputs and settings</h2><table class="details">{_rows(report.details)}</table>'
        )
    m = report.measurements
    if m is not None and len(m):
        parts.append("<h2>Aspect ratio against angular velocity</h2>")
        figs = [_img(figure_png(plot_aspect_ratio(m, report.model)), "d against omega")]
        if report.model is not None:
            figs.append(_img(figure_png(plot_collapse(m, report.model)), "collapse"))
        parts.append('<div class="figs">' + "".join(figs) + "</div>")
        if report.law_curves:
            parts.append("<h2>Elastic laws compared</h2>")
            parts.append(f"<p>{html.escape(report.law_verdict)}</p>")
            parts.append(_img(figure_png(plot_laws(m, report.law_curves)), "the laws' fits"))
        parts.append("<h2>Position and size checks</h2>")
        parts.append(
            _img(figure_png(plot_offset_R0(m, report.model)), "offset and R0 against omega")
        )
        from sdt_pipeline.report_run import run_section_html  # it imports this module

        parts.append(run_section_html(report.frames, m))
        parts.append("<h2>Measurements (one row per rotation speed)</h2>")
        parts.append('<div class="scroll">' + _measurements_table(m) + "</div>")
    if report.overlays:
        parts.append("<h2>Overlays</h2>")
        parts.append(
            "<p>A representative steady frame of each recording: detected contour (solid) and "
            "the finite-element shape at the fitted G0 and Γ (white, dash-dotted).</p>"
        )
        parts.append('<div class="overlays">')
        for name, png in report.overlays:
            parts.append(
                f'<div class="overlay"><h3>{html.escape(name)}</h3>{_img(png, name)}</div>'
            )
        parts.append("</div>")
    if report.fit_text:
        parts.append(
            "<details><summary>Fit details (text report)</summary>"
            f"<pre>{html.escape(report.fit_text)}</pre></details>"
        )
    if report.footer:
        parts.append(f"<footer>{html.escape(report.footer)}</footer>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
