"""What a fit method receives: the checked series, the common inputs, the options.

:func:`validate_table` checks a table of measurements; :func:`measured_series` turns arrays
into a :class:`MeasuredSeries`; :func:`fit_inputs` checks R0, delta_rho and the error
settings into :class:`FitInputs` (which also computes the relative input errors, the sources of
the systematic errors). :class:`FitMethod` is what the registry
(:data:`sdt_pipeline.fit.METHODS`) holds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from sdt_pipeline._lazy import lazy_module
from sdt_pipeline.errors import FitInputError, InputTableError
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit.models import ElasticModel, ElasticSource, cauchy_number
from sdt_pipeline.physics import RPM_RELATIVE_ACCURACY, omega_from_rpm

pd = lazy_module("pandas")  # imported when first used: sdt_pipeline._lazy

if TYPE_CHECKING:  # the types only (imported at run time, they would make circles)
    from sdt_pipeline.fit.coefficients import Coefficients
    from sdt_pipeline.fit.result import FitResult

__all__ = [
    "MIN_POINTS",
    "POINT_SHARE_OF_SHAPE_ACCURACY",
    "RPM_RELATIVE_ACCURACY",
    "FitInputs",
    "FitMethod",
    "FitOptions",
    "MeasuredSeries",
    "fit_inputs",
    "format_cell",
    "measured_series",
    "point_sigma",
    "positive",
    "validate_table",
]

#: Two parameters need at least three points to leave one degree of freedom.
MIN_POINTS = 3
#: The part of the shape measurement's stated accuracy (``aspect_ratio_rel_sys``) that differs
#: from speed to speed, as a fraction of it: chi², the Birge ratio and the law checks judge the
#: residuals against each point's error bar (its scatter) and this floor of d in quadrature
#: (:func:`point_sigma`), the errors a point really has; the fit itself weighs the points by
#: their bars, and the whole stated accuracy stays in the systematic errors (a common scale
#: and a ramp of d, which move every point alike and are largely absorbed by G0 and beta).
#: The edge model's bias on renders with known truth, 0.015-0.06 % over d = 1-6, varies by at
#: most ~4.5e-4 across that range: about half the stated 5e-4; a full-size render of a
#: neo-Hookean bead (2600x1950 px, 98 frames a speed, scatter 2.5e-5) measured d off its truth
#: by 0, +2.7e-4, +1.9e-4 at 6000/9000/12000 rpm, residuals of at most 1.0e-4 of d after the
#: fit, which the bars alone read as chi²/dof = 34.
POINT_SHARE_OF_SHAPE_ACCURACY = 0.5


def validate_table(
    table: pd.DataFrame, *, source: str = "table", min_points: int = MIN_POINTS
) -> pd.DataFrame:
    """Check a table of measurements and return ``omega_rad_s, aspect_ratio, aspect_ratio_err``.

    Parameters
    ----------
    table : DataFrame
        Needs ``omega_rad_s`` or ``rpm`` and ``aspect_ratio``; ``aspect_ratio_err`` optional
        (empty cells stay NaN: the fit then uses equal weights and says so).
        ``omega_rad_s`` wins over ``rpm``.
    source : str
        Name of the file or input, used in error messages.
    min_points : int
        Fewest rows the method fits (:attr:`FitMethod.min_points`).

    Returns
    -------
    DataFrame
        Columns ``omega_rad_s``, ``aspect_ratio`` and ``aspect_ratio_err`` (all-nan when not
        given), float, in the input's row order.

    Raises
    ------
    InputTableError
        Missing columns, non-numeric or non-finite values, non-positive rpm/omega, aspect
        ratios <= 0, errors <= 0, or fewer than ``min_points`` rows.
    FitInputError
        ``table`` is not a DataFrame.
    """
    if not isinstance(table, pd.DataFrame):
        raise FitInputError(f"{source}: expected a table (DataFrame), got {type(table).__name__}")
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
    omega = _numeric_column(table, omega_col, source)
    if omega_col == "rpm":
        omega = omega_from_rpm(omega)
    d = _numeric_column(table, "aspect_ratio", source)
    err = _error_column(table, d.shape, source)
    _check_positive_rows(omega, table[omega_col], omega_col, source, "rotation rates must be > 0")
    bad = np.flatnonzero(d <= 0)
    if bad.size:
        raise InputTableError(
            f"{source}: column 'aspect_ratio' row {int(bad[0]) + 1} is {d[bad[0]]:g};"
            " aspect ratios d_max/d_min must be > 0"
        )
    if d.size < min_points:
        raise InputTableError(
            f"{source}: {d.size} row(s); fitting G0 and Gamma needs at least {min_points}"
            " rotation rates"
            + (" (or sdt-analyze's contour fit of the outlines)" if min_points > 1 else "")
        )
    return pd.DataFrame({"omega_rad_s": omega, "aspect_ratio": d, "aspect_ratio_err": err})


def _numeric_column(
    table: pd.DataFrame, col: str, source: str, *, allow_missing: bool = False
) -> np.ndarray:
    """The column as floats; the first empty or non-numeric cell is an error naming its row."""
    values = pd.to_numeric(table[col], errors="coerce").to_numpy(dtype=float)
    raw_missing = table[col].isna().to_numpy()
    bad = np.flatnonzero(~np.isfinite(values) & ~(allow_missing & raw_missing))
    if bad.size:
        row = int(bad[0])
        what = (
            "is empty/NaN"
            if raw_missing[row]
            else f"is not a finite number ({format_cell(table[col].iloc[row])})"
        )
        raise InputTableError(f"{source}: column '{col}' row {row + 1} {what}")
    return values


def _error_column(table: pd.DataFrame, shape: tuple[int, ...], source: str) -> np.ndarray:
    """``aspect_ratio_err`` (> 0 where given), or all-nan when the column is absent or empty."""
    if "aspect_ratio_err" not in table.columns or table["aspect_ratio_err"].isna().all():
        return np.full(shape, np.nan)
    err = _numeric_column(table, "aspect_ratio_err", source, allow_missing=True)
    bad = np.flatnonzero(err <= 0)
    if bad.size:
        raise InputTableError(
            f"{source}: column 'aspect_ratio_err' row {int(bad[0]) + 1} is {err[bad[0]]:g};"
            " errors must be > 0 (leave the column out to fit with equal weights)"
        )
    return err


def format_cell(value: object) -> str:
    """A table cell in a message: a number as a number (``-9000``, not ``np.int64(-9000)``),
    anything else quoted."""
    if isinstance(value, int | float | np.number) and not isinstance(value, bool):
        return f"{float(value):g}"
    return repr(value)


def _check_positive_rows(
    values: np.ndarray, raw: pd.Series, col: str, source: str, rule: str
) -> None:
    bad = np.flatnonzero(values <= 0)
    if bad.size:
        raise InputTableError(
            f"{source}: column '{col}' row {int(bad[0]) + 1} is "
            f"{format_cell(raw.iloc[bad[0]])}; {rule}"
        )


def positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    """``value`` as a float that is > 0 (or >= 0); :class:`FitInputError` naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise FitInputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise FitInputError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return v


