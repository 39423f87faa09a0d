"""A drop frame's shape and Γ columns: the model-free shape, the Young–Laplace fit's Γ (or the
corrected Vonnegut fallback) and Γ's error, its statistical and edge parts
(:mod:`~sdt_pipeline.drop.frame` for the columns and the rules).

**Γ per frame.** The full-contour rotating Young–Laplace fit
(:mod:`~sdt_pipeline.drop.young_laplace`: b, λ, the centre, the axis angle; across the axis
the model is magnified by ``n``) gives ``Γ = Δρ ω² b³ / (8 α)``, its error from the fit's
covariance scaled by the residual scatter (``method = "young-laplace"``). Near the cylinder
limit (fitted L/D ≥ :data:`VONNEGUT_ASPECT_RATIO`: ``4/27 − α`` < 1e-9, α no longer resolved,
b and α degenerate, and the caps say nothing about Γ beyond the radius: ``f − 1`` < 2e-4),
and when the fit does not converge, ``Gamma_mN_m`` is the corrected Vonnegut value from the
measured L and D (``method = "vonnegut-corrected"``, with its relative error taken from the
fit's when there is one), and ``note`` says so.

``Gamma_err_mN_m`` is the fit's error (``Gamma_stat_err_mN_m``) and the edge's systematic part
(``Gamma_edge_err_mN_m``, :func:`~sdt_pipeline.drop.edge_error.edge_rel_error`) in
quadrature.
"""

from __future__ import annotations

import math

import numpy as np

from sdt_pipeline.config import Optics
from sdt_pipeline.drop.edge_error import edge_rel_error
from sdt_pipeline.drop.young_laplace import YoungLaplaceFit, fit_young_laplace
from sdt_pipeline.drop.young_laplace_start import start_from_size
from sdt_pipeline.image import EdgeFit
from sdt_pipeline.image.shape import BeadShape
from solver.drop import vonnegut_factor, vonnegut_gamma

__all__ = ["VONNEGUT_ASPECT_RATIO", "fit_frame", "gamma_columns"]

#: From this fitted L/D on, Γ is the corrected Vonnegut value (f − 1 = 1.3e-4 at 6).
VONNEGUT_ASPECT_RATIO = 6.0


def fit_frame(
    edges: EdgeFit, shape: BeadShape, optics: Optics, start: YoungLaplaceFit | None = None
) -> YoungLaplaceFit | None:
    """The Young–Laplace fit started from an earlier fit, or else from the model-free shape."""
    if start is not None:
        begin = start.start
    else:
        begin = start_from_size(
            centre_rc=shape.centroid_rc,
            axis_angle_rad=shape.axis_angle_rad,
            length_px=shape.length_px,
            width_px=shape.width_true_px,
        )
    return fit_young_laplace(
        edges.boundary_px_rc, refractive_index=optics.refractive_index, **begin
    )


def gamma_columns(
    row: dict,
    fit: YoungLaplaceFit | None,
    optics: Optics,
    omega_rad_s: float,
    delta_rho_kg_m3: float,
) -> None:
    """Vonnegut raw and corrected, the fit's Γ, the method and its note into ``row``."""
    px = optics.pixel_size_um
    raw = float(
        vonnegut_gamma(
            diameter_m=row["d_min_um"] * 1e-6,
            omega_rad_s=omega_rad_s,
            delta_rho_kg_m3=delta_rho_kg_m3,
        )
    )
    corrected = raw * float(vonnegut_factor(row["aspect_ratio"], out_of_range="nan"))
    row["Gamma_vonnegut_mN_m"] = 1e3 * raw
    row["Gamma_vonnegut_corrected_mN_m"] = 1e3 * corrected
    rel_err = math.nan
    if fit is not None:
        gamma, err = fit.gamma_N_m(
            omega_rad_s=omega_rad_s, delta_rho_kg_m3=delta_rho_kg_m3, pixel_size_um=px
        )
        rel_err = err / gamma
        row.update(
            yl_alpha=fit.alpha,
            yl_lambda=fit.lam,
            yl_b_um=fit.apex_radius_px * px,
            yl_aspect_ratio=fit.aspect_ratio,
            yl_rms_px=fit.rms_px,
            centroid_row_px=fit.centre_rc[0],
            centroid_col_px=fit.centre_rc[1],
            axis_angle_deg=np.degrees(fit.axis_angle_rad),
        )
    if fit is not None and fit.converged and fit.aspect_ratio < VONNEGUT_ASPECT_RATIO:
        row.update(Gamma_mN_m=1e3 * gamma, Gamma_stat_err_mN_m=1e3 * err, method="young-laplace")
        _edge_columns(row, optics)
        return
    if fit is None or not fit.converged:
        row["note"] = (
            "the Young–Laplace fit did not converge: Γ from the corrected Vonnegut formula"
        )
    else:
        row["note"] = (
            f"near the cylinder limit (fitted L/D = {fit.aspect_ratio:.2f} >= "
            f"{VONNEGUT_ASPECT_RATIO:g}, 4/27 - alpha = {fit.alpha_gap:.1e}): b and alpha "
            "degenerate, Γ from the corrected Vonnegut formula"
        )
    row.update(
        Gamma_mN_m=1e3 * corrected,
        Gamma_stat_err_mN_m=1e3 * corrected * rel_err,
        method="vonnegut-corrected",
    )
    _edge_columns(row, optics)


def _edge_columns(row: dict, optics: Optics) -> None:
    """The edge's systematic part of Γ's error (:func:`~.edge_error.edge_rel_error`) and
    the total ``Gamma_err_mN_m`` (the fit's statistical part and it in quadrature)."""
    px = optics.pixel_size_um
    mode = row["imaging"]
    if mode == "brightfield" and optics.camera_gamma is None:
        mode = "brightfield, response not declared"
    rel = edge_rel_error(
        imaging=mode,
        aspect_ratio=row["aspect_ratio"],
        length_px=row["d_max_um"] / px,
        width_apparent_px=row["d_min_apparent_um"] / px,
        blur_px=row.get("edge_sigma_px"),
    )
    row["Gamma_edge_err_mN_m"] = float(abs(row["Gamma_mN_m"]) * rel)
    row["Gamma_err_mN_m"] = math.hypot(row["Gamma_stat_err_mN_m"], row["Gamma_edge_err_mN_m"])
