"""G0(t) and Gamma(t) at one fixed speed: the contour fit per window of consecutive frames.

One speed's outline fixes G0 and Gamma, so a long recording at a fixed speed gives them per
time window: the modulus of a gel that is still setting, swelling or degrading. Each window of
:data:`WINDOW_FRAMES` consecutive frames (the last one takes the remainder when it is at least
half a window) is fitted alone (:func:`~sdt_pipeline.fit.contour.fit_outlines`); its error
(``G0_err_Pa``) holds the statistical part, the edge offset and the shape misfit; the common
scale errors (rpm, delta_rho, pixel size) move every window alike and are left out. The edge
offset of one camera is much the same in every window, so the trend (:func:`window_trend`) is
fitted with the statistical errors alone (``G0_stat_err_Pa``), or the windows' scatter.
A window whose fit fails says why in its row.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pandas as pd
from scipy import special  # its distributions without scipy.stats (~0.4 s to import)

from sdt_pipeline.errors import FitError
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit import laws
from sdt_pipeline.fit.contour import (
    MISFIT_SYS_PER_PX,
    MISFIT_WARN_PX,
    OutlineFit,
    SpeedOutlines,
    fit_outlines,
)

__all__ = [
    "SCATTER_DOF",
    "TREND_NSIGMA",
    "WINDOW_COLUMNS",
    "WINDOW_FRAMES",
    "clean_windows",
    "fit_windows",
    "trend_text",
    "window_trend",
    "with_window_spread",
]

#: Frames per time window.
WINDOW_FRAMES = 8
#: Columns of the window table (``contour_windows.csv``).
WINDOW_COLUMNS = [
    "window",
    "first_frame",
    "last_frame",
    "t_s",
    "n_frames",
    "G0_Pa",
    "G0_err_Pa",
    "G0_stat_err_Pa",
    "G0_total_err_Pa",
    "Gamma_mN_m",
    "Gamma_err_mN_m",
    "Gamma_stat_err_mN_m",
    "Gamma_total_err_mN_m",
    "beta",
    "misfit_px",
    "message",
]


def _windows(n: int, size: int) -> list[slice]:
    edges = list(range(0, n, size))
    out = [slice(a, min(a + size, n)) for a in edges]
    if len(out) > 1 and out[-1].stop - out[-1].start < size / 2:
        last = out.pop()
        out[-1] = slice(out[-1].start, last.stop)
    return out


def _window_time(frames: np.ndarray, times: np.ndarray | None, fps: float | None) -> float:
    """A window's time: its frames' mean time, else mean index / fps, else NaN."""
    if times is not None:
        return float(np.mean(times))
    return float(np.mean(frames)) / fps if fps else math.nan


def _out_of_range(fit: OutlineFit) -> str:
    """Why a window's optimum is no result ("" when it is one)."""
    if fit.at_table_top:
        return "the outline is more deformed than the model table reaches"
    if fit.at_beta_max:
        return "its best beta is at the model table's largest: beyond the table"
    return ""


def _fit_window(one: SpeedOutlines, start, source, fit_kwargs) -> OutlineFit:
    """One window's fit: from the previous window's optimum (the gel changes slowly), again
    from the start search when that lands outside the table or misses the shape."""
    fit = fit_outlines((one,), source=source, start=start, **fit_kwargs)
    if start is not None and (_out_of_range(fit) or fit.misfit_px[0] > MISFIT_WARN_PX):
        again = fit_outlines((one,), source=source, **fit_kwargs)
        if not _out_of_range(again) and again.misfit_px[0] <= fit.misfit_px[0]:
            return again
    return fit


def _values(fit: OutlineFit, common_rel: tuple[float, float]) -> dict:
    """A fitted window's columns: values, their errors (all, statistical, with the common
    scale errors), beta and the shape misfit."""
    g = np.array([1.0, 1.0 / max(fit.beta, 1e-12), 1.0])
    shape = MISFIT_SYS_PER_PX * float(fit.misfit_px[0])
    stat_G0, stat_Gamma = math.sqrt(fit.cov[0, 0]), math.sqrt(g @ fit.cov @ g)
    rel_G0 = math.hypot(stat_G0, fit.sys["edge"][0], shape)
    rel_Gamma = math.hypot(stat_Gamma, g @ fit.sys["edge"], shape)
    Gamma = 1e3 * fit.beta * fit.G0_Pa * fit.R0_m
    return {
        "G0_Pa": fit.G0_Pa,
        "G0_err_Pa": fit.G0_Pa * rel_G0,
        "G0_stat_err_Pa": fit.G0_Pa * stat_G0,
        "G0_total_err_Pa": fit.G0_Pa * math.hypot(rel_G0, common_rel[0]),
        "Gamma_mN_m": Gamma,
        "Gamma_err_mN_m": Gamma * rel_Gamma,
        "Gamma_stat_err_mN_m": Gamma * stat_Gamma,
        "Gamma_total_err_mN_m": Gamma * math.hypot(rel_Gamma, common_rel[1]),
        "beta": fit.beta,
        "misfit_px": float(fit.misfit_px[0]),
    }


