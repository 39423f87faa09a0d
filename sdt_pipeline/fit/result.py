"""The result of a fit: :class:`FitResult` (G0, Gamma, errors, diagnostics, the fitted curve),
:class:`FECheck` (the direct DOLFINx check of the model table), :class:`LawParameters` (the
law's parameters of a fit) and :class:`LawComparison` (the fits of every law and the verdict,
``law="auto"``), with their JSON form and plain-text report. Fields are SI; the dictionaries add
mN/m for Gamma."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from sdt_pipeline._lazy import lazy_module
from sdt_pipeline.errors import FitError
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit.law_comparison import LawComparison, LawFit
from sdt_pipeline.fit.models import cauchy_number
from sdt_pipeline.fit.systematics import ErrorPart, parts_dicts, parts_text
from sdt_pipeline.physics import rpm_from_omega

pd = lazy_module("pandas")  # imported when first used: sdt_pipeline._lazy

__all__ = ["FECheck", "FitResult", "LawComparison", "LawFit", "LawParameters"]

#: The per-point arrays of a FitResult (stored read-only).
_ARRAY_FIELDS = (
    "omega_rad_s",
    "aspect_ratio",
    "aspect_ratio_err",
    "aspect_ratio_fit",
    "residuals",
    "normalized_residuals",
    "alpha",
    "used",
)


@dataclass(frozen=True, eq=False)
class FECheck:
    """A direct DOLFINx sweep at the fitted (alpha_i, beta), compared with the model table.

    Attributes
    ----------
    omega_rad_s, alpha : ndarray
        The points of the series (in the series' order).
    aspect_ratio_fe, aspect_ratio_table : ndarray
        d from the FE sweep and from the table at the same (alpha, beta).
    max_abs_diff : float
        Largest ``|d_fe - d_table|`` over the points.
    contours_rz_um : tuple of ndarray
        Per point, the FE contour ``(N, 2)``: columns (r, z) in µm (true, not magnified),
        from the pole (r = 0) to the equator (z = 0).
    mesh : str
        The mesh the sweep used.
    """

    omega_rad_s: np.ndarray
    alpha: np.ndarray
    aspect_ratio_fe: np.ndarray
    aspect_ratio_table: np.ndarray
    max_abs_diff: float
    contours_rz_um: tuple[np.ndarray, ...]
    mesh: str

    @property
    def rpm(self) -> np.ndarray:
        """Rotation rate of each point in revolutions per minute."""
        return rpm_from_omega(self.omega_rad_s)

    def to_dict(self) -> dict:
        """JSON-serialisable summary (contours included, as lists of [r_um, z_um])."""
        return {
            "omega_rad_s": self.omega_rad_s.tolist(),
            "alpha": self.alpha.tolist(),
            "aspect_ratio_fe": self.aspect_ratio_fe.tolist(),
            "aspect_ratio_table": self.aspect_ratio_table.tolist(),
            "max_abs_diff": self.max_abs_diff,
            "mesh": self.mesh,
            "contours_rz_um": [c.tolist() for c in self.contours_rz_um],
        }


@dataclass(frozen=True)
class LawParameters:
    """A fit's strain-energy law and its parameters (their own units: ``c2``, ``Jm``).

    ``errors``: 1-sigma, nan for a fixed parameter; ``intervals``: statistical profile
    intervals (nan ends where the table ends first; ``Jm`` may reach ``inf``, the neo-Hookean
    limit).
    """

    law: str
    values: dict[str, float]
    errors: dict[str, float]
    intervals: dict[str, tuple[float, float]]


@dataclass(frozen=True, eq=False)
class FitResult:
    """G0 and Gamma fitted to one omega-series, with uncertainties and diagnostics.

    All fields are SI; ``*_err_*`` are 1-sigma totals (statistical and systematic added in
    quadrature), ``*_stat_*`` and ``*_sys_*`` their parts; ``*_interval_*`` are statistical
    68.3 % profile-likelihood intervals (chi² rises by 1, or by chi²/dof without per-point
    errors). Arrays are per point, in the order given, and read-only.

    Attributes
    ----------
    method, coefficients : str
        A name in :data:`sdt_pipeline.fit.METHODS` (``"forward"``, ``"paper"``); the model
        (``forward``) or the a(beta), b(beta) source (``paper``).
    G0_Pa, G0_err_Pa, G0_stat_err_Pa, G0_sys_err_Pa : float
    Gamma_N_m, Gamma_err_N_m, Gamma_stat_err_N_m, Gamma_sys_err_N_m : float
    beta, beta_err : float
        beta = Gamma / (G0 R0); its error is the statistical one plus the shape measurement's
        (``aspect_ratio_rel_sys``): R0, delta_rho and the rpm scale cancel in beta.
    G0_interval_Pa, Gamma_interval_N_m : tuple of float
        Profile-likelihood intervals; an end is ``nan`` where the likelihood does not rise
        enough before the model's range ends (the parameter is unbounded on that side).
    correlation : float
        Statistical correlation coefficient of G0 and Gamma.
    correlation_total : float
        Correlation including the (fully correlated) systematic parts.
    chi2, reduced_chi2 : float
        chi² of the used points against their errors (the bars and the per-point floor) and
        chi²/dof (dof = used points - fitted parameters).
    n_points, n_used, dof : int
    weighted : bool
        Whether per-point errors were given (else equal weights, scale from residuals).
    stat_error_scale : float
        Factor applied to the statistical errors and intervals: 1, or the Birge ratio
        sqrt(chi²/dof) when weighted points scatter improbably far beyond their error bars.
    aspect_ratio_rel_sys : float
        Relative accuracy of the measured d propagated into the systematic errors (0: none).
    aspect_ratio_rel_floor : float
        The part of it that differs from speed to speed: chi², the Birge ratio and the
        normalised residuals judge the residuals against each point's error bar and this
        floor of d in quadrature (:func:`~sdt_pipeline.fit.inputs.point_sigma`; 0: none).
    R0_m, R0_err_m, delta_rho_kg_m3, delta_rho_err_kg_m3, rpm_rel_err : float
        The inputs of the conversion to SI, as used.
    omega_rad_s, aspect_ratio, aspect_ratio_err : ndarray
        The data (``aspect_ratio_err`` is all-nan when not given).
    aspect_ratio_fit, residuals, normalized_residuals : ndarray
        Model d at the fit, ``d - d_fit`` and that divided by the point's error (or by the
        residual scale when unweighted).
    alpha : ndarray
        Cauchy number of each point at the fitted G0.
    used : ndarray of bool
        Points entering the fit (all for ``forward``; d >= threshold for ``paper``).
    A_s, A_err_s, B, B_err, AB_correlation : float
        The line d = A omega + B (``paper`` method; ``nan`` for ``forward``).
    paper_bias_G0_rel, paper_bias_Gamma_rel : float
        ``paper`` method: its relative error on the forward model's own curve at the fitted
        values (what the straight-line approximation costs here; nan when not computable).
    findings : tuple of Finding
        Diagnostics as records (kind, severity, message, keys), made where each arises;
        :attr:`warnings` are their messages.
    fe_check : FECheck or None
        The direct DOLFINx check at the optimum, when it ran.
    law : str
        The strain-energy law of the model (``"neo-hookean"``, ``"mooney-rivlin"``, ``"gent"``).
    law_params, law_params_err, law_params_interval : dict
        Its parameters (fixed or fitted), their 1-sigma errors (nan when fixed) and profile
        intervals (see :class:`LawParameters`).
    law_comparison : LawComparison or None
        With ``law="auto"``: every law's fit and the verdict.
    systematic_parts : tuple of ErrorPart
        What the systematic errors are made of (:mod:`~sdt_pipeline.fit.systematics`).
    contour : dict or None
        ``contour`` method: the outline fit's figures, each speed alone and the consistency
        check (JSON-ready; :mod:`sdt_pipeline.fit.contour_checks`).
    """

    method: str
    coefficients: str
    G0_Pa: float
    G0_err_Pa: float
    G0_stat_err_Pa: float
    G0_sys_err_Pa: float
    Gamma_N_m: float
    Gamma_err_N_m: float
    Gamma_stat_err_N_m: float
    Gamma_sys_err_N_m: float
    beta: float
    beta_err: float
    G0_interval_Pa: tuple[float, float]
    Gamma_interval_N_m: tuple[float, float]
    correlation: float
    correlation_total: float
    chi2: float
    reduced_chi2: float
    n_points: int
    n_used: int
    dof: int
    weighted: bool
    R0_m: float
    R0_err_m: float
    delta_rho_kg_m3: float
    delta_rho_err_kg_m3: float
    rpm_rel_err: float
    omega_rad_s: np.ndarray
    aspect_ratio: np.ndarray
    aspect_ratio_err: np.ndarray
    aspect_ratio_fit: np.ndarray
    residuals: np.ndarray
    normalized_residuals: np.ndarray
    alpha: np.ndarray
    used: np.ndarray
    A_s: float = math.nan
    A_err_s: float = math.nan
    B: float = math.nan
    B_err: float = math.nan
    AB_correlation: float = math.nan
    paper_bias_G0_rel: float = math.nan
    paper_bias_Gamma_rel: float = math.nan
    stat_error_scale: float = 1.0
    aspect_ratio_rel_sys: float = 0.0
    aspect_ratio_rel_floor: float = 0.0
    findings: tuple[Finding, ...] = ()
    fe_check: FECheck | None = None
    law: str = "neo-hookean"
    law_params: dict[str, float] = field(default_factory=dict)
    law_params_err: dict[str, float] = field(default_factory=dict)
    law_params_interval: dict[str, tuple[float, float]] = field(default_factory=dict)
    law_comparison: LawComparison | None = None
    systematic_parts: tuple[ErrorPart, ...] = ()
    contour: dict | None = None
    _predict: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    _contour: Callable[[float], np.ndarray] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        for name in _ARRAY_FIELDS:
            arr = np.array(getattr(self, name))
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    # ---- derived quantities ----

    @property
    def warnings(self) -> tuple[str, ...]:
        """The findings' messages, in order (fit.json's ``warnings``)."""
        return tuple(f.message for f in self.findings)

    @property
    def Gamma_mN_m(self) -> float:
        """Gamma in mN/m."""
        return 1e3 * self.Gamma_N_m

    @property
    def Gamma_err_mN_m(self) -> float:
        """Total 1-sigma error of Gamma in mN/m."""
        return 1e3 * self.Gamma_err_N_m

    @property
    def rpm(self) -> np.ndarray:
        """Rotation rate of each point in revolutions per minute."""
        return rpm_from_omega(self.omega_rad_s)

    def alpha_at(self, omega_rad_s: ArrayLike) -> np.ndarray:
        """Cauchy number ``delta_rho R0² omega² / G0`` at the fitted G0."""
        return cauchy_number(
            np.asarray(omega_rad_s, dtype=float),
            G0_Pa=self.G0_Pa,
            R0_m=self.R0_m,
            delta_rho_kg_m3=self.delta_rho_kg_m3,
        )

    def predict_aspect_ratio(self, omega_rad_s: ArrayLike) -> np.ndarray:
        """The fitted curve d(omega) (vectorised; omega in rad/s).

        For ``forward`` this is the model table at ``(alpha(omega), beta)``; for ``paper`` the
        straight line ``A omega + B`` (meaningful only in the large-deformation range).
        """
        if self._predict is None:
            raise FitError("this FitResult carries no model to predict with")
        return np.asarray(self._predict(np.asarray(omega_rad_s, dtype=float)), dtype=float)

    def predicted_contour_rz_um(self, omega_rad_s: float) -> np.ndarray:
        """Predicted bead contour ``(N, 2)`` (r, z in µm, true scale) at ``omega_rad_s``.

        From the direct FE check when it ran at this omega, else interpolated from the model
        table's stored contours at ``(alpha(omega), beta)``.
        """
        w = float(omega_rad_s)
        if self.fe_check is not None:
            hit = np.flatnonzero(np.isclose(self.fe_check.omega_rad_s, w, rtol=1e-9, atol=0))
            if hit.size:
                return self.fe_check.contours_rz_um[int(hit[0])]
        if self._contour is None:
            raise FitError("no model contours are available for this fit")
        return np.asarray(self._contour(w), dtype=float)

    def points(self) -> pd.DataFrame:
        """One row per point: data, fit, residuals, alpha and beta (for plots and reports)."""
        return pd.DataFrame(
            {
                "rpm": self.rpm,
                "omega_rad_s": self.omega_rad_s,
                "aspect_ratio": self.aspect_ratio,
                "aspect_ratio_err": self.aspect_ratio_err,
                "aspect_ratio_fit": self.aspect_ratio_fit,
                "residual": self.residuals,
                "normalized_residual": self.normalized_residuals,
                "alpha": self.alpha,
                "beta": np.full(self.n_points, self.beta),
                "used": self.used,
            }
        )

    def to_dict(self) -> dict:
        """JSON-serialisable dictionary (SI values; Gamma also in mN/m; nan for "none")."""
        mn = 1e3
        out = {
            "method": self.method,
            "coefficients": self.coefficients,
            "law": self.law,
            "law_params": dict(self.law_params),
            "law_params_err": dict(self.law_params_err),
            "law_params_interval": {k: list(v) for k, v in self.law_params_interval.items()},
            "law_comparison": (
                None if self.law_comparison is None else self.law_comparison.to_list()
            ),
            "G0_Pa": self.G0_Pa,
            "G0_err_Pa": self.G0_err_Pa,
            "G0_stat_err_Pa": self.G0_stat_err_Pa,
            "G0_sys_err_Pa": self.G0_sys_err_Pa,
            "G0_interval_Pa": list(self.G0_interval_Pa),
            "Gamma_mN_m": mn * self.Gamma_N_m,
            "Gamma_err_mN_m": mn * self.Gamma_err_N_m,
            "Gamma_stat_err_mN_m": mn * self.Gamma_stat_err_N_m,
            "Gamma_sys_err_mN_m": mn * self.Gamma_sys_err_N_m,
            "Gamma_interval_mN_m": [mn * v for v in self.Gamma_interval_N_m],
            "beta": self.beta,
            "beta_err": self.beta_err,
            "correlation_G0_Gamma": self.correlation,
            "correlation_G0_Gamma_total": self.correlation_total,
            "chi2": self.chi2,
            "reduced_chi2": self.reduced_chi2,
            "dof": self.dof,
            "n_points": self.n_points,
            "n_used": self.n_used,
            "weighted": self.weighted,
            "stat_error_scale": self.stat_error_scale,
            "aspect_ratio_rel_sys": self.aspect_ratio_rel_sys,
            "aspect_ratio_rel_floor": self.aspect_ratio_rel_floor,
            "R0_um": 1e6 * self.R0_m,
            "R0_err_um": 1e6 * self.R0_err_m,
            "delta_rho_kg_m3": self.delta_rho_kg_m3,
            "delta_rho_err_kg_m3": self.delta_rho_err_kg_m3,
            "rpm_rel_err": self.rpm_rel_err,
            "systematic": parts_dicts(self.systematic_parts, self._error_totals()),
            "A_s": self.A_s,
            "A_err_s": self.A_err_s,
            "B": self.B,
            "B_err": self.B_err,
            "AB_correlation": self.AB_correlation,
            "paper_bias_G0_rel": self.paper_bias_G0_rel,
            "paper_bias_Gamma_rel": self.paper_bias_Gamma_rel,
            "warnings": list(self.warnings),
            "findings": [f.to_dict() for f in self.findings],
            "points": self.points().to_dict(orient="list"),
            "fe_check": None if self.fe_check is None else self.fe_check.to_dict(),
        }
        if self.contour is not None:
            out["contour"] = self.contour
        return out

    def systematic_text(self) -> str:
        """The systematic parts and their shares in one line (the reports')."""
        return parts_text(self.systematic_parts, self._error_totals())

    def _error_totals(self) -> dict[str, float]:
        """The values and total errors the parts' shares are of."""
        return {"G0_Pa": self.G0_Pa, "Gamma_N_m": self.Gamma_N_m,
                "G0_err_Pa": self.G0_err_Pa, "Gamma_err_N_m": self.Gamma_err_N_m}  # fmt: skip

    def _law_lines(self) -> list[str]:
        """The law and its parameters, and the comparison of the laws (``law="auto"``); none
        for the default neo-Hookean fit (whose report stays as it was)."""
        if self.law == "neo-hookean" and self.law_comparison is None:
            return []
        parts = []
        for key, value in self.law_params.items():
            err = self.law_params_err.get(key, math.nan)
            lo, hi = self.law_params_interval.get(key, (math.nan, math.nan))
            fixed = math.isnan(err) and math.isnan(lo) and math.isnan(hi)
            parts.append(
                f"{key} = {value:.4g} (fixed)"
                if fixed
                else f"{key} = {value:.4g} ± {err:.2g}; profile 68% {_interval_text(lo, hi)}"
            )
        lines = [f"  law   = {self.law}" + (": " + ", ".join(parts) if parts else "")]
        if self.law_comparison is not None:
            lines.extend(self.law_comparison.report_lines())
        return lines

    def report(self) -> str:
        """A plain-text report of the fit for a physicist."""
        interval = _interval_text
        lines = [
            f"Fit of G0 and Gamma: method {self.method} ({self.coefficients}), "
            f"{self.n_used} of {self.n_points} points used",
            f"  G0    = {self.G0_Pa:.4g} ± {self.G0_err_Pa:.2g} Pa"
            f"   (stat {self.G0_stat_err_Pa:.2g}, sys {self.G0_sys_err_Pa:.2g});"
            f" statistical profile 68% {interval(*self.G0_interval_Pa)} Pa",
            f"  Gamma = {self.Gamma_mN_m:.4g} ± {self.Gamma_err_mN_m:.2g} mN/m"
            f"   (stat {1e3 * self.Gamma_stat_err_N_m:.2g},"
            f" sys {1e3 * self.Gamma_sys_err_N_m:.2g});"
            f" statistical profile 68% {interval(*self.Gamma_interval_N_m, scale=1e3)} mN/m",
            f"  beta  = {self.beta:.4g} ± {self.beta_err:.2g}",
            *self._law_lines(),
            f"  correlation(G0, Gamma) = {self.correlation:+.3f} (statistical),"
            f" {self.correlation_total:+.3f} (with systematics)",
            f"  chi2 = {self.chi2:.4g} for {self.dof} dof (reduced {self.reduced_chi2:.3g}); "
            + ("weighted by the given errors" if self.weighted else "equal weights"),
            f"  inputs: R0 = {1e6 * self.R0_m:.4g} ± {1e6 * self.R0_err_m:.2g} um,"
            f" delta_rho = {self.delta_rho_kg_m3:.4g} ± {self.delta_rho_err_kg_m3:.2g} kg/m3,"
            f" rpm accuracy {100 * self.rpm_rel_err:.3g} % (common scale error)",
            f"  systematic parts: {self.systematic_text()}",
        ]
        if self.method == "paper":
            lines.append(
                f"  line d = A omega + B: A = {self.A_s:.5g} ± {self.A_err_s:.2g} s,"
                f" B = {self.B:.4g} ± {self.B_err:.2g}, corr {self.AB_correlation:+.3f}"
            )
            if math.isfinite(self.paper_bias_G0_rel):
                lines.append(
                    f"  method bias on the FE curve at these values: G0"
                    f" {self.paper_bias_G0_rel:+.1%}, Gamma {self.paper_bias_Gamma_rel:+.1%}"
                )
        if self.fe_check is not None:
            lines.append(
                f"  FE check ({self.fe_check.mesh} mesh): largest |d_FE - d_table| ="
                f" {self.fe_check.max_abs_diff:.2g}"
            )
        lines.append("  points: rpm, omega [rad/s], d, d_err, d_fit, residual/err, alpha, used")
        for row in self.points().itertuples(index=False):
            lines.append(
                f"    {row.rpm:8.1f} {row.omega_rad_s:9.2f} {row.aspect_ratio:7.4f}"
                f" {row.aspect_ratio_err:7.4f} {row.aspect_ratio_fit:7.4f}"
                f" {row.normalized_residual:+7.2f} {row.alpha:8.3g} {'yes' if row.used else 'no'}"
            )
        if self.warnings:
            lines.append("  warnings:")
            lines.extend(f"    - {w}" for w in self.warnings)
        else:
            lines.append("  no warnings")
        return "\n".join(lines)


def _interval_text(lo: float, hi: float, scale: float = 1.0, fmt: str = ".4g") -> str:
    """``[lo, hi]`` scaled and formatted; an open end (nan) reads "unbounded"."""

    def one(v: float) -> str:
        return "unbounded" if not math.isfinite(v) else format(scale * v, fmt)

    return f"[{one(lo)}, {one(hi)}]"
