"""What a wrong refractive index does to a liquid drop's Γ(ω), and the one index error that
would explain the per-rpm values (a check of :mod:`sdt_pipeline.drop.checks`).

Across-axis lengths are divided by the index ``n`` of the outer fluid: a wrong ``n`` changes the
true D, so ``Γ ∝ D³ f(L/D)`` moves by ``d ln Γ / d ln n = -3 + g(L/D)``
(:func:`index_sensitivity`), which differs between short and long drops: a trend in L/D that
:func:`refractive_index_hypothesis` fits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from sdt_pipeline.drop.stats import weights_of
from solver.drop import vonnegut_log_slope

__all__ = ["IndexHypothesis", "index_sensitivity", "refractive_index_hypothesis"]

#: Relative step in ln(L/D) of the numerical derivative g = d ln f / d ln(L/D).
_LOG_STEP = 1e-4
# Lowest L/D at which f(L/D) is looked up (its table starts at 1 + 1e-8).
_MIN_ASPECT_RATIO = 1.0 + 1e-6


def index_sensitivity(aspect_ratio: ArrayLike) -> np.ndarray:
    """``d ln Γ / d ln n`` at each true L/D: ``-3 + g``, ``g = d ln f / d ln(L/D)``.

    A relative error ``ε`` of the refractive index divides every true D by ``1 + ε`` and
    multiplies L/D by it: ``Γ = f(L/D) Δρ ω² (D/2)³ / 4`` moves by ``(-3 + g) ε``. ``g`` is
    negative (f falls toward 1 as drops lengthen) and large for short drops (about -1.7 at
    L/D = 1.5, -0.6 at 2, -0.03 at 4), so the sensitivity differs from rpm to rpm.

    Parameters
    ----------
    aspect_ratio : array_like
        True L/D (> 1).

    Returns
    -------
    ndarray
    """
    x = np.maximum(np.asarray(aspect_ratio, dtype=float), _MIN_ASPECT_RATIO * (1 + _LOG_STEP))
    return -3.0 + vonnegut_log_slope(x)


@dataclass(frozen=True)
class IndexHypothesis:
    """The one refractive-index error that best explains the per-rpm Γ (see
    :func:`refractive_index_hypothesis`).

    Attributes
    ----------
    rel_error : float
        ``ε``: the index used is ``(1 + ε)`` times the one that makes Γ flat.
    rel_error_err : float
        Its 1-sigma error.
    n_suggested : float
        ``n / (1 + ε)``.
    p_value : float
        Goodness of fit of the points once ``ε`` is removed (nan below 3 points).
    sensitivity_spread : float
        ``max − min`` of ``d ln Γ / d ln n`` over the points: near 0 (long drops) an index
        error cannot make a trend, whatever its size.
    """

    rel_error: float
    rel_error_err: float
    n_suggested: float
    p_value: float
    sensitivity_spread: float

    def to_dict(self) -> dict[str, float]:
        """The fields as a JSON-ready dict."""
        return {
            "rel_error": self.rel_error,
            "rel_error_err": self.rel_error_err,
            "n_suggested": self.n_suggested,
            "p_value": self.p_value,
            "sensitivity_spread": self.sensitivity_spread,
        }


def refractive_index_hypothesis(
    aspect_ratio: ArrayLike, values: ArrayLike, errors: ArrayLike, *, refractive_index: float
) -> IndexHypothesis:
    """Fit ``Γ_i = Γ0 (1 + ε (s_i − s̄))``, ``s_i = d ln Γ/d ln n`` at the measured L/D.

    If the index used is ``(1 + ε)`` times the right one, the measured Γ_i carry the relative
    error ``ε s_i``; the part common to all points (``ε s̄``) is a scale, invisible here, and the
    rest is what this weighted linear fit finds. A good fit (``p_value`` not small) with a
    plausible ``ε`` points at n; a bad one says n alone does not explain the points.

    Parameters
    ----------
    aspect_ratio, values, errors : array_like
        Per point: true L/D, Γ and its 1-sigma error (equal weights when one is missing).
    refractive_index : float, keyword-only
        The index the analysis used.

    Returns
    -------
    IndexHypothesis
        nan fields below 3 points or when the sensitivities do not vary.
    """
    from scipy import special  # lazy (see solver.law_table); scipy.stats: slower still

    x, y, err = (np.asarray(a, dtype=float) for a in (aspect_ratio, values, errors))
    s = index_sensitivity(x)
    spread = float(np.ptp(s)) if s.size else math.nan
    nan = math.nan
    if x.size < 3 or not np.all(np.isfinite(s)) or spread <= 0:
        return IndexHypothesis(nan, nan, nan, nan, spread)
    w = weights_of(err)
    sm = np.sum(w * s) / np.sum(w)
    design = np.column_stack([np.ones_like(s), s - sm])
    sw = np.sqrt(w)
    (g0, g0_eps), *_ = np.linalg.lstsq(design * sw[:, None], y * sw, rcond=None)
    cov = np.linalg.inv((design * w[:, None]).T @ design)
    chi2 = float(np.sum(w * (y - design @ np.array([g0, g0_eps])) ** 2))
    eps = float(g0_eps / g0)
    eps_err = float(math.sqrt(cov[1, 1]) / abs(g0))
    p = float(special.chdtrc(x.size - 2, chi2))  # chi2.sf
    return IndexHypothesis(eps, eps_err, refractive_index / (1.0 + eps), p, spread)
