"""The self-contained HTML report of one bead, and its figures by name.

Everything here is a pure function of plain data (a :class:`BeadReport`): the figures
(:mod:`sdt_pipeline.report_plots`) are embedded as base64 PNG in one HTML file that needs
nothing else to be read, mailed or archived; :func:`bead_figures` gives them by their stable
file names (``<bead>/figures/<name>.png``...). Numbers follow :mod:`sdt_pipeline.display`.
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import pandas as pd

from sdt_pipeline import __version__
from sdt_pipeline.display import significant, value_error
from sdt_pipeline.figures import default_style, figure_png
from sdt_pipeline.physics import rpm_from_omega
from sdt_pipeline.report_html import (
    img,
    measurements_table,
    opening_sections,
    page,
    rows,
)
from sdt_pipeline.report_plots import (
    LawCurve,
    ModelCurves,
    plot_aspect_ratio,
    plot_collapse,
    plot_laws,
    plot_offset_R0,
)
from sdt_pipeline.report_run import run_section_html

if TYPE_CHECKING:
    # Only the types: this module draws plain data and needs neither the fit nor the
    # measurement code at run time.
    from matplotlib.figure import Figure

    from sdt_pipeline.config import Experiment
    from sdt_pipeline.fit import FitResult
    from sdt_pipeline.measure import BeadR0

__all__ = [
    "BEAD_FIGURES",
    "FOOTER",
    "BeadReport",
    "bead_figure_names",
    "bead_figures",
    "fit_details",
    "fit_headline",
    "render_html",
]

# Small print at the bottom of every report.
FOOTER = (
    f"sdt-pipeline {__version__}. Method of A. Carbonaro et al., Spinning elastic beads: a route "
    "for simultaneous measurements of shear modulus and interfacial energy of soft materials."
)
#: The figures of a bead's report: file name (without extension) -> what it shows.
BEAD_FIGURES = {
    "aspect_ratio": "d against ω with the fitted model, residuals below",
    "collapse": "d against a(β)√α + b(β) at the fitted G0, Γ",
    "laws": "every elastic law's fit (when the laws were compared)",
    "offset_R0": "offset from the axis and R0 against ω",
    "G0_time": "G0 and Γ per time window against time (one speed, contour method)",
}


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
        The warnings that change what a number is worth (a speed left out, a flag that is not
        neutral, a fit warning...).
    notes : sequence of str
        Information that leaves the numbers as they are (a recording skipped, a neutral flag,
        an overlay not drawn...), shown apart from the warnings.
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
    windows : DataFrame or None
        G0(t), Γ(t) per time window (``contour_windows.csv``, :mod:`sdt_pipeline.report_contour`).
    """

    bead: str
    status: str
    status_notes: Sequence[str] = ()
    headline: Sequence[tuple[str, str]] = ()
    details: Sequence[tuple[str, str]] = ()
    warnings: Sequence[str] = ()
    notes: Sequence[str] = ()
    measurements: pd.DataFrame | None = None
    model: ModelCurves | None = None
    overlays: Sequence[tuple[str, bytes]] = field(default_factory=tuple)
    fit_text: str = ""
    footer: str = ""
    law_curves: Sequence[LawCurve] = ()
    law_verdict: str = ""
    frames: pd.DataFrame | None = None
    windows: pd.DataFrame | None = None


def fit_headline(result: FitResult) -> tuple[tuple[str, str], ...]:
    """The results of a fit in large type: G0, Γ and β with their errors (and the law, unless
    it is the default neo-Hookean)."""
    rows = (
        ("G0", value_error(result.G0_Pa, result.G0_err_Pa, "Pa")),
        ("Γ", value_error(result.Gamma_mN_m, result.Gamma_err_mN_m, "mN/m")),
        ("β = Γ/(G0 R0)", value_error(result.beta, result.beta_err)),
    )
    law = getattr(result, "law", "neo-hookean")  # a result of before the laws has none
    if law == "neo-hookean" and getattr(result, "law_comparison", None) is None:
        return rows
    params = ", ".join(
        f"{k} = {value_error(v, result.law_params_err[k], missing='fixed')}"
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
        (
            "G0 errors",
            f"statistical {significant(result.G0_stat_err_Pa)} Pa, "
            f"systematic {significant(result.G0_sys_err_Pa)} Pa",
        ),
        (
            "Γ errors",
            f"statistical {significant(1e3 * result.Gamma_stat_err_N_m)} mN/m, "
            f"systematic {significant(1e3 * result.Gamma_sys_err_N_m)} mN/m",
        ),
        ("systematic parts", result.systematic_text()),
        ("correlation(G0, Γ)", f"{result.correlation:+.3f} (statistical)"),
        ("method", f"{result.method} ({result.coefficients})"),
        ("model", model),
        ("R0", f"{value_error(r0.R0_um, 1e6 * result.R0_err_m, 'µm')} ({R0_source})"),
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
        (
            "ρ bead, ρ fluid",
            f"{sample.rho_bead_kg_m3:g}, {sample.rho_fluid_kg_m3:g} kg/m³ "
            f"(± {sample.rho_err_kg_m3:g} each)",
        ),
        (
            "optics",
            f"pixel size {value_error(optics.pixel_size_um, optics.pixel_size_err_um, 'µm/px')}, "
            f"refractive index {value_error(optics.refractive_index, optics.refractive_index_err)}"
            f", axis {optics.axis}",
        ),
        (
            "rpm accuracy",
            f"{100 * experiment.instrument.rpm_rel_err:g} % ([instrument] rpm_rel_err)",
        ),
        ("points used", f"{result.n_used} of {result.n_points}"),
        ("χ²/dof", f"{result.chi2:.3g} / {result.dof} = {result.reduced_chi2:.3g}"),
        ("settings", ", ".join(str(p) for p in experiment.sources)),
        ("sdt-pipeline", __version__),
    )


