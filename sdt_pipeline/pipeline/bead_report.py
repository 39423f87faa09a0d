"""A bead's report and its figures as files: the fitted model evaluated for the plots, the page
(:mod:`sdt_pipeline.report`) and ``<bead>/figures/<name>.<format>``.

``write_figures`` serves a drop's report too (:mod:`sdt_pipeline.drop.finish`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

import solver
from sdt_pipeline import report
from sdt_pipeline.figures import FIGURES_DIR_NAME, default_style, save_figures
from sdt_pipeline.figures_parallel import render_figures
from sdt_pipeline.fit import FitResult
from sdt_pipeline.io import atomic_write_text
from sdt_pipeline.measure import BeadR0
from sdt_pipeline.pipeline import figures_ahead
from sdt_pipeline.pipeline.contour import read_windows
from sdt_pipeline.pipeline.outputs import reported_table, solver_info, solver_label
from sdt_pipeline.pipeline.plan import AnalyzeOptions, SamplePlan
from sdt_pipeline.pipeline.status import Issue, worth_changing
from sdt_pipeline.report_contour import contour_text
from sdt_pipeline.report_plots import LawCurve, ModelCurves

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "MODEL_CURVE_POINTS",
    "figure_content",
    "law_curves",
    "model_curves",
    "report_formats",
    "start_figures",
    "write_failure_report",
    "write_figures",
    "write_report",
]

log = logging.getLogger(__name__)

# Points of the dense model curve d(omega) drawn in the report.
MODEL_CURVE_POINTS = 200


def model_curves(
    measurements: pd.DataFrame, result: FitResult, R0_um: float, label: str
) -> ModelCurves:
    """The fitted model on a dense omega grid and at the data, for the report's figures."""
    omega = measurements["omega_rad_s"].to_numpy(float)
    if result.method == "forward":
        lo, hi = omega.min(), omega.max()
    else:  # the paper method's line holds only over the speeds it was fitted to
        used_omega = result.omega_rad_s[result.used] if result.used.any() else omega
        lo, hi = used_omega.min(), used_omega.max()
    span = hi - lo if hi > lo else hi
    grid = np.linspace(max(lo - 0.05 * span, 0.0), hi + 0.05 * span, MODEL_CURVE_POINTS)
    if grid[0] == 0.0:
        grid = grid[1:]
    coefficients = result.coefficients if result.method == "paper" else "fe"
    ab = solver.ab_coefficients(coefficients if coefficients in ("fe", "paper") else "fe")
    a, b = float(ab.a(result.beta)), float(ab.b(result.beta))
    d_grid = result.predict_aspect_ratio(grid)
    return ModelCurves(
        omega_rad_s=grid,
        aspect_ratio=d_grid,
        aspect_ratio_at_data=result.predict_aspect_ratio(omega),
        collapse_at_data=a * np.sqrt(result.alpha_at(omega)) + b,
        collapse_curve_x=a * np.sqrt(result.alpha_at(grid)) + b,
        collapse_curve_d=d_grid,
        label=label,
        R0_um=R0_um,
    )


def law_curves(measurements: pd.DataFrame, result: FitResult) -> tuple[LawCurve, ...]:
    """Every law's fitted curve when the laws were compared (none otherwise)."""
    if result.law_comparison is None:
        return ()
    omega = measurements["omega_rad_s"].to_numpy(float)
    lo, hi = omega.min(), omega.max()
    span = hi - lo if hi > lo else hi
    grid = np.linspace(max(lo - 0.05 * span, 0.0), hi + 0.05 * span, MODEL_CURVE_POINTS)
    grid = grid[grid > 0.0]
    curves = []
    for fit in result.law_comparison.fits:
        r = fit.result
        params = ", ".join(f"{k} = {v:.3g}" for k, v in r.law_params.items())
        curves.append(
            LawCurve(
                label=f"{r.law}{f' ({params})' if params else ''}, ΔAIC {fit.delta_aic:.1f}",
                omega_rad_s=grid,
                aspect_ratio=r.predict_aspect_ratio(grid),
                aspect_ratio_at_data=r.predict_aspect_ratio(omega),
                chosen=r.law == result.law_comparison.chosen,
            )
        )
    return tuple(curves)


def report_formats(formats: Sequence[str]) -> tuple[str, ...]:
    """The formats a report's figures are rendered in: PNG (the page's) and ``formats`` (those
    of ``--figures``)."""
    return ("png", *formats)


