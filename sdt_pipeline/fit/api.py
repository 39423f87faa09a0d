"""The entry points of the fit: :func:`fit_series` (arrays) and :func:`fit_measurements` (the
per-rpm table of the frame analysis). They check the inputs and hand them to a method of the
registry (:data:`~sdt_pipeline.fit.registry.METHODS`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from sdt_pipeline._lazy import lazy_module
from sdt_pipeline.errors import FitInputError
from sdt_pipeline.fit.determined import with_determination
from sdt_pipeline.fit.inputs import (
    RPM_RELATIVE_ACCURACY,
    FitOptions,
    fit_inputs,
    measured_series,
    positive,
    validate_table,
)
from sdt_pipeline.fit.law_options import check_law_options
from sdt_pipeline.fit.models import ElasticModel, ElasticSource
from sdt_pipeline.fit.paper import PAPER_MIN_ASPECT_RATIO, Coefficients
from sdt_pipeline.fit.registry import DEFAULT_METHOD, METHODS
from sdt_pipeline.fit.result import FitResult
from sdt_pipeline.physics import density_difference_err

pd = lazy_module("pandas")  # imported when first used: sdt_pipeline._lazy

__all__ = ["fit_measurements", "fit_series"]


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
    pixel_size_rel_err: float = 0.0,
    refractive_index_rel_err: float = 0.0,
    R0_from_images: bool = False,
    method: str = DEFAULT_METHOD,
    coefficients: str | Coefficients = "fe",
    model: ElasticModel | ElasticSource | None = None,
    paper_min_aspect_ratio: float = PAPER_MIN_ASPECT_RATIO,
    fe_check: bool | None = None,
    fe_mesh: str | int | None = None,
    law: str | None = None,
    law_params: Mapping[str, float] | None = None,
    contours: object | None = None,
    law_systematic: bool = False,
    on_curve: Callable[[FitResult], None] | None = None,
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
    pixel_size_rel_err, refractive_index_rel_err : float
        Relative 1-sigma errors of the pixel size and of the refractive index the aspect
        ratios (and R0, ``R0_from_images``) were measured with, propagated as systematic
        parts (:mod:`~sdt_pipeline.fit.systematics`). Default 0.
    R0_from_images : bool
        Whether R0 is the bead's volume-equivalent radius measured in the same images (it
        then scales with the pixel size and as ``n^(-2/3)``). Default False (R0 given).
    method : str
        A name in :data:`METHODS`: ``"forward"`` (:mod:`sdt_pipeline.fit.forward`),
        ``"paper"`` (:mod:`sdt_pipeline.fit.paper`) or ``"contour"``
        (:mod:`sdt_pipeline.fit.contour_method`: needs ``contours``; one speed is enough).
    coefficients : {"fe", "paper"} or object
        For ``paper``: the a(beta), b(beta) source passed to :func:`solver.ab_coefficients`
        (``"fe"``: this project's FE fit; ``"paper"``: the paper's Table I cubics), or any
        object with ``a(beta)``, ``b(beta)``, ``beta_for_b(B)``. Ignored by ``forward``.
    model : ElasticModel, object or callable, optional
        For ``forward``: an :class:`~sdt_pipeline.fit.models.ElasticModel`, an object with
        ``aspect_ratio(alpha, beta)`` (and optionally ``gradient``, ``contour``, ``beta_max``,
        ``alpha_max``, ``provenance``) or a callable ``d(alpha, beta)``. Default:
        :func:`solver.load_table`. The ``paper`` method uses it
        only to estimate its own bias (``paper_bias_*``).
    paper_min_aspect_ratio : float
        ``paper`` uses only points with d >= this (default 2.5, the range of the paper's
        a, b fits).
    fe_check : bool or None
        ``forward`` only: run one direct DOLFINx sweep at the optimum to check the table and
        produce contours, solving the law (and law parameters) of the model's provenance
        (default neo-Hookean). None (default) runs it when DOLFINx is available; True
        requires it.
    fe_mesh : str or int, optional
        Mesh of the FE check (``solver.sweep(mesh=...)``); default: the mesh the model table
        was built with (its provenance), else ``"default"``.
    law : str, optional
        ``forward`` only: the strain-energy law, ``"neo-hookean"`` (the default model),
        ``"mooney-rivlin"``, ``"gent"`` (their model tables over ``c2``, ``Jm``) or ``"auto"``
        (fit every law, choose by AIC, say when the data cannot tell them apart; see
        :mod:`sdt_pipeline.fit.laws`). Default: the model's own law.
    law_params : mapping, optional
        Fixed law parameters (``{"Jm": 15.0}``); a parameter of the law left out is fitted
        with G0 and Gamma (its error and profile interval in the result). A value outside
        the law's table is an error.
    contours : ContourData, optional
        ``contour`` only: the steady frames' outlines and the optics
        (:class:`sdt_pipeline.fit.contour_method.ContourData`).
    law_systematic : bool
        ``forward`` without ``law``: compare the laws and put what they say in the errors
        (:func:`sdt_pipeline.fit.laws.with_law_systematic`); ``sdt-analyze`` does. A fit whose
        law does not describe the data gets its misfit in the errors either way.
    on_curve : callable, optional
        ``forward`` only: called with the fitted law's result as soon as its curve is final,
        when the other laws are then weighed into its errors (``law_systematic``, or a
        misfit): the weighing changes only the errors and findings, never G0, Γ or the curve
        (``sdt-analyze`` starts drawing the report's figures then).
    source : str
        Name of the input used in error messages.

    Returns
    -------
    FitResult

    Raises
    ------
    InputTableError
        Invalid data (names the input and the problem).
    FitInputError
        Invalid parameters (names the keyword argument).
    FitError
        The fit cannot produce a result (e.g. too few large-deformation points, B outside the
        range of b(beta)).
    solver.FEMUnavailableError
        ``fe_check=True`` without DOLFINx.
    """
    if method not in METHODS:
        raise FitInputError(f"{source}: method must be one of {tuple(METHODS)}, got {method!r}")
    try:
        law, law_params = check_law_options(law, law_params, method=method, model=model)
    except FitInputError as exc:
        raise FitInputError(f"{source}: {exc}") from None
    series = measured_series(
        omega_rad_s,
        aspect_ratio,
        aspect_ratio_err,
        source=source,
        min_points=METHODS[method].min_points,
    )
    inputs = fit_inputs(
        R0_m=R0_m,
        delta_rho_kg_m3=delta_rho_kg_m3,
        R0_err_m=R0_err_m,
        delta_rho_err_kg_m3=delta_rho_err_kg_m3,
        rpm_rel_err=rpm_rel_err,
        aspect_ratio_rel_sys=aspect_ratio_rel_sys,
        pixel_size_rel_err=pixel_size_rel_err,
        refractive_index_rel_err=refractive_index_rel_err,
        R0_from_images=R0_from_images,
    )
    options = FitOptions(
        model=model,
        coefficients=coefficients,
        paper_min_aspect_ratio=paper_min_aspect_ratio,
        fe_check=fe_check,
        fe_mesh=fe_mesh,
        law=law,
        law_params=law_params,
        contours=contours,
        law_systematic=law_systematic,
        on_curve=on_curve,
    )
    # whatever the method: a total error beyond half the value is said (fit/determined.py)
    return with_determination(METHODS[method].fit(series, inputs, options))


