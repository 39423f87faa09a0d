"""The figures of a bead's report, drawn from its per-rpm table and the fitted model.

The per-rpm table follows ``measure.aggregate_recordings``: ``rpm, omega_rad_s, aspect_ratio,
aspect_ratio_err, R0_um, offset_um, flags`` and, when present, ``R0_err_um``, ``delta0_um`` and a
boolean ``used_in_fit``. Every plot against ω has the rotation speed in rpm on its top axis.
Each function returns a matplotlib figure (draw it inside :func:`sdt_pipeline.figures.
default_style` to ignore a user's matplotlibrc).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from sdt_pipeline import flags
from sdt_pipeline.figures import add_rpm_axis, new_figure

if TYPE_CHECKING:  # matplotlib (slow to import) is imported where a figure is drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "REQUIRED_COLUMNS",
    "LawCurve",
    "ModelCurves",
    "plot_aspect_ratio",
    "plot_collapse",
    "plot_laws",
    "plot_offset_R0",
]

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
    fig = new_figure(6.4, 5.2)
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
    add_rpm_axis(ax)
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
    fig = new_figure(5.2, 4.4)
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
    fig = new_figure(6.4, 5.0)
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
    add_rpm_axis(ax_off)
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
