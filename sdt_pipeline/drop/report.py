"""Figures and the self-contained HTML report of one liquid drop.

A pure function of plain data (a :class:`DropReport`), like :mod:`sdt_pipeline.report` for a
bead: Γ against ω (with the weighted mean and the raw Vonnegut values, which the correction
f(L/D) lifts), Γ against time for each recording with the plateau marked, L/D against ω with
the rotating-drop model at the drop's Γ and volume, the checks, the per-rpm table and the
overlays of the fitted Young–Laplace contour.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from sdt_pipeline import __version__
from sdt_pipeline.display import human_name
from sdt_pipeline.figures import add_rpm_axis, default_style, figure_png, new_figure
from sdt_pipeline.report_html import (
    img,
    measurements_table,
    opening_sections,
    page,
    rows,
)
from sdt_pipeline.report_run import run_section_html

if TYPE_CHECKING:  # matplotlib (slow to import) is imported where a figure is drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "DROP_FIGURES",
    "DROP_FOOTER",
    "DropCurve",
    "DropReport",
    "drop_figures",
    "plot_aspect_ratio_drop",
    "plot_gamma_omega",
    "plot_gamma_time",
    "render_drop_html",
]

DROP_FOOTER = (
    f"sdt-pipeline {__version__}. Rotating-drop tensiometry: B. Vonnegut, Rev. Sci. Instrum. 13, "
    "6 (1942); H. M. Princen, I. Y. Z. Zia, S. G. Mason, J. Colloid Interface Sci. 23, 99 (1967)."
)
#: The figures of a drop's report: file name (without extension) -> what it shows.
DROP_FIGURES = {
    "gamma_omega": "Γ against ω",
    "aspect_ratio": "L/D against ω with the rotating-drop model",
    "gamma_time": "Γ of every frame against time",
}


@dataclass(frozen=True)
class DropCurve:
    """L/D of the rotating-drop model at the drop's Γ and volume, on a grid of ω."""

    omega_rad_s: np.ndarray
    aspect_ratio: np.ndarray
    label: str


@dataclass(frozen=True)
class DropReport:
    """What the report of one drop shows.

    Attributes
    ----------
    name, status : str
        The drop's folder name and status (as a bead's).
    status_notes : sequence of str
        The warnings that set the status, in a few words each.
    headline, details : sequence of (str, str)
        Results in large type; inputs and settings.
    warnings : sequence of str
        The warnings that change what Γ is worth.
    notes : sequence of str
        Information that leaves Γ as it is, shown apart from the warnings.
    checks : sequence of (str, str, str)
        ``(name, status, text)`` of each check of the result.
    measurements : DataFrame or None
        The per-rpm table with a boolean ``used`` column.
    frames : DataFrame or None
        The frame table (``recording, frame, time_s, Gamma_mN_m, Gamma_err_mN_m, steady,
        equilibrated``; ``usable`` when present).
    Gamma_mN_m, Gamma_stat_err_mN_m : float
        The drop's Γ and its statistical error (the band on the Γ(ω) plot); nan when failed.
    curve : DropCurve or None
    overlays : sequence of (str, bytes)
    fit_text, footer : str
    """

    name: str
    status: str
    status_notes: Sequence[str] = ()
    headline: Sequence[tuple[str, str]] = ()
    details: Sequence[tuple[str, str]] = ()
    warnings: Sequence[str] = ()
    notes: Sequence[str] = ()
    checks: Sequence[tuple[str, str, str]] = ()
    measurements: pd.DataFrame | None = None
    frames: pd.DataFrame | None = None
    Gamma_mN_m: float = math.nan
    Gamma_stat_err_mN_m: float = math.nan
    curve: DropCurve | None = None
    overlays: Sequence[tuple[str, bytes]] = field(default_factory=tuple)
    fit_text: str = ""
    footer: str = DROP_FOOTER


def _points(ax: Axes, x, y, err, used, *, label: str, colour: str = "C0") -> None:
    """Points with error bars: used solid, the others open and red."""
    ax.errorbar(x[used], y[used], yerr=err[used], fmt="o", color=colour, capsize=3, label=label)
    if (~used).any():
        ax.errorbar(
            x[~used], y[~used], yerr=err[~used], fmt="o", mfc="none", color="C3", capsize=3,
            label="left out",
        )  # fmt: skip


def _used(measurements: pd.DataFrame) -> np.ndarray:
    if "used" in measurements.columns:
        return measurements["used"].to_numpy(bool)
    return np.isfinite(measurements["Gamma_mN_m"].to_numpy(float))


