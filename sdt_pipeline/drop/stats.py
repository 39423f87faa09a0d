"""The statistics of a liquid drop's per-rpm Γ: their weighted mean with the Birge ratio
(:func:`weighted_mean`, :mod:`sdt_pipeline.drop.fit`) and a trend with a variable (ω, time), a
weighted straight line and whether its slope is a trend (:func:`trend_test`,
:mod:`sdt_pipeline.drop.checks`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "TREND_MIN_REL",
    "TREND_P_VALUE",
    "TrendTest",
    "WeightedMean",
    "trend_test",
    "weighted_mean",
    "weights_of",
]

#: A slope is a trend when its two-sided p-value is below this...
TREND_P_VALUE = 0.01
#: ...and it changes Γ by at least this fraction across the measured range (smaller changes are
#: within the per-frame method's accuracy and are not called a trend however significant).
TREND_MIN_REL = 0.005


@dataclass(frozen=True)
class TrendTest:
    """A weighted straight line through ``(x_i, Γ_i)`` and whether its slope is a trend.

    Attributes
    ----------
    variable : str
        What ``x`` is (``"omega_rad_s"``, ``"time_s"``).
    slope : float
        dΓ/dx (Γ's unit per x's unit).
    slope_err : float
        Its 1-sigma error, from the error bars, inflated by the line's own Birge ratio when the
        points scatter beyond their bars around the line as well.
    rel_change : float
        ``slope × (x_max − x_min) / mean``: the relative change of Γ across the range.
    p_value : float
        Two-sided p-value of the slope (nan below 3 points).
    significant : bool
        ``p_value < TREND_P_VALUE`` and ``|rel_change| >= TREND_MIN_REL``.
    n_points : int
    """

    variable: str
    slope: float
    slope_err: float
    rel_change: float
    p_value: float
    significant: bool
    n_points: int

    def to_dict(self) -> dict[str, object]:
        """The fields as a JSON-ready dict."""
        return {
            "variable": self.variable,
            "slope": self.slope,
            "slope_err": self.slope_err,
            "rel_change": self.rel_change,
            "p_value": self.p_value,
            "significant": self.significant,
            "n_points": self.n_points,
        }


def weights_of(errors: np.ndarray) -> np.ndarray:
    """1/σ² where every σ is a positive number; equal weights otherwise."""
    if errors.size and np.all(np.isfinite(errors)) and np.all(errors > 0):
        return 1.0 / errors**2
    return np.ones_like(errors)


def trend_test(
    x: ArrayLike, values: ArrayLike, errors: ArrayLike, *, variable: str = "omega_rad_s"
) -> TrendTest:
    """Is there a trend of ``values`` with ``x``? A weighted straight-line fit and its slope.

    Parameters
    ----------
    x, values, errors : array_like
        One entry per point; ``errors`` are 1-sigma (equal weights when one is missing).
    variable : str, keyword-only
        Name of ``x`` for the result.

    Returns
    -------
    TrendTest
        With nan slope and ``significant`` False below 3 points or when ``x`` does not vary.
    """
    from scipy import special  # lazy (see solver.law_table); scipy.stats: slower still

    x, y, err = (np.asarray(a, dtype=float) for a in (x, values, errors))
    n = int(x.size)
    if n < 3 or np.ptp(x) <= 0:
        return TrendTest(variable, math.nan, math.nan, math.nan, math.nan, False, n)
    w = weights_of(err)
    weighted = bool(np.all(np.isfinite(err)) and np.all(err > 0))
    xm = np.sum(w * x) / np.sum(w)
    ym = np.sum(w * y) / np.sum(w)
    sxx = np.sum(w * (x - xm) ** 2)
    slope = float(np.sum(w * (x - xm) * (y - ym)) / sxx)
    chi2_line = float(np.sum(w * (y - ym - slope * (x - xm)) ** 2))
    scale2 = chi2_line / (n - 2)
    if weighted:
        scale2 = max(scale2, 1.0)  # the bars set the scale unless the points exceed them
    slope_err = float(math.sqrt(scale2 / sxx))
    t = slope / slope_err if slope_err > 0 else math.inf
    # with a scale from the residuals, the slope's t has n - 2 degrees of freedom
    if not weighted or scale2 > 1.0:
        p = float(2.0 * special.stdtr(n - 2, -abs(t)))  # t(n - 2).sf
    else:
        p = float(2.0 * special.ndtr(-abs(t)))  # norm.sf
    rel = float(slope * np.ptp(x) / ym) if ym != 0 else math.nan
    significant = bool(p < TREND_P_VALUE and abs(rel) >= TREND_MIN_REL)
    return TrendTest(variable, slope, slope_err, rel, p, significant, n)


@dataclass(frozen=True)
class WeightedMean:
    """The weighted mean of values with 1-sigma errors, and how well they agree.

    Attributes
    ----------
    mean : float
    err : float
        Its error: ``err_unscaled × scale``.
    err_unscaled : float
        ``1/sqrt(Σ w)`` (or ``std/sqrt(N)`` without usable errors).
    scale : float
        The Birge ratio ``sqrt(χ²/dof)`` when above 1 (and the errors were used), else 1.
    chi2, p_value : float
        χ² of the values about the mean and its upper-tail probability (nan without errors).
    dof : int
        ``N − 1``.
    weighted : bool
        Whether the errors were used as weights.
    """

    mean: float
    err: float
    err_unscaled: float
    scale: float
    chi2: float
    p_value: float
    dof: int
    weighted: bool


def weighted_mean(
    values: Sequence[float] | np.ndarray, errors: Sequence[float] | np.ndarray
) -> WeightedMean:
    """The inverse-variance weighted mean, with the Birge ratio applied when ``R > 1``.

    Parameters
    ----------
    values, errors : array_like
        One or more values and their 1-sigma errors. When an error is missing or not positive,
        all values get equal weights and their scatter sets the error (``std/sqrt(N)``; nan
        for a single value).

    Returns
    -------
    WeightedMean

    Raises
    ------
    ValueError
        No value.
    """
    from scipy import special  # lazy (see solver.law_table); scipy.stats: slower still

    y, e = np.asarray(values, dtype=float), np.asarray(errors, dtype=float)
    n = int(y.size)
    if n == 0:
        raise ValueError("weighted_mean: no value")
    dof = n - 1
    if np.all(np.isfinite(e)) and np.all(e > 0):
        w = 1.0 / e**2
        mean = float(np.sum(w * y) / np.sum(w))
        err0 = float(1.0 / math.sqrt(np.sum(w)))
        chi2 = float(np.sum(w * (y - mean) ** 2))
        p = float(special.chdtrc(dof, chi2)) if dof > 0 else math.nan  # chi2.sf
        scale = max(1.0, math.sqrt(chi2 / dof)) if dof > 0 else 1.0
        return WeightedMean(mean, err0 * scale, err0, scale, chi2, p, dof, True)
    mean = float(np.mean(y))
    err0 = float(np.std(y, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return WeightedMean(mean, err0, err0, 1.0, math.nan, math.nan, dof, False)
