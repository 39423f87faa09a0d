"""Fit the shear modulus G0 and the interfacial energy Gamma to an omega-series of aspect ratios.

Two methods (see :func:`fit_series`):

``forward`` (default)
    Weighted nonlinear least squares of *all* points against the forward model
    ``d(alpha, beta)`` (the shipped FE model table), with ``alpha = delta_rho R0² omega² / G0``
    and ``beta = Gamma / (G0 R0)``. Parameters are fitted as ``(ln G0, beta)``, which keeps
    G0 > 0 and makes Gamma >= 0 the simple bound beta >= 0.
``paper``
    The two-step method of Carbonaro et al.: a weighted straight line ``d = A omega + B``
    through the large-deformation points, then ``b(beta) = B``, ``G0 = delta_rho (a(beta) R0 /
    A)²`` and ``Gamma = beta R0 G0``.

Uncertainties
    *Statistical*: from the Jacobian of the weighted residuals (standard errors, correlation)
    and from the profile likelihood (intervals where chi² rises by 1 above its minimum, the
    other parameter re-optimised). Without per-point errors the points get equal weights and
    the scatter of the residuals sets the scale (chi²/dof), as in an ordinary least-squares fit.
    With per-point errors, the error bars set the scale unless chi² is improbably large
    (p < ``CHI2_P_VALUE_WARNING``): then the statistical errors and intervals are inflated by
    the Birge ratio sqrt(chi²/dof) (``stat_error_scale``), and a warning says so.

    *Systematic*: the data fix ``alpha_i / omega_i² = delta_rho R0² / G0`` and ``beta``
    exactly, so a relative error of R0, of delta_rho, or a common relative scale error ``s`` of
    every omega (the tachometer's 1 % calibration accuracy, which does not average out across
    points) moves the results by exactly ``d ln G0 = 2 dR0/R0 + d delta_rho/delta_rho + 2 s``
    and ``d ln Gamma = 3 dR0/R0 + d delta_rho/delta_rho + 2 s`` and leaves beta unchanged. These
    are added in quadrature to the statistical errors (``*_err_*``); the profile-likelihood
    intervals are statistical only. A relative accuracy of the measured d itself
    (``aspect_ratio_rel_sys``: the shape measurement's bias, invisible in the scatter) adds a
    systematic part through the fit's linearisation.

This is the one place where the solver's R0 = G0 = 1 units meet SI units.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from scipy import optimize, stats

from sdt_pipeline.errors import FitError, InputTableError

__all__ = [
    "RPM_RELATIVE_ACCURACY",
    "FECheck",
    "FitResult",
    "fit_measurements",
    "fit_series",
    "omega_from_rpm",
    "validate_table",
]

#: Relative accuracy of the SDT's rotation rate (paper, Sec. IV A: "accurate to 1 %").
RPM_RELATIVE_ACCURACY = 0.01
#: The paper's a(beta), b(beta) were fitted on d in [2.5, 6]; its line uses only those points.
PAPER_MIN_ASPECT_RATIO = 2.5
#: Below this largest d the curve is still close to its small-deformation limit
#: d - 1 ~ alpha / (38/5 + 8 beta) (exact incompressible sphere; the paper's biaxial estimate
#: has 10 for 38/5), where G0 and Gamma enter only through one combination.
GAMMA_CONSTRAINED_MIN_ASPECT_RATIO = 2.0
#: Two parameters need at least three points to leave one degree of freedom.
MIN_POINTS = 3
#: With fewer points than this, chi²/dof and the residual-trend test say little.
FEW_POINTS = 5
#: A chi² this improbable (either tail) means the model or the error bars are wrong.
CHI2_P_VALUE_WARNING = 0.01
#: Runs test on the signs of the residuals ordered by omega: this few runs means a trend.
RUNS_P_VALUE_WARNING = 0.05
#: The runs test needs this many points to ever reach the level above.
RUNS_TEST_MIN_POINTS = 6
#: Normalised residuals all below this are an exact fit (noise-free data): no sign test then.
_EXACT_FIT_RESIDUAL = 1e-6
#: A fitted beta this close to a bound is at it (well below the optimiser's tolerance on beta).
_AT_BOUND_BETA = 1e-8
#: The table is trusted when it matches the direct FE solve to this fraction of the data's
#: error: a bias that small moves the fit by much less than its own uncertainty.
_FE_TABLE_DIFF_FRACTION = 0.2
#: Profile-likelihood level of a 68.3 % (1 sigma) interval for one parameter.
PROFILE_DELTA_CHI2 = 1.0
#: A relative error of Gamma above this is reported as "poorly constrained": the value then
#: gives little more than an order of magnitude.
GAMMA_POORLY_CONSTRAINED_REL_ERR = 0.5
#: Grid sizes of the global start search of the forward fit (vectorised, so cheap).
_N_START_BETA = 41
_N_START_ALPHA = 61
#: Largest-alpha range scanned for the start when the model does not say its own range.
_DEFAULT_ALPHA_RANGE = (1e-3, 200.0)
#: How far beyond the model's largest alpha the optimiser may step (the continuation there is
#: only a guard rail: a fit landing beyond alpha_max is flagged).
_BEYOND_TABLE_FACTOR = 4.0
#: Inner 1-D fits of the profiles: iteration limits and the relative step that ends them.
_INNER_MAX_STEPS = 50
_INNER_MAX_HALVINGS = 30
_INNER_XTOL = 1e-8
#: Profile interval ends are located to this fraction of the parameter's standard error.
_PROFILE_XTOL = 1e-4
#: Steps out of the optimum (each x1.6) before an interval end is declared unbounded.
_PROFILE_MAX_STEPS = 60
#: Samples of a(beta), b(beta) behind the paper method's profile likelihood, and the beta
#: range assumed for coefficient objects that do not state one (the paper's FE range).
_ASYMPTOTE_GRID = 1201
_ASYMPTOTE_DEFAULT_BETA_MAX = 12.0
#: Relative step of the numerical derivatives of a(beta), b(beta) and of generic models.
_REL_STEP = 1e-6

_METHODS = ("forward", "paper")


def omega_from_rpm(rpm: Any) -> np.ndarray:
    """Angular velocity in rad/s from a rotation rate in revolutions per minute."""
    return 2.0 * np.pi * np.asarray(rpm, dtype=float) / 60.0


# --------------------------------------------------------------------------------------------
# Results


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
        return self.omega_rad_s * 60.0 / (2.0 * np.pi)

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
        ``"forward"`` or ``"paper"``; the a(beta), b(beta) source (paper method) or the model.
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
        Weighted chi² of the used points and chi²/dof (dof = used points - 2).
    n_points, n_used, dof : int
    weighted : bool
        Whether per-point errors were given (else equal weights, scale from residuals).
    stat_error_scale : float
        Factor applied to the statistical errors and intervals: 1, or the Birge ratio
        sqrt(chi²/dof) when weighted points scatter improbably far beyond their error bars.
    aspect_ratio_rel_sys : float
        Relative accuracy of the measured d propagated into the systematic errors (0: none).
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
    warnings : tuple of str
        Diagnostics in plain words.
    fe_check : FECheck or None
        The direct DOLFINx check at the optimum, when it ran.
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
    warnings: tuple[str, ...] = ()
    fe_check: FECheck | None = None
    _predict: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    _contour: Callable[[float], np.ndarray] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        for name in (
            "omega_rad_s",
            "aspect_ratio",
            "aspect_ratio_err",
            "aspect_ratio_fit",
            "residuals",
            "normalized_residuals",
            "alpha",
            "used",
        ):
            arr = np.array(getattr(self, name))
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    # ---- derived quantities ----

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
        return self.omega_rad_s * 60.0 / (2.0 * np.pi)

    def alpha_at(self, omega_rad_s: Any) -> np.ndarray:
        """Cauchy number ``delta_rho R0² omega² / G0`` at the fitted G0."""
        w = np.asarray(omega_rad_s, dtype=float)
        return self.delta_rho_kg_m3 * self.R0_m**2 * w**2 / self.G0_Pa

    def predict_aspect_ratio(self, omega_rad_s: Any) -> np.ndarray:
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
            "R0_um": 1e6 * self.R0_m,
            "R0_err_um": 1e6 * self.R0_err_m,
            "delta_rho_kg_m3": self.delta_rho_kg_m3,
            "delta_rho_err_kg_m3": self.delta_rho_err_kg_m3,
            "rpm_rel_err": self.rpm_rel_err,
            "A_s": self.A_s,
            "A_err_s": self.A_err_s,
            "B": self.B,
            "B_err": self.B_err,
            "AB_correlation": self.AB_correlation,
            "paper_bias_G0_rel": self.paper_bias_G0_rel,
            "paper_bias_Gamma_rel": self.paper_bias_Gamma_rel,
            "warnings": list(self.warnings),
            "points": self.points().to_dict(orient="list"),
            "fe_check": None if self.fe_check is None else self.fe_check.to_dict(),
        }
        return out

    def report(self) -> str:
        """A plain-text report of the fit for a physicist."""

        def interval(lo: float, hi: float, scale: float = 1.0, fmt: str = ".4g") -> str:
            def one(v: float) -> str:
                return "unbounded" if not math.isfinite(v) else format(scale * v, fmt)

            return f"[{one(lo)}, {one(hi)}]"

        lines = [
            f"Fit of G0 and Gamma: method {self.method} ({self.coefficients}), "
            f"{self.n_used} of {self.n_points} points used",
            f"  G0    = {self.G0_Pa:.4g} ± {self.G0_err_Pa:.2g} Pa"
            f"   (stat {self.G0_stat_err_Pa:.2g}, sys {self.G0_sys_err_Pa:.2g});"
            f" profile 68% {interval(*self.G0_interval_Pa)} Pa",
            f"  Gamma = {self.Gamma_mN_m:.4g} ± {self.Gamma_err_mN_m:.2g} mN/m"
            f"   (stat {1e3 * self.Gamma_stat_err_N_m:.2g},"
            f" sys {1e3 * self.Gamma_sys_err_N_m:.2g});"
            f" profile 68% {interval(*self.Gamma_interval_N_m, scale=1e3)} mN/m",
            f"  beta  = {self.beta:.4g} ± {self.beta_err:.2g}",
            f"  correlation(G0, Gamma) = {self.correlation:+.3f} (statistical),"
            f" {self.correlation_total:+.3f} (with systematics)",
            f"  chi2 = {self.chi2:.4g} for {self.dof} dof (reduced {self.reduced_chi2:.3g}); "
            + ("weighted by the given errors" if self.weighted else "equal weights"),
            f"  inputs: R0 = {1e6 * self.R0_m:.4g} ± {1e6 * self.R0_err_m:.2g} um,"
            f" delta_rho = {self.delta_rho_kg_m3:.4g} ± {self.delta_rho_err_kg_m3:.2g} kg/m3,"
            f" rpm accuracy {100 * self.rpm_rel_err:.3g} % (common scale error)",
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


# --------------------------------------------------------------------------------------------
# Input validation


def validate_table(table: pd.DataFrame, *, source: str = "table") -> pd.DataFrame:
    """Check a table of measurements and return ``omega_rad_s, aspect_ratio, aspect_ratio_err``.

    Parameters
    ----------
    table : DataFrame
        Needs ``omega_rad_s`` or ``rpm`` and ``aspect_ratio``; ``aspect_ratio_err`` optional
        (empty cells stay NaN: the fit then uses equal weights and says so).
        ``omega_rad_s`` wins over ``rpm``.
    source : str
        Name of the file or input, used in error messages.

    Returns
    -------
    DataFrame
        Columns ``omega_rad_s``, ``aspect_ratio`` and ``aspect_ratio_err`` (all-nan when not
        given), float, in the input's row order.

    Raises
    ------
    InputTableError
        Missing columns, non-numeric or non-finite values, non-positive rpm/omega, aspect
        ratios <= 0, errors <= 0, or fewer than three rows.
    """
    if not isinstance(table, pd.DataFrame):
        raise InputTableError(f"{source}: expected a table (DataFrame), got {type(table).__name__}")
    cols = set(table.columns)
    if "omega_rad_s" in cols:
        omega_col = "omega_rad_s"
    elif "rpm" in cols:
        omega_col = "rpm"
    else:
        raise InputTableError(
            f"{source}: needs a column 'rpm' or 'omega_rad_s'; found {sorted(map(str, cols))}"
        )
    if "aspect_ratio" not in cols:
        raise InputTableError(
            f"{source}: needs a column 'aspect_ratio'; found {sorted(map(str, cols))}"
        )

    def numeric(col: str, *, allow_missing: bool = False) -> np.ndarray:
        values = pd.to_numeric(table[col], errors="coerce").to_numpy(dtype=float)
        raw_missing = table[col].isna().to_numpy()
        bad = np.flatnonzero(~np.isfinite(values) & ~(allow_missing & raw_missing))
        if bad.size:
            row = int(bad[0])
            what = (
                "is empty/NaN"
                if raw_missing[row]
                else f"is not a finite number ({table[col].iloc[row]!r})"
            )
            raise InputTableError(f"{source}: column '{col}' row {row + 1} {what}")
        return values

    omega = numeric(omega_col)
    if omega_col == "rpm":
        omega = omega_from_rpm(omega)
    d = numeric("aspect_ratio")
    if "aspect_ratio_err" in cols and not table["aspect_ratio_err"].isna().all():
        err = numeric("aspect_ratio_err", allow_missing=True)
        bad = np.flatnonzero(err <= 0)
        if bad.size:
            raise InputTableError(
                f"{source}: column 'aspect_ratio_err' row {int(bad[0]) + 1} is {err[bad[0]]:g};"
                " errors must be > 0 (leave the column out to fit with equal weights)"
            )
    else:
        err = np.full(d.shape, np.nan)
    bad = np.flatnonzero(omega <= 0)
    if bad.size:
        raise InputTableError(
            f"{source}: column '{omega_col}' row {int(bad[0]) + 1} is"
            f" {table[omega_col].iloc[bad[0]]!r}; rotation rates must be > 0"
        )
    bad = np.flatnonzero(d <= 0)
    if bad.size:
        raise InputTableError(
            f"{source}: column 'aspect_ratio' row {int(bad[0]) + 1} is {d[bad[0]]:g};"
            " aspect ratios d_max/d_min must be > 0"
        )
    if d.size < MIN_POINTS:
        raise InputTableError(
            f"{source}: {d.size} row(s); fitting G0 and Gamma needs at least {MIN_POINTS}"
            " rotation rates"
        )
    return pd.DataFrame({"omega_rad_s": omega, "aspect_ratio": d, "aspect_ratio_err": err})


def _positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputTableError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InputTableError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return v


# --------------------------------------------------------------------------------------------
# Models in solver units


class _Model:
    """Adapter: ``d(alpha, beta)`` with its gradient and its (alpha, beta) range.

    A model table covers ``alpha <= alpha_max(beta)`` only; beyond it ``d`` is continued
    linearly in alpha (C1) so that the optimiser's trial steps and the profile scans never
    fail, and a fit that ends up there is flagged.
    """

    def __init__(self, model: Any, name: str) -> None:
        self.name = name
        self._obj = model
        if hasattr(model, "aspect_ratio"):
            self._d = model.aspect_ratio
        elif callable(model):
            self._d = model
        else:
            raise TypeError("model must have .aspect_ratio(alpha, beta) or be callable")
        self._grad = getattr(model, "gradient", None)
        self.beta_max = float(getattr(model, "beta_max", math.inf))
        amax = getattr(model, "alpha_max", None)
        if callable(amax):
            self._amax: Callable[[Any], np.ndarray] | None = amax
            nodes = getattr(model, "beta_nodes", np.linspace(0.0, self.beta_max, 25))
            self.alpha_cap = float(np.max(amax(np.asarray(nodes, dtype=float))))
        elif amax is not None:
            self._amax = lambda b, a=float(amax): np.full(np.shape(b), a)
            self.alpha_cap = float(amax)
        else:
            self._amax = None
            self.alpha_cap = _DEFAULT_ALPHA_RANGE[1]
        self.d_max = float(getattr(model, "d_max", math.inf))
        self.has_contour = hasattr(model, "contour")

    def alpha_max(self, beta: Any) -> np.ndarray:
        """Largest alpha the model covers at ``beta`` (inf for a formula)."""
        if self._amax is None:
            return np.full(np.shape(beta), math.inf)
        return np.asarray(self._amax(self._clip_beta(beta)), dtype=float)

    def _clip_beta(self, beta: Any) -> np.ndarray:
        return np.clip(np.asarray(beta, dtype=float), 0.0, self.beta_max)

    def _split(self, alpha: Any, beta: Any):
        a, b = np.broadcast_arrays(np.asarray(alpha, dtype=float), self._clip_beta(beta))
        # just inside the edge: the table's own range test is t <= 1 in floating point
        cap = self.alpha_max(b) * (1.0 - 1e-12)
        return a, b, np.minimum(a, cap), a > cap

    def d(self, alpha: Any, beta: Any) -> np.ndarray:
        if self._amax is None:
            return np.asarray(self._d(alpha, beta), dtype=float)
        a, b, ac, out = self._split(alpha, beta)
        d = np.asarray(self._d(ac, b), dtype=float)
        if np.any(out):
            slope = self._raw_gradient(ac, b)[0]
            d = np.where(out, d + slope * (a - ac), d)
        return d

    def gradient(self, alpha: Any, beta: Any) -> tuple[np.ndarray, np.ndarray]:
        if self._amax is None:
            return self._raw_gradient(alpha, beta)
        _, b, ac, _ = self._split(alpha, beta)
        # Beyond the edge: the slope in alpha of the edge; d(beta) of the edge (approximate).
        return self._raw_gradient(ac, b)

    def _raw_gradient(self, alpha: Any, beta: Any) -> tuple[np.ndarray, np.ndarray]:
        if self._grad is not None:
            ga, gb = self._grad(alpha, beta)
            return np.asarray(ga, dtype=float), np.asarray(gb, dtype=float)
        alpha = np.asarray(alpha, dtype=float)
        beta = np.asarray(beta, dtype=float)
        ha = _REL_STEP * np.maximum(np.abs(alpha), 1.0)
        hb = _REL_STEP * np.maximum(np.abs(beta), 1.0)
        a_lo = np.maximum(alpha - ha, 0.0)
        ga = (self._d(alpha + ha, beta) - self._d(a_lo, beta)) / (alpha + ha - a_lo)
        b_lo = np.maximum(beta - hb, 0.0)
        b_hi = np.minimum(beta + hb, self.beta_max)
        gb = (self._d(alpha, b_hi) - self._d(alpha, b_lo)) / (b_hi - b_lo)
        return np.asarray(ga, dtype=float), np.asarray(gb, dtype=float)

    def contour(self, alpha: float, beta: float) -> np.ndarray:
        return np.asarray(self._obj.contour(alpha, beta), dtype=float)


class _Asymptote:
    """The paper's large-deformation law ``d = a(beta) sqrt(alpha) + b(beta)`` as a model.

    a and b are sampled once on a fine beta grid and interpolated by cubic splines (exact for
    the paper's cubics, ~1e-7 from the FE spline): the profile likelihood evaluates them
    hundreds of times, and that must not cost a spline construction each time.
    """

    def __init__(self, coef: Any) -> None:
        from scipy.interpolate import CubicSpline

        self.beta_max = float(getattr(coef, "beta_max", _ASYMPTOTE_DEFAULT_BETA_MAX))
        grid = np.linspace(0.0, self.beta_max, _ASYMPTOTE_GRID)
        self._a = CubicSpline(grid, np.asarray(coef.a(grid), dtype=float))
        self._b = CubicSpline(grid, np.asarray(coef.b(grid), dtype=float))
        self._da, self._db = self._a.derivative(), self._b.derivative()

    def aspect_ratio(self, alpha: Any, beta: Any) -> np.ndarray:
        return self._a(beta) * np.sqrt(np.asarray(alpha, dtype=float)) + self._b(beta)

    def gradient(self, alpha: Any, beta: Any) -> tuple[np.ndarray, np.ndarray]:
        s = np.sqrt(np.asarray(alpha, dtype=float))
        with np.errstate(divide="ignore"):
            dd_da = self._a(beta) / (2.0 * s)
        return dd_da, self._da(beta) * s + self._db(beta)


# --------------------------------------------------------------------------------------------
# The least-squares problem in (u = ln G0, beta)


@dataclass(frozen=True)
class _Series:
    omega: np.ndarray  # rad/s
    d: np.ndarray
    sigma: np.ndarray  # the weights' errors (ones when unweighted)
    k: float  # delta_rho R0² in kg/m, so alpha = k omega² / G0
    R0: float


class _Problem:
    def __init__(self, series: _Series, model: _Model) -> None:
        self.s = series
        self.m = model
        self.w2 = series.omega**2

    def alpha(self, u: float) -> np.ndarray:
        return self.s.k * self.w2 * math.exp(-u)

    def residuals(self, u: float, beta: float) -> np.ndarray:
        return (self.m.d(self.alpha(u), beta) - self.s.d) / self.s.sigma

    def chi2(self, u: float, beta: float) -> float:
        r = self.residuals(u, beta)
        return float(r @ r)

    def jacobian(self, u: float, beta: float) -> np.ndarray:
        a = self.alpha(u)
        ga, gb = self.m.gradient(a, beta)
        return np.column_stack([-a * ga, np.broadcast_to(gb, a.shape)]) / self.s.sigma[:, None]

    # ---- global start and local optimum ----

    def start(self) -> tuple[float, float]:
        """Best point of a vectorised grid in (alpha at the fastest point, beta)."""
        beta_hi = self.m.beta_max if math.isfinite(self.m.beta_max) else 20.0
        betas = np.linspace(0.0, beta_hi, _N_START_BETA)
        cap = np.minimum(self.m.alpha_max(betas), self.m.alpha_cap)
        frac = np.geomspace(_DEFAULT_ALPHA_RANGE[0] / _DEFAULT_ALPHA_RANGE[1], 1.0, _N_START_ALPHA)
        a_top = frac[:, None] * cap[None, :]  # (alpha, beta): alpha of the fastest point
        w2max = self.w2.max()
        alphas = a_top[:, :, None] * (self.w2 / w2max)[None, None, :]
        with np.errstate(all="ignore"):
            dm = self.m.d(alphas, betas[None, :, None])
        r = (dm - self.s.d) / self.s.sigma
        c2 = np.where(np.isfinite(r), r**2, np.inf).sum(axis=2)
        i, j = np.unravel_index(int(np.argmin(c2)), c2.shape)
        u = math.log(self.s.k * w2max / a_top[i, j])
        return u, float(betas[j])

    def bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        # Up to a few times beyond the model's range (continued linearly there, and flagged).
        u_lo = (
            math.log(self.s.k * self.w2.max() / (_BEYOND_TABLE_FACTOR * self.m.alpha_cap))
            if math.isfinite(self.m.alpha_cap)
            else -math.inf
        )
        u_hi = math.log(self.s.k * self.w2.min() / 1e-9)
        return (u_lo, u_hi), (0.0, self.m.beta_max)

    def optimum(self, u0: float, b0: float) -> tuple[float, float]:
        (u_lo, u_hi), (b_lo, b_hi) = self.bounds()
        x0 = [min(max(u0, u_lo + 1e-9), u_hi - 1e-9), min(max(b0, b_lo), b_hi)]
        sol = optimize.least_squares(
            lambda p: self.residuals(p[0], p[1]),
            x0,
            jac=lambda p: self.jacobian(p[0], p[1]),
            bounds=([u_lo, b_lo], [u_hi, b_hi]),
            x_scale=[0.1, 0.1],
            xtol=1e-12,
            ftol=1e-12,
            gtol=1e-12,
            method="trf",
        )
        u, beta = float(sol.x[0]), float(sol.x[1])
        if beta < _AT_BOUND_BETA:
            beta = 0.0
        elif math.isfinite(b_hi) and beta > b_hi - _AT_BOUND_BETA:
            beta = b_hi
        return u, beta

    # ---- profiles ----

    def profile_G0(self, u: float, b_start: float) -> tuple[float, float]:
        """min over beta of chi² at fixed u; returns (chi2, beta)."""
        _, (b_lo, b_hi) = self.bounds()

        def rj(b: float) -> tuple[np.ndarray, np.ndarray]:
            return self.residuals(u, b), self.jacobian(u, b)[:, 1]

        return _minimize_1d(rj, b_start, b_lo, b_hi)

    def profile_Gamma(self, gamma: float, u_start: float) -> tuple[float, float]:
        """min over u of chi² at fixed Gamma (beta = Gamma / (R0 e^u)); returns (chi2, u)."""
        (u_lo, u_hi), (_, b_hi) = self.bounds()
        if gamma > 0 and math.isfinite(b_hi):
            # beta <= beta_max means e^u >= Gamma / (R0 beta_max)
            u_lo = max(u_lo, math.log(gamma / (self.s.R0 * b_hi)))
        if u_lo >= u_hi:
            return math.inf, u_start

        def rj(u: float) -> tuple[np.ndarray, np.ndarray]:
            beta = gamma / (self.s.R0 * math.exp(u))
            j = self.jacobian(u, beta)
            return self.residuals(u, beta), j[:, 0] - beta * j[:, 1]

        return _minimize_1d(rj, u_start, u_lo, u_hi)


def _minimize_1d(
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


def _profile_interval(
    profile: Callable[[float, float], tuple[float, float]],
    x_best: float,
    inner_best: float,
    step: float,
    lo_bound: float,
    hi_bound: float,
    level: float,
) -> tuple[float, float]:
    """Where the profiled chi² crosses ``level`` on each side of ``x_best``.

    ``profile(x, inner_start) -> (chi2, inner_opt)``; the search steps out from ``step`` (the
    standard error, where a quadratic chi² would cross) by factors of 1.6, warm-starting the
    inner fit, then brackets the crossing. An end is nan when the bound is reached first
    (except a bound at 0, which is then the end: Gamma >= 0 and beta >= 0 are physical).
    """
    ends = []
    for sign in (-1.0, 1.0):
        bound = lo_bound if sign < 0 else hi_bound
        x_in, inner = x_best, inner_best
        h = step
        x_out = math.nan
        for _ in range(_PROFILE_MAX_STEPS):
            x_try = x_best + sign * h
            if (sign < 0 and x_try <= bound) or (sign > 0 and x_try >= bound):
                x_try = bound
            c, inner_try = profile(x_try, inner)
            if not math.isfinite(c) or c >= level:
                x_out = x_try
                break
            if x_try == bound:
                break
            x_in, inner = x_try, inner_try
            h *= 1.6
        if math.isnan(x_out):
            ends.append(bound if bound == 0.0 else math.nan)
            continue
        inner_ref = [inner]

        def f(x: float, inner_ref=inner_ref) -> float:
            c, inner_ref[0] = profile(x, inner_ref[0])
            return (c if math.isfinite(c) else 1e300) - level

        try:
            x_end = optimize.brentq(
                f, min(x_in, x_out), max(x_in, x_out), xtol=_PROFILE_XTOL * step, rtol=1e-12
            )
        except ValueError:  # the warm-started inner fits disagree at round-off level
            x_end = x_out
        ends.append(x_end)
    return ends[0], ends[1]


# --------------------------------------------------------------------------------------------
# Public API


def fit_series(
    omega_rad_s: Sequence[float] | np.ndarray,
    aspect_ratio: Sequence[float] | np.ndarray,
    aspect_ratio_err: Sequence[float] | np.ndarray | None = None,
    *,
    R0_m: float,
    delta_rho_kg_m3: float,
    R0_err_m: float = 0.0,
    delta_rho_err_kg_m3: float = 0.0,
    rpm_rel_err: float = RPM_RELATIVE_ACCURACY,
    aspect_ratio_rel_sys: float = 0.0,
    method: str = "forward",
    coefficients: str | Any = "fe",
    model: Any = None,
    paper_min_aspect_ratio: float = PAPER_MIN_ASPECT_RATIO,
    fe_check: bool | None = None,
    fe_mesh: str | int | None = None,
    source: str = "series",
) -> FitResult:
    """Fit G0 and Gamma to aspect ratios d = d_max/d_min measured at angular velocities omega.

    Parameters
    ----------
    omega_rad_s, aspect_ratio : array_like
        One value per rotation rate (rad/s; true, refraction-corrected aspect ratio).
    aspect_ratio_err : array_like, optional
        1-sigma error of each d. Without it (or when some are NaN, with a warning) the points
        get equal weights and the residual scatter sets the error scale (then chi²/dof is 1
        by construction).
    R0_m, delta_rho_kg_m3 : float
        Undeformed bead radius (m) and density difference rho_fluid - rho_bead (kg/m³, > 0).
    R0_err_m, delta_rho_err_kg_m3 : float
        Their 1-sigma errors, propagated as systematic errors.
    rpm_rel_err : float
        Relative accuracy of the rotation rate, treated as one common scale error of all
        omegas (a calibration error, which does not average out). Default 1 %.
    aspect_ratio_rel_sys : float
        Relative accuracy of the measured d itself (the bias of the shape measurement, which
        the scatter between frames does not show; ``sdt-analyze`` passes the image analysis's
        validated accuracy). Propagated, linearised, as two systematic patterns of this
        relative size: a common scale of all d and a ramp from -1 to +1 times it across the
        measured d range. Default 0 (the errors given are complete).
    method : {"forward", "paper"}
        See the module docstring.
    coefficients : {"fe", "paper"} or object
        For ``paper``: the a(beta), b(beta) source passed to :func:`solver.ab_coefficients`
        (``"fe"``: this project's FE fit; ``"paper"``: the paper's Table I cubics), or any
        object with ``a(beta)``, ``b(beta)``, ``beta_for_b(B)``. Ignored by ``forward``.
    model : object, optional
        For ``forward``: an object with ``aspect_ratio(alpha, beta)`` (and optionally
        ``gradient``, ``contour``, ``beta_max``, ``alpha_max``) or a callable
        ``d(alpha, beta)``. Default: :func:`solver.load_table`. The ``paper`` method uses it
        only to estimate its own bias (``paper_bias_*``).
    paper_min_aspect_ratio : float
        ``paper`` uses only points with d >= this (default 2.5, the range of the paper's
        a, b fits).
    fe_check : bool or None
        ``forward`` only: run one direct DOLFINx sweep at the optimum to check the table and
        produce contours. None (default) runs it when DOLFINx is available; True requires it.
    fe_mesh : str or int, optional
        Mesh of the FE check (``solver.sweep(mesh=...)``); default: the mesh the model table
        was built with (its provenance), else ``"default"``.
    source : str
        Name of the input used in error messages.

    Returns
    -------
    FitResult

    Raises
    ------
    InputTableError
        Invalid data or parameters (names the input and the problem).
    FitError
        The fit cannot produce a result (e.g. too few large-deformation points, B outside the
        range of b(beta)).
    solver.FEMUnavailableError
        ``fe_check=True`` without DOLFINx.
    """
    if method not in _METHODS:
        raise InputTableError(f"{source}: method must be one of {_METHODS}, got {method!r}")
    try:
        table = pd.DataFrame(
            {
                "omega_rad_s": np.asarray(omega_rad_s, dtype=float).ravel(),
                "aspect_ratio": np.asarray(aspect_ratio, dtype=float).ravel(),
                "aspect_ratio_err": (
                    np.full(np.size(aspect_ratio), np.nan)
                    if aspect_ratio_err is None
                    else np.asarray(aspect_ratio_err, dtype=float).ravel()
                ),
            }
        )
    except (ValueError, TypeError) as exc:
        raise InputTableError(
            f"{source}: omega, aspect ratio and errors must be numeric arrays of one length ({exc})"
        ) from None
    data = validate_table(table, source=source)
    R0 = _positive("R0_m", R0_m)
    drho = _positive("delta_rho_kg_m3 (rho_fluid - rho_bead)", delta_rho_kg_m3)
    R0_err = _positive("R0_err_m", R0_err_m, allow_zero=True)
    drho_err = _positive("delta_rho_err_kg_m3", delta_rho_err_kg_m3, allow_zero=True)
    rpm_err = _positive("rpm_rel_err", rpm_rel_err, allow_zero=True)
    d_sys = _positive("aspect_ratio_rel_sys", aspect_ratio_rel_sys, allow_zero=True)

    omega = data["omega_rad_s"].to_numpy()
    d = data["aspect_ratio"].to_numpy()
    err = data["aspect_ratio_err"].to_numpy()
    weighted = bool(np.isfinite(err).all())
    sigma = err if weighted else np.ones_like(d)
    notes = []
    missing = np.flatnonzero(np.isnan(err))
    if 0 < missing.size < err.size:
        rows = ", ".join(str(i + 1) for i in missing)
        notes.append(
            f"aspect_ratio_err is missing for {missing.size} of {err.size} points (rows {rows}):"
            " all points were fitted with equal weights, the residual scatter setting the errors"
        )
    k = drho * R0**2
    common = dict(
        R0=R0, R0_err=R0_err, drho=drho, drho_err=drho_err, rpm_err=rpm_err, d_rel_sys=d_sys
    )

    if method == "paper":
        return _fit_paper(
            omega,
            d,
            err,
            sigma,
            weighted,
            k,
            coefficients,
            paper_min_aspect_ratio,
            model,
            source,
            common,
            notes,
        )
    return _fit_forward(omega, d, err, sigma, weighted, k, model, fe_check, fe_mesh, common, notes)


def fit_measurements(
    measurements: pd.DataFrame,
    *,
    R0_um: float,
    R0_err_um: float = 0.0,
    rho_bead_kg_m3: float,
    rho_fluid_kg_m3: float,
    rho_err_kg_m3: float = 0.0,
    source: str = "measurements",
    **options: Any,
) -> FitResult:
    """Fit the per-rpm table of the frame analysis (``measure.aggregate_recordings``).

    Parameters
    ----------
    measurements : DataFrame
        Columns ``rpm`` or ``omega_rad_s``, ``aspect_ratio``, optionally ``aspect_ratio_err``
        (other columns are ignored).
    R0_um, R0_err_um : float
        Bead radius and its 1-sigma error in µm.
    rho_bead_kg_m3, rho_fluid_kg_m3 : float
        Densities; the fluid must be denser.
    rho_err_kg_m3 : float
        1-sigma error of each density (independent), propagated into delta_rho.
    source : str
        Name of the table in error messages (e.g. its file path).
    **options
        Passed to :func:`fit_series` (``method``, ``coefficients``, ``fe_check``, ...).

    Returns
    -------
    FitResult
    """
    data = validate_table(measurements, source=source)
    rho_b = _positive("rho_bead_kg_m3", rho_bead_kg_m3)
    rho_f = _positive("rho_fluid_kg_m3", rho_fluid_kg_m3)
    if rho_f <= rho_b:
        raise InputTableError(
            f"{source}: rho_fluid_kg_m3 ({rho_f:g}) must exceed rho_bead_kg_m3 ({rho_b:g}):"
            " a bead is centred and stretched only in a denser liquid"
        )
    rho_err = _positive("rho_err_kg_m3", rho_err_kg_m3, allow_zero=True)
    err = data["aspect_ratio_err"].to_numpy()
    return fit_series(
        data["omega_rad_s"].to_numpy(),
        data["aspect_ratio"].to_numpy(),
        err,
        R0_m=_positive("R0_um", R0_um) * 1e-6,
        R0_err_m=_positive("R0_err_um", R0_err_um, allow_zero=True) * 1e-6,
        delta_rho_kg_m3=rho_f - rho_b,
        delta_rho_err_kg_m3=math.sqrt(2.0) * rho_err,
        source=source,
        **options,
    )


# --------------------------------------------------------------------------------------------
# The two methods


def _relative_input_errors(common: dict) -> tuple[float, float, float]:
    """Relative errors of R0, delta_rho and the rpm scale (the sources of the systematics)."""
    return common["R0_err"] / common["R0"], common["drho_err"] / common["drho"], common["rpm_err"]


def _systematics(common: dict) -> tuple[float, float]:
    """Relative systematic errors of (G0, Gamma) from R0, delta_rho and the rpm scale."""
    rR, rr, rs = _relative_input_errors(common)
    return math.hypot(2 * rR, rr, 2 * rs), math.hypot(3 * rR, rr, 2 * rs)


def _finish(
    *,
    problem: _Problem,
    u: float,
    beta: float,
    weighted: bool,
    omega_all: np.ndarray,
    d_all: np.ndarray,
    err_all: np.ndarray,
    used: np.ndarray,
    method: str,
    coefficients: str,
    common: dict,
    cov_override: np.ndarray | None,
    predict: Callable[[np.ndarray], np.ndarray],
    warnings: list[str],
    extra: dict,
) -> FitResult:
    """Errors, intervals, chi² and diagnostics shared by both methods; ``predict``: d(ω)."""
    R0 = common["R0"]
    d_fit_all = predict(omega_all)
    n_used = int(used.sum())
    dof = n_used - 2
    chi2 = problem.chi2(u, beta)
    # Unweighted: the residual scatter is the error scale (ordinary least squares). Weighted:
    # the error bars are the scale, unless the points scatter improbably far beyond them; then
    # the statistical errors are inflated by the Birge ratio sqrt(chi²/dof) rather than quoted
    # too small (the diagnostics say so).
    birge2 = _birge_ratio2(chi2, dof) if weighted else 1.0
    scale2 = (chi2 / dof if dof > 0 else math.nan) if not weighted else birge2
    J = problem.jacobian(u, beta)
    if cov_override is not None:
        cov = cov_override * birge2
    else:
        try:
            cov = np.linalg.inv(J.T @ J) * scale2
        except np.linalg.LinAlgError:
            cov = np.full((2, 2), np.nan)
            warnings.append(
                "the fit is degenerate (G0 and Gamma cannot be separated by these points)"
            )
    G0 = math.exp(u)
    Gamma = beta * R0 * G0
    var_u, var_b, cov_ub = cov[0, 0], cov[1, 1], cov[0, 1]
    G0_stat = G0 * math.sqrt(max(var_u, 0.0))
    Gamma_stat = R0 * G0 * math.sqrt(max(beta**2 * var_u + var_b + 2 * beta * cov_ub, 0.0))
    cov_G_Gamma = G0 * R0 * G0 * (beta * var_u + cov_ub)
    corr = cov_G_Gamma / (G0_stat * Gamma_stat) if G0_stat > 0 and Gamma_stat > 0 else math.nan
    relG, relGam = _systematics(common)
    # The systematic parts are fully correlated (each source moves G0 and Gamma the same way).
    rR, rr, rs = _relative_input_errors(common)
    cov_sys = G0 * Gamma * (2 * rR * 3 * rR + rr * rr + 4 * rs * rs)
    # The shape measurement's own bias, propagated through the fit's linearisation.
    cm = _shape_bias_covariance(J, problem.s.d, problem.s.sigma, common["d_rel_sys"])
    var_G0_shape = G0**2 * cm[0, 0]
    var_Gamma_shape = (R0 * G0) ** 2 * (beta**2 * cm[0, 0] + cm[1, 1] + 2 * beta * cm[0, 1])
    G0_sys = math.sqrt((relG * G0) ** 2 + max(var_G0_shape, 0.0))
    Gamma_sys = math.sqrt((relGam * Gamma) ** 2 + max(var_Gamma_shape, 0.0))
    cov_sys += G0 * R0 * G0 * (beta * cm[0, 0] + cm[0, 1])
    beta_err = math.sqrt(max(var_b + cm[1, 1], 0.0))
    G0_err = math.hypot(G0_stat, G0_sys)
    Gamma_err = math.hypot(Gamma_stat, Gamma_sys)
    corr_tot = (
        (cov_G_Gamma + cov_sys) / (G0_err * Gamma_err) if G0_err > 0 and Gamma_err > 0 else math.nan
    )

    # Profile-likelihood intervals (statistical).
    level = chi2 + PROFILE_DELTA_CHI2 * (scale2 if math.isfinite(scale2) else math.nan)
    exact = not weighted and math.sqrt(chi2 / max(n_used, 1)) < _EXACT_FIT_RESIDUAL
    if exact or (math.isfinite(level) and level <= chi2):  # exact fit without error bars
        G0_int, Gamma_int = (G0, G0), (Gamma, Gamma)
    elif math.isfinite(level) and math.isfinite(var_u) and var_u > 0:
        (u_lo, u_hi), (_, b_hi) = problem.bounds()
        su = math.sqrt(var_u)
        ulo, uhi = _profile_interval(problem.profile_G0, u, beta, su, u_lo, u_hi, level)
        G0_int = (
            math.exp(ulo) if math.isfinite(ulo) else math.nan,
            math.exp(uhi) if math.isfinite(uhi) else math.nan,
        )
        s_gam = max(Gamma_stat, 1e-6 * max(Gamma, G0 * R0))
        gam_hi_bound = b_hi * R0 * math.exp(u_hi) if math.isfinite(b_hi) else math.inf
        Gamma_int = _profile_interval(
            problem.profile_Gamma, Gamma, u, s_gam, 0.0, gam_hi_bound, level
        )
    else:
        G0_int = Gamma_int = (math.nan, math.nan)

    # Residuals of all points (unused ones too, against the fitted curve).
    resid = d_all - d_fit_all
    if weighted:
        norm = resid / err_all
    else:
        norm = (
            resid / math.sqrt(scale2) if math.isfinite(scale2) and scale2 > 0 else resid * math.nan
        )
    alpha_all = problem.s.k * omega_all**2 / G0

    _diagnose(
        warnings,
        d=d_all,
        used=used,
        norm=norm,
        chi2=chi2,
        dof=dof,
        weighted=weighted,
        beta=beta,
        beta_max=problem.m.beta_max,
        alpha_max_fit=float(alpha_all[used].max()),
        alpha_max_model=float(problem.m.alpha_max(beta)),
        Gamma=Gamma,
        Gamma_err=Gamma_err,
        Gamma_int=Gamma_int,
    )
    return FitResult(
        method=method,
        coefficients=coefficients,
        G0_Pa=G0,
        G0_err_Pa=G0_err,
        G0_stat_err_Pa=G0_stat,
        G0_sys_err_Pa=G0_sys,
        Gamma_N_m=Gamma,
        Gamma_err_N_m=Gamma_err,
        Gamma_stat_err_N_m=Gamma_stat,
        Gamma_sys_err_N_m=Gamma_sys,
        beta=beta,
        beta_err=beta_err,
        G0_interval_Pa=tuple(G0_int),
        Gamma_interval_N_m=tuple(Gamma_int),
        correlation=corr,
        correlation_total=corr_tot,
        chi2=chi2,
        reduced_chi2=chi2 / dof if dof > 0 else math.nan,
        n_points=int(d_all.size),
        n_used=n_used,
        dof=dof,
        weighted=weighted,
        stat_error_scale=math.sqrt(birge2),
        aspect_ratio_rel_sys=common["d_rel_sys"],
        R0_m=R0,
        R0_err_m=common["R0_err"],
        delta_rho_kg_m3=common["drho"],
        delta_rho_err_kg_m3=common["drho_err"],
        rpm_rel_err=common["rpm_err"],
        omega_rad_s=omega_all,
        aspect_ratio=d_all,
        aspect_ratio_err=err_all,
        aspect_ratio_fit=d_fit_all,
        residuals=resid,
        normalized_residuals=norm,
        alpha=alpha_all,
        used=used,
        warnings=tuple(warnings),
        _predict=predict,
        **extra,
    )


def _shape_bias_covariance(
    J: np.ndarray, d: np.ndarray, sigma: np.ndarray, rel: float
) -> np.ndarray:
    """Covariance of (ln G0, beta) from a bias of the measured d of relative size ``rel``.

    Two independent patterns, each of amplitude ``rel``: a common scale (``rel * d``) and a
    ramp across the fitted d range (``rel * d * t``, t from -1 to +1). Each shifts the
    weighted least-squares optimum by ``pinv(J) @ (delta_d / sigma)`` (linearised).
    """
    if rel <= 0 or d.size < 2 or not np.all(np.isfinite(J)):
        return np.zeros((2, 2))
    span = d.max() - d.min()
    t = 2.0 * (d - d.min()) / span - 1.0 if span > 0 else np.zeros_like(d)
    pinv = np.linalg.pinv(J)
    shifts = [pinv @ (rel * d * pattern / sigma) for pattern in (np.ones_like(d), t)]
    return sum(np.outer(x, x) for x in shifts)


def _birge_ratio2(chi2: float, dof: int) -> float:
    """chi²/dof when chi² is improbably large (p < CHI2_P_VALUE_WARNING), else 1."""
    if dof > 0 and float(stats.chi2.sf(chi2, dof)) < CHI2_P_VALUE_WARNING:
        return chi2 / dof
    return 1.0


def _diagnose(
    warnings: list[str],
    *,
    d: np.ndarray,
    used: np.ndarray,
    norm: np.ndarray,
    chi2: float,
    dof: int,
    weighted: bool,
    beta: float,
    beta_max: float,
    alpha_max_fit: float,
    alpha_max_model: float,
    Gamma: float,
    Gamma_err: float,
    Gamma_int: tuple[float, float],
) -> None:
    """Append plain-words diagnostics to ``warnings``."""
    n_used = int(used.sum())
    if d.max() < GAMMA_CONSTRAINED_MIN_ASPECT_RATIO:
        warnings.append(
            f"no point reaches d >= {GAMMA_CONSTRAINED_MIN_ASPECT_RATIO:g} (largest d ="
            f" {d.max():.3g}): in small deformations d depends mainly on alpha/(7.6 + 8 beta),"
            " so Gamma is poorly constrained; spin faster to separate G0 and Gamma"
        )
    elif beta > 0 and (
        Gamma_err > GAMMA_POORLY_CONSTRAINED_REL_ERR * Gamma or not math.isfinite(Gamma_int[1])
    ):
        warnings.append(
            f"Gamma is poorly constrained (relative error {Gamma_err / Gamma:.0%})"
            if math.isfinite(Gamma_int[1])
            else "Gamma is poorly constrained (its interval is open)"
        )
    if n_used < FEW_POINTS:
        warnings.append(
            f"only {n_used} points enter the fit of 2 parameters ({dof} degree(s) of freedom):"
            " chi² and the residual checks say little; measure more rotation rates"
        )
    if weighted and dof > 0:
        p = float(stats.chi2.sf(chi2, dof))
        if p < CHI2_P_VALUE_WARNING:
            warnings.append(
                f"chi²/dof = {chi2 / dof:.3g} (p = {p:.2g}): the model does not describe the"
                " points within their error bars (the errors are underestimated, or a point is"
                " bad, or the bead is not neo-Hookean); the statistical errors were therefore"
                f" scaled up by sqrt(chi²/dof) = {math.sqrt(chi2 / dof):.3g}"
            )
        p_low = float(stats.chi2.cdf(chi2, dof))
        if p_low < CHI2_P_VALUE_WARNING:
            warnings.append(
                f"chi²/dof = {chi2 / dof:.3g} is improbably small (p = {p_low:.2g}): the points"
                " scatter far less than their error bars say, so those are probably"
                " overestimated and the quoted statistical errors are too large"
            )
    r = norm[used]
    if (
        r.size >= RUNS_TEST_MIN_POINTS
        and np.all(np.isfinite(r))
        and np.max(np.abs(r)) > _EXACT_FIT_RESIDUAL
    ):
        p_runs = _runs_test_p(r)
        if p_runs < RUNS_P_VALUE_WARNING:
            warnings.append(
                f"the residuals have a trend with omega (runs test p = {p_runs:.2g}): the"
                " model's curve does not follow the shape of the data"
            )
    if beta <= 0.0:
        warnings.append(
            "the fit is at the bound Gamma = 0: the data prefer no interfacial energy; the"
            " quoted Gamma error (from the Jacobian) is not reliable, use the interval"
        )
    elif math.isfinite(beta_max) and beta >= beta_max * (1 - 1e-9):
        warnings.append(
            f"the fit is at the largest beta of the model ({beta_max:g}): Gamma is only a lower"
            " estimate; the model table does not reach this bead's beta"
        )
    if alpha_max_fit > alpha_max_model * (1 - 1e-9):
        warnings.append(
            f"the fastest point's alpha ({alpha_max_fit:.4g}) is beyond the model's range"
            f" (alpha <= {alpha_max_model:.4g} at this beta): the fit extrapolates the table"
            " and its G0 is not trustworthy"
        )


def _runs_test_p(r: np.ndarray) -> float:
    """One-sided Wald–Wolfowitz p-value for too few sign runs in ``r`` (exact for small n)."""
    s = r > 0
    n1 = int(s.sum())
    n2 = int(s.size - n1)
    if n1 == 0 or n2 == 0:
        return 0.0 if s.size >= RUNS_TEST_MIN_POINTS else 1.0
    runs = 1 + int(np.count_nonzero(s[1:] != s[:-1]))
    # Exact distribution of the number of runs given n1, n2.
    total = math.comb(n1 + n2, n1)
    p = 0.0
    for k in range(2, runs + 1):
        if k % 2 == 0:
            m = k // 2
            ways = 2 * math.comb(n1 - 1, m - 1) * math.comb(n2 - 1, m - 1)
        else:
            m = (k - 1) // 2
            ways = math.comb(n1 - 1, m) * math.comb(n2 - 1, m - 1) + math.comb(
                n1 - 1, m - 1
            ) * math.comb(n2 - 1, m)
        p += ways / total
    return p


def _fit_forward(
    omega, d, err, sigma, weighted, k, model, fe_check, fe_mesh, common, notes
) -> FitResult:
    import solver

    if model is None:
        model = solver.load_table()
        name = "fe-table"
    else:
        name = getattr(model, "name", type(model).__name__)
    m = _Model(model, str(name))
    series = _Series(omega=omega, d=d, sigma=sigma, k=k, R0=common["R0"])
    problem = _Problem(series, m)
    warnings: list[str] = list(notes)
    if math.isfinite(m.d_max) and d.max() > m.d_max:
        warnings.append(
            f"the largest measured d ({d.max():.3g}) is beyond the model table's range"
            f" (d <= {m.d_max:.3g}); such points cannot be matched"
        )
    u0, b0 = problem.start()
    u, beta = problem.optimum(u0, b0)
    G0 = math.exp(u)

    def predict(w: np.ndarray) -> np.ndarray:
        return m.d(k * w**2 / G0, beta)

    contour = None
    if m.has_contour:

        def contour(w: float) -> np.ndarray:
            return m.contour(k * w**2 / G0, beta) * common["R0"] * 1e6

    check = None
    run_check = fe_check if fe_check is not None else solver.fem_available()
    if run_check:
        d_fit = predict(omega)
        noise = (
            float(np.min(err))
            if weighted
            else float(np.sqrt(np.mean((d - d_fit) ** 2) * d.size / max(d.size - 2, 1)))
        )
        if fe_mesh is None:
            fe_mesh = getattr(model, "provenance", {}).get("mesh", "default")
        check = _fe_check(m, k * omega**2 / G0, beta, omega, fe_mesh, common["R0"], noise, warnings)

    return _finish(
        problem=problem,
        u=u,
        beta=beta,
        weighted=weighted,
        omega_all=omega,
        d_all=d,
        err_all=err,
        used=np.ones(d.size, dtype=bool),
        method="forward",
        coefficients=m.name,
        common=common,
        cov_override=None,
        predict=predict,
        warnings=warnings,
        extra=dict(fe_check=check, _contour=contour),
    )


def _fe_check(
    m: _Model,
    alpha: np.ndarray,
    beta: float,
    omega: np.ndarray,
    mesh: str | int,
    R0: float,
    noise: float,
    warnings: list[str],
) -> FECheck | None:
    """One DOLFINx sweep through the fitted alphas at the fitted beta.

    ``noise`` is the typical error of one d (the smallest error bar, or the rms residual).
    """
    import solver
    from solver.errors import SolverConvergenceError

    order = np.argsort(alpha)
    try:
        states = solver.sweep(beta, [float(a) for a in alpha[order]], mesh=mesh)
    except SolverConvergenceError as exc:
        warnings.append(f"the direct FE check at the optimum did not converge: {exc}")
        return None
    d_fe = np.empty_like(alpha)
    contours: list[np.ndarray] = [np.empty((0, 2))] * alpha.size
    for i, st in zip(order, states, strict=True):
        d_fe[i] = st.aspect_ratio
        contours[i] = np.asarray(st.contour_rz, dtype=float) * R0 * 1e6
    d_tab = m.d(alpha, beta)
    diff = float(np.max(np.abs(d_fe - d_tab)))
    if diff > _FE_TABLE_DIFF_FRACTION * noise:
        warnings.append(
            f"the model table differs from the direct FE solution by up to {diff:.2g} in d at"
            f" the optimum, not small against the scatter of the data ({noise:.2g}): the"
            " table's interpolation (or the FE mesh) biases this fit; rebuild the table finer"
        )
    return FECheck(
        omega_rad_s=omega.copy(),
        alpha=alpha.copy(),
        aspect_ratio_fe=d_fe,
        aspect_ratio_table=d_tab,
        max_abs_diff=diff,
        contours_rz_um=tuple(contours),
        mesh=str(mesh),
    )


def _coefficients(coefficients: str | Any, source: str) -> tuple[Any, str]:
    if isinstance(coefficients, str):
        if coefficients not in ("fe", "paper"):
            raise InputTableError(
                f"{source}: coefficients must be 'fe' or 'paper', got {coefficients!r}"
            )
        import solver

        return solver.ab_coefficients(coefficients), coefficients
    for attr in ("a", "b", "beta_for_b"):
        if not callable(getattr(coefficients, attr, None)):
            raise TypeError(f"coefficients object lacks a callable .{attr}()")
    return coefficients, str(getattr(coefficients, "source", type(coefficients).__name__))


def _line_inversion(
    w: np.ndarray, y: np.ndarray, s: np.ndarray, coef: Any, k: float, source: str
) -> tuple[float, float, np.ndarray, float, float]:
    """Weighted line ``y = A w + B``, then ``b(beta) = B``, ``G0 = k (a(beta) / A)²``.

    Returns ``(A, B, cov_AB, beta, G0)``; ``cov_AB`` from the weights alone (unscaled).
    """
    X = np.column_stack([w, np.ones_like(w)]) / s[:, None]
    (A, B), *_ = np.linalg.lstsq(X, y / s, rcond=None)
    cov_AB = np.linalg.inv(X.T @ X)
    if A <= 0:
        raise FitError(f"{source}: the line d = A omega + B has slope A = {A:.3g} <= 0")
    beta = _beta_for_b(coef, float(B), source)
    G0 = k * (float(coef.a(beta)) / A) ** 2
    return float(A), float(B), cov_AB, beta, G0


def _paper_bias(
    model: Any, w: np.ndarray, s: np.ndarray, coef: Any, k: float, G0: float, beta: float
) -> tuple[float, float] | None:
    """Relative bias of the paper method at (G0, beta): what it returns, on the forward
    model's own curve d(alpha(omega), beta) at the used omegas, minus the truth.

    None when the forward model is unavailable or the curve leaves its range.
    """
    import solver

    try:
        table = _Model(solver.load_table() if model is None else model, "forward")
        if math.isfinite(table.beta_max) and beta > table.beta_max:
            return None
        alpha = k * w**2 / G0
        if np.any(alpha > table.alpha_max(beta)):
            return None
        y = table.d(alpha, beta)
        _, _, _, beta_b, G0_b = _line_inversion(w, y, s, coef, k, "model curve")
    except (FileNotFoundError, ValueError, FitError):
        return None
    return G0_b / G0 - 1.0, (beta_b * G0_b) / (beta * G0) - 1.0 if beta > 0 else math.nan


def _fit_paper(
    omega, d, err, sigma, weighted, k, coefficients, d_threshold, model, source, common, notes
) -> FitResult:
    coef, coef_name = _coefficients(coefficients, source)
    d_threshold = _positive("paper_min_aspect_ratio", d_threshold)
    used = d >= d_threshold
    n_used = int(used.sum())
    if n_used < MIN_POINTS:
        raise FitError(
            f"{source}: the paper method fits a line through the points with d >="
            f" {d_threshold:g}, and only {n_used} of {d.size} reach it (needs {MIN_POINTS});"
            " use --method forward, or lower the threshold"
        )
    w, y, s = omega[used], d[used], sigma[used]
    A, B, cov_AB, beta, G0 = _line_inversion(w, y, s, coef, k, source)
    if not weighted:
        res = y - (A * w + B)
        cov_AB = cov_AB * (float(res @ res) / (n_used - 2))
    u = math.log(G0)

    # Jacobian of (u, beta) in (A, B): b(beta) = B and u = ln k + 2 ln a(beta) - 2 ln A.
    beta_max = float(getattr(coef, "beta_max", math.inf))
    h = _REL_STEP * max(abs(beta), 1.0)
    b_lo, b_hi = max(beta - h, 0.0), min(beta + h, beta_max)
    db = (float(coef.b(b_hi)) - float(coef.b(b_lo))) / (b_hi - b_lo)
    da = (float(coef.a(b_hi)) - float(coef.a(b_lo))) / (b_hi - b_lo)
    dbeta_dB = 1.0 / db
    du_dbeta = 2.0 * da / float(coef.a(beta))
    Jt = np.array([[-2.0 / A, du_dbeta * dbeta_dB], [0.0, dbeta_dB]])
    cov = Jt @ cov_AB @ Jt.T

    m = _Model(_Asymptote(coef), f"asymptote-{coef_name}")
    m.beta_max = beta_max
    m.alpha_cap = math.inf
    series = _Series(omega=w, d=y, sigma=s, k=k, R0=common["R0"])
    problem = _Problem(series, m)

    def predict(ww: np.ndarray) -> np.ndarray:
        return A * ww + B

    def contour(ww: float) -> np.ndarray:
        import solver

        shapes = solver.load_table() if model is None else model
        return np.asarray(shapes.contour(k * ww**2 / G0, beta)) * common["R0"] * 1e6

    sA, sB = math.sqrt(cov_AB[0, 0]), math.sqrt(cov_AB[1, 1])
    warnings: list[str] = list(notes)
    bias = _paper_bias(model, w, s, coef, k, G0, beta)
    if bias is not None:
        rel_G0 = math.sqrt(cov[0, 0])
        if abs(bias[0]) > rel_G0:
            warnings.append(
                f"the straight line is only an approximation of the FE curve: on the model's"
                f" own curve at the fitted values this method returns G0 off by {bias[0]:+.1%}"
                f" and Gamma by {bias[1]:+.1%}, more than the statistical error"
                f" ({rel_G0:.1%} in G0); prefer --method forward"
            )
    else:
        bias = (math.nan, math.nan)
    return _finish(
        problem=problem,
        u=u,
        beta=beta,
        weighted=weighted,
        omega_all=omega,
        d_all=d,
        err_all=err,
        used=used,
        method="paper",
        coefficients=coef_name,
        common=common,
        cov_override=cov,
        predict=predict,
        warnings=warnings,
        extra=dict(
            A_s=float(A),
            A_err_s=sA,
            B=float(B),
            B_err=sB,
            AB_correlation=float(cov_AB[0, 1] / (sA * sB)),
            paper_bias_G0_rel=bias[0],
            paper_bias_Gamma_rel=bias[1],
            _contour=contour if model is None or hasattr(model, "contour") else None,
        ),
    )


def _beta_for_b(coef: Any, B: float, source: str) -> float:
    try:
        beta = float(np.asarray(coef.beta_for_b(B)))
    except (ValueError, ArithmeticError) as exc:
        raise FitError(
            f"{source}: the intercept B = {B:.4g} of the line has no beta with b(beta) = B ({exc})"
        ) from None
    if not math.isfinite(beta) or beta < 0:
        raise FitError(
            f"{source}: the intercept B = {B:.4g} of the line has no beta >= 0 with b(beta) = B"
            " in the range of the coefficients"
        )
    return beta
