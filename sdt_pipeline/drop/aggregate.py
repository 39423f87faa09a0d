"""One row per rotation speed from a liquid drop's frames: Γ with its error, sizes, flags.

:func:`aggregate_drop_recordings` gives the per-rpm table of a drop (:data:`DROP_RPM_COLUMNS`):
the bead's columns (:data:`~sdt_pipeline.measure.aggregate.RPM_COLUMNS`: ``aspect_ratio`` is
L/D, ``d_max_um`` L, ``d_min_um`` the true D, ``R0_um`` the volume-equivalent radius) plus the
median Γ over the plateau frames and its error, the raw and corrected Vonnegut values, the
median Young–Laplace residual, the time of the plateau and when it began.

Γ's statistical error per speed (``Gamma_stat_err_mN_m``) is the larger of two estimates of
the standard error of the median: the frames' scatter (``sqrt(π/2) σ / sqrt(n)``, as for a
bead's aspect ratio) and the frames' own fit errors (their median, times ``sqrt(π/2) /
sqrt(n)``); with a handful of frames the scatter alone can come out small by chance. The
edge's systematic part (``Gamma_edge_err_mN_m``, :mod:`~sdt_pipeline.drop.edge_error`)
is the frames' median; ``Gamma_err_mN_m`` is the two in quadrature, ``edge_err_fraction`` the
edge's share of its variance.

Flags (:data:`sdt_pipeline.flags.RPM_FLAGS`): ``transient``, ``few_frames``,
``not_equilibrated`` (Γ reached no plateau: left out of the drop's Γ), ``offset_large``,
``offset_inconsistent``, ``buoyancy``, ``volume_drift``, ``frames_dropped``, ``truncated`` as
for beads (``n_frames_dropped`` counts the frames the reader lost), and the frame flags that
most of the frames used carry.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from sdt_pipeline import flags
from sdt_pipeline.config import Experiment
from sdt_pipeline.drop.recording import frame_usable
from sdt_pipeline.measure.aggregate import (
    RPM_COLUMNS,
    add_speed_flags,
    buoyancy_omega_rad_s,
    delta0_um,
    offset_words,
    per_recording_table,
)
from sdt_pipeline.measure.shared import MIN_FRAMES
from sdt_pipeline.physics import omega_from_rpm
from solver.drop import volume_over_r3

__all__ = [
    "DROP_RPM_COLUMNS",
    "aggregate_drop_recordings",
    "drop_volume_radius_um",
]

#: Columns of a drop's per-rpm table (``measurements.csv``): the bead's, then the drop's own.
DROP_RPM_COLUMNS = [
    *RPM_COLUMNS,
    "Gamma_mN_m",
    "Gamma_err_mN_m",
    "Gamma_stat_err_mN_m",
    "Gamma_edge_err_mN_m",
    "edge_err_fraction",
    "Gamma_vonnegut_mN_m",
    "Gamma_vonnegut_corrected_mN_m",
    "yl_rms_px",
    "time_s",
    "plateau_start_s",
]
# Standard error of the median of n normal values is this factor times σ/√n.
_MEDIAN_SE_FACTOR = math.sqrt(math.pi / 2)
# Frame flags a drop's speed carries when most of its frames used carry them (beyond the
# bead's), when the frame analysis writes them.
_CARRIED = (*flags.CARRIED_FRAME_FLAGS, "imaging_mismatch")


def drop_volume_radius_um(length_um: np.ndarray, diameter_um: np.ndarray) -> np.ndarray:
    """Volume-equivalent radius ``(3 V / 4π)^(1/3)`` of a rotating drop of true L and D.

    The rotating drop's shape is fixed by L/D, so ``V = (V/r³)(L/D) × (D/2)³``
    (:func:`solver.drop.volume_over_r3`); nan where L/D is not above 1.
    """
    length, diameter = np.asarray(length_um, float), np.asarray(diameter_um, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = volume_over_r3(length / diameter, out_of_range="nan") * (diameter / 2.0) ** 3
    return np.cbrt(0.75 * v / np.pi)


def _se_median(values: np.ndarray) -> float:
    if values.size < 2:
        return math.nan
    return float(_MEDIAN_SE_FACTOR * np.std(values, ddof=1) / np.sqrt(values.size))


def _median(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(np.median(values)) if values.size else math.nan


def _column(df: pd.DataFrame, name: str) -> np.ndarray:
    """A column as floats, all nan when the frame analysis does not write it."""
    return df[name].to_numpy(float) if name in df.columns else np.full(len(df), math.nan)


def _gamma_err(gamma: np.ndarray, frame_err: np.ndarray) -> float:
    """The larger of the scatter's and the frames' own standard error of the median Γ."""
    n = gamma.size
    scatter = _se_median(gamma)
    own = _median(frame_err) * _MEDIAN_SE_FACTOR / math.sqrt(n) if n else math.nan
    candidates = [v for v in (scatter, own) if math.isfinite(v)]
    return max(candidates) if candidates else math.nan


def _gamma_errors(gamma: np.ndarray, used: pd.DataFrame) -> dict[str, float]:
    """Γ's error per speed: the statistical part (:func:`_gamma_err` on the frames' fit errors),
    the edge's systematic part (the frames' median: common to them, it does not average out)
    and the two in quadrature (``Gamma_err_mN_m``)."""
    stat_col = "Gamma_stat_err_mN_m" if "Gamma_stat_err_mN_m" in used.columns else "Gamma_err_mN_m"
    stat = _gamma_err(gamma, _column(used, stat_col))
    edge = _median(_column(used, "Gamma_edge_err_mN_m"))
    total = math.hypot(stat, edge) if math.isfinite(edge) else stat
    frac = (edge / total) ** 2 if math.isfinite(edge) and total > 0 else math.nan
    return {
        "Gamma_err_mN_m": total,
        "Gamma_stat_err_mN_m": stat,
        "Gamma_edge_err_mN_m": edge,
        "edge_err_fraction": frac,
    }


def _flag_words(grp: pd.DataFrame, used: pd.DataFrame, n_transient: int) -> list[str]:
    """The speed's own flags from its frames (not the drop's)."""
    words = ["transient"] if n_transient else []
    for flag in _CARRIED:
        if len(used) and flag in used.columns and used[flag].astype(bool).mean() > 0.5:
            words.append(flag)
    if len(used) < MIN_FRAMES:
        words.append("few_frames")
    if "equilibrated" in grp.columns and not bool(grp["equilibrated"].iloc[0]):
        words.append("not_equilibrated")
    lost = _lost(grp)
    if lost["unreadable"]:
        words.append("frames_dropped")
    if lost["missing"]:
        words.append("truncated")
    return words


def _lost(grp: pd.DataFrame) -> dict[str, int]:
    """Frames the reader lost, by reason (:data:`sdt_pipeline.flags.LOST_FRAME_FLAGS`)."""
    return {f: int(grp[f].astype(bool).sum()) if f in grp else 0 for f in flags.LOST_FRAME_FLAGS}


def _rpm_row(name: str, rpm: float, grp: pd.DataFrame, experiment: Experiment) -> dict:
    """The per-rpm row of one recording's frames."""
    usable = frame_usable(grp)
    steady = grp["steady"].to_numpy(bool) if "steady" in grp.columns else usable
    used = grp[usable & steady]
    n_transient = int((usable & ~steady).sum())
    omega = float(omega_from_rpm(rpm))
    gamma = _column(used, "Gamma_mN_m")
    ok = np.isfinite(gamma)
    length, diameter = _column(used, "d_max_um"), _column(used, "d_min_um")
    # the frames' own volume-equivalent radius (of the outline), else from L and D
    radius = _column(used, "R0_um")
    if not np.isfinite(radius).any():
        radius = drop_volume_radius_um(length, diameter)
    radius = radius[np.isfinite(radius)]
    ar = _column(used, "aspect_ratio")
    ar = ar[np.isfinite(ar)]
    start = _column(grp, "start_s")
    row = {
        "recording": name,
        "rpm": float(rpm),
        "omega_rad_s": omega,
        "aspect_ratio": _median(ar),
        "aspect_ratio_err": _se_median(ar),
        "d_max_um": _median(length),
        "d_min_um": _median(diameter),
        "R0_um": _median(radius),
        "R0_err_um": _se_median(radius),
        "offset_um": _median(_column(used, "offset_um")),
        "delta0_um": float(delta0_um(experiment.sample, omega)),
        "n_frames": len(used),
        "n_transient": n_transient,
        "n_frames_dropped": sum(_lost(grp).values()),
        "Gamma_mN_m": _median(gamma),
        **_gamma_errors(gamma[ok], used[ok]),
        "Gamma_vonnegut_mN_m": _median(_column(used, "Gamma_vonnegut_mN_m")),
        "Gamma_vonnegut_corrected_mN_m": _median(_column(used, "Gamma_vonnegut_corrected_mN_m")),
        "yl_rms_px": _median(_column(used, "yl_rms_px")),
        # on the experiment's clock only: without a start time, times count per recording
        "time_s": _median(_column(used, "time_s")) if np.isfinite(start).any() else math.nan,
        "plateau_start_s": _column(used, "time_s")[0] if len(used) else math.nan,
    }
    row["flags"] = flags.join(
        [*_flag_words(grp, used, n_transient), *offset_words(row, experiment.optics)]
    )
    return row