def fit_windows(
    speed: SpeedOutlines,
    frames: Sequence[int],
    *,
    source,
    fps: float | None = None,
    times_s: Sequence[float] | None = None,
    window: int = WINDOW_FRAMES,
    common_rel: tuple[float, float] = (0.0, 0.0),
    **fit_kwargs,
) -> pd.DataFrame:
    """G0 and Gamma per window of consecutive frames of one speed (:data:`WINDOW_COLUMNS`).

    A window whose optimum leaves the model table, or whose fit fails, has no values and
    says why in ``message``; one whose shape misfit exceeds
    :data:`~sdt_pipeline.fit.contour.MISFIT_WARN_PX` keeps them and says so (the trend
    leaves both out).

    Parameters
    ----------
    speed : SpeedOutlines
        The outlines of the frames, in time order.
    frames : sequence of int
        Each outline's frame index (``t_s`` is the window's mean index over ``fps``; NaN
        without a frame rate).
    source : object
        The model (as :func:`~sdt_pipeline.fit.contour.fit_outlines`).
    fps : float, optional
    times_s : sequence of float, optional
        Each outline's time (a run's log clock); ``t_s`` is then the window's mean time.
    window : int
    common_rel : (float, float)
        The relative errors of G0 and Gamma common to all windows (rpm, delta_rho, pixel
        size: the bead's fit's), in ``G0_total_err_Pa`` and ``Gamma_total_err_mN_m``.
    **fit_kwargs
        ``pixel_size_um``, ``refractive_index``, ``R0_m``, ``delta_rho_kg_m3``, ...
    """
    rows, start = [], None
    frames = np.asarray(frames, dtype=int)
    times = None if times_s is None else np.asarray(times_s, dtype=float)
    for k, part in enumerate(_windows(len(speed.points_px_rc), window)):
        one = replace(  # the recording's edge calibration too
            speed,
            label=f"{speed.label} frames {frames[part][0]}-{frames[part][-1]}",
            points_px_rc=speed.points_px_rc[part],
            poses=speed.poses[part],
        )
        row = dict.fromkeys(WINDOW_COLUMNS, math.nan)
        row.update(
            window=k,
            first_frame=int(frames[part][0]),
            last_frame=int(frames[part][-1]),
            n_frames=part.stop - part.start,
            t_s=_window_time(frames[part], None if times is None else times[part], fps),
            message="",
        )
        rows.append(row)
        try:
            fit = _fit_window(one, start, source, fit_kwargs)
        except FitError as exc:
            row["message"] = f"not fitted: {exc}"
            continue
        if why := _out_of_range(fit):
            row["message"] = f"not fitted: {why}"
            continue
        row.update(_values(fit, common_rel))
        if fit.misfit_px[0] > MISFIT_WARN_PX:
            row["message"] = f"shape misfit {fit.misfit_px[0]:.2g} px (> {MISFIT_WARN_PX:g})"
        else:
            start = (math.log(fit.G0_Pa), fit.beta, math.log(fit.R0_m))
    return pd.DataFrame(rows, columns=WINDOW_COLUMNS)


#: A slope beyond this many of its errors is a trend (below it the report says "no trend").
TREND_NSIGMA = 3.0
#: From this many degrees of freedom (windows − 2) on, the windows' scatter about the line
#: sets the slope's error (up or down); with fewer it only scales the error up.
SCATTER_DOF = 4


def clean_windows(table: pd.DataFrame) -> np.ndarray:
    """Which windows have no message (fitted, not flagged): those the trend uses."""
    message = table["message"]
    return (message.isna() | (message.astype(str).str.strip() == "")).to_numpy(bool)


