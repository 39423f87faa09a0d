"""The instrument's log of a run (or a typed schedule) as a time → rpm (and temperature) table,
and the run cut into segments at one speed.

**Reading a log.** Exports differ: the header line may follow a preamble, the separator may be
``,`` ``;`` a tab or spaces, numbers may have a decimal comma, the columns have many names.
:func:`read_log` finds the header line (the first line whose fields are mostly words, followed
by a line of numbers), lets pandas sniff the separator (``sep=None, engine="python"``), reads
decimal commas, and takes the columns by name (:data:`TIME_NAMES`, :data:`RPM_NAMES`,
:data:`TEMPERATURE_NAMES`); the ``[log]`` table (:class:`~sdt_pipeline.config.run.LogFormat`)
says any of these when the detection needs help. Times may be seconds or clock times
(``hh:mm:ss``, counted from the first line).

**Segments.** :func:`find_segments` cuts the log where the rpm steps or ramps: a sample that
differs from the one before by more than ``max(STEP_NSIGMA × σ, STEP_REL × rpm)`` (σ the
robust scatter of the sample-to-sample differences) starts another run; runs of fewer than
:data:`MIN_SEGMENT_SAMPLES` samples are a ramp, not a segment (unless the speeds on either side
agree: a glitch, and the runs are one). A slow drift is no step: its segment's spread says
it. A segment runs from its first to its last sample at the speed; its rpm is their median,
its spread the range of the medians of its first, middle and last thirds
(:data:`SPREAD_PARTS`), relative to it: a wander, not the log's noise.
A schedule's segments are its entries, each to the next one's time.

This module imports pandas only when a log is read (the frame stage's workers import the
recordings package).
"""

from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sdt_pipeline.config.run import LogFormat, RunSource
from sdt_pipeline.errors import ConfigError
from sdt_pipeline.physics import robust_sigma

__all__ = [
    "MIN_SEGMENT_SAMPLES",
    "RPM_NAMES",
    "SPREAD_PARTS",
    "STEP_NSIGMA",
    "STEP_REL",
    "TEMPERATURE_NAMES",
    "TIME_NAMES",
    "InstrumentLog",
    "Segment",
    "find_segments",
    "read_log",
    "run_log",
]

#: Column names recognised (lower case, without spaces, brackets, units' punctuation).
TIME_NAMES = ("time_s", "times", "time", "t_s", "ts", "t", "zeit", "elapsed", "elapsed_s")
RPM_NAMES = ("rpm", "speed_rpm", "speed", "rotation_rpm", "drehzahl", "upm", "omega_rpm")
TEMPERATURE_NAMES = ("temperature_c", "temperature", "temp_c", "temp", "t_c", "tc", "celsius")
#: A sample further than max(STEP_NSIGMA σ, STEP_REL rpm) from its segment's median starts
#: another one.
STEP_NSIGMA, STEP_REL = 6.0, 5e-3
#: Fewer samples at one speed than this: part of a ramp.
MIN_SEGMENT_SAMPLES = 3
#: A segment's rpm spread is the range of the medians of its first, middle and last parts.
SPREAD_PARTS = 3


@dataclass(frozen=True)
class InstrumentLog:
    """The rotation rate (and temperature) against time, on the instrument's clock.

    Attributes
    ----------
    source : str
        The log file, or ``schedule of <file>: [videos] "<name>"``.
    time_s, rpm : tuple[float, ...]
        Samples, times increasing.
    temperature_C : tuple[float, ...] or None
        Per sample, when the log has a temperature column.
    stepwise : bool
        A schedule: the rpm holds from each time to the next (a log: linear between samples).
    """

    source: str
    time_s: tuple[float, ...]
    rpm: tuple[float, ...]
    temperature_C: tuple[float, ...] | None = None
    stepwise: bool = False

    @property
    def interval_s(self) -> float:
        """The median time between samples (0 for a schedule of one entry)."""
        return float(np.median(np.diff(self.time_s))) if len(self.time_s) > 1 else 0.0

    def rpm_at(self, time_s: np.ndarray) -> np.ndarray:
        """The logged rpm at each time (a schedule's step, else linear between samples)."""
        t = np.asarray(time_s, float)
        if self.stepwise:
            i = np.searchsorted(np.asarray(self.time_s), t, side="right") - 1
            return np.asarray(self.rpm)[np.clip(i, 0, len(self.rpm) - 1)]
        return np.interp(t, self.time_s, self.rpm)

    def temperature_at(self, time_s: np.ndarray) -> np.ndarray:
        """The logged temperature at each time (linear between samples; nan without one)."""
        t = np.asarray(time_s, float)
        if self.temperature_C is None:
            return np.full(t.shape, math.nan)
        return np.interp(t, self.time_s, self.temperature_C)


