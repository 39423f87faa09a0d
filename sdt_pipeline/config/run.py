"""The settings of a run: one long recording whose speed is stepped, with the instrument's log
or a typed schedule (``[videos] "run.tif" = {rpm_log = "run_log.csv", start_s = 12.0}`` or
``{schedule = [[0, 3000], [20, 4000]], start_s = 0.0}``), the ``[log]`` table (how the log's
CSV export is laid out, when its detection needs help) and the thermal coefficients of the
densities in ``[sample]``.

Every problem is a :class:`~sdt_pipeline.errors.ConfigError` naming the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sdt_pipeline.errors import ConfigError

__all__ = [
    "LOG_KEYS",
    "RUN_VIDEO_KEYS",
    "THERMAL_KEYS",
    "LogFormat",
    "RunSource",
    "ThermalDensities",
    "log_format",
    "run_source",
    "thermal_densities",
]

#: Keys of a ``[videos]`` entry that make it a run.
RUN_VIDEO_KEYS = ("rpm_log", "schedule")
#: Keys of the ``[log]`` table.
LOG_KEYS = (
    "time_column",
    "rpm_column",
    "temperature_column",
    "separator",
    "decimal",
    "skip_rows",
)
#: Keys of ``[sample]`` for densities that follow the temperature (linear coefficients).
THERMAL_KEYS = (
    "density_reference_C",
    "drho_bead_dT_kg_m3_K",
    "drho_drop_dT_kg_m3_K",
    "drho_fluid_dT_kg_m3_K",
)
_SEPARATORS = (",", ";", "\t", " ")
_DECIMALS = (".", ",")


@dataclass(frozen=True)
class RunSource:
    """Where the speed of a run comes from: the instrument's log, or a typed schedule.

    Attributes
    ----------
    log_path : Path or None
        The log (a CSV), its path resolved against the settings file that names it.
    schedule : tuple of (time_s, rpm) or None
        The typed schedule: from each ``time_s`` on, the speed is ``rpm`` (a step).
    start_s : float
        Time of the recording's first frame on the log's (or the schedule's) clock.
    settings_file : Path
        The ``experiment.toml`` whose ``[videos]`` entry says this (for messages).
    key : str
        That entry's name.
    """

    log_path: Path | None
    schedule: tuple[tuple[float, float], ...] | None
    start_s: float
    settings_file: Path
    key: str

    @property
    def where(self) -> str:
        """``<file>: [videos] "<key>"`` (the start of a message about this entry)."""
        return f'{self.settings_file}: [videos] "{self.key}"'


@dataclass(frozen=True)
class LogFormat:
    """How a log's CSV is laid out (``[log]``); None everywhere means detected.

    Attributes
    ----------
    time_column, rpm_column, temperature_column : str or None
        Column names of the time (s), the rotation rate (rpm) and the temperature (°C).
    separator : str or None
        ``","``, ``";"``, a tab or a space.
    decimal : str or None
        ``"."`` or ``","`` (decimal comma).
    skip_rows : int or None
        Lines before the header line (an export's preamble).
    source : Path or None
        The settings file of the ``[log]`` table (for messages).
    """

    time_column: str | None = None
    rpm_column: str | None = None
    temperature_column: str | None = None
    separator: str | None = None
    decimal: str | None = None
    skip_rows: int | None = None
    source: Path | None = None


@dataclass(frozen=True)
class ThermalDensities:
    """Densities at a reference temperature and their linear thermal coefficients:
    ``ρ(T) = ρ(T_ref) + dρ/dT (T − T_ref)`` for the sample and for the outer fluid.

    Attributes
    ----------
    reference_C : float
        The temperature at which ``[sample]``'s densities hold.
    drho_sample_dT_kg_m3_K, drho_fluid_dT_kg_m3_K : float
        Coefficients of the bead's (or drop's) and of the fluid's density (kg/m³ per K).
    """

    reference_C: float
    drho_sample_dT_kg_m3_K: float = 0.0
    drho_fluid_dT_kg_m3_K: float = 0.0

    def delta_rho_kg_m3(self, delta_rho_ref_kg_m3: float, temperature_C: float) -> float:
        """``ρ_fluid(T) − ρ_sample(T)`` from the difference at the reference temperature."""
        slope = self.drho_fluid_dT_kg_m3_K - self.drho_sample_dT_kg_m3_K
        return delta_rho_ref_kg_m3 + slope * (temperature_C - self.reference_C)


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where} must be a number, got {value!r}")
    return float(value)


def _schedule(value: Any, where: str) -> tuple[tuple[float, float], ...]:
    """``[[time_s, rpm], ...]``: times increasing, rpm > 0."""
    fix = "give [[time_s, rpm], ...] with increasing times, e.g. [[0, 3000], [20, 4000]]"
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where} must be a list of [time_s, rpm] pairs ({fix})")
    pairs = []
    for item in value:
        if not (isinstance(item, list) and len(item) == 2):
            raise ConfigError(f"{where}: {item!r} is not a [time_s, rpm] pair ({fix})")
        t, rpm = (_number(v, where) for v in item)
        if rpm <= 0:
            raise ConfigError(f"{where}: rpm {rpm:g} at {t:g} s must be > 0 ({fix})")
        if pairs and t <= pairs[-1][0]:
            raise ConfigError(
                f"{where}: times not increasing ({t:g} s after {pairs[-1][0]:g} s) ({fix})"
            )
        pairs.append((t, rpm))
    return tuple(pairs)


def run_source(name: str, table: dict[str, Any], path: Path) -> RunSource:
    """A ``[videos]`` entry with ``rpm_log`` or ``schedule`` as a :class:`RunSource`.

    Raises
    ------
    ConfigError
        Both a log and a schedule, an ``rpm`` beside them, a log path that is not a string, a
        malformed schedule, a start time that is not a number.
    """
    where = f'{path}: [videos] "{name}"'
    if all(k in table for k in RUN_VIDEO_KEYS):
        raise ConfigError(
            f"{where} gives both rpm_log and schedule: keep the one the speeds come from"
        )
    if "rpm" in table:
        given = next(k for k in RUN_VIDEO_KEYS if k in table)
        raise ConfigError(
            f"{where} gives both rpm and {given}: a run's speeds come from its {given}; remove rpm"
        )
    start = _number(table.get("start_s", 0.0), f"{where} start_s")
    if "schedule" in table:
        return RunSource(None, _schedule(table["schedule"], f"{where} schedule"), start, path, name)
    log = table["rpm_log"]
    if not isinstance(log, str) or not log:
        raise ConfigError(f"{where} rpm_log must be the log file's path, got {log!r}")
    return RunSource(path.parent / log, None, start, path, name)


def log_format(entries: dict[str, tuple[Any, Path]]) -> LogFormat:
    """The ``[log]`` table, checked (unknown keys are refused by the caller)."""
    values: dict[str, Any] = {}
    source = None
    for key, (value, path) in entries.items():
        source = path
        where = f"{path}: [log] {key}"
        if key == "skip_rows":
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ConfigError(f"{where} must be a whole number >= 0, got {value!r}")
        elif key == "separator" and value not in _SEPARATORS:
            raise ConfigError(f"{where} must be one of {_SEPARATORS}, got {value!r}")
        elif key == "decimal" and value not in _DECIMALS:
            raise ConfigError(f"{where} must be one of {_DECIMALS}, got {value!r}")
        elif key.endswith("_column") and not (isinstance(value, str) and value):
            raise ConfigError(f"{where} must be a column name, got {value!r}")
        values[key] = value
    return LogFormat(**values, source=source)


def thermal_densities(entries: dict[str, tuple[Any, Path]], kind: str) -> ThermalDensities | None:
    """The thermal keys of ``[sample]`` (:data:`THERMAL_KEYS`), or None when none is given."""
    if not entries:
        return None
    other = "drho_drop_dT_kg_m3_K" if kind == "bead" else "drho_bead_dT_kg_m3_K"
    values = {}
    for key, (value, path) in entries.items():
        if key == other:
            raise ConfigError(f"{path}: [sample] {key} is not a key of a {kind}")
        values[key] = _number(value, f"{path}: [sample] {key}")
    if "density_reference_C" not in values:
        path = next(iter(entries.values()))[1]
        raise ConfigError(
            f"{path}: [sample] thermal coefficients need density_reference_C (the temperature "
            "at which rho_*_kg_m3 hold)"
        )
    own = "drho_bead_dT_kg_m3_K" if kind == "bead" else "drho_drop_dT_kg_m3_K"
    return ThermalDensities(
        values["density_reference_C"],
        values.get(own, 0.0),
        values.get("drho_fluid_dT_kg_m3_K", 0.0),
    )
