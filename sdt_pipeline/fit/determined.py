"""Whether a fit's G0 and Γ are determined at all: a total error beyond half the value.

A fit can end with every check passed and still quote G0 = 2.9 ± 3.9 Pa: the deformation is
too small for the curve d(ω) to tell G0 from Γ (they are then nearly fully anti-correlated),
or the elastic laws, which the data cannot tell apart, give values that far apart (their
spread is in the errors as a model systematic). :func:`undetermined_findings` makes the
warning ``undetermined`` when the *total* relative error of G0 or Γ (statistical, the stated
inputs' systematic parts and the laws' spread in quadrature) exceeds
:data:`UNDETERMINED_REL_ERR`, naming what dominates that error and what would shrink it.
:func:`with_determination` adds it to a finished result (:func:`sdt_pipeline.fit.fit_series`
does, for every method).
"""

from __future__ import annotations

import math
from dataclasses import replace

from sdt_pipeline.findings import Finding
from sdt_pipeline.fit.diagnostics import GAMMA_POORLY_CONSTRAINED_REL_ERR
from sdt_pipeline.fit.result import FitResult

__all__ = [
    "GAMMA_WARNED_KINDS",
    "UNDETERMINED_REL_ERR",
    "undetermined_findings",
    "with_determination",
]

#: A total relative (1-sigma) error above this leaves a value undetermined: its 2-sigma range
#: then reaches zero, so that it gives little more than an order of magnitude (the level of
#: "Γ poorly constrained", :data:`~.diagnostics.GAMMA_POORLY_CONSTRAINED_REL_ERR`).
UNDETERMINED_REL_ERR = GAMMA_POORLY_CONSTRAINED_REL_ERR
#: Findings that already warn that Γ is loose (the check then speaks only of G0).
GAMMA_WARNED_KINDS = ("small_deformation", "gamma_poor", "gamma_zero", "contour_gamma_loose")
#: Findings of a law the data reject (the laws' difference is then a misfit, not a spread).
MISFIT_KINDS = ("law_misfit", "law_inadequate")
#: Above this |correlation| of G0 and Γ, the data fix one combination of them only.
_DEGENERATE_CORRELATION = 0.9
#: What an input's error is called, and its settings key.
_INPUT_WORDS = {
    "R0": ("the bead radius R0", "sample.R0_um"),
    "delta_rho": ("the density difference", "sample.rho_err_kg_m3"),
    "rpm": ("the rotation rate's calibration", "instrument.rpm_rel_err"),
    "pixel_size": ("the pixel size", "optics.pixel_size_err_um"),
    "refractive_index": ("the refractive index", "optics.refractive_index_err"),
    "shape": ("the shape measurement's accuracy", ""),
}


def _largest_part(result: FitResult, which: str) -> tuple[str, float]:
    """The largest contribution to the total error of ``which`` (``"G0"``, ``"Gamma"``):
    ``"statistical"``, ``"law"`` (the laws' spread: what the stated parts leave of the
    systematic error) or an input's name, with its 1-sigma error."""
    unit = "Pa" if which == "G0" else "N_m"
    stat = getattr(result, f"{which}_stat_err_{unit}")
    sys_total = getattr(result, f"{which}_sys_err_{unit}")
    parts = {p.source: getattr(p, f"{which}_err_{unit}") for p in result.systematic_parts}
    parts = {k: v for k, v in parts.items() if math.isfinite(v)}
    stated = math.sqrt(sum(v**2 for k, v in parts.items() if k != "law"))
    law = parts.get("law", math.sqrt(max(sys_total**2 - stated**2, 0.0)))
    parts = {**{k: v for k, v in parts.items() if k != "law"}, "law": law, "statistical": stat}
    return max(parts.items(), key=lambda kv: kv[1])


def _advice(result: FitResult, cause: str) -> tuple[str, tuple[str, ...]]:
    """Why the error is that large and what would shrink it, and the settings concerned."""
    if cause == "law" and any(f.kind in MISFIT_KINDS for f in result.findings):
        return (
            "the law fitted does not describe the data and the law that fits best gives values"
            " that far apart (the model-misfit systematic): fit with --law auto once the"
            " optics are checked (the law warning says why)",
            ("model.law",),
        )
    if cause == "law":
        return (
            "the elastic laws, which these data cannot tell apart, give values that far apart:"
            " state the law ([model] law, --law) if it is known, or spin faster (larger"
            " deformations tell the laws apart)",
            ("model.law",),
        )
    if cause == "statistical":
        rho = result.correlation
        why = (
            f"the deformation is too small to tell G0 from Γ (their correlation is {rho:+.2f})"
            if abs(rho) > _DEGENERATE_CORRELATION
            else "the points scatter too much for the speeds measured"
        )
        return f"{why}: spin faster, measure a larger bead, or more frames per speed", ()
    words, key = _INPUT_WORDS.get(cause, (cause, ""))
    return f"the error of {words} dominates: measure it better", (key,) if key else ()


def undetermined_findings(result: FitResult) -> list[Finding]:
    """The ``undetermined`` warning of ``result`` (empty when G0 and Γ are determined)."""
    gamma_warned = any(f.kind in GAMMA_WARNED_KINDS for f in result.findings)
    rows = [("G0", "G0", result.G0_Pa, result.G0_err_Pa, 1.0, "Pa")]
    if not gamma_warned:
        rows.append(("Gamma", "Γ", result.Gamma_N_m, result.Gamma_err_N_m, 1e3, "mN/m"))
    loose = []
    for which, name, value, err, scale, unit in rows:
        rel = err / value if value > 0 else math.inf
        if rel > UNDETERMINED_REL_ERR:  # nan: no warning
            words = f"{name} = {scale * value:.3g} ± {scale * err:.2g} {unit}, {rel:.0%}"
            loose.append((which, name, words, rel))
    if not loose:
        return []
    which = max(loose, key=lambda row: row[3])[0]
    advice, keys = _advice(result, _largest_part(result, which)[0])
    names = " and ".join(row[1] for row in loose)
    message = (
        f"{names} {'are' if len(loose) > 1 else 'is'} not determined, the total error above"
        f" {UNDETERMINED_REL_ERR:.0%} of the value ({'; '.join(row[2] for row in loose)}):"
        f" {advice}"
    )
    short = f"{names} not determined (± {max(row[3] for row in loose):.0%})"
    return [Finding("undetermined", "warning", message, keys, short)]


def with_determination(result: FitResult) -> FitResult:
    """``result`` with its ``undetermined`` warning, if any (see the module docstring)."""
    found = undetermined_findings(result)
    return replace(result, findings=(*result.findings, *found)) if found else result
