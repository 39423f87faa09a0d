"""The smooth background of a coarse frame: a low-degree 2-D polynomial fitted, robustly, to the
pixels away from anything bright (:func:`fit_background`; the lamp's glow varies smoothly
across the field). Used by :mod:`~sdt_pipeline.image.segment` and
:mod:`~sdt_pipeline.image.polarity`.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from sdt_pipeline.physics import robust_sigma

__all__ = ["BACKGROUND_DEGREE", "fit_background"]

# Background pixels used for the fit: plenty for a handful of coefficients.
BACKGROUND_SAMPLES = 4000
# Degree of the 2-D polynomial background: the lamp's glow varies smoothly across the field.
BACKGROUND_DEGREE = 2
# Coarse image sizes whose polynomial basis is kept (a recording has one; tests a few more).
BASIS_CACHE_SIZE = 8


def _powers(degree: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(degree + 1) for j in range(degree + 1 - i)]


def _poly_terms(rows: np.ndarray, cols: np.ndarray, shape, degree: int) -> np.ndarray:
    """``x**i * y**j`` for each term of :func:`_powers` (a factor ``x**0`` or ``y**0``, exactly
    1, left out), one row per point."""
    y = rows / max(shape[0], 1) - 0.5
    x = cols / max(shape[1], 1) - 0.5
    xp, yp = (
        [1.0, x, *(x**i for i in range(2, degree + 1))],
        [1.0, y, *(y**j for j in range(2, degree + 1))],
    )
    powers = _powers(degree)
    terms = np.empty((x.size, len(powers)))
    for k, (i, j) in enumerate(powers):
        terms[:, k] = xp[i] * yp[j] if i and j else (xp[i] if i else yp[j])
    return terms


@lru_cache(maxsize=BASIS_CACHE_SIZE)
def _grid_powers(shape: tuple[int, int], degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Powers ``0..degree`` of the row and of the column coordinates of a grid (read-only; a
    function of the shape alone, kept for the next frame of that size)."""
    y = np.arange(shape[0]) / max(shape[0], 1) - 0.5
    x = np.arange(shape[1]) / max(shape[1], 1) - 0.5
    vy = y[:, None] ** np.arange(degree + 1)[None, :]
    vx = x[:, None] ** np.arange(degree + 1)[None, :]
    vy.flags.writeable = vx.flags.writeable = False
    return vy, vx


def _poly_grid(coef: np.ndarray, shape, degree: int) -> np.ndarray:
    """The polynomial of :func:`_poly_terms` evaluated on the whole grid (separably)."""
    cmat = np.zeros((degree + 1, degree + 1))
    for c, (i, j) in zip(coef, _powers(degree), strict=True):
        cmat[j, i] = c
    vy, vx = _grid_powers(tuple(shape), degree)
    return (vy @ cmat @ vx.T).astype(np.float32)


def _lstsq(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # normal equations: a handful of well-scaled terms (coordinates in [-0.5, 0.5])
    return np.linalg.solve(a.T @ a + 1e-12 * np.eye(a.shape[1]), a.T @ b)


def fit_background(coarse: np.ndarray, exclude: np.ndarray, *, degree: int = BACKGROUND_DEGREE):
    """Smooth polynomial background of a coarse image, fitted outside ``exclude``.

    Parameters
    ----------
    coarse : ndarray
        2-D ``(row, col)`` image.
    exclude : ndarray of bool
        Pixels not to use (bright objects and their surroundings).
    degree : int, keyword-only
        Total degree of the polynomial in ``(row, col)``.

    Returns
    -------
    background : ndarray of float32
        The fitted surface, same shape as ``coarse``.
    noise : float
        Robust standard deviation (:func:`~sdt_pipeline.physics.robust_sigma`) of the residual
        at the fitted pixels.
    """
    n_keep = exclude.size - np.count_nonzero(exclude)
    n_terms = (degree + 1) * (degree + 2) // 2
    if n_keep < 4 * n_terms:  # nothing left to fit: a flat background at a low percentile
        level = float(np.percentile(coarse, 5))
        return np.full(coarse.shape, level, np.float32), float(np.std(coarse))
    # a regular sub-grid of about BACKGROUND_SAMPLES pixels (before looking for the kept ones)
    stride = max(1, int(np.sqrt(n_keep / BACKGROUND_SAMPLES)))
    keep = ~exclude[::stride, ::stride]
    rr, cc = np.nonzero(keep)
    vals = coarse[::stride, ::stride][keep].astype(np.float64)
    terms = _poly_terms(rr * stride, cc * stride, coarse.shape, degree)
    coef = _lstsq(terms, vals)
    # one robust re-fit: drop dust and reflections that survived the exclusion
    resid = vals - terms @ coef
    mad = robust_sigma(resid)
    good = np.abs(resid) < 4 * max(mad, 1e-12)
    if np.count_nonzero(good) > 4 * n_terms:
        terms, vals = np.compress(good, terms, axis=0), vals[good]
        coef = _lstsq(terms, vals)
        mad = robust_sigma(vals - terms @ coef)
    return _poly_grid(coef, coarse.shape, degree), float(mad)
