"""An elastic bead model in solver units, ``d(alpha, beta)``, as a forward model.

Adapts the model table of a strain-energy law (:class:`solver.ModelTable`, from
:func:`solver.load_table`), the paper's asymptote (:class:`sdt_pipeline.fit.paper.AsymptoteLaw`)
or any callable ``d(alpha, beta)`` to :class:`~sdt_pipeline.fit.models.protocol.ForwardModel`
with the parameters ``(ln_G0, beta)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from sdt_pipeline.fit.models.protocol import Parameter, cauchy_number

__all__ = [
    "REL_STEP",
    "AspectRatioSource",
    "ElasticModel",
    "ElasticSource",
    "elastic_parameters",
]

#: Largest-alpha range scanned for the start when the model does not say its own range.
DEFAULT_ALPHA_RANGE = (1e-3, 200.0)
#: How far beyond the model's largest alpha the optimiser may step (the continuation there is
#: only a guard rail: a fit landing beyond alpha_max is flagged).
BEYOND_TABLE_FACTOR = 4.0
#: Smallest alpha of the search box (at the slowest point): a bead that is not deformed.
_ALPHA_MIN_SEARCH = 1e-9
#: Relative step of the numerical derivatives of generic models.
REL_STEP = 1e-6
#: Grid sizes of the global start search (vectorised, so cheap).
_N_START_BETA = 41
_N_START_ALPHA = 61
#: beta range of the start search for a model without a largest beta.
_START_BETA_MAX = 20.0
#: beta nodes at which a model's alpha_max(beta) is sampled when it does not list its own.
_N_ALPHA_MAX_NODES = 25


class AspectRatioSource(Protocol):
    """An elastic bead model in solver units (the interface of :class:`solver.ModelTable`).

    Optional members, used when present: ``gradient(alpha, beta) -> (dd_dalpha, dd_dbeta)``,
    ``contour(alpha, beta)``, ``beta_max``, ``alpha_max(beta)`` (or a number), ``beta_nodes``,
    ``d_max``, ``provenance`` (``law``, ``law_params``, ``mesh``), ``name``.
    """

    def aspect_ratio(self, alpha: np.ndarray, beta: np.ndarray | float) -> np.ndarray: ...


#: What :class:`ElasticModel` adapts: an object with ``aspect_ratio`` or a callable d(alpha, beta).
ElasticSource = AspectRatioSource | Callable[[np.ndarray, np.ndarray | float], np.ndarray]


def elastic_parameters(beta_max: float, law_params: Mapping[str, float]) -> tuple[Parameter, ...]:
    """``ln_G0`` and ``beta`` (in ``[0, beta_max]``) fitted; the law's parameters fixed."""
    fixed = tuple(
        Parameter(name=str(k), unit="1", fitted=False, value=float(v))
        for k, v in sorted(law_params.items())
    )
    return (
        Parameter(name="ln_G0", unit="ln(Pa)"),
        Parameter(name="beta", unit="1", lower=0.0, upper=beta_max),
        *fixed,
    )


