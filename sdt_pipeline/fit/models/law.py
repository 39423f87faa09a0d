"""A strain-energy law's model table with its parameter fitted, as a forward model.

:class:`LawModel` adapts a :class:`solver.law_table.LawTable` (the table of Mooney–Rivlin over
``c2``, of Gent over ``1/Jm``) to :class:`~sdt_pipeline.fit.models.protocol.ForwardModel` with
three fitted parameters ``(ln_G0, beta, q)``, ``q`` the table's coordinate of the law parameter
(``c2``, or ``1/Jm``: the neo-Hookean limit ``Jm -> inf`` is the bound ``q = 0``). With the law
parameter fixed the model is an :class:`~sdt_pipeline.fit.models.ElasticModel` of the table's
slice (:meth:`LawModel.at`). :class:`LawSpec` is what a fit reports about the law.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from sdt_pipeline.fit.models.elastic import BEYOND_TABLE_FACTOR, ElasticModel
from sdt_pipeline.fit.models.protocol import Parameter, cauchy_number
from solver.law_table import LawGrid, LawTable, LawTableSlice

__all__ = ["LawModel", "LawSpec", "coordinate_name"]

#: Smallest alpha of the search box (at the slowest point): a bead that is not deformed.
_ALPHA_MIN_SEARCH = 1e-9


def coordinate_name(grid: LawGrid) -> str:
    """The fitted parameter's name: ``"c2"``, or ``"inv_Jm"`` for ``1/Jm``."""
    return f"inv_{grid.parameter}" if grid.inverse else grid.parameter


@dataclass(frozen=True)
class LawSpec:
    """The law of a fit: its name, its fixed parameters (parameter units) and, when its
    parameter is fitted, the table grid that converts the fitted coordinate (the third fitted
    parameter) to the parameter."""

    law: str = "neo-hookean"
    fixed: Mapping[str, float] = field(default_factory=dict)
    grid: LawGrid | None = None


