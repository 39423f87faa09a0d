"""Large-deformation coefficients: d ~ a(beta) sqrt(alpha) + b(beta) for d in [2.5, 6].

Two sources behind one type:

- ``"fe"``: fitted here, for each beta node of the shipped model table, by least squares of
  ``d = a sqrt(alpha) + b`` over ``d`` in :data:`D_RANGE` (points uniform in sqrt(alpha)),
  then interpolated in beta by a cubic spline;
- ``"paper"``: the cubic fits ``K1 + K2 beta + K3 beta**2 + K4 beta**3`` of the paper's
  Table I (Carbonaro et al.), valid for beta in [0, 12].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

#: Fit range of the aspect ratio (the paper's, matching its experiments).
D_RANGE = (2.5, 6.0)
#: Table I of the paper: (K1, K2, K3, K4) of a(beta) and b(beta).
PAPER_A = (0.4422, -0.02848, 1.69e-3, -6.65e-5)
PAPER_B = (0.3327, -0.3467, 3.12e-2, -1.23e-3)
#: Beta range of the paper's fits (its FE runs covered beta in [0, 12]).
PAPER_BETA_MAX = 12.0


@dataclass(frozen=True)
class ABCoefficients:
    """a(beta) and b(beta) of ``d = a sqrt(alpha) + b``.

    Attributes
    ----------
    source : {"fe", "paper"}
        Where the coefficients come from.
    beta_nodes, a_nodes, b_nodes : ndarray
        The tabulated values (for ``"paper"``: the cubics sampled at integer beta).
    beta_max : float
        Upper end of the valid beta range (lower end 0).
    """

    source: str
    beta_nodes: np.ndarray = field(repr=False)
    a_nodes: np.ndarray = field(repr=False)
    b_nodes: np.ndarray = field(repr=False)
    beta_max: float

    def _check(self, beta) -> np.ndarray:
        b = np.asarray(beta, dtype=float)
        if np.any(~np.isfinite(b)) or np.any(b < 0) or np.any(b > self.beta_max):
            raise ValueError(f"beta outside [0, {self.beta_max:g}] of the {self.source} a, b")
        return b

    @cached_property
    def _splines(self) -> tuple[CubicSpline, CubicSpline]:
        return CubicSpline(self.beta_nodes, self.a_nodes), CubicSpline(
            self.beta_nodes, self.b_nodes
        )

    def a(self, beta) -> np.ndarray:
        """Slope a(beta) (vectorised)."""
        b = self._check(beta)
        if self.source == "paper":
            return np.polynomial.polynomial.polyval(b, PAPER_A)
        return self._splines[0](b)

    def b(self, beta) -> np.ndarray:
        """Intercept b(beta) (vectorised)."""
        bb = self._check(beta)
        if self.source == "paper":
            return np.polynomial.polynomial.polyval(bb, PAPER_B)
        return self._splines[1](bb)

    def beta_for_b(self, intercept) -> np.ndarray:
        """Inverse of the (decreasing) b(beta): the beta whose intercept is ``intercept``.

        Raises
        ------
        ValueError
            ``intercept`` outside ``[b(beta_max), b(0)]``.
        """
        vals = np.atleast_1d(np.asarray(intercept, dtype=float))
        lo, hi = float(self.b(self.beta_max)), float(self.b(0.0))
        out = np.empty(vals.shape)
        for i, v in np.ndenumerate(vals):
            if not lo <= v <= hi:
                raise ValueError(
                    f"intercept b = {v:g} outside [{lo:.4g}, {hi:.4g}] of the {self.source} b(beta)"
                )
            out[i] = brentq(lambda x, v=v: float(self.b(x)) - v, 0.0, self.beta_max, xtol=1e-13)
        return out.reshape(np.shape(intercept))

    def to_dict(self) -> dict:
        """JSON-ready dict (nodes and, for the paper, its Table I coefficients)."""
        out = {
            "source": self.source,
            "d_range": list(D_RANGE),
            "beta": self.beta_nodes.tolist(),
            "a": self.a_nodes.tolist(),
            "b": self.b_nodes.tolist(),
        }
        if self.source == "paper":
            out["K_a"] = list(PAPER_A)
            out["K_b"] = list(PAPER_B)
        return out


def fe_coefficients_from_table(table) -> ABCoefficients:
    """Fit a, b at each beta node of a :class:`~solver.table.ModelTable`."""
    from solver.table import fit_ab

    betas = table.beta_nodes
    ab = np.array([fit_ab(table, float(b), d_range=D_RANGE) for b in betas])
    return ABCoefficients(
        source="fe", beta_nodes=betas, a_nodes=ab[:, 0], b_nodes=ab[:, 1], beta_max=table.beta_max
    )


@lru_cache(maxsize=2)
def ab_coefficients(source: str = "fe") -> ABCoefficients:
    """a(beta), b(beta) from the shipped FE table (``"fe"``) or the paper's cubics.

    Parameters
    ----------
    source : {"fe", "paper"}
        ``"fe"``: fitted to the shipped model table over d in [2.5, 6]; ``"paper"``: Table I.

    Returns
    -------
    ABCoefficients
    """
    if source == "paper":
        nodes = np.arange(0.0, PAPER_BETA_MAX + 1.0)
        return ABCoefficients(
            source="paper",
            beta_nodes=nodes,
            a_nodes=np.polynomial.polynomial.polyval(nodes, PAPER_A),
            b_nodes=np.polynomial.polynomial.polyval(nodes, PAPER_B),
            beta_max=PAPER_BETA_MAX,
        )
    if source == "fe":
        from solver.table import load_table

        return fe_coefficients_from_table(load_table())
    raise ValueError(f"unknown a, b source {source!r}: expected 'fe' or 'paper'")
