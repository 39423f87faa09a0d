"""The ``forward`` method: weighted nonlinear least squares of *all* points against the model.

The model is the shipped FE model table (:func:`solver.load_table`, neo-Hookean) unless another
is given, parameters ``(ln G0, beta)`` (:class:`~sdt_pipeline.fit.models.ElasticModel`); with
``law`` (:mod:`sdt_pipeline.fit.laws`) the table of that law, its parameter fixed (the table's
slice, an ElasticModel) or fitted too (:class:`~sdt_pipeline.fit.models.LawModel`, parameters
``(ln G0, beta, q)``), and ``law="auto"`` compares the laws (:func:`laws.compare_laws`). When
DOLFINx is there, one direct FE sweep at the optimum checks the table
(:func:`check_against_fe`), with the table's own law, law parameters and mesh, and gives the
contours of the overlays.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

import solver
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit import law_options, laws
from sdt_pipeline.fit.assemble import Optimum, assemble_result
from sdt_pipeline.fit.inputs import (
    FitInputs,
    FitMethod,
    FitOptions,
    MeasuredSeries,
    point_sigma,
)
from sdt_pipeline.fit.law_ahead import fit_ahead
from sdt_pipeline.fit.models import ElasticModel, ElasticSource, FEModel, LawModel, LawSpec
from sdt_pipeline.fit.problem import LeastSquaresProblem
from sdt_pipeline.fit.result import FECheck, FitResult
from solver.law_table import LAW_GRIDS, LawTableSlice

__all__ = ["FE_TABLE_DIFF_FRACTION", "METHOD", "check_against_fe", "elastic_model", "fit_forward"]

#: The table is trusted when it matches the direct FE solve to this fraction of the data's
#: error: a bias that small moves the fit by much less than its own uncertainty.
FE_TABLE_DIFF_FRACTION = 0.2
#: Name of the shipped model table as a model (a law's table: ``fe-table-<law>``).
TABLE_MODEL_NAME = "fe-table"


def elastic_model(model: ElasticModel | ElasticSource | None) -> ElasticModel:
    """``model`` as an :class:`ElasticModel`; None is the shipped model table."""
    if model is None:
        return ElasticModel(solver.load_table(), name=TABLE_MODEL_NAME)
    if isinstance(model, ElasticModel):
        return model
    return ElasticModel(model, name=str(getattr(model, "name", type(model).__name__)))


def fit_forward(series: MeasuredSeries, inputs: FitInputs, options: FitOptions) -> FitResult:
    """The forward method (see the module docstring); options ``model``, ``law``,
    ``law_params``, ``fe_check``, ``fe_mesh``, ``law_systematic``: without a law (nor a
    model) the neo-Hookean fit then carries the other laws' verdict in its errors
    (:func:`laws.with_law_systematic`), as does a fit whose law does not describe the data."""
    if options.law == law_options.AUTO:
        return laws.compare_laws(series, inputs, options, fit_one=fit_one_law)
    # the law not stated: what the other laws say is in the errors (some of them fitted on
    # a second core meanwhile); a law stated: only a misfit is (its law_inadequate finding)
    unstated = options.law is None and options.law_systematic and options.model is None
    ahead = fit_ahead(series, inputs, options, fit_one=fit_one_law) if unstated else None
    try:
        result = fit_one_law(series, inputs, options)
        if options.model is not None:
            return result
        if unstated or any(f.kind == "law_inadequate" for f in result.findings):
            if options.on_curve is not None:  # the weighing changes only the errors
                options.on_curve(result)
            return laws.with_law_systematic(
                result, series, inputs, options, fit_one=fit_one_law, prefit=ahead
            )
        return result
    finally:
        if ahead is not None:  # not taken (this process failed meanwhile): not left running
            ahead.child.stop()


def fit_one_law(
    series: MeasuredSeries,
    inputs: FitInputs,
    options: FitOptions,
    *,
    suggest_law_auto: bool = True,
) -> FitResult:
    """The forward fit with one law: the model's (neo-Hookean by default), or ``options.law``
    with its parameter fixed (``options.law_params``) or fitted."""
    law = options.law or "neo-hookean"
    if law == "neo-hookean" or law not in LAW_GRIDS:
        model = elastic_model(options.model)
        spec = LawSpec(model.law, dict(model.law_params))
        return _fit(series, inputs, options, model, spec, suggest_law_auto=suggest_law_auto)
    table = law_options.law_table(law)
    fixed = law_options.fixed_law_params(law, options.law_params)
    name = f"{TABLE_MODEL_NAME}-{law}"
    if fixed:
        q = table.coordinate(fixed[table.parameter])
        model = ElasticModel(LawTableSlice(table, q), name=name)
        spec = LawSpec(law, fixed)
        return _fit(series, inputs, options, model, spec, suggest_law_auto=suggest_law_auto)
    free = LawModel(table, name=name)
    spec = LawSpec(law, {}, table.grid)
    return _fit(series, inputs, options, free, spec, suggest_law_auto=suggest_law_auto)


def _fit(
    series: MeasuredSeries,
    inputs: FitInputs,
    options: FitOptions,
    model: ElasticModel | LawModel,
    law: LawSpec,
    *,
    suggest_law_auto: bool = True,
) -> FitResult:
    """Optimum, FE check and result of ``model``: an ElasticModel (2 parameters), or a LawModel
    (3), whose slice at the fitted q then predicts, gives the contours and is checked."""
    problem = LeastSquaresProblem(
        model,
        series.omega_rad_s,
        series.aspect_ratio,
        series.sigma,
        R0_m=inputs.R0_m,
        delta_rho_kg_m3=inputs.delta_rho_kg_m3,
    )
    u, beta, *law_values = problem.optimum(problem.start())
    at = model.at(law_values[0]) if isinstance(model, LawModel) else model
    warnings = [*series.notes, *_table_range_warnings(at, series.aspect_ratio)]
    G0 = math.exp(u)

    def predict(w: np.ndarray) -> np.ndarray:
        return at.d(inputs.alpha(w, G0_Pa=G0), beta)

    contour = None
    if at.has_contour:

        def contour(w: float) -> np.ndarray:
            return at.contour_rz_um(
                (u, beta), w, R0_m=inputs.R0_m, delta_rho_kg_m3=inputs.delta_rho_kg_m3
            )

    check = None
    run_check = options.fe_check if options.fe_check is not None else solver.fem_available()
    if run_check:
        check = check_against_fe(
            at,
            (u, beta),
            series,
            inputs,
            noise=_typical_error(series, inputs, predict(series.omega_rad_s)),
            mesh=options.fe_mesh,
            warnings=warnings,
        )
    optimum = Optimum(
        method=METHOD.name,
        coefficients=model.name,
        problem=problem,
        model=at,
        u=u,
        beta=beta,
        used=np.ones(series.aspect_ratio.size, dtype=bool),
        predict=predict,
        findings=tuple(warnings),
        law=law,
        law_values=tuple(law_values),
        suggest_law_auto=suggest_law_auto,
        intervals=options.intervals,
    )
    return replace(assemble_result(optimum, series, inputs), fe_check=check, _contour=contour)


def _table_range_warnings(model: ElasticModel, d: np.ndarray) -> list[Finding]:
    if math.isfinite(model.d_max) and d.max() > model.d_max:
        message = (
            f"the largest measured d ({d.max():.3g}) is beyond the model table's range"
            f" (d <= {model.d_max:.3g}); such points cannot be matched"
        )
        return [Finding("beyond_table", "warning", message, (), "d beyond the model table")]
    return []


def _typical_error(series: MeasuredSeries, inputs: FitInputs, d_fit: np.ndarray) -> float:
    """The typical error of one d: the smallest error a point really has (its error bar and the
    per-point floor, :func:`~sdt_pipeline.fit.inputs.point_sigma`), or the rms residual (per
    dof)."""
    d = series.aspect_ratio
    if series.weighted:
        err = series.aspect_ratio_err
        return float(np.min(point_sigma(err, d, rel_floor=inputs.aspect_ratio_rel_floor)))
    return float(np.sqrt(np.mean((d - d_fit) ** 2) * d.size / max(d.size - 2, 1)))


def check_against_fe(
    model: ElasticModel,
    params: tuple[float, float],
    series: MeasuredSeries,
    inputs: FitInputs,
    *,
    noise: float,
    mesh: str | int | None,
    warnings: list[Finding],
) -> FECheck | None:
    """One DOLFINx sweep through the fitted alphas at the fitted beta, against ``model``.

    The FE model is the one the table claims to interpolate (:meth:`FEModel.checking`: its law,
    law parameters and, unless ``mesh`` is given, mesh). ``noise`` is the typical error of one
    d; a larger difference than a fraction of it, or a sweep that does not converge, is
    appended to ``warnings``. Returns None when the sweep failed.
    """
    fe = FEModel.checking(model, mesh=mesh)
    try:
        sol = fe.solve(
            params,
            series.omega_rad_s,
            R0_m=inputs.R0_m,
            delta_rho_kg_m3=inputs.delta_rho_kg_m3,
        )
    except solver.SolverConvergenceError as exc:
        message = f"the direct FE check at the optimum did not converge: {exc}"
        short = "the DOLFINx check at the optimum did not converge"
        warnings.append(Finding("fe_check_failed", "warning", message, (), short))
        return None
    d_tab = model.d(sol.alpha, params[1])
    diff = float(np.max(np.abs(sol.aspect_ratio - d_tab)))
    if diff > FE_TABLE_DIFF_FRACTION * noise:
        message = (
            f"the model table differs from the direct FE solution by up to {diff:.2g} in d at"
            f" the optimum, not small against the scatter of the data ({noise:.2g}): the"
            " table's interpolation (or the FE mesh) biases this fit; rebuild the table finer"
        )
        short = "the DOLFINx check disagrees with the model table"
        warnings.append(Finding("fe_check_differs", "warning", message, (), short))
    return FECheck(
        omega_rad_s=series.omega_rad_s.copy(),
        alpha=sol.alpha.copy(),
        aspect_ratio_fe=sol.aspect_ratio,
        aspect_ratio_table=d_tab,
        max_abs_diff=diff,
        contours_rz_um=sol.contours_rz_um,
        mesh=str(fe.mesh),
    )


METHOD = FitMethod(
    name="forward",
    summary="weighted least squares of all points against the FE model table (default)",
    fit=fit_forward,
)
