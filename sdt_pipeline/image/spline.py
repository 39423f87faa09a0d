"""The periodic cubic spline of a closed outline, in numpy (as ``scipy.interpolate.CubicSpline``
with ``bc_type="periodic"``, to rounding).

Why not scipy's: the frame stage's worker processes would import ``scipy.interpolate`` (with
``scipy.special``, ``scipy.linalg`` and ``scipy.sparse``) for this alone, a quarter of a second
of every worker's start. The system is the classic one for the knots' second derivatives, cyclic
tridiagonal and diagonally dominant: solved by the Thomas algorithm with the Sherman–Morrison
correction for its two corners.
"""

from __future__ import annotations

import numpy as np

__all__ = ["periodic_cubic"]


def _thomas(sub: list[float], diag: list[float], sup: list[float], rhs: np.ndarray) -> np.ndarray:
    """Solve a tridiagonal system (``sub[i]`` at ``(i, i-1)``, ``sup[i]`` at ``(i, i+1)``)
    without pivoting (diagonally dominant), for the columns of ``rhs`` ``(n, k)``; plain floats:
    a loop over a few hundred rows costs less in Python than in numpy's per-call overhead. The
    elimination's pivots once, then each column's two sweeps as a scalar recurrence."""
    n = len(diag)
    ratio, pivot = [0.0] * n, [0.0] * n
    den = diag[0]
    pivot[0], ratio[0] = den, sup[0] / den
    for i in range(1, n):
        den = diag[i] - sub[i] * ratio[i - 1]
        pivot[i], ratio[i] = den, sup[i] / den
    sub_pivot = list(zip(sub[1:], pivot[1:], strict=True))
    ratio_down = ratio[-2::-1]
    out = np.empty(rhs.shape)
    for j, col in enumerate(rhs.T.tolist()):
        d = col[0] / pivot[0]
        forward = [d]
        for v, (s_i, den) in zip(col[1:], sub_pivot, strict=True):
            d = (v - s_i * d) / den
            forward.append(d)
        x = forward[-1]
        back = [x]
        for d_i, c_i in zip(forward[-2::-1], ratio_down, strict=True):
            x = d_i - c_i * x
            back.append(x)
        out[:, j] = back[::-1]
    return out


def _second_derivatives(h: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """Second derivatives ``M`` at the knots of the periodic spline: for every knot ``i``
    (indices modulo ``n``), ``h[i-1] M[i-1] + 2 (h[i-1] + h[i]) M[i] + h[i] M[i+1] =
    6 (slope[i] - slope[i-1])``; ``h`` the knot spacings, ``slope`` the chords' slopes."""
    n = h.size
    h_list = h.tolist()
    diag = [2.0 * (a + b) for a, b in zip([h_list[-1], *h_list[:-1]], h_list, strict=True)]
    # the right-hand sides, and a last column for u (below)
    rhs = np.zeros((n, slope.shape[1] + 1))
    np.subtract(slope[1:], slope[:-1], out=rhs[1:, :-1])
    np.subtract(slope[0], slope[-1], out=rhs[0, :-1])
    rhs[:, :-1] *= 6.0
    # the matrix is T + u vᵀ, T tridiagonal: the corners (0, n-1) and (n-1, 0) are h[n-1]
    corner = h_list[-1]
    gamma = -diag[0]
    diag[0] -= gamma
    diag[-1] -= corner * corner / gamma
    rhs[0, -1], rhs[-1, -1] = gamma, corner
    sol = _thomas([0.0, *h_list[:-1]], diag, [*h_list[:-1], 0.0], rhs)
    y, z = sol[:, :-1], sol[:, -1]
    ratio = corner / gamma  # v = (1, 0, ..., 0, corner / gamma)
    v_y = y[0] + ratio * y[-1]
    v_z = z[0] + ratio * z[-1]
    return y - np.outer(z, v_y / (1.0 + v_z))


def periodic_cubic(knots: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The periodic cubic spline through ``values`` at ``knots``, evaluated at ``at``.

    Parameters
    ----------
    knots : ndarray, shape (n + 1,)
        Increasing knots; the spline's period is ``knots[-1] - knots[0]``.
    values : ndarray, shape (n + 1, k)
        Values at the knots (``values[-1]`` equal to ``values[0]``).
    at : ndarray, shape (m,)
        Where to evaluate, within ``[knots[0], knots[-1]]``.

    Returns
    -------
    ndarray, shape (m, k)
        (The transpose of a ``(k, m)`` array: each column contiguous.)
    """
    h = knots[1:] - knots[:-1]
    slope = (values[1:] - values[:-1]) / h[:, None]
    m_knot = _second_derivatives(h, slope)
    m_next = np.concatenate([m_knot[1:], m_knot[:1]])
    # each piece as a cubic in the distance t from its first knot, (k, 4, n): one gather
    hc = h[:, None]
    coef = np.stack(
        [
            values[:-1],
            slope - hc * (2.0 * m_knot + m_next) / 6.0,
            0.5 * m_knot,
            (m_next - m_knot) / (6.0 * hc),
        ]
    ).transpose(2, 0, 1)
    k = np.clip(np.searchsorted(knots, at, side="right") - 1, 0, h.size - 1)
    c = np.take(coef, k, axis=2)  # (faster than indexing the last axis)
    t = at - knots[k]
    return (((c[:, 3] * t + c[:, 2]) * t + c[:, 1]) * t + c[:, 0]).T
