"""A law's bend or a calibration's: neo-Hookean with every d scaled by a fitted factor.

The measured aspect ratio is proportional to the refractive index the images are corrected
with (the capillary magnifies the radial axis by it), so an index off by 1.5 % scales every
d by 1.5 %: near d = 1 that is an offset, and it bends d(ω) the way a law that stiffens or
softens with strain does. A law with a fitted parameter (Mooney–Rivlin's c2, Gent's Jm)
then fits better than neo-Hookean and gives a confident wrong G0 (a render at n = 1.28
instead of 1.299: Gent, G0 −3.9σ). :func:`scaled_neo_hookean` fits neo-Hookean with a
common factor ``s`` on d (one more parameter, for Akaike's criterion); when that fits as well
as the law, the data cannot tell the law from a wrong index (or another error scaling d: the
axis, the edges' bias), and :mod:`sdt_pipeline.fit.laws` says so.

A wrong pixel size or density difference does not bend d(ω): d is a ratio of lengths, and
both only rescale G0 and Γ (:mod:`sdt_pipeline.fit.systematics`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from sdt_pipeline.errors import FitError
from sdt_pipeline.fit.inputs import FitInputs, FitOptions, MeasuredSeries
from sdt_pipeline.fit.result import FitResult

__all__ = ["INDEX_SCALE_RANGE", "LOOKALIKE_WORDS", "IndexBend", "scaled_neo_hookean"]

#: The factors on d searched: a refractive index off by up to 5 % (beyond, the pipeline's
#: checks of the walls and of d < 1 see it).
INDEX_SCALE_RANGE = (0.95, 1.05)
#: What else bends d(ω) as a law does, for the law warnings (written once here).
LOOKALIKE_WORDS = (
    "a wrong refractive index ([optics] refractive_index: every d scales with it), a tilted"
    " axis or a bias of the edges bend d(ω) as a stiffening or softening law does (a wrong"
    " pixel size or density difference only rescales G0 and Γ): check them before changing"
    " the law"
)


@dataclass(frozen=True)
class IndexBend:
    """The neo-Hookean fit with every d multiplied by ``scale`` (fitted): its Akaike
    criterion ``aic`` (counting ``scale`` as a parameter) and ``G0_Pa``, ``Gamma_N_m``."""

    scale: float
    aic: float
    G0_Pa: float
    Gamma_N_m: float


def _scaled(series: MeasuredSeries, s: float) -> MeasuredSeries:
    sigma = series.sigma * s if series.weighted else series.sigma
    return replace(
        series,
        aspect_ratio=series.aspect_ratio * s,
        aspect_ratio_err=series.aspect_ratio_err * s,
        sigma=sigma,
    )


def scaled_neo_hookean(
    series: MeasuredSeries,
    inputs: FitInputs,
    options: FitOptions,
    *,
    fit_one: Callable[..., FitResult],
    criterion: Callable[[FitResult], float],
) -> IndexBend | None:
    """The neo-Hookean fit of ``series`` with a common factor on d fitted in
    :data:`INDEX_SCALE_RANGE` (``criterion``: the comparison's AIC); None when it fails."""
    from scipy.optimize import minimize_scalar  # lazy (see solver.law_table)

    opts = replace(options, law="neo-hookean", law_params={}, fe_check=False, intervals=False)
    fits: dict[float, FitResult] = {}

    def aic_at(s: float) -> float:
        try:
            fits[s] = fit_one(_scaled(series, s), inputs, opts, suggest_law_auto=False)
        except FitError:
            return math.inf
        return criterion(fits[s])

    best = minimize_scalar(aic_at, bounds=INDEX_SCALE_RANGE, method="bounded",
                           options={"xatol": 1e-4})  # fmt: skip
    s = float(best.x)
    if not (math.isfinite(best.fun) and s in fits):
        return None
    r = fits[s]
    return IndexBend(s, float(best.fun) + 2.0, r.G0_Pa, r.Gamma_N_m)