@dataclass(frozen=True, eq=False)
class MeasuredSeries:
    """The checked omega-series of one sample, in the input's order.

    Attributes
    ----------
    omega_rad_s, aspect_ratio : ndarray
    aspect_ratio_err : ndarray
        1-sigma errors; all-nan when not given.
    weighted : bool
        Whether every point has an error (else equal weights, the scatter setting the scale).
    sigma : ndarray
        The errors the weights use: ``aspect_ratio_err``, or ones when unweighted.
    notes : tuple of Finding
        Warnings about the input (missing errors).
    source : str
        Name of the input in messages.
    """

    omega_rad_s: np.ndarray
    aspect_ratio: np.ndarray
    aspect_ratio_err: np.ndarray
    weighted: bool
    sigma: np.ndarray
    notes: tuple[Finding, ...]
    source: str


def measured_series(
    omega_rad_s: ArrayLike,
    aspect_ratio: ArrayLike,
    aspect_ratio_err: ArrayLike | None,
    *,
    source: str,
    min_points: int = MIN_POINTS,
) -> MeasuredSeries:
    """Check the arrays (as :func:`validate_table`) into a :class:`MeasuredSeries`."""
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
    data = validate_table(table, source=source, min_points=min_points)
    return _series_from_table(data, source=source)


def _series_from_table(data: pd.DataFrame, *, source: str) -> MeasuredSeries:
    omega = data["omega_rad_s"].to_numpy()
    d = data["aspect_ratio"].to_numpy()
    err = data["aspect_ratio_err"].to_numpy()
    weighted = bool(np.isfinite(err).all())
    notes = []
    missing = np.flatnonzero(np.isnan(err))
    if 0 < missing.size < err.size:
        rows = ", ".join(str(i + 1) for i in missing)
        message = (
            f"aspect_ratio_err is missing for {missing.size} of {err.size} points (rows {rows}):"
            " all points were fitted with equal weights, the residual scatter setting the errors"
        )
        short = "equal weights (error bars missing for some speeds)"
        notes.append(Finding("equal_weights", "warning", message, (), short))
    return MeasuredSeries(
        omega_rad_s=omega,
        aspect_ratio=d,
        aspect_ratio_err=err,
        weighted=weighted,
        sigma=err if weighted else np.ones_like(d),
        notes=tuple(notes),
        source=source,
    )


def point_sigma(err: np.ndarray, d: np.ndarray, *, rel_floor: float) -> np.ndarray:
    """The error a point really has: its error bar (its scatter) and a relative floor of d (the
    shape measurement's part that differs from speed to speed) in quadrature."""
    return np.sqrt(err**2 + (rel_floor * d) ** 2)


