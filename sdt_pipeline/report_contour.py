"""The contour fit in a bead's report: its lines of text (each speed alone, the consistency
verdict and, beside it, the d(omega) fit of the same speeds), and G0(t), Gamma(t) per time
window of a bead at one speed (``contour_windows.csv``: :mod:`sdt_pipeline.fit.contour_windows`)
drawn against time with error bars and the fitted trend, with the trend in words."""

from __future__ import annotations

import html
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from sdt_pipeline.figures import new_figure
from sdt_pipeline.fit.contour_windows import clean_windows, trend_text, window_trend
from sdt_pipeline.report_html import img

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from sdt_pipeline.fit import FitResult

__all__ = ["WINDOWS_FIGURE", "contour_text", "plot_windows", "windows_html", "windows_trends"]

#: The G0(t) figure's file name (``figures/G0_time.<format>``) and what it shows.
WINDOWS_FIGURE = ("G0_time", "G0 and Γ per time window against time, with the fitted trend")
_PANELS = (("G0_Pa", "G0", "Pa"), ("Gamma_mN_m", "Γ", "mN/m"))


def contour_text(result: FitResult) -> str:
    """The contour fit's own lines (empty for the other methods)."""
    c = result.contour
    if result.method != "contour" or not c:
        return ""
    lines = [
        "",
        f"contour fit: {c['n_edge_points']} edge points on {c['n_frames']} frames"
        f" ({c['n_outliers']} left out), residual {c['rms_px']:.3g} px rms, shape misfit"
        f" {max(c['misfit_px_per_speed']):.2g} px",
    ]
    speeds = c.get("speeds", [])
    if speeds:
        lines.append("each speed alone:")
        lines += [
            f"  {r['rpm']:>8.0f} rpm  G0 = {r['G0_Pa']:.4g} Pa ± {100 * r['G0_rel_err']:.2g} %"
            f"   Gamma = {r['Gamma_mN_m']:.4g} mN/m ± {100 * r['Gamma_rel_err']:.2g} %"
            for r in speeds
        ]
        verdict = c.get("consistency", {})
        if "p_value" in verdict:
            lines.append(
                f"  consistency: chi² {verdict['chi2_G0'] + verdict['chi2_Gamma']:.3g} for"
                f" {2 * verdict['dof']} dof, p = {verdict['p_value']:.2g}"
            )
    d_fit = c.get("d_fit")
    if d_fit and "error" not in d_fit:
        lines.append(
            f"d(omega) fit of the same speeds: G0 = {d_fit['G0_Pa']:.4g} ± {d_fit['G0_err_Pa']:.2g}"
            f" Pa, Gamma = {d_fit['Gamma_mN_m']:.4g} ± {d_fit['Gamma_err_mN_m']:.2g} mN/m"
        )
    elif d_fit:
        lines.append(f"d(omega) fit of the same speeds: not fitted ({d_fit['error']})")
    return "\n".join(lines)


def windows_trends(table: pd.DataFrame) -> dict[str, dict]:
    """The trend of G0 and of Gamma (:func:`~sdt_pipeline.fit.contour_windows.window_trend`)
    by column name."""
    return {col: window_trend(table, col) for col, _, _ in _PANELS}


def _time_axis(table: pd.DataFrame) -> tuple[np.ndarray, str]:
    """The windows' x (min, else the mid frame: the trend's unit) and its label."""
    t = table["t_s"].to_numpy(float) / 60.0
    if np.isfinite(t).all():
        return t, "time (min; from the first frame, a run's: on the log's clock)"
    mid = 0.5 * (table["first_frame"] + table["last_frame"]).to_numpy(float)
    return mid, "frame (no [optics] fps: no time axis)"


def plot_windows(table: pd.DataFrame, truth: pd.DataFrame | None = None) -> Figure:
    """G0 and Gamma per window against time (error bars: each window's error; inner bars: its
    statistical part), the fitted straight line of each; ``truth`` (columns ``time_s`` or
    ``frame``, ``G0_Pa``, ``Gamma_mN_m``) drawn as a line when given (synthetic gels)."""
    fig = new_figure(6.4, 5.0)
    axes = fig.subplots(2, 1, sharex=True)
    x, label = _time_axis(table)
    trends = windows_trends(table)
    clean = clean_windows(table)
    for ax, (col, name, unit) in zip(axes, _PANELS, strict=True):
        y = table[col].to_numpy(float)
        err = table[col.replace("_Pa", "_err_Pa").replace("_mN_m", "_err_mN_m")]
        stat = table[col.replace("_Pa", "_stat_err_Pa").replace("_mN_m", "_stat_err_mN_m")]
        ax.errorbar(x, y, yerr=err.to_numpy(float), fmt="none", capsize=3, color="C0")
        ax.errorbar(x, y, yerr=stat.to_numpy(float), fmt="none", elinewidth=2.5, color="C0",
                    alpha=0.5, label="statistical part")  # fmt: skip
        ax.plot(x[clean], y[clean], "o", ms=4, color="C0", label="per window (error)")
        if (~clean).any():
            ax.plot(x[~clean], y[~clean], "o", ms=5, mfc="none", color="C3",
                    label="flagged (left out of the trend)")  # fmt: skip
        trend = trends[col]
        if trend:
            grid = np.linspace(np.nanmin(x), np.nanmax(x), 50)
            ax.plot(grid, trend["intercept"] + trend["slope"] * grid, "--", color="C1",
                    label="trend (straight line)")  # fmt: skip
        ax.set_title(trend_text(trend, name, unit).split(" (")[0], fontsize=8, loc="left")
        if truth is not None and col in truth.columns:
            tx = truth["time_s"] / 60.0 if "time_s" in truth.columns else truth["frame"]
            ax.plot(tx, truth[col], color="k", lw=1.0, label="truth")
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    axes[-1].set_xlabel(label)
    return fig


def windows_html(table: pd.DataFrame | None, pngs: dict[str, bytes]) -> str:
    """The report's section of G0(t) ("" without a window table)."""
    if table is None or not len(table):
        return ""
    trends = windows_trends(table)
    lines = [trend_text(trends[col], name, unit) for col, name, unit in _PANELS]
    failed = table[~clean_windows(table)]
    lines += [f"window {int(r.window)}: {r.message}" for r in failed.itertuples()]
    common = (table["G0_total_err_Pa"] ** 2 - table["G0_err_Pa"] ** 2).clip(lower=0) ** 0.5
    if np.isfinite(common).any():
        share = float(np.nanmedian(common / table["G0_Pa"]))
        lines.append(f"common to all windows (rpm, Δρ, pixel size): ±{100 * share:.2g} % of G0")
    text = (
        f"The contour fit per window of {int(table['n_frames'].median())} consecutive frames "
        "(contour_windows.csv). Error bars: each window's error (statistical, edge offset, "
        "shape misfit; the common scale errors of rpm, Δρ and pixel size move all windows "
        "alike and are left out); the trend's error from the statistical parts or, with "
        "enough windows, their scatter about the line."
    )
    body = "".join(f"<li>{html.escape(line)}</li>" for line in lines)
    name, alt = WINDOWS_FIGURE
    figure = img(pngs[name], alt) if name in pngs else ""
    return f"<h2>G0 and Γ against time</h2><p>{html.escape(text)}</p><ul>{body}</ul>{figure}"
