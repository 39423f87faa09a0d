"""The ``law`` and ``law_params`` options of a fit: which law, its parameters, its table.

``law`` is a name of :data:`solver.laws.LAWS` or ``"auto"`` (:data:`AUTO`: every law compared,
:func:`~sdt_pipeline.fit.laws.compare_laws`); :data:`LAW_CHOICES` lists them. A law with a
parameter uses its model table (:func:`law_table`); a parameter given in ``law_params`` is
fixed (it must lie in the table: :func:`fixed_law_params`), one left out is fitted with G0 and
Gamma (:class:`~sdt_pipeline.fit.models.LawModel`).
"""

from __future__ import annotations

from collections.abc import Mapping

import solver
from sdt_pipeline.errors import FitError, FitInputError
from solver.law_table import LAW_GRIDS, LawTable
from solver.laws import LAWS, check_law

__all__ = ["AUTO", "LAW_CHOICES", "check_law_options", "fixed_law_params", "law_table"]

#: The ``law`` option's value that compares every law.
AUTO = "auto"
#: What ``law`` takes (the CLIs' ``--law`` choices).
LAW_CHOICES: tuple[str, ...] = (*LAWS, AUTO)


def _law_of_parameter() -> dict[str, str]:
    return {p.name: name for name, law in LAWS.items() for p in law.parameters}


def check_law_options(
    law: str | None, law_params: Mapping[str, float] | None, *, method: str, model: object
) -> tuple[str | None, dict[str, float]]:
    """Check ``law`` and ``law_params`` (:class:`FitInputError` naming the keyword).

    Returns ``(law, law_params)``: ``law`` None when not given (the model's own law), the
    parameters as floats. Each parameter must belong to ``law`` (to one of the laws for
    ``auto``) and lie in its table; the ``paper`` method and a ``model`` of one's own take
    no law.
    """
    params = {str(k): v for k, v in (law_params or {}).items()}
    if law is None and not params:
        return None, {}
    if law is not None and law not in LAW_CHOICES:
        raise FitInputError(f"law must be one of {LAW_CHOICES}, got {law!r}")
    if law is None:
        raise FitInputError("law_params needs law (the law the parameters belong to)")
    if law != "neo-hookean" and method not in ("forward", "contour"):
        raise FitInputError(
            f"method {method!r} is neo-Hookean only; law={law!r} needs 'forward' or 'contour'"
        )
    if law != "neo-hookean" and model is not None:
        raise FitInputError("give model or law, not both (a model has its own law)")
    owners = _law_of_parameter()
    for key in params:
        if key not in owners or (law != AUTO and owners[key] != law):
            expected = sorted(owners) if law == AUTO else [p.name for p in LAWS[law].parameters]
            raise FitInputError(
                f"law_params: {law} has no parameter {key!r} (its parameters: {expected or 'none'})"
            )
    out = {}
    for key, value in params.items():
        try:
            out[key] = float(value)
        except (TypeError, ValueError):
            raise FitInputError(f"law_params: {key} must be a number, got {value!r}") from None
        fixed_law_params(owners[key], {key: out[key]})  # admissible and in the table
    return law, out


def law_table(law: str) -> LawTable:
    """The shipped table of ``law`` (:class:`FitError` when it is missing)."""
    try:
        return solver.load_law_table(law)
    except FileNotFoundError as exc:
        raise FitError(str(exc)) from None


def fixed_law_params(law: str, law_params: Mapping[str, float]) -> dict[str, float]:
    """The parameters of ``law`` among ``law_params``, checked against the law and its table
    (:class:`FitInputError`: "gent Jm = 2 is outside the gent model table (Jm >= 3)")."""
    mine = {p.name for p in LAWS[law].parameters}
    chosen = {k: float(v) for k, v in law_params.items() if k in mine}
    try:
        check_law(law, chosen)
        if law in LAW_GRIDS:
            for value in chosen.values():
                law_table(law).coordinate(value)
    except ValueError as exc:  # TableRangeError is one
        raise FitInputError(f"law_params: {exc}") from None
    return chosen