def window_trend(table: pd.DataFrame, value: str = "G0_Pa") -> dict:
    """The straight line through a window table's ``value`` against time, weighted by the
    windows' statistical errors: its slope per minute (per frame without a time axis) and its
    error. The windows' statistical errors treat the residual pattern of the outline as noise,
    but most of it (pixel-locking, the edge model) repeats in every window: with at least
    :data:`SCATTER_DOF` degrees of freedom the windows' own scatter about the line sets the
    error (× sqrt(chi²/dof)); with fewer it only scales it up.

    Returns
    -------
    dict
        ``slope`` and ``slope_err`` (``value``'s unit per ``unit``: "min", or "frame"
        without a frame rate), ``intercept`` (at t = 0), ``chi2``, ``dof``,
        ``from_scatter`` (the error scaled by the scatter), ``sigma`` (the slope's
        significance as a Gaussian σ: Student's t when the error is from the scatter),
        ``n_windows``, ``value``; ``{}``
        with fewer than 3 fitted windows. The common scale errors (rpm, Δρ, pixel size)
        are not in it: they scale the slope as they scale G0.
    """
    err_col = value.replace("_Pa", "_stat_err_Pa").replace("_mN_m", "_stat_err_mN_m")
    t = table["t_s"].to_numpy(float) / 60.0
    unit = "min"
    if not np.isfinite(t).all():
        t, unit = 0.5 * (table["first_frame"] + table["last_frame"]).to_numpy(float), "frame"
    y, e = table[value].to_numpy(float), table[err_col].to_numpy(float)
    ok = np.isfinite(y) & np.isfinite(e) & (e > 0) & clean_windows(table)
    if ok.sum() < 3:
        return {}
    t, y, w = t[ok], y[ok], 1.0 / e[ok] ** 2
    t0 = float(np.average(t, weights=w))
    A = np.column_stack([np.ones_like(t), t - t0])
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    coef = cov @ (A.T @ (w * y))
    dof = int(ok.sum()) - 2
    chi2 = float(np.sum(w * (y - A @ coef) ** 2))
    scatter = chi2 / dof if dof > 0 else 1.0
    scale = scatter if dof >= SCATTER_DOF else max(1.0, scatter)
    err = float(math.sqrt(cov[1, 1] * scale))
    z = abs(float(coef[1])) / err if err > 0 else math.inf
    # an error from the scatter is itself uncertain: Student's t with dof, as a Gaussian σ
    p = 2.0 * float(special.stdtr(dof, -z) if scale != 1.0 else special.ndtr(-z))
    return {
        "slope": float(coef[1]),
        "slope_err": err,
        "sigma": -float(special.ndtri(p / 2.0)) if p > 0 else math.inf,
        "unit": unit,
        "value": value,
        "intercept": float(coef[0] - coef[1] * t0),
        "chi2": chi2,
        "dof": dof,
        "from_scatter": scale != 1.0,
        "n_windows": int(ok.sum()),
    }


def trend_text(trend: dict, name: str = "G0", unit: str = "Pa") -> str:
    """The trend in words: "G0 rises by 1.9 ± 0.1 Pa/min (…σ; chi²/dof …)" or "no trend"."""
    if not trend:
        return f"{name}(t): fewer than 3 windows fitted, no trend stated"
    s, e, per, z = trend["slope"], trend["slope_err"], trend["unit"], trend["sigma"]
    fit = f"{trend['n_windows']} windows, chi²/dof {trend['chi2']:.3g}/{trend['dof']}"
    if trend["from_scatter"]:
        fit += ", error from the windows' scatter"
    if z < TREND_NSIGMA:
        return f"{name} shows no trend: {s:+.2g} ± {e:.2g} {unit}/{per} ({z:.1f} σ; {fit})"
    verb = "rises" if s > 0 else "falls"
    return f"{name} {verb} by {abs(s):.3g} ± {e:.2g} {unit}/{per} ({z:.1f} σ; {fit})"


def with_window_spread(result, table: pd.DataFrame | None):
    """The bead's result (its fit of the whole recording) with, for G0 and for Gamma whose
    windows show a trend (beyond :data:`TREND_NSIGMA`), a warning that the whole recording's
    value is a mean over a changing shape and half the windows' spread (about that value)
    in its systematic errors: a setting gel is not one shape, its one value no measurement."""
    if table is None:
        return result
    ok = clean_windows(table)
    spread, texts = {}, []
    for name, col, unit, value in (
        ("G0", "G0_Pa", "Pa", result.G0_Pa),
        ("Gamma", "Gamma_mN_m", "mN/m", result.Gamma_mN_m),
    ):
        trend, y = window_trend(table, col), table[col].to_numpy(float)[ok]
        if not trend or trend["sigma"] < TREND_NSIGMA:
            continue
        spread[name] = 0.5 * float(np.ptp([value, *y]))
        texts.append(f"{name} {y[0]:.3g} -> {y[-1]:.3g} {unit} ({trend_text(trend, name, unit)})")
    if not spread:
        return result
    message = (
        f"the shape changes over the recording: per window {'; '.join(texts)}: the whole"
        " recording's G0 and Gamma are a mean over it, not one state; half the windows' spread"
        " is included in their errors: G0(t), Gamma(t) per window are the result"
    )
    found = Finding("windows_trend", "warning", message, (), "shape changes: see G0(t)")
    dGamma = 1e-3 * spread.get("Gamma", 0.0)
    return laws.with_systematic(result, spread.get("G0", 0.0), dGamma, found)