def fit_measurements(
    measurements: pd.DataFrame,
    *,
    R0_um: float,
    R0_err_um: float = 0.0,
    rho_bead_kg_m3: float,
    rho_fluid_kg_m3: float,
    rho_err_kg_m3: float = 0.0,
    source: str = "measurements",
    **options: object,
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

    Raises
    ------
    InputTableError, FitInputError, FitError
        As :func:`fit_series`.
    """
    method = str(options.get("method", DEFAULT_METHOD))
    min_points = METHODS[method].min_points if method in METHODS else 1
    data = validate_table(measurements, source=source, min_points=min_points)
    rho_b = positive("rho_bead_kg_m3", rho_bead_kg_m3)
    rho_f = positive("rho_fluid_kg_m3", rho_fluid_kg_m3)
    if rho_f <= rho_b:
        raise FitInputError(
            f"{source}: rho_fluid_kg_m3 ({rho_f:g}) must exceed rho_bead_kg_m3 ({rho_b:g}):"
            " a bead is centred and stretched only in a denser liquid"
        )
    rho_err = positive("rho_err_kg_m3", rho_err_kg_m3, allow_zero=True)
    err = data["aspect_ratio_err"].to_numpy()
    return fit_series(
        data["omega_rad_s"].to_numpy(),
        data["aspect_ratio"].to_numpy(),
        err,
        R0_m=positive("R0_um", R0_um) * 1e-6,
        R0_err_m=positive("R0_err_um", R0_err_um, allow_zero=True) * 1e-6,
        delta_rho_kg_m3=rho_f - rho_b,
        delta_rho_err_kg_m3=density_difference_err(rho_err),
        source=source,
        **options,
    )