def plot_gamma_omega(
    measurements: pd.DataFrame, *, Gamma_mN_m: float, Gamma_stat_err_mN_m: float
) -> Figure:
    """Γ per speed against ω, the drop's weighted mean with its statistical band, and the raw
    Vonnegut values (which underestimate Γ for short drops)."""
    omega = measurements["omega_rad_s"].to_numpy(float)
    gamma = measurements["Gamma_mN_m"].to_numpy(float)
    err = measurements["Gamma_err_mN_m"].to_numpy(float)
    fig = new_figure(6.4, 4.4)
    ax = fig.add_subplot()
    if math.isfinite(Gamma_mN_m):
        band = Gamma_stat_err_mN_m if math.isfinite(Gamma_stat_err_mN_m) else 0.0
        ax.axhspan(Gamma_mN_m - band, Gamma_mN_m + band, color="0.85", zorder=0)
        ax.axhline(Gamma_mN_m, color="k", lw=1.2, label=f"drop: Γ = {Gamma_mN_m:.4g} mN/m")
    _points(ax, omega, gamma, err, _used(measurements), label="per speed (median of plateau)")
    if "Gamma_vonnegut_mN_m" in measurements.columns:
        raw = measurements["Gamma_vonnegut_mN_m"].to_numpy(float)
        ax.plot(omega, raw, "x", color="0.45", label="Vonnegut Δρω²r³/4 (uncorrected)")
    ax.set_xlabel(r"angular velocity $\omega$ (rad/s)")
    add_rpm_axis(ax)
    ax.set_ylabel("Γ (mN/m)")
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def plot_gamma_time(frames: pd.DataFrame) -> Figure:
    """Γ of every frame against time, one colour per recording: transient frames open, plateau
    frames solid, a dashed line where the plateau starts; recordings that never equilibrated
    are labelled so; a shaded band of ± the edge's systematic part (``Gamma_edge_err_mN_m``).
    Without a frame rate the frame index is the time axis."""
    have_time = bool(np.isfinite(frames["time_s"].to_numpy(float)).any())
    xcol = "time_s" if have_time else "frame"
    fig = new_figure(6.4, 4.4)
    ax = fig.add_subplot()
    for k, (name, grp) in enumerate(frames.groupby("recording", sort=False)):
        colour = f"C{k % 10}"
        x, g = grp[xcol].to_numpy(float), grp["Gamma_mN_m"].to_numpy(float)
        steady = grp["steady"].to_numpy(bool)
        ok = bool(grp["equilibrated"].iloc[0]) if "equilibrated" in grp.columns else True
        label = f"{name}" + ("" if ok else " (not equilibrated)")
        if "Gamma_edge_err_mN_m" in grp.columns:  # the edge's systematic part: a band
            edge = grp["Gamma_edge_err_mN_m"].to_numpy(float)
            ax.fill_between(x, g - edge, g + edge, color=colour, alpha=0.15, lw=0)
        ax.plot(x[steady], g[steady], "o", ms=3.5, color=colour, label=label)
        ax.plot(x[~steady], g[~steady], "o", ms=3.5, mfc="none", color=colour)
        if steady.any() and (~steady).any():
            ax.axvline(x[steady][0], color=colour, ls="--", lw=0.8)
    ax.set_xlabel("time (s)" if have_time else "frame")
    ax.set_ylabel("Γ (mN/m)")
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return fig


