"""A run's per-speed rows: each segment's time span, logged speed and its spread, temperature,
relaxation time and, with thermal coefficients, its density difference.

The aggregation gives a run's segments their per-speed rows exactly as it gives a recording of
its own (a segment is a :class:`~sdt_pipeline.recordings.Recording` slice);
:func:`add_run_columns` adds :data:`RUN_RPM_COLUMNS` to them. A segment whose logged rpm
wanders by more than :data:`RPM_WANDER_REL` is flagged ``rpm_wander``. With ``[sample]``
thermal coefficients, ``delta_rho_kg_m3`` is Δρ at the segment's temperature, and a drop's Γ of
the segment follows it (Γ ∝ Δρ at a given shape and ω). The steady frames after a step still
carry the fitted approach's last remaining change (the steady rule lets a settling frame in at
1 % of the step, many times the median's error): the segment's ``aspect_ratio`` is corrected
by it (``aspect_ratio_settle_corr``, its error added to ``aspect_ratio_err``).
:func:`run_notes` says what a run's table shows beyond the speeds' flags: a temperature that
varies by more than :data:`TEMPERATURE_RANGE_C` over the run, and the relaxations that could
not be measured.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sdt_pipeline import flags
from sdt_pipeline._lazy import lazy_module
from sdt_pipeline.config import Experiment
from sdt_pipeline.measure.relaxation import segment_relaxation
from sdt_pipeline.recordings import Recording

pd = lazy_module("pandas")  # imported when first used: sdt_pipeline._lazy

__all__ = [
    "RPM_WANDER_REL",
    "RUN_RPM_COLUMNS",
    "TEMPERATURE_RANGE_C",
    "add_run_columns",
    "run_notes",
]

#: A segment's logged rpm spread beyond this fraction flags it ``rpm_wander``.
RPM_WANDER_REL = 5e-3
#: A run's temperature varying by more than this (°C) is a warning.
TEMPERATURE_RANGE_C = 0.5
#: Columns of a run's per-speed rows beyond the recording's.
RUN_RPM_COLUMNS = [
    "segment",
    "start_s",
    "end_s",
    "rpm_spread_rel",
    "temperature_C",
    "delta_rho_kg_m3",
    "relaxation_time_s",
    "relaxation_time_err_s",
    "relaxation_note",
    "aspect_ratio_settle_corr",
    "aspect_ratio_settle_corr_err",
]
_GAMMA_COLUMNS = (
    "Gamma_mN_m",
    "Gamma_err_mN_m",
    "Gamma_vonnegut_mN_m",
    "Gamma_vonnegut_corrected_mN_m",
)


def _row(frames: pd.DataFrame, rec: Recording, experiment: Experiment) -> dict:
    seg = rec.run.segment
    temps = frames["temperature_C"].to_numpy(float) if "temperature_C" in frames else np.array([])
    temps = temps[np.isfinite(temps)]
    temp = float(np.median(temps)) if temps.size else math.nan
    drho = experiment.sample.delta_rho_kg_m3
    if experiment.thermal is not None and math.isfinite(temp):
        drho = experiment.thermal.delta_rho_kg_m3(drho, temp)
    relax = segment_relaxation(frames, rec)
    shift, shift_err = _settle_correction(frames, rec, relax)
    return {
        "segment": seg.index,
        "start_s": seg.start_s,
        "end_s": min(seg.end_s, float(np.max(frames["time_s"]))) if len(frames) else seg.end_s,
        "rpm_spread_rel": seg.rpm_spread_rel,
        "temperature_C": temp,
        "delta_rho_kg_m3": drho,
        "relaxation_time_s": relax.tau_s,
        "relaxation_time_err_s": relax.tau_err_s,
        "relaxation_note": relax.note,
        "aspect_ratio_settle_corr": shift,
        "aspect_ratio_settle_corr_err": shift_err,
    }


def _settle_correction(frames: pd.DataFrame, rec: Recording, relax) -> tuple[float, float]:
    """What the fitted approach's remaining change moves the steady frames' median aspect
    ratio by (to add to it), and its 1-sigma error (the remaining changes' errors are one
    error, common to the frames: their mean)."""
    if relax is None or frames.empty or not {"steady", "usable"} <= set(frames.columns):
        return 0.0, 0.0
    y = frames["aspect_ratio"].to_numpy(float)
    used = frames["usable"].to_numpy(bool) & frames["steady"].to_numpy(bool) & np.isfinite(y)
    if not used.any():
        return 0.0, 0.0
    t = frames["time_s"].to_numpy(float)[used] - rec.run.segment.start_s
    off, off_err = relax.remaining(t)
    shift = float(np.median(y[used] - off) - np.median(y[used]))
    return shift, float(np.mean(off_err))


def add_run_columns(
    measurements: pd.DataFrame,
    frames: pd.DataFrame,
    recordings: Sequence[Recording],
    experiment: Experiment,
) -> pd.DataFrame:
    """The per-speed table with :data:`RUN_RPM_COLUMNS` for the rows of a run's segments
    (unchanged when no recording is one).

    Parameters
    ----------
    measurements : DataFrame
        One row per recording (``recording`` column), as the aggregation gives it.
    frames : DataFrame
        The frame table (``recording``, ``frame``, ``aspect_ratio``, ``usable``,
        ``temperature_C``).
    recordings : sequence of Recording
        The bead's (or drop's) recordings; those with ``run`` are segments.
    experiment : Experiment

    Returns
    -------
    DataFrame
    """
    segments = {r.name: r for r in recordings if r.run is not None}
    if not segments or measurements.empty:
        return measurements
    out = measurements.copy()
    rows = []
    for _, row in out.iterrows():
        rec = segments.get(str(row["recording"]))
        if rec is None:
            rows.append(dict.fromkeys(RUN_RPM_COLUMNS, math.nan))
            continue
        rows.append(_row(frames[frames["recording"] == rec.name], rec, experiment))
    extra = pd.DataFrame(rows, index=out.index, columns=RUN_RPM_COLUMNS)
    ref = experiment.sample.delta_rho_kg_m3
    scale = extra["delta_rho_kg_m3"].fillna(ref).to_numpy(float) / ref
    for col in _GAMMA_COLUMNS:
        if col in out.columns:
            out[col] = out[col].to_numpy(float) * scale
    # the steady frames' aspect ratio freed of the approach's remaining change (its error in)
    corr = extra["aspect_ratio_settle_corr"].fillna(0.0).to_numpy(float)
    corr_err = extra["aspect_ratio_settle_corr_err"].fillna(0.0).to_numpy(float)
    out["aspect_ratio"] = out["aspect_ratio"].to_numpy(float) + corr
    out["aspect_ratio_err"] = np.hypot(out["aspect_ratio_err"].to_numpy(float), corr_err)
    wander = extra["rpm_spread_rel"].to_numpy(float) > RPM_WANDER_REL
    out["flags"] = [
        flags.join([*flags.split(cell), "rpm_wander"]) if w else cell
        for cell, w in zip(out["flags"], wander, strict=True)
    ]
    return pd.concat([out, extra], axis=1)


def run_notes(measurements: pd.DataFrame, frames: pd.DataFrame) -> list[tuple[str, str, str]]:
    """What a run shows beyond its speeds' flags, as ``(severity, text, short)``: a temperature
    varying by more than :data:`TEMPERATURE_RANGE_C` (warning), a relaxation not measured or
    not exponential (info)."""
    if "relaxation_note" not in measurements.columns:
        return []
    notes = []
    temps = frames["temperature_C"].to_numpy(float) if "temperature_C" in frames else np.array([])
    temps = temps[np.isfinite(temps)]
    if temps.size and np.ptp(temps) > TEMPERATURE_RANGE_C:
        text = (
            f"the temperature varies by {np.ptp(temps):.2g} °C over the run ({temps.min():.4g} "
            f"to {temps.max():.4g} °C, more than {TEMPERATURE_RANGE_C:g} °C): Γ and the "
            "densities depend on it (temperature_C per segment in measurements.csv)"
        )
        notes.append(("warning", text, f"temperature varies by {np.ptp(temps):.2g} °C"))
    for _, row in measurements.iterrows():
        note = row["relaxation_note"]
        if isinstance(note, str) and note:
            text = f"{row['rpm']:g} rpm ({row['recording']}): relaxation time: {note}"
            notes.append(("info", text, f"{row['rpm']:g} rpm: τ {note.split(' (')[0]}"))
    return notes
