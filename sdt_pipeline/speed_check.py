"""A speed that disagrees with its neighbours, named with its likely cause.

After a bead's fit, the points should scatter about the curve within their errors. One speed
far off while the others agree is a wrong point, not a wrong law (a law misfit bends every
residual): most often its rpm (frames at 11000 rpm named 12000), or a shape that was not
steady. :func:`check_speeds` names the recording, how far its d is from the fitted curve, and
the rpm at which the curve gives its d, with where its rpm came from.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from sdt_pipeline.config import Experiment
from sdt_pipeline.findings import Finding
from sdt_pipeline.physics import robust_sigma, rpm_from_omega
from sdt_pipeline.recordings import rpm_source

__all__ = ["SPEED_MIN_POINTS", "SPEED_NSIGMA", "SPEED_SPREAD_FACTOR", "check_speeds"]

#: A speed is named when its residual exceeds this many σ of its own error bar (with the
#: shape measurement's accuracy)...
SPEED_NSIGMA = 5.0
#: ...and this many times the robust spread of the other speeds' residuals (so that a law
#: that bends every residual, or error bars too small for all, names no single speed).
SPEED_SPREAD_FACTOR = 4.0
#: Fewer used points than this: one cannot be told from "the others".
SPEED_MIN_POINTS = 5
# The fitted curve is searched for the point's d within this factor of its ω.
_SEARCH = (0.6, 1.5)


def _rpm_that_fits(result: object, i: int) -> float:
    """The rpm at which the fitted curve gives point ``i``'s d (nan when it does not)."""
    w = float(result.omega_rad_s[i])
    grid = np.linspace(_SEARCH[0] * w, _SEARCH[1] * w, 721)
    try:
        curve = np.asarray(result.predict_aspect_ratio(grid), dtype=float)
    except Exception:
        return math.nan
    ok = np.isfinite(curve)
    grid, curve = grid[ok], curve[ok]
    d = float(result.aspect_ratio[i])
    if curve.size < 2 or np.any(np.diff(curve) <= 0) or not curve[0] <= d <= curve[-1]:
        return math.nan
    return float(rpm_from_omega(np.interp(d, curve, grid)))


def check_speeds(result: object, to_fit: pd.DataFrame, experiment: Experiment) -> list[Finding]:
    """The one speed far from the fitted curve while the others agree, if any.

    Parameters
    ----------
    result : FitResult
        The bead's fit (``aspect_ratio``, ``aspect_ratio_err``, ``residuals``, ``used``,
        ``omega_rad_s``, ``predict_aspect_ratio``).
    to_fit : DataFrame
        The speeds fitted, in the fit's order (``recording``, ``rpm``).
    experiment : Experiment

    Returns
    -------
    list[Finding]
        At most one warning, naming the recording, its rpm and the rpm its d fits.
    """
    used = np.asarray(result.used, bool)
    if int(used.sum()) < SPEED_MIN_POINTS or len(to_fit) != used.size:
        return []
    d = np.asarray(result.aspect_ratio, float)
    err = np.asarray(result.aspect_ratio_err, float)
    sigma = np.hypot(np.where(np.isfinite(err), err, 0.0), result.aspect_ratio_rel_sys * d)
    z = np.where(used, np.asarray(result.residuals, float) / sigma, 0.0)
    i = int(np.argmax(np.abs(z)))
    others = z[used & (np.arange(z.size) != i)]
    spread = max(robust_sigma(others, centre=0.0), 1.0)
    if not (abs(z[i]) > SPEED_NSIGMA and abs(z[i]) > SPEED_SPREAD_FACTOR * spread):
        return []
    row = to_fit.iloc[i]
    name, rpm = str(row["recording"]), float(row["rpm"])
    fits = _rpm_that_fits(result, i)
    at = f", which gives this d at ≈ {fits:.0f} rpm" if math.isfinite(fits) else ""
    message = (
        f"{name} ({rpm:g} rpm) disagrees with its neighbours: d = {d[i]:.4g} is {z[i]:+.0f} σ "
        f"from the curve fitted through the speeds (the others within {spread:.2g} σ){at}: is "
        f"its rpm right (from {rpm_source(name, experiment)})? Else its shape was not steady"
    )
    guess = f"≈ {fits:.0f} rpm?" if math.isfinite(fits) else "its rpm?"
    short = f"{rpm:g} rpm off the curve ({guess})"
    return [Finding("speed_outlier", "warning", message, ("videos",), short)]
