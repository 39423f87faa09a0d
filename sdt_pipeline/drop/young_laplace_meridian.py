"""The exact meridians of the rotating liquid drop (Princen's family, ``lam`` its member) at the
nodes a Young–Laplace fit (:mod:`~sdt_pipeline.drop.young_laplace`) compares with the edge
points: the quarter meridian from the equator to the pole in units of the apex radius b."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solver.drop_family import (
    drop_table,
    first_integral,
    pt_from_lam,
    rho_alpha_gap,
    tau_max,
    zeta,
)

__all__ = [
    "LAM_BOUNDS",
    "MERIDIAN_NODES",
    "Meridian",
    "lam_for_aspect_ratio",
    "meridian",
    "meridians",
]

# Meridian nodes in tau (equator 0 .. pole tau_max): the caps (the last CAP_SPAN_TAU of tau,
# where all the curvature is) CAP_DENSITY times denser than the near-cylinder body; the layout
# is continuous in lam, so a finite difference in lam compares corresponding points.
MERIDIAN_NODES = 257
CAP_SPAN_TAU, BODY_DENSITY = 8.0, 0.1
# Gauss–Legendre nodes per interval for X (exact to ~1e-12 with the layout above).
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(4)
#: Range of lam the fit may explore: L/D from ~1 + 1e-6 (sphere) to ~35.
LAM_BOUNDS = (-15.0, 60.0)


@dataclass(frozen=True)
class Meridian:
    """A quarter meridian of the rotating drop in units of b, from the equator to the pole.

    Attributes
    ----------
    lam, rho, alpha, alpha_gap : float
        The family member (``ρ = r/b``, ``α``, ``4/27 − α``).
    r, x, sin_phi : ndarray
        Distance from the axis ``R``, position along it from the equator ``X`` and ``sin φ`` at
        the nodes (equator ``(ρ, 0)`` first, pole ``(0, L/2)`` last).
    """

    lam: float
    rho: float
    alpha: float
    alpha_gap: float
    r: np.ndarray
    x: np.ndarray
    sin_phi: np.ndarray

    @property
    def half_length(self) -> float:
        """``L / 2`` in units of b."""
        return float(self.x[-1])

    @property
    def aspect_ratio(self) -> float:
        """``L / D`` (true lengths)."""
        return float(self.x[-1] / self.rho)

    @property
    def curvature(self) -> np.ndarray:
        """Meridional curvature ``dφ/ds = 1 − 3 α R²`` at the nodes (1/b)."""
        return 1.0 - 3.0 * self.alpha * self.r**2


def _tau_nodes(tmax: np.ndarray) -> np.ndarray:
    """Node layout (a row per ``tmax``): piecewise uniform, the body BODY_DENSITY times coarser
    than the caps."""
    split = np.maximum(tmax - CAP_SPAN_TAU, 0.0)
    body = BODY_DENSITY * split
    u = np.linspace(0.0, body + (tmax - split), MERIDIAN_NODES, axis=-1)
    return np.where(u < body[:, None], u / BODY_DENSITY, split[:, None] + (u - body[:, None]))


def meridians(lams: tuple[float, ...]) -> list[Meridian]:
    """:func:`meridian` of each ``lam``, computed together (one pass of numpy calls)."""
    lam = np.asarray(lams, dtype=float)
    p, t = pt_from_lam(lam)
    rho, alpha, gap = rho_alpha_gap(p, t)
    tau = _tau_nodes(tau_max(p, t))
    lo, hi = tau[:, :-1, None], tau[:, 1:, None]
    half = 0.5 * (hi - lo)
    quad = lo + half * (_GL_NODES + 1.0)
    # the first integral at the nodes and at the quadrature's points in one evaluation
    r, h, g = first_integral(
        p[:, None], t[:, None], np.concatenate([tau, quad.reshape(lam.size, -1)], axis=1)
    )
    h_q, g_q = (v[:, MERIDIAN_NODES:].reshape(quad.shape) for v in (h, g))
    x = np.cumsum((half * _GL_WEIGHTS * h_q * g_q).sum(axis=2), axis=1)
    x = np.concatenate([np.zeros((lam.size, 1)), x], axis=1)
    r, sin_phi = r[:, :MERIDIAN_NODES], h[:, :MERIDIAN_NODES]
    r[:, -1], sin_phi[:, 0] = 0.0, 1.0  # the pole exactly on the axis; the equator's tangent
    sin_phi = np.clip(sin_phi, -1.0, 1.0)
    return [
        Meridian(
            float(lam[i]), float(rho[i]), float(alpha[i]), float(gap[i]), r[i], x[i], sin_phi[i]
        )
        for i in range(lam.size)
    ]


def meridian(lam: float) -> Meridian:
    """The exact quarter meridian of the family member ``lam`` (see the module docstring)."""
    return meridians((lam,))[0]


def lam_for_aspect_ratio(aspect_ratio: float) -> float:
    """``lam`` of the drop with this true ``L/D`` (table, ~1e-9; clipped to a start range)."""
    x = float(np.clip(aspect_ratio, 1.0 + 1e-4, 30.0))
    return float(np.clip(drop_table().lam_of_zx(zeta(x - 1.0)), *LAM_BOUNDS))
