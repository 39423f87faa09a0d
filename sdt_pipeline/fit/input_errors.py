"""The systematic parts of the stated input errors (:mod:`~sdt_pipeline.fit.systematics` says
how each input moves G0 and Γ): made from a fit's inputs and its optimum."""

from __future__ import annotations

import math

import numpy as np

from sdt_pipeline.fit.inputs import FitInputs
from sdt_pipeline.fit.systematics import R0_VOLUME_INDEX_EXPONENT, ErrorPart

__all__ = ["input_parts"]


def _linear_part(source: str, rel: float, sG: float, sGam: float, G0: float, Gamma: float):
    """A part whose input moves ``ln G0`` and ``ln Γ`` by ``sG`` and ``sGam`` times ``rel``."""
    dG, dGam = sG * rel * G0, sGam * rel * Gamma
    return ErrorPart(source, rel, sG, sGam, abs(dG), abs(dGam), dG * dGam)


def _index_part(
    inputs: FitInputs, d: np.ndarray, sigma: np.ndarray, J: np.ndarray, *, G0: float, beta: float
) -> tuple[ErrorPart, np.ndarray]:
    """The refractive index's part, and its shift of the fitted parameters per unit ``δn/n``
    (for the law parameters' errors)."""
    rel, R0 = inputs.refractive_index_rel_err, inputs.R0_m
    if d.size >= 2 and np.all(np.isfinite(J)):
        shift = np.linalg.pinv(J) @ (d / sigma)  # every d scaled by (1 + δn/n)
    else:
        shift = np.full(J.shape[1], math.nan)
    r_exp = R0_VOLUME_INDEX_EXPONENT if inputs.R0_from_images else 0.0
    du = float(shift[0]) + 2.0 * r_exp  # G0 ∝ R0² at fixed data
    # Γ = beta R0 G0: absolute per unit δn/n (beta may be 0)
    dGamma = R0 * G0 * (beta * (float(shift[0]) + 3.0 * r_exp) + float(shift[1]))
    Gamma = beta * R0 * G0
    sGam = dGamma / Gamma if Gamma > 0 else math.nan
    # no stated error, no part (even where the linearisation fails: nan, then)
    dG, dGam = (du * rel * G0, dGamma * rel) if rel > 0 else (0.0, 0.0)
    part = ErrorPart("refractive_index", rel, du, sGam, abs(dG), abs(dGam), dG * dGam)
    return part, shift * rel


def input_parts(
    inputs: FitInputs,
    d: np.ndarray,
    sigma: np.ndarray,
    J: np.ndarray,
    *,
    G0_Pa: float,
    beta: float,
) -> tuple[tuple[ErrorPart, ...], np.ndarray]:
    """The parts of the stated input errors (see the module doc), and the refractive index's
    shift of every fitted parameter (1 sigma; its square adds to their systematic variance).

    ``d, sigma, J``: the fitted points, their errors and the Jacobian of the weighted
    residuals at the optimum.
    """
    G0, R0 = G0_Pa, inputs.R0_m
    Gamma = beta * R0 * G0
    pixel = (2.0, 3.0) if inputs.R0_from_images else (0.0, 0.0)
    parts = [
        _linear_part("R0", inputs.R0_err_m / R0, 2.0, 3.0, G0, Gamma),
        _linear_part(
            "delta_rho", inputs.delta_rho_err_kg_m3 / inputs.delta_rho_kg_m3, 1.0, 1.0, G0, Gamma
        ),
        _linear_part("rpm", inputs.rpm_rel_err, 2.0, 2.0, G0, Gamma),
        _linear_part("pixel_size", inputs.pixel_size_rel_err, *pixel, G0, Gamma),
    ]
    index, shift = _index_part(inputs, d, sigma, J, G0=G0, beta=beta)
    return (*parts, index), shift
