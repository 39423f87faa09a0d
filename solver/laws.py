"""Incompressible hyperelastic strain-energy densities, in units of the shear modulus G0 = 1.

Each law is written in the invariants ``I1 = tr C`` and ``I2 = (I1**2 - tr C**2) / 2`` of the
right Cauchy–Green tensor and reduces to neo-Hookean ``W = (I1 - 3) / 2`` in a limit:

- ``"neo-hookean"``: ``W = (I1 - 3) / 2``.
- ``"mooney-rivlin"``: ``W = (1/2 - c2) (I1 - 3) + c2 (I2 - 3)``, parameter ``c2`` in [0, 1/2]
  (small-strain shear modulus stays 1); ``c2 = 0`` is neo-Hookean.
- ``"gent"``: ``W = -(Jm / 2) ln(1 - (I1 - 3) / Jm)``, parameter ``Jm > 0`` (the locking value of
  ``I1 - 3``); neo-Hookean as ``Jm -> inf``.

:data:`LAWS` is the one list of the laws (name -> :class:`Law`: its parameters with their
defaults and bounds, and its energy); the CLI's ``--law`` choices, the FE solver and the table
builder read it. A new law is one energy function and one entry there.

This module is pure Python. An energy is written with the arithmetic of its arguments and the
``ln`` it is given, so the same function builds the UFL expression (:func:`strain_energy`,
called by :mod:`solver.fem` only, passes ``ufl.ln``) without this module importing UFL.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ufl.core.expr import Expr

__all__ = [
    "DEFAULT_PARAMS",
    "LAWS",
    "Law",
    "LawParameter",
    "check_law",
    "strain_energy",
]

#: An energy density ``W(I1, I2, params, ln)`` of the UFL invariants, with ``ln = ufl.ln``.
Energy = Callable[["Expr", "Expr", Mapping[str, float], Callable[["Expr"], "Expr"]], "Expr"]


@dataclass(frozen=True)
class LawParameter:
    """One dimensionless parameter of a strain-energy law.

    Attributes
    ----------
    name : str
        Key in ``law_params``.
    default : float
        Value used when ``law_params`` leaves it out.
    lower, upper : float
        Admissible range (``-inf`` / ``inf``: unbounded on that side).
    lower_open : bool
        The lower bound itself is excluded (``Jm > 0``).
    description : str
        What it is, for help texts.
    """

    name: str
    default: float
    lower: float = -math.inf
    upper: float = math.inf
    lower_open: bool = False
    description: str = ""

    def admits(self, value: float) -> bool:
        """Whether ``value`` is in the admissible range."""
        above = value > self.lower if self.lower_open else value >= self.lower
        return above and value <= self.upper

    @property
    def range_text(self) -> str:
        """The admissible range as in the error messages: ``"in [0, 0.5]"``, ``"> 0"``."""
        if math.isinf(self.upper):
            return f"{'>' if self.lower_open else '>='} {self.lower:g}"
        return f"in {'(' if self.lower_open else '['}{self.lower:g}, {self.upper:g}]"


@dataclass(frozen=True)
class Law:
    """A strain-energy law: its name, parameters and energy density (G0 = 1).

    Attributes
    ----------
    name : str
        Registry key (``"neo-hookean"``, ...).
    parameters : tuple of LawParameter
        Its parameters, in a fixed order (empty for neo-Hookean).
    energy : callable
        ``energy(I1, I2, params, ln) -> W`` with ``params`` complete and checked.
    description : str
        One line, for help texts.
    """

    name: str
    parameters: tuple[LawParameter, ...]
    energy: Energy
    description: str = ""

    @property
    def defaults(self) -> dict[str, float]:
        """Default value of each parameter."""
        return {p.name: p.default for p in self.parameters}


def _neo_hookean(I1: Expr, I2: Expr, params: Mapping[str, float], ln: Callable) -> Expr:
    return 0.5 * (I1 - 3.0)


def _mooney_rivlin(I1: Expr, I2: Expr, params: Mapping[str, float], ln: Callable) -> Expr:
    c2 = params["c2"]
    return (0.5 - c2) * (I1 - 3.0) + c2 * (I2 - 3.0)


def _gent(I1: Expr, I2: Expr, params: Mapping[str, float], ln: Callable) -> Expr:
    jm = params["Jm"]
    return -0.5 * jm * ln(1.0 - (I1 - 3.0) / jm)


#: The strain-energy laws, by name (the one list; iterate it for the names).
LAWS: dict[str, Law] = {
    law.name: law
    for law in (
        Law("neo-hookean", (), _neo_hookean, "W = (I1 - 3) / 2"),
        Law(
            "mooney-rivlin",
            (LawParameter("c2", 0.1, 0.0, 0.5, description="weight of I2 - 3"),),
            _mooney_rivlin,
            "W = (1/2 - c2) (I1 - 3) + c2 (I2 - 3)",
        ),
        Law(
            "gent",
            (LawParameter("Jm", 50.0, 0.0, lower_open=True, description="locking I1 - 3"),),
            _gent,
            "W = -(Jm / 2) ln(1 - (I1 - 3) / Jm)",
        ),
    )
}

#: Default parameters of each law (used for keys missing from ``law_params``).
DEFAULT_PARAMS: dict[str, dict[str, float]] = {name: law.defaults for name, law in LAWS.items()}


def check_law(law: str, law_params: Mapping[str, float] | None) -> tuple[str, dict[str, float]]:
    """Validate a law name and its parameters; return ``(law, complete parameter dict)``.

    Raises
    ------
    ValueError
        Unknown law, unknown parameter name, or a parameter outside its admissible range.
    """
    if law not in LAWS:
        raise ValueError(f"unknown strain-energy law {law!r}: expected one of {list(LAWS)}")
    spec = LAWS[law]
    params = spec.defaults
    for key, value in (law_params or {}).items():
        if key not in params:
            raise ValueError(
                f"law {law!r} has no parameter {key!r} (its parameters: {sorted(params) or 'none'})"
            )
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"law parameter {key!r} must be finite, got {value}")
        params[key] = value
    for p in spec.parameters:
        if not p.admits(params[p.name]):
            raise ValueError(f"{law} {p.name} must be {p.range_text}, got {params[p.name]}")
    return law, params


def strain_energy(law: str, params: Mapping[str, float], I1: Expr, I2: Expr) -> Expr:
    """UFL expression of the strain-energy density ``W(I1, I2)`` (G0 = 1)."""
    import ufl  # the solver's dependency, not this module's

    if law not in LAWS:
        raise ValueError(f"unknown strain-energy law {law!r}")
    return LAWS[law].energy(I1, I2, params, ufl.ln)
