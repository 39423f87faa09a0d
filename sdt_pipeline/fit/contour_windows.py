"""G0(t) and Gamma(t) at one fixed speed: the contour fit per window of consecutive frames.

One speed's outline fixes G0 and Gamma, so a long recording at a fixed speed gives them per
time window: the modulus of a gel that is still setting, swelling or degrading. Each window of
:data:`WINDOW_FRAMES` consecutive frames (the last one takes the remainder when it is at least
half a window) is fitted alone (:func:`~sdt_pipeline.fit.contour.fit_outlines`); its errors
are the parts that differ between windows (statistical, edge offset, shape misfit); the common
scale errors (rpm, delta_rho, pixel size) move every window alike and are left out, so a trend
is seen against the right errors. A window whose fit fails says why in its row.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from sdt_pipeline.errors import FitError
from sdt_pipeline.fit.contour import MISFIT_SYS_PER_PX, SpeedOutlines, fit_outlines

__all__ = ["WINDOW_COLUMNS", "WINDOW_FRAMES", "fit_windows"]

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
    "Gamma_mN_m",
    "Gamma_err_mN_m",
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


def fit_windows(
    speed: SpeedOutlines,
    frames: Sequence[int],
    *,
    source,
    fps: float | None = None,
    window: int = WINDOW_FRAMES,
    **fit_kwargs,
) -> pd.DataFrame:
    """G0 and Gamma per window of consecutive frames of one speed (:data:`WINDOW_COLUMNS`).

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
    window : int
    **fit_kwargs
        ``pixel_size_um``, ``refractive_index``, ``R0_m``, ``delta_rho_kg_m3``, ...
    """
    rows = []
    frames = np.asarray(frames, dtype=int)
    for k, part in enumerate(_windows(len(speed.points_px_rc), window)):
        one = SpeedOutlines(
            label=f"{speed.label} frames {frames[part][0]}-{frames[part][-1]}",
            omega_rad_s=speed.omega_rad_s,
            points_px_rc=speed.points_px_rc[part],
            poses=speed.poses[part],
            aspect_ratio=speed.aspect_ratio,
        )
        row = dict.fromkeys(WINDOW_COLUMNS, math.nan)
        row.update(
            window=k,
            first_frame=int(frames[part][0]),
            last_frame=int(frames[part][-1]),
            n_frames=part.stop - part.start,
            t_s=float(np.mean(frames[part])) / fps if fps else math.nan,
            message="",
        )
        try:
            fit = fit_outlines((one,), source=source, **fit_kwargs)
        except FitError as exc:
            row["message"] = str(exc)
            rows.append(row)
            continue
        g = np.array([1.0, 1.0 / max(fit.beta, 1e-12), 1.0])
        shape = MISFIT_SYS_PER_PX * float(fit.misfit_px[0])
        rel_G0 = math.hypot(math.sqrt(fit.cov[0, 0]), fit.sys["edge"][0], shape)
        rel_Gamma = math.hypot(math.sqrt(g @ fit.cov @ g), g @ fit.sys["edge"], shape)
        Gamma = fit.beta * fit.G0_Pa * fit.R0_m
        row.update(
            G0_Pa=fit.G0_Pa,
            G0_err_Pa=fit.G0_Pa * rel_G0,
            Gamma_mN_m=1e3 * Gamma,
            Gamma_err_mN_m=1e3 * Gamma * rel_Gamma,
            beta=fit.beta,
            misfit_px=float(fit.misfit_px[0]),
        )
        rows.append(row)
    return pd.DataFrame(rows, columns=WINDOW_COLUMNS)
