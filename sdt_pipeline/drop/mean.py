"""A drop's weighted mean of per-speed Γ (:func:`~sdt_pipeline.drop.stats.weighted_mean`) split
into its statistical and edge parts."""

from __future__ import annotations

import numpy as np
import pandas as pd

from sdt_pipeline.drop.stats import WeightedMean

__all__ = ["edge_split"]

_COLUMNS = ("Gamma_stat_err_mN_m", "Gamma_edge_err_mN_m")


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
