"""Incompressible hyperelastic strain-energy densities, in units of the shear modulus G0 = 1.

Each law is written in the invariants ``I1 = tr C`` and ``I2 = (I1**2 - tr C**2) / 2`` of the
right Cauchy–Green tensor and reduces to neo-Hookean ``W = (I1 - 3) / 2`` in a limit:

- ``"neo-hookean"``: ``W = (I1 - 3) / 2``.
- ``"mooney-rivlin"``: ``W = (1/2 - c2) (I1 - 3) + c2 (I2 - 3)``, parameter ``c2`` in [0, 1/2]
  (small-strain shear modulus stays 1); ``c2 = 0`` is neo-Hookean.
- ``"gent"``: ``W = -(Jm / 2) ln(1 - (I1 - 3) / Jm)``, parameter ``Jm > 0`` (the locking value of
  ``I1 - 3``); neo-Hookean as ``Jm -> inf``.

The name/parameter validation here is pure Python; :func:`strain_energy` builds the UFL
expression (it imports UFL, so only :mod:`solver.fem` calls it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

LAWS: tuple[str, ...] = ("neo-hookean", "mooney-rivlin", "gent")

#: Default parameters of each law (used for keys missing from ``law_params``).
DEFAULT_PARAMS: dict[str, dict[str, float]] = {
    "neo-hookean": {},
    "mooney-rivlin": {"c2": 0.1},
    "gent": {"Jm": 50.0},
}


def check_law(law: str, law_params: Mapping[str, float] | None) -> tuple[str, dict[str, float]]:
    """Validate a law name and its parameters; return ``(law, complete parameter dict)``.

    Raises
    ------
    ValueError
        Unknown law, unknown parameter name, or a parameter outside its admissible range.
    """
    if law not in LAWS:
        raise ValueError(f"unknown strain-energy law {law!r}: expected one of {list(LAWS)}")
    params = dict(DEFAULT_PARAMS[law])
    for key, value in (law_params or {}).items():
        if key not in params:
            raise ValueError(
                f"law {law!r} has no parameter {key!r} (its parameters: {sorted(params) or 'none'})"
            )
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"law parameter {key!r} must be finite, got {value}")
        params[key] = value
    if law == "mooney-rivlin" and not 0.0 <= params["c2"] <= 0.5:
        raise ValueError(f"mooney-rivlin c2 must be in [0, 0.5], got {params['c2']}")
    if law == "gent" and params["Jm"] <= 0.0:
        raise ValueError(f"gent Jm must be > 0, got {params['Jm']}")
    return law, params


def strain_energy(law: str, params: Mapping[str, float], I1: Any, I2: Any) -> Any:
    """UFL expression of the strain-energy density ``W(I1, I2)`` (G0 = 1)."""
    import ufl

    if law == "neo-hookean":
        return 0.5 * (I1 - 3.0)
    if law == "mooney-rivlin":
        c2 = params["c2"]
        return (0.5 - c2) * (I1 - 3.0) + c2 * (I2 - 3.0)
    if law == "gent":
        jm = params["Jm"]
        return -0.5 * jm * ufl.ln(1.0 - (I1 - 3.0) / jm)
    raise ValueError(f"unknown strain-energy law {law!r}")
