"""The systematic parts of a bead's G0 and Γ, one per stated input error, each with its share.

The data fix ``alpha_i / omega_i² = delta_rho R0² / G0`` and ``beta`` exactly, so a relative
error ``r`` of an input moves ``ln G0`` and ``ln Γ`` (``Γ = beta R0 G0``) by fixed multiples
of it, fully correlated (the *sensitivities* ``d ln G0 / d ln x``, ``d ln Γ / d ln x``):

* ``R0`` (its own error): 2 and 3; ``delta_rho``: 1 and 1; ``rpm`` (one scale error of every
  omega): 2 and 2.
* ``pixel_size``: only through R0 when R0 is measured from the bead's volume (R0 ∝ pixel
  size): 2 and 3; none when R0 is given (the aspect ratio is a ratio of lengths).
* ``refractive_index``: the across-axis lengths are divided by ``n``, so every measured
  ``d`` scales as ``n`` (a common scale of the data, propagated through the fit's
  linearisation, ``pinv(J) @ (d / sigma)``) and a volume-measured R0 as ``n^(-2/3)``.
* ``shape``: the shape measurement's own bias (:func:`~sdt_pipeline.fit.uncertainty.
  shape_bias_covariance`), and ``law``: the spread across elastic laws the data cannot tell
  apart (``law="auto"``).

Each part's *share* is its variance over the total variance of the value (statistical and
systematic): what the error is made of, on the report and in ``fit.json``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

__all__ = [
    "R0_VOLUME_INDEX_EXPONENT",
    "ErrorPart",
    "parts_dicts",
    "parts_text",
    "percent",
    "variance_share",
]

#: ``d ln R0 / d ln n`` of a volume-measured R0: the volume is ``∝ length × width²`` and each
#: across-axis width is divided by ``n``, so ``R0³ ∝ n⁻²``.
R0_VOLUME_INDEX_EXPONENT = -2.0 / 3.0


def variance_share(part: float, total: float) -> float:
    """``(part / total)²``: the fraction of a total error's variance one part makes (nan
    without a total)."""
    return (part / total) ** 2 if total > 0 and math.isfinite(total) else math.nan


@dataclass(frozen=True)
class ErrorPart:
    """One systematic source of a bead's G0 and Γ.

    Attributes
    ----------
    source : str
        ``"R0"``, ``"delta_rho"``, ``"rpm"``, ``"pixel_size"``, ``"refractive_index"``,
        ``"shape"`` or ``"law"``.
    input_rel_err : float
        Relative 1-sigma error of the input (nan for ``law``).
    G0_sensitivity, Gamma_sensitivity : float
        ``d ln G0 / d ln input`` and ``d ln Γ / d ln input`` (for ``shape``, the rms over
        its two patterns; nan for ``law``).
    G0_err_Pa, Gamma_err_N_m : float
        The 1-sigma error it gives G0 and Γ.
    cov_G0_Gamma : float
        Its covariance of G0 and Γ (Pa·N/m).
    """

    source: str
    input_rel_err: float
    G0_sensitivity: float
    Gamma_sensitivity: float
    G0_err_Pa: float
    Gamma_err_N_m: float
    cov_G0_Gamma: float = 0.0

    def to_dict(self, *, G0_Pa: float, Gamma_N_m: float, G0_err_Pa: float,
                Gamma_err_N_m: float) -> dict[str, object]:  # fmt: skip
        """JSON-ready, with the relative errors and the shares of the totals given."""
        return {
            "source": self.source,
            "input_rel_err": self.input_rel_err,
            "G0_sensitivity": self.G0_sensitivity,
            "Gamma_sensitivity": self.Gamma_sensitivity,
            "G0_rel_err": self.G0_err_Pa / G0_Pa if G0_Pa > 0 else math.nan,
            "Gamma_rel_err": self.Gamma_err_N_m / Gamma_N_m if Gamma_N_m > 0 else math.nan,
            "G0_share": variance_share(self.G0_err_Pa, G0_err_Pa),
            "Gamma_share": variance_share(self.Gamma_err_N_m, Gamma_err_N_m),
        }


def parts_dicts(parts: Sequence[ErrorPart], totals: Mapping[str, float]) -> list[dict[str, object]]:
    """A fit's systematic ``parts`` as JSON-ready dicts, with their shares of its total errors
    (``totals``: ``G0_Pa``, ``Gamma_N_m``, ``G0_err_Pa``, ``Gamma_err_N_m``)."""
    return [p.to_dict(**totals) for p in parts]


def parts_text(parts: Sequence[ErrorPart], totals: Mapping[str, float]) -> str:
    """A fit's systematic parts in one line: each input error, what it gives G0 and Γ, and its
    share of their errors ("rpm 1 %: G0 2 %, Γ 2 % (share 61 %, 58 %)"); the rpm accuracy
    always, other parts when they give something."""
    out = []
    for p, d in zip(parts, parts_dicts(parts, totals), strict=True):
        if p.source != "rpm" and p.G0_err_Pa == 0 and p.Gamma_err_N_m == 0:
            continue
        given = "" if math.isnan(p.input_rel_err) else f" {percent(p.input_rel_err)}"
        out.append(
            f"{p.source}{given}: G0 {percent(d['G0_rel_err'])}, Γ {percent(d['Gamma_rel_err'])}"
            f" (share {percent(d['G0_share'])}, {percent(d['Gamma_share'])})"
        )
    return "; ".join(out)


def percent(x: float) -> str:
    """A fraction as a percentage for people: 2 significant digits, whole numbers from 10 %,
    "< 0.01 %" below that, "–" when not finite (no ``1e+02 %``)."""
    if not math.isfinite(x):
        return "–"
    v = 100 * x
    if v == 0:
        return "0 %"
    if abs(v) < 0.01:
        return "< 0.01 %"
    return f"{v:.0f} %" if abs(v) >= 10 else f"{v:.2g} %"