def bead_figures(report: BeadReport, names: Collection[str] | None = None) -> dict[str, Figure]:
    """The figures of a bead's report by file name (:data:`BEAD_FIGURES`), those it has data
    for (of ``names`` only, when given), in the report's order; draw inside
    :func:`~sdt_pipeline.figures.default_style`."""
    makers = _bead_figure_makers(report)
    return {name: make() for name, make in makers.items() if names is None or name in names}


def bead_figure_names(report: BeadReport) -> tuple[str, ...]:
    """The names of the figures :func:`bead_figures` draws for ``report``, in order (none
    drawn)."""
    return tuple(_bead_figure_makers(report))


def _bead_figure_makers(report: BeadReport) -> dict[str, Callable[[], Figure]]:
    """What draws each figure the report has data for, by name, in the report's order: the
    figures read only ``measurements``, ``model``, ``law_curves`` and ``windows``."""
    m, model = report.measurements, report.model
    if m is None or not len(m):
        return {}
    makers = {"aspect_ratio": lambda: plot_aspect_ratio(m, model)}
    if model is not None:
        makers["collapse"] = lambda: plot_collapse(m, model)
    if report.law_curves:
        makers["laws"] = lambda: plot_laws(m, report.law_curves)
    makers["offset_R0"] = lambda: plot_offset_R0(m, model)
    if report.windows is not None and len(report.windows):
        makers["G0_time"] = lambda: _plot_windows(report.windows)
    return makers


def _plot_windows(windows: pd.DataFrame) -> Figure:
    from sdt_pipeline.report_contour import plot_windows  # imports the fit: only here

    return plot_windows(windows)


def render_html(report: BeadReport, pngs: Mapping[str, bytes] | None = None) -> str:
    """The self-contained HTML report of one bead (figures embedded as base64 PNG).

    Parameters
    ----------
    report : BeadReport
        What to show.
    pngs : mapping, optional
        The figures of :func:`bead_figures` as PNG, by name (drawn here when omitted).

    Returns
    -------
    str
        A complete HTML document.
    """
    with default_style():
        if pngs is None:
            pngs = {name: figure_png(fig) for name, fig in bead_figures(report).items()}
        return page(f"SDT analysis of bead {report.bead}", _sections(report, pngs))


def _sections(report: BeadReport, pngs: Mapping[str, bytes]) -> list[str]:
    parts = opening_sections(
        report.status,
        report.status_notes,
        report.headline,
        report.warnings,
        report.notes,
        report.measurements,
    )
    m = report.measurements
    if report.details:
        parts.append(
            f'<h2>Inputs and settings</h2><table class="details">{rows(report.details)}</table>'
        )
    if m is not None and len(m):
        parts.append("<h2>Aspect ratio against angular velocity</h2>")
        figs = [img(pngs[n], BEAD_FIGURES[n]) for n in ("aspect_ratio", "collapse") if n in pngs]
        parts.append('<div class="figs">' + "".join(figs) + "</div>")
        if "laws" in pngs:
            parts.append("<h2>Elastic laws compared</h2>")
            parts.append(f"<p>{html.escape(report.law_verdict)}</p>")
            parts.append(img(pngs["laws"], BEAD_FIGURES["laws"]))
        parts.append("<h2>Position and size checks</h2>")
        parts.append(img(pngs["offset_R0"], BEAD_FIGURES["offset_R0"]))
        parts.append(run_section_html(report.frames, m))
        if report.windows is not None:
            from sdt_pipeline.report_contour import windows_html

            parts.append(windows_html(report.windows, pngs))
        parts.append("<h2>Measurements (one row per rotation speed)</h2>")
        parts.append(measurements_table(m))
    if report.overlays:
        parts.append("<h2>Overlays</h2>")
        parts.append(
            "<p>A representative steady frame of each recording: detected contour (solid) and "
            "the finite-element shape at the fitted G0 and Γ (white, dash-dotted).</p>"
        )
        parts.append('<div class="overlays">')
        for name, png in report.overlays:
            parts.append(f'<div class="overlay"><h3>{html.escape(name)}</h3>{img(png, name)}</div>')
        parts.append("</div>")
    if report.fit_text:
        parts.append(
            "<details><summary>Fit details (text report)</summary>"
            f"<pre>{html.escape(report.fit_text)}</pre></details>"
        )
    if report.footer:
        parts.append(f"<footer>{html.escape(report.footer)}</footer>")
    return parts