@dataclass(frozen=True)
class FitInputs:
    """The inputs every method shares: the conversion to SI and the sources of systematics.

    Attributes
    ----------
    R0_m, R0_err_m : float
        Radius at rest and its 1-sigma error.
    delta_rho_kg_m3, delta_rho_err_kg_m3 : float
        rho_fluid - rho_bead (> 0) and its 1-sigma error.
    rpm_rel_err : float
        Common relative scale error of every omega.
    aspect_ratio_rel_sys : float
        Relative accuracy of the measured d itself (0: none).
    pixel_size_rel_err, refractive_index_rel_err : float
        Relative 1-sigma errors of the pixel size and of ``n`` the measurement used (0: not
        propagated; see :mod:`~sdt_pipeline.fit.systematics`).
    R0_from_images : bool
        Whether R0 was measured from the bead's volume in the images (then it scales with
        the pixel size and as ``n^(-2/3)``).
    """

    R0_m: float
    R0_err_m: float
    delta_rho_kg_m3: float
    delta_rho_err_kg_m3: float
    rpm_rel_err: float
    aspect_ratio_rel_sys: float
    pixel_size_rel_err: float = 0.0
    refractive_index_rel_err: float = 0.0
    R0_from_images: bool = False

    @property
    def aspect_ratio_rel_floor(self) -> float:
        """The relative floor of every point's error (:data:`POINT_SHARE_OF_SHAPE_ACCURACY`
        of ``aspect_ratio_rel_sys``)."""
        return POINT_SHARE_OF_SHAPE_ACCURACY * self.aspect_ratio_rel_sys

    @property
    def k_kg_m(self) -> float:
        """``delta_rho R0²`` (kg/m), so that ``alpha = k omega² / G0``."""
        return self.delta_rho_kg_m3 * self.R0_m**2

    def alpha(self, omega_rad_s: np.ndarray | float, *, G0_Pa: float) -> np.ndarray | float:
        """Cauchy number at ``omega_rad_s`` for this sample and ``G0_Pa``."""
        return cauchy_number(
            omega_rad_s, G0_Pa=G0_Pa, R0_m=self.R0_m, delta_rho_kg_m3=self.delta_rho_kg_m3
        )


def fit_inputs(
    *,
    R0_m: float,
    delta_rho_kg_m3: float,
    R0_err_m: float,
    delta_rho_err_kg_m3: float,
    rpm_rel_err: float,
    aspect_ratio_rel_sys: float,
    pixel_size_rel_err: float = 0.0,
    refractive_index_rel_err: float = 0.0,
    R0_from_images: bool = False,
) -> FitInputs:
    """Check the common inputs (each named by its keyword in errors) into :class:`FitInputs`."""
    return FitInputs(
        R0_m=positive("R0_m", R0_m),
        delta_rho_kg_m3=positive("delta_rho_kg_m3 (rho_fluid - rho_bead)", delta_rho_kg_m3),
        R0_err_m=positive("R0_err_m", R0_err_m, allow_zero=True),
        delta_rho_err_kg_m3=positive("delta_rho_err_kg_m3", delta_rho_err_kg_m3, allow_zero=True),
        rpm_rel_err=positive("rpm_rel_err", rpm_rel_err, allow_zero=True),
        aspect_ratio_rel_sys=positive(
            "aspect_ratio_rel_sys", aspect_ratio_rel_sys, allow_zero=True
        ),
        pixel_size_rel_err=positive("pixel_size_rel_err", pixel_size_rel_err, allow_zero=True),
        refractive_index_rel_err=positive(
            "refractive_index_rel_err", refractive_index_rel_err, allow_zero=True
        ),
        R0_from_images=bool(R0_from_images),
    )


@dataclass(frozen=True)
class FitOptions:
    """The method-specific options of :func:`sdt_pipeline.fit.fit_series` (each method reads
    those it uses; see there)."""

    model: ElasticModel | ElasticSource | None
    coefficients: str | Coefficients
    paper_min_aspect_ratio: float
    fe_check: bool | None
    fe_mesh: str | int | None
    law: str | None = None
    law_params: Mapping[str, float] = field(default_factory=dict)
    #: The outlines of the ``contour`` method (``fit.contour_method.ContourData``).
    contours: object | None = None
    law_systematic: bool = False
    #: False: no profile-likelihood intervals (nan; the errors stand), for fits whose
    #: intervals nobody reads (the laws weighed for another law's systematic).
    intervals: bool = True
    #: Called with the fitted law's result once its curve is final, before the other laws
    #: are weighed into its errors (``law_systematic``: :func:`~sdt_pipeline.fit.api.fit_series`).
    on_curve: Callable[[FitResult], None] | None = None


@dataclass(frozen=True)
class FitMethod:
    """A fit method as the registry holds it.

    Attributes
    ----------
    name : str
        The name ``fit_series(method=...)`` and the CLIs' ``--method`` take.
    summary : str
        One line for help texts.
    fit : callable
        ``fit(series, inputs, options) -> FitResult``.
    min_points : int
        Fewest speeds it fits (two parameters from d alone need three; the outline, one).
    """

    name: str
    summary: str
    fit: Callable[[MeasuredSeries, FitInputs, FitOptions], FitResult]
    min_points: int = MIN_POINTS
