"""The ``forward`` method: weighted nonlinear least squares of *all* points against the model.

The model is the shipped FE model table (:func:`solver.load_table`) unless another is given;
parameters ``(ln G0, beta)`` (:class:`~sdt_pipeline.fit.models.ElasticModel`). When DOLFINx is
there, one direct FE sweep at the optimum checks the table (:func:`check_against_fe`), with the
table's own law, law parameters and mesh, and gives the contours of the overlays.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

import solver
from sdt_pipeline.fit.assemble import Optimum, assemble_result
from sdt_pipeline.fit.inputs import FitInputs, FitMethod, FitOptions, MeasuredSeries
from sdt_pipeline.fit.models import ElasticModel, ElasticSource, FEModel
from sdt_pipeline.fit.problem import LeastSquaresProblem
from sdt_pipeline.fit.result import FECheck, FitResult

__all__ = ["FE_TABLE_DIFF_FRACTION", "METHOD", "check_against_fe", "elastic_model", "fit_forward"]

#: The table is trusted when it matches the direct FE solve to this fraction of the data's
#: error: a bias that small moves the fit by much less than its own uncertainty.
FE_TABLE_DIFF_FRACTION = 0.2
#: Name of the shipped model table as a model.
TABLE_MODEL_NAME = "fe-table"


def elastic_model(model: ElasticModel | ElasticSource | None) -> ElasticModel:
    """``model`` as an :class:`ElasticModel`; None is the shipped model table."""
    if model is None:
        return ElasticModel(solver.load_table(), name=TABLE_MODEL_NAME)
    if isinstance(model, ElasticModel):
        return model
    return ElasticModel(model, name=str(getattr(model, "name", type(model).__name__)))


def fit_forward(series: MeasuredSeries, inputs: FitInputs, options: FitOptions) -> FitResult:
    """The forward method (see the module docstring); options ``model``, ``fe_check``,
    ``fe_mesh``."""
    model = elastic_model(options.model)
    problem = LeastSquaresProblem(
        model,
        series.omega_rad_s,
        series.aspect_ratio,
        series.sigma,
        R0_m=inputs.R0_m,
        delta_rho_kg_m3=inputs.delta_rho_kg_m3,
    )
    warnings = [*series.notes, *_table_range_warnings(model, series.aspect_ratio)]
    u, beta = problem.optimum(problem.start())
    G0 = math.exp(u)

    def predict(w: np.ndarray) -> np.ndarray:
        return model.d(inputs.alpha(w, G0_Pa=G0), beta)

    contour = None
    if model.has_contour:

        def contour(w: float) -> np.ndarray:
            return model.contour_rz_um(
                (u, beta), w, R0_m=inputs.R0_m, delta_rho_kg_m3=inputs.delta_rho_kg_m3
            )

    check = None
    run_check = options.fe_check if options.fe_check is not None else solver.fem_available()
    if run_check:
        check = check_against_fe(
            model,
            (u, beta),
            series,
            inputs,
            noise=_typical_error(series, predict(series.omega_rad_s)),
            mesh=options.fe_mesh,
            warnings=warnings,
        )
    optimum = Optimum(
        method=METHOD.name,
        coefficients=model.name,
        problem=problem,
        model=model,
        u=u,
        beta=beta,
        used=np.ones(series.aspect_ratio.size, dtype=bool),
        predict=predict,
        warnings=tuple(warnings),
    )
    return replace(assemble_result(optimum, series, inputs), fe_check=check, _contour=contour)


def _table_range_warnings(model: ElasticModel, d: np.ndarray) -> list[str]:
    if math.isfinite(model.d_max) and d.max() > model.d_max:
        return [
            f"the largest measured d ({d.max():.3g}) is beyond the model table's range"
            f" (d <= {model.d_max:.3g}); such points cannot be matched"
        ]
    return []


def _typical_error(series: MeasuredSeries, d_fit: np.ndarray) -> float:
    """The typical error of one d: the smallest error bar, or the rms residual (per dof)."""
    d = series.aspect_ratio
    if series.weighted:
        return float(np.min(series.aspect_ratio_err))
    return float(np.sqrt(np.mean((d - d_fit) ** 2) * d.size / max(d.size - 2, 1)))


def check_against_fe(
    model: ElasticModel,
    params: tuple[float, float],
    series: MeasuredSeries,
    inputs: FitInputs,
    *,
    noise: float,
    mesh: str | int | None,
    warnings: list[str],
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
        warnings.append(f"the direct FE check at the optimum did not converge: {exc}")
        return None
    d_tab = model.d(sol.alpha, params[1])
    diff = float(np.max(np.abs(sol.aspect_ratio - d_tab)))
    if diff > FE_TABLE_DIFF_FRACTION * noise:
        warnings.append(
            f"the model table differs from the direct FE solution by up to {diff:.2g} in d at"
            f" the optimum, not small against the scatter of the data ({noise:.2g}): the"
            " table's interpolation (or the FE mesh) biases this fit; rebuild the table finer"
        )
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