@dataclass(frozen=True)
class Segment:
    """A stretch of a run at one speed.

    Attributes
    ----------
    index : int
        1-based, in time order over the log.
    start_s, end_s : float
        Its first and last log sample at the speed (a schedule: its time and the next entry's).
    rpm : float
        Median of the logged rpm over it.
    rpm_spread_rel : float
        Range of the medians of its thirds, relative to ``rpm``.
    previous_rpm : float or None
        The speed before it (None for the log's first segment: no step into it is seen).
    temperature_C : float
        Median logged temperature over it (nan without a temperature column).
    """

    index: int
    start_s: float
    end_s: float
    rpm: float
    rpm_spread_rel: float
    previous_rpm: float | None
    temperature_C: float = math.nan


def _normal(name: str) -> str:
    """A column name as compared: lower case, units' brackets and punctuation to ``_``."""
    text = str(name).strip().lower().replace("°", "")
    text = re.sub(r"[\s\[\]\(\)/]+", "_", text)
    return text.strip("_")


def _is_number(field: str) -> bool:
    return re.fullmatch(r"[-+]?(\d+([.,]\d*)?|[.,]\d+)([eE][-+]?\d+)?|\d+:\d\d(:\d\d)?([.,]\d+)?",
                        field.strip()) is not None  # fmt: skip


def _fields(line: str) -> list[str]:
    return [f for f in re.split(r"[;,\t]|\s{2,}", line.strip()) if f.strip()]


def _header_line(lines: list[str]) -> int | None:
    """The index of the header line: mostly words, the next non-empty line all numbers."""
    for i, line in enumerate(lines[:200]):
        words = [f for f in re.split(r"[;,\t]| +", line.strip()) if f.strip()]
        if len(words) < 2 or sum(not _is_number(w) for w in words) < len(words) / 2:
            continue
        following = next((ln for ln in lines[i + 1 :] if ln.strip()), "")
        data = [f for f in re.split(r"[;\t]| +", following.strip()) if f.strip()]
        if data and all(_is_number(f) or "," in f for f in data):
            return i
    return None


def _pick(columns: list[str], wanted: str | None, names: tuple[str, ...]) -> str | None:
    """The column named ``wanted``, else the first whose name is one of ``names``, else one
    that starts with one of them and a unit (a speed must say its unit is rpm)."""
    if wanted is not None:
        return wanted if wanted in columns else None
    normal = {_normal(c): c for c in columns}
    for name in names:
        if name in normal:
            return normal[name]
    for name in (n for n in names if len(n) > 1):  # "Zeit [s]" -> zeit_s; "Speed (rpm)"
        hit = next(
            (
                c
                for n, c in normal.items()
                if n.startswith(name + "_")
                and (names is not RPM_NAMES or any(u in n for u in ("rpm", "upm", "min")))
            ),
            None,
        )
        if hit is not None:
            return hit
    return None


def _numbers(values, decimal: str | None, where: str) -> np.ndarray:
    """A column as floats: decimal commas read, clock times as seconds from the first."""
    import pandas as pd

    text = pd.Series(values).astype(str).str.strip()
    if text.str.fullmatch(r"\d+:\d\d(:\d\d)?([.,]\d+)?").all():
        clock = text.str.replace(",", ".", regex=False)
        clock = clock.where(clock.str.count(":") == 2, "00:" + clock)
        seconds = pd.to_timedelta(clock).dt.total_seconds().to_numpy(float)
        return seconds - seconds[0]
    if decimal == "," or (decimal is None and text.str.fullmatch(r"[-+]?\d*,\d+").any()):
        text = text.str.replace(",", ".", regex=False)
    out = pd.to_numeric(text, errors="coerce").to_numpy(float)
    bad = np.nonzero(~np.isfinite(out))[0]
    if bad.size:
        value = text.iloc[bad[0]]
        raise ConfigError(f"{where}: not a number in data line {bad[0] + 1} ({value!r})")
    return out