class LawModel:
    """A law table as a :class:`ForwardModel` in ``(ln_G0, beta, q)``.

    As :class:`ElasticModel`, d is continued linearly in alpha beyond the table's largest
    alpha (a guard rail for the optimiser; a fit landing there is flagged).

    Parameters
    ----------
    table : solver.law_table.LawTable
        The law's table.
    name : str
        Name reported with the fit.
    """

    def __init__(self, table: LawTable, *, name: str) -> None:
        self.table = table
        self.name = name
        self.grid = table.grid
        self.law = table.law
        self.provenance: Mapping[str, object] = table.provenance
        self.beta_max = table.beta_max
        self.q_range = table.q_range
        betas, qs = table.beta_nodes, np.asarray(self.grid.nodes, dtype=float)
        self.alpha_cap = float(max(np.max(table.alpha_max(betas, q)) for q in qs))
        self._last: tuple[tuple, tuple[np.ndarray, np.ndarray]] | None = None
        self.parameters = (
            Parameter(name="ln_G0", unit="ln(Pa)"),
            Parameter(name="beta", unit="1", lower=0.0, upper=self.beta_max),
            Parameter(
                name=coordinate_name(self.grid),
                unit="1",
                lower=self.q_range[0],
                upper=self.q_range[1],
            ),
        )

    def at(self, q: float) -> ElasticModel:
        """The model at a fixed coordinate ``q`` (2 fitted parameters)."""
        return ElasticModel(LawTableSlice(self.table, q), name=self.name)

    # ---- solver units, continued beyond the table's alpha ----

    def _split(self, alpha, beta, q: float):
        a, b = np.broadcast_arrays(
            np.asarray(alpha, dtype=float),
            np.clip(np.asarray(beta, dtype=float), 0.0, self.beta_max),
        )
        q = min(max(float(q), self.q_range[0]), self.q_range[1])
        cap = self.table.alpha_max(b, q) * (1.0 - 1e-12)
        return a, b, q, np.minimum(a, cap), a > cap

    def value_and_gradient(self, alpha, beta, q: float) -> tuple[np.ndarray, ...]:
        """``(d, dd/dalpha, dd/dbeta, dd/dq)``, d continued linearly beyond alpha_max (where
        the derivatives are the edge's)."""
        a, b, q, ac, out = self._split(alpha, beta, q)
        d, ga, gb, gq = self.table.value_and_gradient(ac, b, q)
        if np.any(out):
            d = np.where(out, d + ga * (a - ac), d)
        return d, ga, gb, gq

    def d(self, alpha, beta, q: float) -> np.ndarray:
        """d at ``(alpha, beta, q)`` (continued linearly beyond alpha_max)."""
        return self.value_and_gradient(alpha, beta, q)[0]

    def gradient(self, alpha, beta, q: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(dd/dalpha, dd/dbeta, dd/dq)``; beyond the edge those of the edge."""
        return self.value_and_gradient(alpha, beta, q)[1:]

    # ---- the ForwardModel protocol ----

    def _evaluate(
        self, params: Sequence[float], omega_rad_s: np.ndarray, R0_m: float, delta_rho_kg_m3: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """(d, Jacobian) at ``params``; the last one is kept (a least-squares step asks for
        the residuals and then the Jacobian at the same point)."""
        key = (tuple(map(float, params)), R0_m, delta_rho_kg_m3, omega_rad_s.tobytes())
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        u, beta, q = params
        a = delta_rho_kg_m3 * R0_m**2 * omega_rad_s**2 * math.exp(-u)
        d, ga, gb, gq = self.value_and_gradient(a, beta, q)
        jac = np.column_stack([-a * ga, np.broadcast_to(gb, a.shape), np.broadcast_to(gq, a.shape)])
        self._last = (key, (d, jac))
        return d, jac

    def predict(
        self,
        params: Sequence[float],
        omega_rad_s: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> np.ndarray:
        """d at each omega for ``params = (ln G0, beta, q)``."""
        return self._evaluate(params, omega_rad_s, R0_m, delta_rho_kg_m3)[0]

    def jacobian(
        self,
        params: Sequence[float],
        omega_rad_s: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> np.ndarray:
        """``(N, 3)``: by ln G0 (``-alpha dd/dalpha``), beta and q."""
        return self._evaluate(params, omega_rad_s, R0_m, delta_rho_kg_m3)[1]

    def contour_rz_um(
        self, params: Sequence[float], omega_rad_s: float, *, R0_m: float, delta_rho_kg_m3: float
    ) -> np.ndarray:
        """The table's contour at ``(alpha(omega), beta, q)``, in µm."""
        u, beta, q = params
        alpha = cauchy_number(
            omega_rad_s, G0_Pa=math.exp(u), R0_m=R0_m, delta_rho_kg_m3=delta_rho_kg_m3
        )
        return self.table.contour(alpha, beta, q) * R0_m * 1e6

    def search_bounds(
        self, omega_rad_s: np.ndarray, *, R0_m: float, delta_rho_kg_m3: float
    ) -> tuple[tuple[float, float], ...]:
        """ln G0 as :meth:`ElasticModel.search_bounds` (over the whole table), beta in
        ``[0, beta_max]``, q over the table."""
        k = delta_rho_kg_m3 * R0_m**2
        w2 = omega_rad_s**2
        u_lo = math.log(k * w2.max() / (BEYOND_TABLE_FACTOR * self.alpha_cap))
        u_hi = math.log(k * w2.min() / _ALPHA_MIN_SEARCH)
        return (u_lo, u_hi), (0.0, self.beta_max), self.q_range

    def initial_guess(
        self,
        omega_rad_s: np.ndarray,
        aspect_ratio: np.ndarray,
        sigma: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> tuple[float, float, float]:
        """The best of the fixed-q starts (:meth:`ElasticModel.initial_guess`) at the q nodes."""
        kw = {"R0_m": R0_m, "delta_rho_kg_m3": delta_rho_kg_m3}
        best: tuple[float, tuple[float, float, float]] | None = None
        for q in self.grid.nodes:
            u, beta = self.at(q).initial_guess(omega_rad_s, aspect_ratio, sigma, **kw)
            r = (self.predict((u, beta, q), omega_rad_s, **kw) - aspect_ratio) / sigma
            c2 = float(r @ r) if np.all(np.isfinite(r)) else math.inf
            if best is None or c2 < best[0]:
                best = (c2, (u, beta, float(q)))
        assert best is not None
        return best[1]