def plot_aspect_ratio_drop(measurements: pd.DataFrame, curve: DropCurve | None) -> Figure:
    """L/D against ω, with the rotating-drop model at the drop's Γ and volume."""
    omega = measurements["omega_rad_s"].to_numpy(float)
    x = measurements["aspect_ratio"].to_numpy(float)
    err = measurements["aspect_ratio_err"].to_numpy(float)
    fig = new_figure(6.4, 4.4)
    ax = fig.add_subplot()
    if curve is not None:
        ax.plot(curve.omega_rad_s, curve.aspect_ratio, color="k", lw=1.2, label=curve.label)
    _points(ax, omega, x, err, _used(measurements), label="measured L/D")
    ax.set_xlabel(r"angular velocity $\omega$ (rad/s)")
    add_rpm_axis(ax)
    ax.set_ylabel("L/D (–)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


_OVERLAY_NOTE = (
    "<h2>Overlays</h2><p>A plateau frame of each recording: the detected edge (solid) and the "
    "fitted rotating Young–Laplace contour (dash-dotted: white on fluorescence, red on "
    'brightfield).</p><div class="overlays">'
)


def _plateau_table(frames: pd.DataFrame) -> str:
    """Per recording: frames, frames on the plateau, where it starts, the verdict."""
    head = "<tr><th>recording</th><th>frames</th><th>on the plateau</th><th>plateau from</th>"
    rows = [head + "<th>equilibrium</th></tr>"]
    for name, grp in frames.groupby("recording", sort=False):
        steady = grp["steady"].to_numpy(bool)
        ok = bool(grp["equilibrated"].iloc[0]) if "equilibrated" in grp.columns else True
        start = "–"
        if steady.any():
            first = grp[steady].iloc[0]
            t = float(first["time_s"])
            start = f"{t:.4g} s" if math.isfinite(t) else f"frame {int(first['frame'])}"
        verdict = "reached" if ok else "not equilibrated (left out)"
        cells = (str(name), str(len(grp)), str(int(steady.sum())), start, verdict)
        rows.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
    return '<div class="scroll"><table class="data">' + "".join(rows) + "</table></div>"


def _checks_table(checks: Sequence[tuple[str, str, str]]) -> str:
    rows = []
    for name, status, text in checks:
        css = "check-na" if status == "n/a" else f"check-{status}"
        rows.append(
            f'<tr><td class="{css}"><b>{html.escape(status)}</b></td>'
            f"<td>{html.escape(human_name(name))}</td><td>{html.escape(text)}</td></tr>"
        )
    return '<table class="checks">' + "".join(rows) + "</table>"


def drop_figures(report: DropReport) -> dict[str, Figure]:
    """The figures of a drop's report by file name (:data:`DROP_FIGURES`), those it has data
    for; draw inside :func:`~sdt_pipeline.figures.default_style`."""
    figures = {}
    m = report.measurements
    if m is not None and len(m):
        figures["gamma_omega"] = plot_gamma_omega(
            m, Gamma_mN_m=report.Gamma_mN_m, Gamma_stat_err_mN_m=report.Gamma_stat_err_mN_m
        )
        figures["aspect_ratio"] = plot_aspect_ratio_drop(m, report.curve)
    f = report.frames
    if f is not None and len(f) and "Gamma_mN_m" in f.columns:
        figures["gamma_time"] = plot_gamma_time(f)
    return figures


def render_drop_html(report: DropReport, pngs: Mapping[str, bytes] | None = None) -> str:
    """The self-contained HTML report of one drop (figures embedded as base64 PNG; ``pngs``:
    those of :func:`drop_figures` by name, drawn here when omitted)."""
    with default_style():
        if pngs is None:
            pngs = {name: figure_png(fig) for name, fig in drop_figures(report).items()}
        return page(f"SDT analysis of liquid drop {report.name}", _sections(report, pngs))


def _sections(report: DropReport, pngs: Mapping[str, bytes]) -> list[str]:
    parts = opening_sections(
        report.status,
        report.status_notes,
        report.headline,
        report.warnings,
        report.notes,
        report.measurements,
    )
    if report.checks:
        parts.append("<h2>Checks</h2>" + _checks_table(report.checks))
    if report.details:
        parts.append(
            f'<h2>Inputs and settings</h2><table class="details">{rows(report.details)}</table>'
        )
    parts += _figures(report, pngs)
    if report.overlays:
        parts.append(_OVERLAY_NOTE)
        for name, png in report.overlays:
            parts.append(f"<div><h3>{html.escape(name)}</h3>{img(png, name)}</div>")
        parts.append("</div>")
    if report.fit_text:
        parts.append(
            "<details><summary>Details (text report)</summary>"
            f"<pre>{html.escape(report.fit_text)}</pre></details>"
        )
    parts.append(f"<footer>{html.escape(report.footer)}</footer>")
    return parts


def _figures(report: DropReport, pngs: Mapping[str, bytes]) -> list[str]:
    parts = []
    if "gamma_omega" in pngs:
        parts.append("<h2>Γ against angular velocity</h2>")
        figs = [img(pngs[n], DROP_FIGURES[n]) for n in ("gamma_omega", "aspect_ratio")]
        parts.append('<div class="figs">' + "".join(figs) + "</div>")
    if "gamma_time" in pngs:
        parts.append(
            "<h2>Γ against time (dynamic tension)</h2><p>Each frame's Γ; open symbols before "
            "the plateau (dashed line: where it starts), solid on it. Only plateau frames of "
            "equilibrated recordings enter the drop's Γ.</p>"
        )
        parts.append(img(pngs["gamma_time"], DROP_FIGURES["gamma_time"]))
        parts.append(_plateau_table(report.frames))
    m = report.measurements
    parts.append(run_section_html(report.frames, m))
    if m is not None and len(m):
        parts.append("<h2>Measurements (one row per rotation speed)</h2>")
        parts.append(measurements_table(m, {"time_s": lambda row, c: f"{row[c]:.4g}"}))
    return parts