class ElasticModel:
    """An elastic bead model ``d(alpha, beta)`` as a :class:`ForwardModel` in ``(ln_G0, beta)``.

    Fitting ``ln G0`` keeps G0 > 0, and Gamma >= 0 becomes the simple bound beta >= 0. A model
    table covers ``alpha <= alpha_max(beta)`` only; beyond it ``d`` is continued linearly in
    alpha (C1) so that the optimiser's trial steps and the profile scans never fail, and a fit
    that ends up there is flagged.

    Parameters
    ----------
    source : AspectRatioSource or callable
        The model in solver units (see :class:`AspectRatioSource`).
    name : str
        Name reported with the fit.
    beta_max, alpha_cap : float, optional
        Override the largest beta and the largest alpha of the search (default: the source's).

    Also offers the solver-unit view the elastic fit's diagnostics need: :meth:`d`,
    :meth:`gradient`, :meth:`alpha_max`, :meth:`contour`, ``beta_max``, ``d_max``, ``law``.
    """

    def __init__(
        self,
        source: ElasticSource,
        *,
        name: str,
        beta_max: float | None = None,
        alpha_cap: float | None = None,
    ) -> None:
        self.name = name
        self._obj = source
        if hasattr(source, "aspect_ratio"):
            self._d = source.aspect_ratio
        elif callable(source):
            self._d = source
        else:
            raise TypeError("model must have .aspect_ratio(alpha, beta) or be callable")
        self._grad = getattr(source, "gradient", None)
        self.beta_max = float(getattr(source, "beta_max", math.inf))
        self._amax, self.alpha_cap = self._alpha_range(source)
        if beta_max is not None:
            self.beta_max = beta_max
        if alpha_cap is not None:
            self.alpha_cap = alpha_cap
        self.d_max = float(getattr(source, "d_max", math.inf))
        self.has_contour = hasattr(source, "contour")
        self.provenance: Mapping[str, object] = getattr(source, "provenance", {})
        # A source that does not say its law is taken as the shipped one (neo-Hookean).
        self.law = str(self.provenance.get("law", "neo-hookean"))
        self.law_params: dict[str, float] = dict(self.provenance.get("law_params") or {})
        self.parameters = elastic_parameters(self.beta_max, self.law_params)

    def _alpha_range(
        self, source: ElasticSource
    ) -> tuple[Callable[[np.ndarray], np.ndarray] | None, float]:
        """``alpha_max(beta)`` of the source (None: unbounded) and its largest value."""
        amax = getattr(source, "alpha_max", None)
        if callable(amax):
            nodes = getattr(
                source, "beta_nodes", np.linspace(0.0, self.beta_max, _N_ALPHA_MAX_NODES)
            )
            return amax, float(np.max(amax(np.asarray(nodes, dtype=float))))
        if amax is not None:
            return (lambda b, a=float(amax): np.full(np.shape(b), a)), float(amax)
        return None, DEFAULT_ALPHA_RANGE[1]

    # ---- the ForwardModel protocol (SI units, parameters (ln G0, beta)) ----

    def predict(
        self,
        params: Sequence[float],
        omega_rad_s: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> np.ndarray:
        """d at each omega for ``params = (ln G0, beta)``."""
        u, beta = params
        return self.d(_alpha_ln(omega_rad_s, u, R0_m, delta_rho_kg_m3), beta)

    def jacobian(
        self,
        params: Sequence[float],
        omega_rad_s: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> np.ndarray:
        """``(N, 2)``: d d / d ln G0 = -alpha dd/dalpha, and dd/dbeta."""
        u, beta = params
        a = _alpha_ln(omega_rad_s, u, R0_m, delta_rho_kg_m3)
        ga, gb = self.gradient(a, beta)
        return np.column_stack([-a * ga, np.broadcast_to(gb, a.shape)])

    def contour_rz_um(
        self, params: Sequence[float], omega_rad_s: float, *, R0_m: float, delta_rho_kg_m3: float
    ) -> np.ndarray:
        """The source's contour at ``(alpha(omega), beta)``, in µm."""
        u, beta = params
        alpha = cauchy_number(
            omega_rad_s, G0_Pa=math.exp(u), R0_m=R0_m, delta_rho_kg_m3=delta_rho_kg_m3
        )
        return self.contour(alpha, beta) * R0_m * 1e6

    def search_bounds(
        self, omega_rad_s: np.ndarray, *, R0_m: float, delta_rho_kg_m3: float
    ) -> tuple[tuple[float, float], tuple[float, float]]:
        """ln G0 from a few times beyond the model's largest alpha at the fastest point (it is
        continued linearly there, and flagged) to no deformation at the slowest; beta in
        ``[0, beta_max]``."""
        k = delta_rho_kg_m3 * R0_m**2
        w2 = omega_rad_s**2
        u_lo = (
            math.log(k * w2.max() / (BEYOND_TABLE_FACTOR * self.alpha_cap))
            if math.isfinite(self.alpha_cap)
            else -math.inf
        )
        u_hi = math.log(k * w2.min() / _ALPHA_MIN_SEARCH)
        return (u_lo, u_hi), (0.0, self.beta_max)

    def initial_guess(
        self,
        omega_rad_s: np.ndarray,
        aspect_ratio: np.ndarray,
        sigma: np.ndarray,
        *,
        R0_m: float,
        delta_rho_kg_m3: float,
    ) -> tuple[float, float]:
        """Best point of a vectorised grid in (alpha at the fastest point, beta)."""
        k = delta_rho_kg_m3 * R0_m**2
        w2 = omega_rad_s**2
        beta_hi = self.beta_max if math.isfinite(self.beta_max) else _START_BETA_MAX
        betas = np.linspace(0.0, beta_hi, _N_START_BETA)
        cap = np.minimum(self.alpha_max(betas), self.alpha_cap)
        lo, hi = DEFAULT_ALPHA_RANGE
        frac = np.geomspace(lo / hi, 1.0, _N_START_ALPHA)
        a_top = frac[:, None] * cap[None, :]  # (alpha, beta): alpha of the fastest point
        w2max = w2.max()
        alphas = a_top[:, :, None] * (w2 / w2max)[None, None, :]
        with np.errstate(all="ignore"):
            dm = self.d(alphas, betas[None, :, None])
        r = (dm - aspect_ratio) / sigma
        c2 = np.where(np.isfinite(r), r**2, np.inf).sum(axis=2)
        i, j = np.unravel_index(int(np.argmin(c2)), c2.shape)
        u = math.log(k * w2max / a_top[i, j])
        return u, float(betas[j])

    # ---- solver units ----

    def alpha_max(self, beta: ArrayLike) -> np.ndarray:
        """Largest alpha the model covers at ``beta`` (inf for a formula)."""
        if self._amax is None:
            return np.full(np.shape(beta), math.inf)
        return np.asarray(self._amax(self._clip_beta(beta)), dtype=float)

    def _clip_beta(self, beta: ArrayLike) -> np.ndarray:
        return np.clip(np.asarray(beta, dtype=float), 0.0, self.beta_max)

    def _split(
        self, alpha: ArrayLike, beta: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Broadcast (alpha, beta clipped), alpha capped at the edge, and where it was beyond."""
        a, b = np.broadcast_arrays(np.asarray(alpha, dtype=float), self._clip_beta(beta))
        # just inside the edge: the table's own range test is t <= 1 in floating point
        cap = self.alpha_max(b) * (1.0 - 1e-12)
        return a, b, np.minimum(a, cap), a > cap

    def d(self, alpha: ArrayLike, beta: ArrayLike) -> np.ndarray:
        """Aspect ratio at ``(alpha, beta)`` (continued linearly beyond alpha_max)."""
        if self._amax is None:
            return np.asarray(self._d(alpha, beta), dtype=float)
        a, b, ac, out = self._split(alpha, beta)
        d = np.asarray(self._d(ac, b), dtype=float)
        if np.any(out):
            slope = self._raw_gradient(ac, b)[0]
            d = np.where(out, d + slope * (a - ac), d)
        return d

    def gradient(self, alpha: ArrayLike, beta: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(dd/dalpha, dd/dbeta)``; beyond the edge those of the edge (dd/dbeta approximate)."""
        if self._amax is None:
            return self._raw_gradient(alpha, beta)
        _, b, ac, _ = self._split(alpha, beta)
        return self._raw_gradient(ac, b)

    def _raw_gradient(self, alpha: ArrayLike, beta: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        if self._grad is not None:
            ga, gb = self._grad(alpha, beta)
            return np.asarray(ga, dtype=float), np.asarray(gb, dtype=float)
        alpha = np.asarray(alpha, dtype=float)
        beta = np.asarray(beta, dtype=float)
        ha = REL_STEP * np.maximum(np.abs(alpha), 1.0)
        hb = REL_STEP * np.maximum(np.abs(beta), 1.0)
        a_lo = np.maximum(alpha - ha, 0.0)
        ga = (self._d(alpha + ha, beta) - self._d(a_lo, beta)) / (alpha + ha - a_lo)
        b_lo = np.maximum(beta - hb, 0.0)
        b_hi = np.minimum(beta + hb, self.beta_max)
        gb = (self._d(alpha, b_hi) - self._d(alpha, b_lo)) / (b_hi - b_lo)
        return np.asarray(ga, dtype=float), np.asarray(gb, dtype=float)

    def contour(self, alpha: float, beta: float) -> np.ndarray:
        """The source's contour ``(N, 2)`` (r, z in R0 units) at ``(alpha, beta)``."""
        return np.asarray(self._obj.contour(alpha, beta), dtype=float)


def _alpha_ln(omega_rad_s: np.ndarray, u: float, R0_m: float, delta_rho_kg_m3: float) -> np.ndarray:
    """alpha from ``u = ln G0``: ``delta_rho R0² omega² e^-u`` (the least-squares form)."""
    k = delta_rho_kg_m3 * R0_m**2
    return k * omega_rad_s**2 * math.exp(-u)
