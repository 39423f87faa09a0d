"""The direct DOLFINx solve of a strain-energy law as a forward model (:class:`FEModel`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

import solver
from sdt_pipeline.fit.models.elastic import REL_STEP, ElasticModel, elastic_parameters
from sdt_pipeline.fit.models.protocol import Parameter, cauchy_number

__all__ = ["FEModel", "FESolution"]


@dataclass(frozen=True, eq=False)
class FESolution:
    """Direct FE equilibria at the points of a series (in the series' order).

    ``alpha``: the Cauchy numbers solved; ``aspect_ratio``: d of each; ``contours_rz_um``: the
    contours ``(N, 2)`` in µm (true scale).
    """

    alpha: np.ndarray
    aspect_ratio: np.ndarray
    contours_rz_um: tuple[np.ndarray, ...]


@dataclass(frozen=True)
class FEModel:
    """The direct DOLFINx solve of a strain-energy law as a :class:`ForwardModel`.

    One continuation sweep (:func:`solver.sweep`) per evaluation, through the series' alphas at
    one beta: seconds to minutes, so it checks a table at an optimum rather than being fitted
    (its :meth:`jacobian` takes finite differences, two more sweeps; its start comes from the
    biaxial approximation). Needs DOLFINx (:func:`solver.fem_available`).

    Parameters
    ----------
    law : str
        Strain-energy law (:mod:`solver.laws`).
    law_params : mapping
        The law's parameters (fixed), as :func:`solver.sweep` takes them.
    mesh : str, int or (int, int)
        As :func:`solver.sweep`.
    """

    law: str = "neo-hookean"
    law_params: Mapping[str, float] = field(default_factory=dict)
    mesh: str | int | tuple[int, int] = "default"

    @classmethod
    def checking(cls, table: ElasticModel, *, mesh: str | int | None = None) -> FEModel:
        """The FE model a table claims to interpolate: its law and law parameters, and the
        mesh it was built with unless ``mesh`` is given."""
        if mesh is None:
            mesh = table.provenance.get("mesh", "default")
        # a law table's slice at its neo-Hookean limit (Jm = inf) is solved as neo-Hookean
        if table.provenance.get("solved_law") == "neo-hookean":
            return cls(law="neo-hookean", law_params={}, mesh=mesh)
        return cls(law=table.law, law_params=dict(table.law_params), mesh=mesh)

    @property
    def name(self) -> str:
        """``fe-<law>``."""
        return f"fe-{self.law}"

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        """``(ln_G0, beta)`` fitted, the law's parameters fixed."""
        return elastic_parameters(math.inf, self.law_params)

    @property
    def provenance(self) -> Mapping[str, object]:
        """The solver and its settings."""
        return {
            "solver": "solver.sweep",
            "law": self.law,
            "law_params": dict(self.law_params),
            "mesh": self.mesh,
        }

    def solve(
        self,
        params: Sequence[float],
        omega_rad_s: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> FESolution:
        """One sweep through the series' alphas (in increasing order) at the given beta.

        Raises :class:`solver.SolverConvergenceError` when Newton fails.
        """
        u, beta = params
        alpha = cauchy_number(
            omega_rad_s, G0_Pa=math.exp(u), R0_m=R0_m, delta_rho_kg_m3=delta_rho_kg_m3
        )
        order = np.argsort(alpha)
        states = solver.sweep(
            beta,
            [float(a) for a in alpha[order]],
            law=self.law,
            mesh=self.mesh,
            law_params=dict(self.law_params) or None,
        )
        d_fe = np.empty_like(alpha)
        contours: list[np.ndarray] = [np.empty((0, 2))] * alpha.size
        for i, st in zip(order, states, strict=True):
            d_fe[i] = st.aspect_ratio
            contours[i] = np.asarray(st.contour_rz, dtype=float) * R0_m * 1e6
        return FESolution(alpha=alpha, aspect_ratio=d_fe, contours_rz_um=tuple(contours))

    def predict(
        self,
        params: Sequence[float],
        omega_rad_s: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> np.ndarray:
        """d of the FE equilibria."""
        return self.solve(
            params, omega_rad_s, R0_m=R0_m, delta_rho_kg_m3=delta_rho_kg_m3
        ).aspect_ratio

    def jacobian(
        self,
        params: Sequence[float],
        omega_rad_s: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> np.ndarray:
        """Forward differences in ln G0 and beta (two more sweeps)."""
        kw = {"R0_m": R0_m, "delta_rho_kg_m3": delta_rho_kg_m3}
        u, beta = params
        d0 = self.predict(params, omega_rad_s, **kw)
        hu = REL_STEP * max(abs(u), 1.0)
        hb = REL_STEP * max(abs(beta), 1.0)
        du = (self.predict((u + hu, beta), omega_rad_s, **kw) - d0) / hu
        db = (self.predict((u, beta + hb), omega_rad_s, **kw) - d0) / hb
        return np.column_stack([du, db])

    def contour_rz_um(
        self, params: Sequence[float], omega_rad_s: float, *, R0_m: float, delta_rho_kg_m3: float
    ) -> np.ndarray:
        """The FE contour at one omega (one sweep)."""
        sol = self.solve(
            params, np.array([float(omega_rad_s)]), R0_m=R0_m, delta_rho_kg_m3=delta_rho_kg_m3
        )
        return sol.contours_rz_um[0]

    def search_bounds(
        self, omega_rad_s: np.ndarray, *, R0_m: float, delta_rho_kg_m3: float
    ) -> tuple[tuple[float, float], tuple[float, float]]:
        """As a model without a largest alpha or beta."""
        return self._biaxial().search_bounds(
            omega_rad_s, R0_m=R0_m, delta_rho_kg_m3=delta_rho_kg_m3
        )

    def initial_guess(
        self,
        omega_rad_s: np.ndarray,
        aspect_ratio: np.ndarray,
        sigma: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> tuple[float, float]:
        """The start the biaxial approximation gives (cheap, vectorised)."""
        return self._biaxial().initial_guess(
            omega_rad_s, aspect_ratio, sigma, R0_m=R0_m, delta_rho_kg_m3=delta_rho_kg_m3
        )

    @staticmethod
    def _biaxial() -> ElasticModel:
        return ElasticModel(solver.biaxial_aspect_ratio, name="biaxial", alpha_cap=math.inf)
