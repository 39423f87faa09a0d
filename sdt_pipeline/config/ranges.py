"""Plausible values of the settings, written once: one range per key, and the unit slips that
explain a value outside it.

A value outside its key's range is an error (:func:`check_plausible`); when a usual unit slip
brings it into the range (a density typed in g/cm³, a pixel size in nm, a temperature in K)
the message says so and gives the value to write::

    rho_bead_kg_m3 = 0.997: g/cm³? 0.997 g/cm³ = 997 kg/m³ (write rho_bead_kg_m3 = 997;
    plausible: 400 to 5000 kg/m³)

The ranges are wide on purpose (every real spinning-drop set-up is inside them): they catch
values wrong by a unit factor, not unusual experiments. ``experiment.toml``
(:mod:`sdt_pipeline.config.load`) and ``sdt-fit``'s ``--rho-bead``, ``--rho-fluid`` and
``--R0-um`` use the same table. An error setting must also stay below the value it is the
error of (:func:`check_error_size`: ``pixel_size_err_um = 1`` for a 4.6 µm pixel is a
percentage, most likely).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "ERROR_OF",
    "RANGES",
    "PlausibleRange",
    "UnitSlip",
    "check_error_size",
    "check_plausible",
]


@dataclass(frozen=True)
class UnitSlip:
    """A unit a value may have been typed in: ``value * factor + offset`` in the key's unit."""

    unit: str
    factor: float
    offset: float = 0.0

    def convert(self, value: float) -> float:
        """``value`` (in :attr:`unit`) in the key's unit."""
        return value * self.factor + self.offset


@dataclass(frozen=True)
class PlausibleRange:
    """The plausible values of one settings key (both ends included) and its unit slips.

    Attributes
    ----------
    low, high : float
        The range, in the key's own unit.
    unit : str
        The key's unit as written for people ("kg/m³").
    what : str
        What the value is ("density of a liquid or gel").
    slips : tuple of UnitSlip
        Units a value outside the range may have been typed in.
    """

    low: float
    high: float
    unit: str
    what: str
    slips: tuple[UnitSlip, ...] = ()

    def contains(self, value: float) -> bool:
        """Whether ``value`` is plausible."""
        return self.low <= value <= self.high

    def explain(self, name: str, value: float) -> str | None:
        """None for a plausible value, else why not and the likely fix (see module doc)."""
        if self.contains(value):
            return None
        unit = f" {self.unit}" if self.unit else ""
        where = f"plausible: {_g(self.low)} to {_g(self.high)}{unit}"
        eq = " " if name.startswith("-") else " = "  # a command-line option, or a key
        fits = [(slip.unit, slip.convert(value)) for slip in self.slips]
        fits = [(u, fixed) for u, fixed in fits if self.contains(fixed)]
        if not fits:
            return f"{name}{eq}{_g(value)} is not a plausible {self.what} ({where}); check its unit"
        guesses = " Or ".join(f"{u}? {_g(value)} {u} = {_g(fixed)}{unit}" for u, fixed in fits)
        write = f"write {name}{eq}{_g(fits[0][1])}; " if len(fits) == 1 else ""
        return f"{name}{eq}{_g(value)}: {guesses} ({write}{where})"


def _g(value: float) -> str:
    """A number as people write it (6 significant digits at most, no float noise)."""
    return f"{value:.6g}"


_DENSITY = PlausibleRange(
    400.0, 5000.0, "kg/m³", "density of a liquid or gel", (UnitSlip("g/cm³", 1e3),)
)
_LENGTH_UM = (UnitSlip("mm", 1e3), UnitSlip("m", 1e6), UnitSlip("nm", 1e-3))
_LENGTH_MM = (UnitSlip("µm", 1e-3), UnitSlip("cm", 10.0), UnitSlip("m", 1e3))
_SPEED = (UnitSlip("rev/s", 60.0), UnitSlip("thousands of rpm", 1e3))

#: Settings key -> its plausible range (the key's unit is in its name; ``rpm`` is a
#: ``[videos]`` entry's speed).
RANGES: dict[str, PlausibleRange] = {
    "rho_bead_kg_m3": _DENSITY,
    "rho_drop_kg_m3": _DENSITY,
    "rho_fluid_kg_m3": _DENSITY,
    "pixel_size_um": PlausibleRange(0.02, 200.0, "µm", "pixel size", _LENGTH_UM),
    # up to the widest capillary's radius; a 10× error inside it is for the volume check
    "R0_um": PlausibleRange(5.0, 25000.0, "µm", "bead radius", _LENGTH_UM[:2]),
    "capillary_diameter_mm": PlausibleRange(0.3, 50.0, "mm", "capillary diameter", _LENGTH_MM),
    "refractive_index": PlausibleRange(1.0, 2.5, "", "refractive index"),
    "temperature_C": PlausibleRange(
        -40.0, 200.0, "°C", "temperature", (UnitSlip("K", 1.0, -273.15),)
    ),
    "fps": PlausibleRange(1e-4, 1e7, "frames/s", "frame rate"),
    # value ∝ light^γ: 1 a linear camera, 0.45 an sRGB-like one
    "camera_gamma": PlausibleRange(0.2, 1.5, "", "camera response exponent (1 linear)"),
    "rpm": PlausibleRange(100.0, 50000.0, "rpm", "rotation speed", _SPEED),
    "rpm_rel_err": PlausibleRange(
        0.0, 0.2, "", "relative accuracy of the rotation rate", (UnitSlip("%", 0.01),)
    ),
}

#: Error key -> the keys whose value it is the error of (the smallest one bounds it).
ERROR_OF: dict[str, tuple[str, ...]] = {
    "pixel_size_err_um": ("pixel_size_um",),
    "refractive_index_err": ("refractive_index",),
    "R0_err_um": ("R0_um",),
    "rho_err_kg_m3": ("rho_bead_kg_m3", "rho_drop_kg_m3", "rho_fluid_kg_m3"),
}


def check_plausible(key: str, value: float, *, name: str | None = None) -> str | None:
    """None when ``value`` of settings key ``key`` is plausible (or ``key`` has no range);
    else the message (naming ``name``, default ``key``) with the likely fix."""
    entry = RANGES.get(key)
    if entry is None or not math.isfinite(value):
        return None
    return entry.explain(name or key, value)


def check_error_size(
    key: str, error: float, values: dict[str, float], *, name: str | None = None
) -> str | None:
    """None when the 1-sigma ``error`` of ``key`` (a key of :data:`ERROR_OF`) is below half the
    smallest of the ``values`` it is the error of; else the message with the likely fix (a
    percentage given for an error)."""
    of = [(k, values[k]) for k in ERROR_OF.get(key, ()) if values.get(k) is not None]
    if not of:
        return None
    ref_key, ref = min(of, key=lambda kv: kv[1])
    if error < 0.5 * ref:
        return None
    name = name or key
    return (
        f"{name} = {_g(error)} is not a 1-sigma error of {ref_key} = {_g(ref)} (it must be "
        f"below half of it); a percentage? {_g(error)} % of {_g(ref)} is {_g(0.01 * error * ref)}"
    )