def write_figures(
    bead_out: Path,
    draw: Callable[[], dict[str, Figure]],
    formats: Sequence[str],
    *,
    ahead: figures_ahead.FiguresAhead | None = None,
) -> dict[str, bytes]:
    """Draw a report's figures (in the default style), write them as
    ``figures/<name>.<format>`` for each of ``formats`` (removing those of earlier runs) and
    return them as PNG by name, for the page (each figure drawn once per format, the page's
    PNG the file's; on two cores half of them in a forked child: :mod:`sdt_pipeline.
    figures_parallel`). ``ahead``: the report's first figures, drawn meanwhile
    (:mod:`~sdt_pipeline.pipeline.figures_ahead`); ``draw`` draws the others, here."""
    with default_style():
        rendered = render_figures(draw(), report_formats(formats), fork=ahead is None)
    if ahead is not None:  # its figures come first (every one but the last)
        rendered = {**ahead.take(), **rendered}
    save_figures(rendered, bead_out / FIGURES_DIR_NAME, formats)
    return {name: by_format["png"] for name, by_format in rendered.items()}


def start_figures(
    bead: SamplePlan, measurements: pd.DataFrame, r0: BeadR0, options: AnalyzeOptions
) -> Callable[[FitResult], None]:
    """The fit's ``on_curve`` for a bead (``measurements`` its per-speed table): the report's
    figures started from the fitted curve (:func:`figures_ahead.start`). Whatever fails there
    is only logged: the report then draws them itself (and meets the error again, if any)."""

    def on_curve(result: FitResult) -> None:
        try:
            table = reported_table(measurements, result)
            content = figure_content(bead, table, result, r0, solver_info(result, options))
            figures_ahead.start(bead.out_dir, content, report_formats(options.figures))
        except Exception:  # a head start only: never the fit's failure
            log.debug("%s: the report's figures not started ahead", bead.name, exc_info=True)

    return on_curve


def figure_content(
    bead: SamplePlan, measurements: pd.DataFrame, result: FitResult, r0: BeadR0, info: dict
) -> report.BeadReport:
    """A bead's report with only what its figures are drawn from (``measurements`` with its
    ``used_in_fit`` column, the model curves, the laws' curves, the time windows)."""
    model = f"fit ({result.method}, {solver_label(info)})"
    return report.BeadReport(
        bead=bead.name,
        status="fitted",
        measurements=measurements,
        model=model_curves(measurements, result, r0.R0_um, model),
        law_curves=law_curves(measurements, result),
        windows=read_windows(bead.out_dir) if result.method == "contour" else None,
    )


def write_report(
    bead: SamplePlan,
    measurements: pd.DataFrame,
    result: FitResult,
    overlays: Sequence[tuple[str, bytes]],
    issues: Sequence[Issue],
    r0: BeadR0,
    R0_source: str,
    info: dict,
    options: AnalyzeOptions,
    *,
    status: str = "fitted",
    frames: pd.DataFrame | None = None,
) -> Path:
    """``report.html`` of a fitted bead (``measurements`` with its ``used_in_fit`` column) and
    its figures as files; the issues that change what the numbers are worth are its warnings
    (and set its status line), the others its notes; ``frames``: a run's frame table, drawn on
    one time axis."""
    figured = figure_content(bead, measurements, result, r0, info)
    content = replace(
        figured,
        status=status,
        status_notes=tuple(i.terminal for i in worth_changing(issues)),
        headline=report.fit_headline(result),
        details=report.fit_details(
            result, r0=r0, R0_source=R0_source, experiment=bead.experiment, model=solver_label(info)
        ),
        warnings=tuple(i.text for i in issues if i.severity != "info"),
        notes=tuple(i.text for i in issues if i.severity == "info"),
        overlays=tuple(overlays),
        fit_text=result.report() + contour_text(result),
        footer=report.FOOTER,
        law_verdict=result.law_comparison.verdict if result.law_comparison else "",
        frames=frames,
    )
    ahead = figures_ahead.pending(bead.out_dir, figured, report_formats(options.figures))
    done = ahead.names if ahead is not None else ()
    rest = [n for n in report.bead_figure_names(content) if n not in done]
    pngs = write_figures(
        bead.out_dir, lambda: report.bead_figures(content, rest), options.figures, ahead=ahead
    )
    return atomic_write_text(bead.out_dir / "report.html", report.render_html(content, pngs))


def write_failure_report(
    bead: SamplePlan,
    message: str,
    issues: Sequence[Issue],
    measurements: pd.DataFrame | None,
    *,
    status: str = "failed",
) -> Path:
    """``report.html`` of a bead that failed (or was skipped): why, its warnings and notes,
    and what was measured (no figure files: those are a fitted bead's)."""
    page = report.render_html(
        report.BeadReport(
            bead=bead.name,
            status=status,
            headline=(("error" if status == "failed" else "skipped", message),),
            warnings=tuple(i.text for i in issues if i.severity != "info"),
            notes=tuple(i.text for i in issues if i.severity == "info"),
            measurements=measurements,
            footer=report.FOOTER,
        )
    )
    return atomic_write_text(bead.out_dir / "report.html", page)
