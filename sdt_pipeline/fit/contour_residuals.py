"""The contour fit's residuals: their correlation along the outline, the outline's shape
misfit per polar-angle bin, and the refitted shifts of the shared parameters by a change of
the residuals (an edge offset varying around the outline, a refractive index).

``problem`` is the fit's problem (:mod:`sdt_pipeline.fit.contour`): its ``points`` per frame,
``speed_of_frame``, ``speeds`` and whether it fits the edge offsets (``offsets``: the residuals
then end with the offset's prior).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sdt_pipeline.fit.contour_model import polar_points

__all__ = [
    "EDGE_PATTERNS",
    "MAX_LAG",
    "N_MISFIT_BINS",
    "misfit_profile",
    "point_phis",
    "refit_shift",
    "residual_tau",
    "varying_edge_shifts",
]

#: Polar-angle patterns of an edge offset varying around the outline (pole to equator), whose
#: refitted shifts of G0, beta and R0 are the ``edge`` systematic: a detector whose offset
#: depends on the edge's curvature or its direction to the pixel grid.
EDGE_PATTERNS = (2, 4, 6)
#: Polar-angle bins (pole to equator) of the misfit profile.
N_MISFIT_BINS = 16
#: Largest lag of the residuals' autocorrelation along the outline.
MAX_LAG = 8


def residual_tau(residuals: np.ndarray, sizes: Sequence[int]) -> float:
    """Variance inflation of a mean of residuals correlated along each frame's outline:
    ``1 + 2 sum_k rho_k`` over the lags while the pooled autocorrelation stays positive."""
    chunks, start = [], 0
    for size in sizes:
        chunks.append(residuals[start : start + size])
        start += size
    var = np.mean(residuals**2)
    tau = 1.0
    for lag in range(1, MAX_LAG + 1):
        prods = [np.sum(c[lag:] * c[:-lag]) for c in chunks if len(c) > lag]
        count = sum(len(c) - lag for c in chunks if len(c) > lag)
        if not count:
            break
        rho = float(np.sum(prods)) / count / var
        if rho <= 0:
            break
        tau += 2.0 * rho
    return tau


def refit_shift(normal, dr: np.ndarray, n: int = 3) -> np.ndarray:
    """The change of the first ``n`` shared parameters when the residuals change by ``dr``
    (re-fitted; ``normal``: the fit's
    :class:`~sdt_pipeline.fit.contour_problem.NormalEquations`)."""
    return normal.shift(dr)[:n]


def point_phis(problem, poses: np.ndarray, keep) -> np.ndarray:
    """The folded polar angle of every kept point about its frame's pose."""
    return np.concatenate(
        [
            polar_points(p[keep[i]], poses[i, :2], poses[i, 2])[0]
            for i, p in enumerate(problem.points)
        ]
    )


def varying_edge_shifts(problem, poses, keep, normal, amplitude_px: float, n: int = 3) -> dict:
    """The shifts of (ln G0, beta, ln R0) by an edge offset varying around the outline, one
    independent source per pattern ``cos(k phi)`` of :data:`EDGE_PATTERNS` at rms
    ``amplitude_px``, refitted (``edge`` for the first, the caps against the sides; with the
    edge offsets fitted, only the offset's variation biases the shape); the first ``n``
    shared parameters."""
    phi = point_phis(problem, poses, keep)
    out = {}
    for k in EDGE_PATTERNS:
        pattern = np.cos(k * phi)
        pattern *= amplitude_px / max(float(np.sqrt(np.mean(pattern**2))), 1e-12)
        dr = np.append(-pattern, 0) if problem.offsets else -pattern
        out["edge" if not out else f"edge_cos{k}"] = refit_shift(normal, dr, n)
    return out


def misfit_profile(problem, poses: np.ndarray, keep, r: np.ndarray, sizes) -> np.ndarray:
    """Per speed, the rms over polar-angle bins of the bin's mean residual (see OutlineFit)."""
    phi = point_phis(problem, poses, keep)
    speed = np.repeat(problem.speed_of_frame, sizes)
    bins = np.minimum((phi / (0.5 * np.pi) * N_MISFIT_BINS).astype(int), N_MISFIT_BINS - 1)
    out = []
    for s in range(len(problem.speeds)):
        on = speed == s
        sums = np.bincount(bins[on], weights=r[on], minlength=N_MISFIT_BINS)
        counts = np.bincount(bins[on], minlength=N_MISFIT_BINS)
        filled = counts > 0
        means = sums[filled] / counts[filled]
        if not means.size:
            out.append(math.nan)
            continue
        # the bins' means scatter by rms / sqrt(count) from noise alone: the excess is shape
        noise = np.mean(np.sum(r[on] ** 2) / np.count_nonzero(on) / counts[filled])
        out.append(float(np.sqrt(max(np.mean(means**2) - noise, 0.0))))
    return np.array(out)
