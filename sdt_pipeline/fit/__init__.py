"""Fit the shear modulus G0 and the interfacial energy Gamma to an omega-series of aspect ratios.

Methods (the registry :data:`METHODS`; see :func:`fit_series`):

``forward`` (default, :mod:`~sdt_pipeline.fit.forward`)
    Weighted nonlinear least squares of *all* points against the forward model
    ``d(alpha, beta)`` (the shipped FE model table), with ``alpha = delta_rho R0² omega² / G0``
    and ``beta = Gamma / (G0 R0)``. Parameters are fitted as ``(ln G0, beta)``, which keeps
    G0 > 0 and makes Gamma >= 0 the simple bound beta >= 0.
``paper`` (:mod:`~sdt_pipeline.fit.paper`)
    The two-step method of Carbonaro et al.: a weighted straight line ``d = A omega + B``
    through the large-deformation points, then ``b(beta) = B``, ``G0 = delta_rho (a(beta) R0 /
    A)²`` and ``Gamma = beta R0 G0``.

``contour`` (:mod:`~sdt_pipeline.fit.contour_method`)
    The steady frames' whole sub-pixel outlines against the model table's contour at
    ``(alpha_s, beta)``, R0 and each frame's pose fitted with them: one speed is enough
    (``contours``: :class:`~sdt_pipeline.fit.contour_method.ContourData`); each speed alone as
    a consistency check; G0(t) per window of frames (:mod:`~sdt_pipeline.fit.contour_windows`).

Laws (:mod:`~sdt_pipeline.fit.laws`)
    ``law="mooney-rivlin"|"gent"`` fits with that law's model table, its parameter fixed
    (``law_params``) or fitted with G0 and Gamma; ``law="auto"`` fits every law and chooses by
    AIC, reporting the simplest law and the spread across the laws as a model systematic when
    the data cannot tell them apart (ΔAIC < 2).

Uncertainties (:mod:`~sdt_pipeline.fit.uncertainty`)
    *Statistical*: from the Jacobian of the weighted residuals (standard errors, correlation)
    and from the profile likelihood (intervals where chi² rises by 1 above its minimum, the
    other parameter re-optimised). Without per-point errors the points get equal weights and
    the scatter of the residuals sets the scale (chi²/dof), as in an ordinary least-squares fit.
    With per-point errors, the error bars set the scale unless chi² is improbably large
    (p < ``CHI2_P_VALUE_WARNING``; chi² judged against each bar and the shape measurement's
    per-point floor, ``aspect_ratio_rel_floor``, in quadrature): then the statistical errors
    and intervals are inflated by the Birge ratio sqrt(chi²/dof) (``stat_error_scale``), and
    a warning says so.

    *Systematic*: the data fix ``alpha_i / omega_i² = delta_rho R0² / G0`` and ``beta``
    exactly, so a relative error of R0, of delta_rho, or a common relative scale error ``s`` of
    every omega (the tachometer's 1 % calibration accuracy, which does not average out across
    points) moves the results by exactly ``d ln G0 = 2 dR0/R0 + d delta_rho/delta_rho + 2 s``
    and ``d ln Gamma = 3 dR0/R0 + d delta_rho/delta_rho + 2 s`` and leaves beta unchanged. These
    are added in quadrature to the statistical errors (``*_err_*``); the profile-likelihood
    intervals are statistical only. A relative accuracy of the measured d itself
    (``aspect_ratio_rel_sys``: the shape measurement's bias, invisible in the scatter) adds a
    systematic part through the fit's linearisation.

Modules: ``inputs`` (checks; what a method receives), ``models`` (the forward-model protocol
and its adapters), ``laws`` (the law options and their comparison), ``problem`` (the
least-squares problem), ``uncertainty``, ``diagnostics``, ``assemble`` (optimum -> result),
``forward``, ``paper``, ``contour*`` (the contour method), ``result``, ``registry``, ``api``.
This package is the one place where the solver's R0 = G0 = 1 units meet SI units.
"""

from sdt_pipeline.errors import FitError, FitInputError, InputTableError
from sdt_pipeline.fit.api import fit_measurements, fit_series
from sdt_pipeline.fit.diagnostics import (
    FEW_POINTS,
    GAMMA_CONSTRAINED_MIN_ASPECT_RATIO,
    GAMMA_POORLY_CONSTRAINED_REL_ERR,
    RUNS_P_VALUE_WARNING,
    RUNS_TEST_MIN_POINTS,
)
from sdt_pipeline.fit.inputs import (
    MIN_POINTS,
    RPM_RELATIVE_ACCURACY,
    FitInputs,
    FitMethod,
    FitOptions,
    MeasuredSeries,
    validate_table,
)
from sdt_pipeline.fit.law_options import LAW_CHOICES
from sdt_pipeline.fit.laws import AIC_INDISTINGUISHABLE
from sdt_pipeline.fit.models import (
    ElasticModel,
    FEModel,
    ForwardModel,
    LawModel,
    LawSpec,
    Parameter,
    cauchy_number,
)
from sdt_pipeline.fit.paper import COEFFICIENT_SOURCES, PAPER_MIN_ASPECT_RATIO
from sdt_pipeline.fit.registry import DEFAULT_METHOD, METHODS
from sdt_pipeline.fit.result import FECheck, FitResult, LawComparison, LawFit
from sdt_pipeline.fit.uncertainty import CHI2_P_VALUE_WARNING, PROFILE_DELTA_CHI2
from sdt_pipeline.physics import omega_from_rpm

__all__ = [
    "AIC_INDISTINGUISHABLE",
    "CHI2_P_VALUE_WARNING",
    "COEFFICIENT_SOURCES",
    "DEFAULT_METHOD",
    "FEW_POINTS",
    "GAMMA_CONSTRAINED_MIN_ASPECT_RATIO",
    "GAMMA_POORLY_CONSTRAINED_REL_ERR",
    "LAW_CHOICES",
    "METHODS",
    "MIN_POINTS",
    "PAPER_MIN_ASPECT_RATIO",
    "PROFILE_DELTA_CHI2",
    "RPM_RELATIVE_ACCURACY",
    "RUNS_P_VALUE_WARNING",
    "RUNS_TEST_MIN_POINTS",
    "ElasticModel",
    "FECheck",
    "FEModel",
    "FitError",
    "FitInputError",
    "FitInputs",
    "FitMethod",
    "FitOptions",
    "FitResult",
    "ForwardModel",
    "InputTableError",
    "LawComparison",
    "LawFit",
    "LawModel",
    "LawSpec",
    "MeasuredSeries",
    "Parameter",
    "cauchy_number",
    "fit_measurements",
    "fit_series",
    "omega_from_rpm",
    "validate_table",
]
