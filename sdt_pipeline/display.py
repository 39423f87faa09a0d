"""How numbers and names are shown to a reader: one rule for digits, human names for keys.

The rule for a value with an error (terminal line, ``summary.csv``'s ``result`` column, the
reports): the error to two significant digits, the value to the same decimal place
(``5.997 ± 0.2`` is shown ``6.00 ± 0.20``, ``1.4999 ± 0.03`` is ``1.500 ± 0.030``). An error
that was not given (zero or missing) is said so in words, never ``± 0``.
"""

from __future__ import annotations

import math

__all__ = [
    "ERROR_DIGITS",
    "NOT_GIVEN",
    "VALUE_DIGITS",
    "human_name",
    "significant",
    "value_error",
    "value_with_decimals",
]

#: Significant digits of an error.
ERROR_DIGITS = 2
#: Significant digits of a value shown without an error.
VALUE_DIGITS = 4
#: The words for an error that was not given.
NOT_GIVEN = "error not given"

# Internal keys (config keys, systematic sources, column stems) -> what a reader calls them.
_NAMES = {
    "delta_rho": "density difference",
    "rho_bead": "bead density",
    "rho_drop": "drop density",
    "rho_fluid": "fluid density",
    "rpm": "rotation speed",
    "pixel_size": "pixel size",
    "refractive_index": "refractive index",
    "aspect_ratio": "aspect ratio",
    "omega": "angular velocity",
    "R0": "radius R0",
    "omega_trend": "trend with ω",
    "rpm_scale": "rotation-speed scale",
}
# Unit suffixes of column names -> the unit as written.
_UNITS = {
    "rad_s": "rad/s",
    "um": "µm",
    "mN_m": "mN/m",
    "N_m": "N/m",
    "Pa": "Pa",
    "kg_m3": "kg/m³",
    "px": "px",
    "s": "s",
    "mm": "mm",
}


def _decimals(error: float, digits: int) -> int:
    """Decimal places that show ``error`` to ``digits`` significant digits (negative: tens...)."""
    rounded = float(f"{abs(error):.{digits - 1}e}")  # rounding first: 0.0996 -> 0.10
    return digits - 1 - math.floor(math.log10(rounded))


def _fixed(value: float, decimals: int) -> str:
    if decimals >= 0:
        return f"{value:.{decimals}f}"
    step = 10.0 ** (-decimals)
    return f"{round(value / step) * step:.0f}"


def significant(value: float, digits: int = ERROR_DIGITS) -> str:
    """``value`` to ``digits`` significant digits in plain notation (0.020, 2.0, 120).

    Zero and non-finite values are shown as ``0``, ``nan``, ``inf``.
    """
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    return _fixed(value, _decimals(value, digits))


def value_with_decimals(value: float, error: float, digits: int = ERROR_DIGITS) -> str:
    """``value`` to the decimal place of ``error`` shown to ``digits`` significant digits."""
    if not math.isfinite(value):
        return f"{value:g}"
    return _fixed(value, _decimals(error, digits))


def value_error(
    value: float, error: float | None, unit: str = "", *, missing: str = NOT_GIVEN
) -> str:
    """A value and its error by the one rule: ``"6.00 ± 0.20 Pa"``.

    Parameters
    ----------
    value : float
        The value (nan: ``"nan"``).
    error : float or None
        Its 1-sigma error; None, nan or 0 when it was not given.
    unit : str
        Appended after a space when given.
    missing : str
        Said in parentheses when the error was not given (``"6.00 Pa (error not given)"``).

    Returns
    -------
    str
    """
    tail = f" {unit}" if unit else ""
    if not math.isfinite(value):
        return f"{value:g}{tail}"
    if error is None or not math.isfinite(error) or error <= 0:
        return f"{value:.{VALUE_DIGITS}g}{tail} ({missing})"
    return f"{value_with_decimals(value, error)} ± {significant(error)}{tail}"


def human_name(key: str) -> str:
    """What a reader calls an internal key: ``"refractive_index"`` -> ``"refractive index"``,
    ``"G0_err_Pa"`` -> ``"G0 error (Pa)"``, ``"omega_rad_s"`` -> ``"angular velocity (rad/s)"``.
    """
    if key in _NAMES:
        return _NAMES[key]
    unit = ""
    for suffix, shown in sorted(_UNITS.items(), key=lambda kv: -len(kv[0])):
        if key.endswith(f"_{suffix}"):
            key, unit = key[: -len(suffix) - 1], shown
            break
    stem, error = (key[:-4], True) if key.endswith("_err") else (key, False)
    words = _NAMES.get(stem, stem.replace("_", " "))
    if error:
        words += " error"
    return f"{words} ({unit})" if unit else words
