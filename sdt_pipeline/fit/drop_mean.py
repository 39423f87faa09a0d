"""The weighted mean of a drop's per-speed Γ, and its statistical and edge parts apart."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = ["WeightedMean", "edge_split", "weighted_mean"]

_COLUMNS = ("Gamma_stat_err_mN_m", "Gamma_edge_err_mN_m")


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


def edge_split(points: pd.DataFrame, mean: WeightedMean) -> tuple[float, float | None]:
    """The weighted mean's statistical error and the edge's relative systematic error.

    The speeds are weighted by their whole errors (``Gamma_err_mN_m``: the statistical and the
    edge's parts in quadrature, so a speed whose Γ the edge makes uncertain counts less; the
    :class:`WeightedMean` ``mean`` of them). The mean's statistical
    error is then ``sqrt(Σ w² σ_stat²) / Σ w`` times the Birge ratio, and the edge's part
    ``Σ w δ_edge / Σ w`` (common to all speeds: it does not average out), relative to Γ.

    Parameters
    ----------
    points : DataFrame
        The speeds used: ``Gamma_err_mN_m``, and ``Gamma_stat_err_mN_m``,
        ``Gamma_edge_err_mN_m`` when the measurement wrote them.
    mean : WeightedMean
        Their weighted mean.

    Returns
    -------
    (float, float or None)
        The statistical error (mN/m) and the edge's relative error; without the columns (an
        older table), the mean's error and None.
    """
    if not mean.weighted or any(c not in points.columns for c in _COLUMNS):
        return mean.err, None
    stat, edge = (points[c].to_numpy(float) for c in _COLUMNS)
    if not (np.all(np.isfinite(stat)) and np.all(np.isfinite(edge))):
        return mean.err, None
    w = 1.0 / points["Gamma_err_mN_m"].to_numpy(float) ** 2
    stat_err = float(np.sqrt(np.sum(w**2 * stat**2)) / np.sum(w)) * mean.scale
    return stat_err, float(np.sum(w * edge) / np.sum(w)) / abs(mean.mean)