def _add_drop_flags(out: pd.DataFrame, experiment: Experiment) -> None:
    """Add, in place, ``buoyancy`` (ω below the drop's buoyancy speed) and ``volume_drift``
    (volume-equivalent radius off the drop's median over its equilibrated speeds)."""
    good = ~out["flags"].map(lambda c: "not_equilibrated" in flags.split(c)).astype(bool)
    ref = _median(out.loc[good if good.any() else out.index, "R0_um"].to_numpy(float))
    omega_b = buoyancy_omega_rad_s(experiment.sample, ref) if math.isfinite(ref) else math.nan
    add_speed_flags(out, omega_buoyancy_rad_s=omega_b, R0_ref_um=ref)


def aggregate_drop_recordings(frames_df: pd.DataFrame, *, experiment: Experiment) -> pd.DataFrame:
    """One row per recording of a drop, from its plateau frames, with the quality flags.

    Parameters
    ----------
    frames_df : DataFrame
        The drop's frame tables
        (:func:`~sdt_pipeline.drop.recording.measure_drop_recording`), concatenated.
    experiment : Experiment, keyword-only

    Returns
    -------
    DataFrame
        Columns :data:`DROP_RPM_COLUMNS`, sorted by rpm then recording.
    """
    out = per_recording_table(frames_df, _rpm_row, DROP_RPM_COLUMNS, experiment=experiment)
    if out.empty:
        return out
    _add_drop_flags(out, experiment)
    return out
