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
    a loop over a few hundred rows costs less in Python than in numpy's per-call overhead."""
    n = len(diag)
    rows = rhs.tolist()
    c = [0.0] * n
    d = [rows[0]] * n
    den = diag[0]
    c[0] = sup[0] / den
    d[0] = [v / den for v in rows[0]]
    for i in range(1, n):
        den = diag[i] - sub[i] * c[i - 1]
        c[i] = sup[i] / den
        prev, s_i = d[i - 1], sub[i]
        d[i] = [(v - s_i * p) / den for v, p in zip(rows[i], prev, strict=True)]
    x = [d[-1]] * n
    for i in range(n - 2, -1, -1):
        nxt, c_i = x[i + 1], c[i]
        x[i] = [v - c_i * q for v, q in zip(d[i], nxt, strict=True)]
    return np.array(x)


def _second_derivatives(h: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """Second derivatives ``M`` at the knots of the periodic spline: for every knot ``i``
    (indices modulo ``n``), ``h[i-1] M[i-1] + 2 (h[i-1] + h[i]) M[i] + h[i] M[i+1] =
    6 (slope[i] - slope[i-1])``; ``h`` the knot spacings, ``slope`` the chords' slopes."""
    n = h.size
    diag = 2.0 * (np.roll(h, 1) + h)
    rhs = 6.0 * (slope - np.roll(slope, 1, axis=0))
    # the matrix is T + u vᵀ, T tridiagonal: the corners (0, n-1) and (n-1, 0) are h[n-1]
    corner = float(h[-1])
    gamma = -float(diag[0])
    t_diag = diag.copy()
    t_diag[0] -= gamma
    t_diag[-1] -= corner * corner / gamma
    sub = [0.0, *h[:-1].tolist()]
    sup = [*h[:-1].tolist(), 0.0]
    u = np.zeros((n, 1))
    u[0, 0], u[-1, 0] = gamma, corner
    sol = _thomas(sub, t_diag.tolist(), sup, np.hstack([rhs, u]))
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
    """
    h = np.diff(knots)
    slope = np.diff(values, axis=0) / h[:, None]
    m_knot = _second_derivatives(h, slope)
    m_next = np.roll(m_knot, -1, axis=0)
    k = np.clip(np.searchsorted(knots, at, side="right") - 1, 0, h.size - 1)
    hk = h[k][:, None]
    lo = (at - knots[k])[:, None]
    hi = (knots[k + 1] - at)[:, None]
    mk, mn = m_knot[k], m_next[k]
    return (
        (mk * hi**3 + mn * lo**3) / (6.0 * hk)
        + (values[k] / hk - mk * hk / 6.0) * hi
        + (values[k + 1] / hk - mn * hk / 6.0) * lo
    )
