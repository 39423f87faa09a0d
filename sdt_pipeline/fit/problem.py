"""The weighted least-squares problem of one series against one forward model.

``chi²(p) = sum(((model.predict(p, omega) - d) / sigma)²)`` over the fitted parameters ``p``
of a :class:`~sdt_pipeline.fit.models.ForwardModel`: its global start and local optimum, and
the profiles (one parameter fixed, the others re-optimised) behind the profile-likelihood
intervals: one other parameter by :func:`minimize_1d`, several by :func:`minimize_nd`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from sdt_pipeline.fit.models import ForwardModel, fitted_parameters

__all__ = ["LeastSquaresProblem", "minimize_1d", "minimize_nd"]

#: A fitted parameter this close to a physical bound is at it (well below the optimiser's
#: tolerance on beta).
AT_BOUND = 1e-8
#: Margin inside the search box of the start of a parameter without physical bounds.
_START_MARGIN = 1e-9
#: Scale of the parameters for the optimiser (ln G0 and beta are both of order 0.1-10).
_X_SCALE = 0.1
#: Tolerances of the local optimiser.
_TOL = 1e-12
#: Inner 1-D fits of the profiles: iteration limits and the relative step that ends them.
_INNER_MAX_STEPS = 50
_INNER_MAX_HALVINGS = 30
_INNER_XTOL = 1e-8


class LeastSquaresProblem:
    """Weighted residuals of a series against ``model``, with their Jacobian.

    Parameters
    ----------
    model : ForwardModel
    omega_rad_s, aspect_ratio, sigma : ndarray
        The points that enter the fit and the errors that weight them.
    R0_m, delta_rho_kg_m3 : float
        The sample, passed to the model.
    """

    def __init__(
        self,
        model: ForwardModel,
        omega_rad_s: np.ndarray,
        aspect_ratio: np.ndarray,
        sigma: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> None:
        self.model = model
        self.omega = omega_rad_s
        self.d = aspect_ratio
        self.sigma = sigma
        self.R0_m = R0_m
        self.delta_rho_kg_m3 = delta_rho_kg_m3
        self._sample = {"R0_m": R0_m, "delta_rho_kg_m3": delta_rho_kg_m3}

    def residuals(self, params: Sequence[float]) -> np.ndarray:
        """``(d_model - d) / sigma`` at each point."""
        return (self.model.predict(params, self.omega, **self._sample) - self.d) / self.sigma

    def chi2(self, params: Sequence[float]) -> float:
        """Sum of the squared weighted residuals."""
        r = self.residuals(params)
        return float(r @ r)

    def jacobian(self, params: Sequence[float]) -> np.ndarray:
        """``(N, n_fitted)``: derivatives of the weighted residuals."""
        return self.model.jacobian(params, self.omega, **self._sample) / self.sigma[:, None]

    def bounds(self) -> tuple[tuple[float, float], ...]:
        """The model's search box for this series, per fitted parameter."""
        return self.model.search_bounds(self.omega, **self._sample)

    def start(self) -> tuple[float, ...]:
        """The model's global start for this series."""
        return self.model.initial_guess(self.omega, self.d, self.sigma, **self._sample)

    def optimum(self, start: Sequence[float]) -> tuple[float, ...]:
        """Local trust-region optimum from ``start`` inside :meth:`bounds`.

        A parameter with physical bounds may end on one (beta = 0: no interfacial energy) and
        is put exactly there when within :data:`AT_BOUND`; the others are bounded only by the
        search box (the model's range) and start strictly inside it.
        """
        from scipy import optimize  # lazy: scipy is slow to import (see solver.law_table)

        box = self.bounds()
        physical = [
            math.isfinite(p.lower) or math.isfinite(p.upper) for p in fitted_parameters(self.model)
        ]
        x0 = [
            min(max(x, lo), hi) if phys else min(max(x, lo + _START_MARGIN), hi - _START_MARGIN)
            for x, (lo, hi), phys in zip(start, box, physical, strict=True)
        ]
        sol = optimize.least_squares(
            self.residuals,
            x0,
            jac=self.jacobian,
            bounds=([lo for lo, _ in box], [hi for _, hi in box]),
            x_scale=[_X_SCALE] * len(x0),
            xtol=_TOL,
            ftol=_TOL,
            gtol=_TOL,
            method="trf",
        )
        out = []
        for x, (lo, hi), phys in zip(sol.x, box, physical, strict=True):
            x = float(x)
            if phys and x < lo + AT_BOUND:
                x = lo
            elif phys and math.isfinite(hi) and x > hi - AT_BOUND:
                x = hi
            out.append(x)
        return tuple(out)

    def profile_first(self, value: float, other_start: float) -> tuple[float, float]:
        """min of chi² over the second parameter with the first fixed at ``value`` (a
        two-parameter problem); returns (chi2, second parameter)."""
        _, (lo, hi) = self.bounds()

        def rj(x: float) -> tuple[np.ndarray, np.ndarray]:
            return self.residuals((value, x)), self.jacobian((value, x))[:, 1]

        return minimize_1d(rj, other_start, lo, hi)

    def profile(
        self, index: int, value: float, start: Sequence[float]
    ) -> tuple[float, tuple[float, ...]]:
        """min of chi² over the other parameters with parameter ``index`` fixed at ``value``,
        from ``start`` (all parameters); returns (chi2, all parameters at that minimum)."""
        box = self.bounds()
        free = [i for i in range(len(box)) if i != index]

        def full(x: np.ndarray) -> list[float]:
            p = [0.0] * len(box)
            p[index] = value
            for i, xi in zip(free, x, strict=True):
                p[i] = float(xi)
            return p

        def rj(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            p = full(x)
            return self.residuals(p), self.jacobian(p)[:, free]

        c, x = minimize_nd(
            rj, [start[i] for i in free], [box[i][0] for i in free], [box[i][1] for i in free]
        )
        return c, tuple(full(x))


def minimize_1d(
    rj: Callable[[float], tuple[np.ndarray, np.ndarray]], x0: float, lo: float, hi: float
) -> tuple[float, float]:
    """Bounded 1-D Gauss–Newton with step halving: min of ``|r(x)|²``; returns (chi2, x).

    ``rj(x) -> (residuals, d residuals / dx)``. Warm-started from a neighbouring profile point
    it converges in a few steps, far cheaper than a general optimiser per profile point.
    """
    x = min(max(x0, lo), hi)
    r, j = rj(x)
    c = float(r @ r)
    for _ in range(_INNER_MAX_STEPS):
        jj = float(j @ j)
        if jj <= 0.0:
            break
        step = -float(j @ r) / jj
        for _ in range(_INNER_MAX_HALVINGS):
            x_new = min(max(x + step, lo), hi)
            r_new, j_new = rj(x_new)
            c_new = float(r_new @ r_new)
            if c_new <= c:
                break
            step *= 0.5
        else:
            break
        moved = abs(x_new - x)
        x, r, j, c = x_new, r_new, j_new, c_new
        if moved <= _INNER_XTOL * (1.0 + abs(x)):
            break
    return c, x


def minimize_nd(
    rj: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x0: Sequence[float],
    lo: Sequence[float],
    hi: Sequence[float],
) -> tuple[float, np.ndarray]:
    """Bounded Gauss–Newton in several parameters with step halving: min of ``|r(x)|²``.

    ``rj(x) -> (residuals, Jacobian (N, k))``. A parameter on a bound whose step points out of
    the box is held there for that step (an active set), so a minimum on a bound (a law at its
    neo-Hookean limit) is reached. Returns (chi2, x). Warm-started, as in the profiles, it
    needs a few steps.
    """
    lo_a, hi_a = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    x = np.clip(np.asarray(x0, dtype=float), lo_a, hi_a)
    r, j = rj(x)
    c = float(r @ r)
    for _ in range(_INNER_MAX_STEPS):
        step = _projected_step(r, j, x, lo_a, hi_a)
        if step is None:
            break
        for _ in range(_INNER_MAX_HALVINGS):
            x_new = np.clip(x + step, lo_a, hi_a)
            r_new, j_new = rj(x_new)
            c_new = float(r_new @ r_new)
            if c_new <= c:
                break
            step = 0.5 * step
        else:
            break
        moved = np.abs(x_new - x)
        x, r, j, c = x_new, r_new, j_new, c_new
        if np.all(moved <= _INNER_XTOL * (1.0 + np.abs(x))):
            break
    return c, x


def _projected_step(
    r: np.ndarray, j: np.ndarray, x: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray | None:
    """The Gauss–Newton step with the parameters held that sit on a bound and would leave it;
    None when no parameter can move."""
    free = np.ones(x.size, dtype=bool)
    for _ in range(x.size):
        step = np.zeros(x.size)
        if not free.any():
            return None
        sol, *_ = np.linalg.lstsq(j[:, free], -r, rcond=None)
        step[free] = sol
        out = free & (((x <= lo) & (step < 0)) | ((x >= hi) & (step > 0)))
        if not out.any():
            return step if np.any(step != 0) else None
        free &= ~out
    return None
