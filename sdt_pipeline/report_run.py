"""The run on one time axis: the picture of a run (one recording with speed steps) an operator
checks first, in the report of its bead or drop.

Panels sharing the time axis (the log's clock): the logged rpm of every frame with each
segment's median; the aspect ratio (d of a bead, L/D of a drop) of every frame, steady frames
solid and the others open, with the fitted exponential approach after each step; a drop's Γ per
frame; the logged temperature. Dotted lines mark where each segment's speed starts, the shaded
bands the steady plateaus. Nothing is drawn for a folder of one recording per speed.
"""

from __future__ import annotations

import html
import math

import numpy as np
import pandas as pd

from sdt_pipeline.figures import figure_png, new_figure
from sdt_pipeline.report_html import img

__all__ = ["is_run", "plot_run", "run_section_html"]


def is_run(frames: pd.DataFrame | None) -> bool:
    """Whether a frame table is a run's (its frames carry a ``segment`` and a log time)."""
    return frames is not None and len(frames) > 0 and {"segment", "time_s"} <= set(frames.columns)


def _panels(frames: pd.DataFrame) -> list[str]:
    panels = ["rpm_log", "aspect_ratio"]
    if "Gamma_mN_m" in frames.columns:
        panels.append("Gamma_mN_m")
    if np.isfinite(frames["temperature_C"].to_numpy(float)).any():
        panels.append("temperature_C")
    return panels


_LABELS = {
    "rpm_log": "rpm (log)",
    "aspect_ratio": "aspect ratio",
    "Gamma_mN_m": "Γ (mN/m)",
    "temperature_C": "T (°C)",
}


def _mark_segments(ax, frames: pd.DataFrame, measurements: pd.DataFrame | None) -> None:
    for _, grp in frames.groupby("segment", sort=True):
        t, steady = grp["time_s"].to_numpy(float), grp["steady"].to_numpy(bool)
        if steady.any():
            ax.axvspan(t[steady].min(), t[steady].max(), color="C2", alpha=0.08, lw=0)
    if measurements is not None and "start_s" in measurements.columns:
        lo = float(frames["time_s"].min())
        for start in measurements["start_s"].to_numpy(float):
            if math.isfinite(start) and start >= lo:
                ax.axvline(start, color="0.4", ls=":", lw=0.8)


def _relaxation_curve(ax, grp: pd.DataFrame, row: pd.Series) -> None:
    """The fitted approach ``y∞ + A exp(−(t − t0)/τ)`` over a segment (by least squares on
    its frames at speed, with the segment's τ)."""
    tau, t0 = float(row["relaxation_time_s"]), float(row["start_s"])
    t, y = grp["time_s"].to_numpy(float), grp["aspect_ratio"].to_numpy(float)
    ok = (t >= t0) & np.isfinite(y) & grp["usable"].to_numpy(bool)
    if not (math.isfinite(tau) and ok.sum() >= 3):
        return
    x = np.exp(-(t[ok] - t0) / tau)
    coef, *_ = np.linalg.lstsq(np.column_stack([np.ones_like(x), x]), y[ok], rcond=None)
    grid = np.linspace(t0, t[ok].max(), 100)
    ax.plot(grid, coef[0] + coef[1] * np.exp(-(grid - t0) / tau), color="C3", lw=1.0)


def plot_run(frames: pd.DataFrame, measurements: pd.DataFrame | None = None):
    """The run on one time axis (see the module docstring); a matplotlib Figure."""
    panels = _panels(frames)
    fig = new_figure(7.2, 1.6 + 1.4 * len(panels))
    axes = fig.subplots(len(panels), 1, sharex=True)
    frames = frames.sort_values("time_s")
    rows = [] if measurements is None else list(measurements.iterrows())
    by_name = {str(r["recording"]): r for _, r in rows}
    for ax, col in zip(np.atleast_1d(axes), panels, strict=True):
        t, y = frames["time_s"].to_numpy(float), frames[col].to_numpy(float)
        steady = frames["steady"].to_numpy(bool)
        if col in ("rpm_log", "temperature_C"):
            ax.plot(t, y, "-", color="C0", lw=1.0)
        else:
            ax.plot(t[steady], y[steady], "o", ms=3, color="C0", label="steady")
            ax.plot(t[~steady], y[~steady], "o", ms=3, mfc="none", color="C0", label="settling")
        if col == "rpm_log":
            for name, grp in frames.groupby("recording", sort=False):
                if str(name) in by_name:
                    ts = grp["time_s"].to_numpy(float)
                    ax.hlines(by_name[str(name)]["rpm"], ts.min(), ts.max(), color="C1", lw=2)
        if col == "aspect_ratio":
            for name, grp in frames.groupby("recording", sort=False):
                if str(name) in by_name and "relaxation_time_s" in by_name[str(name)]:
                    _relaxation_curve(ax, grp, by_name[str(name)])
            ax.legend(fontsize=7, loc="upper left")
        _mark_segments(ax, frames, measurements)
        ax.set_ylabel(_LABELS[col])
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[-1].set_xlabel("time on the log's clock (s)")
    return fig


def run_section_html(frames: pd.DataFrame | None, measurements: pd.DataFrame | None) -> str:
    """The report's section of a run ("" when the frames are not a run's)."""
    if not is_run(frames):
        return ""
    text = (
        "One recording whose speed was stepped: the logged rpm (orange: each segment's median), "
        "the aspect ratio of every frame (open: settling after a step; red: the fitted "
        "exponential approach, whose τ is relaxation_time_s), Γ of a drop's frames and the "
        "temperature, against the log's time. Dotted: where a segment's speed starts; shaded: "
        "its steady frames, the only ones that enter its row."
    )
    png = figure_png(plot_run(frames, measurements))
    return f"<h2>The run on one time axis</h2><p>{html.escape(text)}</p>{img(png, 'the run')}"