def read_log(path: str | Path, fmt: LogFormat | None = None) -> InstrumentLog:
    """Read an instrument's log (a CSV export; see the module docstring).

    Raises
    ------
    ConfigError
        The file cannot be read, no header line, no time or rpm column (naming the columns
        found and the ``[log]`` key that sets it), a value that is not a number, times not
        increasing.
    """
    import pandas as pd

    path, fmt = Path(path), fmt or LogFormat()
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: the run's rpm_log cannot be read ({exc.strerror})") from None
    text = raw.decode("utf-8-sig", errors="replace").replace("\r\n", "\n")
    lines = text.split("\n")
    skip = fmt.skip_rows if fmt.skip_rows is not None else _header_line(lines)
    if skip is None:
        raise ConfigError(
            f"{path}: no header line found (column names above the numbers); say how many "
            "lines come before it with [log] skip_rows"
        )
    sep = fmt.separator if fmt.separator not in (None, " ") else (r"\s+" if fmt.separator else None)
    try:
        body = io.StringIO("\n".join(lines[skip:]))
        df = pd.read_csv(body, sep=sep, engine="python", dtype=str)
    except (pd.errors.ParserError, ValueError) as exc:
        why = f"{path}: not a readable CSV table ({exc}); set [log] separator"
        raise ConfigError(why) from None
    columns = [str(c).strip() for c in df.columns]
    df.columns = columns
    found = f"columns found: {columns}"
    picked = {}
    for key, names, wanted in (
        ("time_column", TIME_NAMES, fmt.time_column),
        ("rpm_column", RPM_NAMES, fmt.rpm_column),
        ("temperature_column", TEMPERATURE_NAMES, fmt.temperature_column),
    ):
        picked[key] = _pick(columns, wanted, names)
        if picked[key] is None and (key != "temperature_column" or wanted is not None):
            what = f"column {wanted!r}" if wanted else f"{key.split('_')[0]} column"
            raise ConfigError(f"{path}: no {what} ({found}); name it with [log] {key}")
    df = df.dropna(how="all")
    where = f"{path}: column {picked['time_column']!r}"
    t = _numbers(df[picked["time_column"]], fmt.decimal, where)
    rpm_col = picked["rpm_column"]
    rpm = _numbers(df[rpm_col], fmt.decimal, f"{path}: column {rpm_col!r}")
    temp = None
    if picked["temperature_column"] is not None:
        col = picked["temperature_column"]
        temp = tuple(_numbers(df[col], fmt.decimal, f"{path}: column {col!r}").tolist())
    _check_times(t, where, skip)
    return InstrumentLog(str(path), tuple(t.tolist()), tuple(rpm.tolist()), temp)


def _check_times(t: np.ndarray, where: str, skip: int) -> None:
    if t.size < 2:
        raise ConfigError(f"{where}: {t.size} sample(s); a log needs the speed over time")
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        i = int(bad[0])
        raise ConfigError(
            f"{where}: times not increasing ({t[i + 1]:g} s after {t[i]:g} s, data lines "
            f"{i + 1}-{i + 2} after the header on line {skip + 1}); the log must be in time order"
        )


def run_log(run: RunSource, fmt: LogFormat | None = None) -> InstrumentLog:
    """The log of a run: its ``rpm_log`` file read, or its typed ``schedule``."""
    if run.schedule is not None:
        times, rpms = zip(*run.schedule, strict=True)
        return InstrumentLog(f"{run.where} schedule", times, rpms, None, stepwise=True)
    return read_log(run.log_path, fmt)


def _segment(index: int, log: InstrumentLog, idx: np.ndarray, previous: float | None) -> Segment:
    t, r = np.asarray(log.time_s)[idx], np.asarray(log.rpm)[idx]
    rpm = float(np.median(r))
    smooth = np.array([np.median(part) for part in np.array_split(r, min(SPREAD_PARTS, r.size))])
    temp = math.nan
    if log.temperature_C is not None:
        temp = float(np.median(np.asarray(log.temperature_C)[idx]))
    spread = float(np.ptp(smooth)) / rpm if rpm > 0 else 0.0
    return Segment(index, float(t[0]), float(t[-1]), rpm, spread, previous, temp)


def _without_spikes(runs: list[list[int]], r: np.ndarray, jump: float) -> list[list[int]]:
    """Runs joined across a ramp of fewer than :data:`MIN_SEGMENT_SAMPLES` samples when the
    speeds on either side agree (a glitch of the log, not a step)."""
    out = [runs[0]]
    for k in range(1, len(runs)):
        prev, run = out[-1], runs[k]
        if len(prev) < MIN_SEGMENT_SAMPLES and len(out) > 1 and len(run) >= MIN_SEGMENT_SAMPLES:
            before = float(np.median(r[out[-2]]))
            if abs(float(np.median(r[run])) - before) <= max(STEP_NSIGMA * jump, STEP_REL * before):
                glitch = out.pop()
                out[-1] = out[-1] + glitch + run
                continue
        out.append(run)
    return out


def find_segments(log: InstrumentLog) -> list[Segment]:
    """The segments of a run at one speed (the rule of the module docstring), in time order."""
    t, r = np.asarray(log.time_s, float), np.asarray(log.rpm, float)
    if log.stepwise:
        ends = [*t[1:], math.inf]
        return [
            Segment(i + 1, float(t[i]), float(ends[i]), float(r[i]), 0.0,
                    float(r[i - 1]) if i else None)
            for i in range(t.size)
        ]  # fmt: skip
    jump = robust_sigma(np.diff(r)) if r.size > 2 else 0.0
    runs: list[list[int]] = [[0]]
    for i in range(1, r.size):
        if abs(r[i] - r[i - 1]) <= max(STEP_NSIGMA * jump, STEP_REL * r[i - 1]):
            runs[-1].append(i)
        else:
            runs.append([i])
    runs = _without_spikes(runs, r, jump)
    segments: list[Segment] = []
    for run in runs:
        if len(run) >= MIN_SEGMENT_SAMPLES:
            previous = float(r[run[0] - 1]) if run[0] > 0 else None  # a step or a ramp into it
            segments.append(_segment(len(segments) + 1, log, np.asarray(run), previous))
    return segments
