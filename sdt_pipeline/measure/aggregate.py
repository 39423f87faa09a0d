"""One row per rotation speed from a bead's frames, the quality checks, and the bead's R0.

:func:`aggregate_recordings` gives the per-rpm table (:data:`RPM_COLUMNS`): the steady frames'
median aspect ratio with its standard error, sizes, offset, the buoyancy bound, the frames
lost by the reader (``n_frames_dropped``), and the flags of :data:`sdt_pipeline.flags.RPM_FLAGS`
(thresholds: :data:`OFFSET_LARGE_FRACTION`, :data:`OFFSET_TOLERANCE_PX`,
:data:`BUOYANCY_REL_TOLERANCE`, :data:`VOLUME_DRIFT_TOLERANCE`, :data:`NOT_STEADY_REL`,
:data:`~sdt_pipeline.measure.recording.MIN_FRAMES`) plus the frame flags of
:data:`~sdt_pipeline.flags.CARRIED_FRAME_FLAGS` carried by most of the frames used.
:func:`bead_R0` gives the radius used downstream.

Error bars: ``aspect_ratio_err`` is the standard error of the median of the steady frames. A
speed with fewer than ``MIN_FRAMES`` steady frames cannot estimate its own scatter, so it gets
(at least) the error of a pooled model: the robust relative scatter of ``d`` from frame to
frame over the bead's other recordings, times ``d``, over ``sqrt(n)`` (:func:`pooled_scatter`).
It stays NaN only when no recording of the bead has two steady frames (then every point lacks
an error, and the fit weighs them equally, saying so).

A speed is ``not_steady`` when no frame settled (:func:`~sdt_pipeline.measure.mark_steady`
found no steady run), or when its steady frames only rise (or only fall) by more than
:data:`NOT_STEADY_REL` (twice the steady band) and beyond the scatter of the recordings that
did settle (noise that large would show there): its median is then a point of the transient,
not of the equilibrium, and it is left out of the fit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from sdt_pipeline import flags
from sdt_pipeline._lazy import lazy_module
from sdt_pipeline.config import Experiment, Optics, Sample
from sdt_pipeline.measure.recording import MIN_FRAMES, STEADY_REL_TOL
from sdt_pipeline.physics import G_M_S2, buoyancy_bound_m, omega_from_rpm, robust_sigma

pd = lazy_module("pandas")  # imported when first used: sdt_pipeline._lazy

__all__ = [
    "RPM_COLUMNS",
    "BeadR0",
    "add_speed_flags",
    "aggregate_recordings",
    "bead_R0",
    "buoyancy_omega_rad_s",
    "delta0_um",
    "offset_words",
    "per_recording_table",
    "pooled_scatter",
]

# Offset flags (:func:`offset_words`): the buoyancy explains an offset up to its bound delta0
# give or take this many apparent pixels (the offset's measurement allowance); an offset beyond
# that is inconsistent, and large when the part left unexplained exceeds this fraction of d_min.
OFFSET_LARGE_FRACTION = 0.02
OFFSET_TOLERANCE_PX = 3.0
# Buoyancy is negligible when its offset bound delta0 is below this fraction of R0 (for the
# paper's beads, R0 ≈ 730 µm, this gives the quoted "< 7 µm for ω > 800 rad/s").
BUOYANCY_REL_TOLERANCE = 0.01
# The bead is incompressible: R0 from the volume should agree at all rpm to this fraction.
VOLUME_DRIFT_TOLERANCE = 0.01
# Standard error of the median of n normal values is this factor times σ/√n.
_MEDIAN_SE_FACTOR = np.sqrt(np.pi / 2)
#: Steady frames still moving one way by more than this fraction of d, twice the half-width of
#: the steady band (``STEADY_REL_TOL``), sweep across the whole band: the bead has not settled.
NOT_STEADY_REL = 2 * STEADY_REL_TOL
# ...and by more than this many of the pooled frame-to-frame scatters (noise cannot do that).
NOT_STEADY_NSIGMA = 4.0
# The pooled relative scatter is at least this (identical frames would give a zero error bar,
# which no weighted fit accepts).
POOLED_REL_FLOOR = 1e-6

#: Columns of the per-rpm table (``measurements.csv``).
RPM_COLUMNS = [
    "recording",
    "rpm",
    "omega_rad_s",
    "aspect_ratio",
    "aspect_ratio_err",
    "d_max_um",
    "d_min_um",
    "R0_um",
    "R0_err_um",
    "offset_um",
    "delta0_um",
    "n_frames",
    "n_transient",
    "n_frames_dropped",
    "flags",
]


def delta0_um(sample: Sample, omega_rad_s: ArrayLike) -> np.ndarray:
    """Largest buoyancy offset ``Δρ g / (ρ_fluid ω²)`` of the bead from the axis.

    Parameters
    ----------
    sample : Sample
        Densities of the bead and the fluid.
    omega_rad_s : array_like
        Angular velocities (rad/s).

    Returns
    -------
    ndarray
        The inviscid bound (µm, true); viscous drag only reduces the offset.
    """
    bound_m = buoyancy_bound_m(
        omega_rad_s,
        delta_rho_kg_m3=sample.delta_rho_kg_m3,
        rho_fluid_kg_m3=sample.rho_fluid_kg_m3,
    )
    return bound_m * 1e6


def buoyancy_omega_rad_s(sample: Sample, R0_um: float) -> float:
    """ω above which buoyancy is negligible: ``delta0 < BUOYANCY_REL_TOLERANCE × R0``.

    Parameters
    ----------
    sample : Sample
        Densities of the bead and the fluid.
    R0_um : float
        The bead's radius at rest.

    Returns
    -------
    float
        Angular velocity (rad/s).
    """
    # physics.buoyancy_bound_m solved for omega (the bound set to a fraction of R0).
    return float(
        np.sqrt(
            sample.delta_rho_kg_m3
            * G_M_S2
            / (sample.rho_fluid_kg_m3 * BUOYANCY_REL_TOLERANCE * R0_um * 1e-6)
        )
    )


@dataclass(frozen=True)
class BeadR0:
    """The bead's radius at rest used downstream.

    Attributes
    ----------
    R0_um, R0_err_um : float
        Radius and its uncertainty.
    source : str
        ``"config"`` (``[sample] R0_um``) or ``"volume"`` (median over the steady rpms).
    spread_rel : float
        Relative spread (max − min over median) of the per-rpm ``R0_um`` (volume drift).
    n_rpm : int
        Recordings the median was taken over.
    omega_buoyancy_rad_s : float
        ω above which buoyancy is negligible for this bead.
    """

    R0_um: float
    R0_err_um: float
    source: str
    spread_rel: float
    n_rpm: int
    omega_buoyancy_rad_s: float


def _se_median(values: np.ndarray) -> float:
    if values.size < 2:
        return np.nan
    return float(_MEDIAN_SE_FACTOR * np.std(values, ddof=1) / np.sqrt(values.size))


def bead_R0(rpm_df: pd.DataFrame, *, experiment: Experiment) -> BeadR0:
    """The bead's R0: ``[sample] R0_um`` if set, else the median of the per-rpm ``R0_um``.

    The median leaves out the speeds flagged with one of
    :data:`sdt_pipeline.flags.R0_EXCLUDED_FLAGS` (unless all are).

    Parameters
    ----------
    rpm_df : DataFrame
        Output of :func:`aggregate_recordings` (or its per-rpm part), with ``R0_um``,
        ``R0_err_um`` and ``flags``.
    experiment : Experiment, keyword-only

    Returns
    -------
    BeadR0
    """
    excluded = rpm_df["flags"].map(
        lambda cell: any(word in flags.R0_EXCLUDED_FLAGS for word in flags.split(cell))
    )
    good = rpm_df[~excluded.astype(bool)]
    if good.empty:
        good = rpm_df
    r0 = good["R0_um"].to_numpy(float)
    r0 = r0[np.isfinite(r0)]
    med = float(np.median(r0)) if r0.size else np.nan
    spread = float(np.ptp(r0) / med) if r0.size >= 2 else 0.0
    if r0.size >= 2:
        err = _se_median(r0)
    elif r0.size == 1:
        err = float(good["R0_err_um"].to_numpy(float)[0])
    else:
        err = np.nan
    sample = experiment.sample
    if sample.R0_um is not None:
        value = sample.R0_um
        value_err = sample.R0_err_um if sample.R0_err_um is not None else 0.0
        source = "config"
    else:
        value, value_err, source = med, err, "volume"
    omega_b = buoyancy_omega_rad_s(sample, value) if np.isfinite(value) else np.nan
    return BeadR0(
        R0_um=float(value),
        R0_err_um=float(value_err),
        source=source,
        spread_rel=spread,
        n_rpm=int(r0.size),
        omega_buoyancy_rad_s=omega_b,
    )


def offset_words(row: dict, optics: Optics) -> list[str]:
    """The offset flags of one speed's row: what the buoyancy does not explain.

    The buoyancy sets an object at most ``delta0_um`` off the axis (the inviscid bound: drag
    only reduces it); the measured ``offset_um`` matches it within :data:`OFFSET_TOLERANCE_PX`
    apparent pixels. The excess ``|offset| - delta0 - tolerance`` is the offset the buoyancy
    does not explain: ``offset_inconsistent`` when positive, ``offset_large`` too when above
    :data:`OFFSET_LARGE_FRACTION` of ``d_min_um`` (an object sitting at its buoyancy offset is
    neither, however large that offset is against its width).

    Parameters
    ----------
    row : dict
        ``offset_um``, ``delta0_um`` (NaN when unknown: taken as 0 for ``offset_large``, and
        no ``offset_inconsistent``) and ``d_min_um`` of one speed.
    optics : Optics
        Pixel size and refractive index (the tolerance's pixels in µm).

    Returns
    -------
    list of str
        The flag words, in :data:`sdt_pipeline.flags.FLAGS` order.
    """
    if not math.isfinite(row["offset_um"]):
        return []
    slack = OFFSET_TOLERANCE_PX * optics.pixel_size_um / optics.refractive_index
    delta0 = row["delta0_um"]
    excess = abs(row["offset_um"]) - (delta0 if math.isfinite(delta0) else 0.0) - slack
    words = []
    if excess > OFFSET_LARGE_FRACTION * row["d_min_um"]:
        words.append("offset_large")
    if math.isfinite(delta0) and excess > 0:
        words.append("offset_inconsistent")
    return words


def _rpm_row(name: str, rpm: float, grp: pd.DataFrame, experiment: Experiment) -> dict:
    """The per-rpm row of one recording's frames, with its own flags (not the bead's)."""
    optics, sample = experiment.optics, experiment.sample
    used = grp[grp["steady"] & grp["usable"]]
    words = []
    n_transient = int((grp["usable"] & ~grp["steady"]).sum())
    if n_transient:
        words.append("transient")
    for flag in flags.CARRIED_FRAME_FLAGS:
        if len(used) and used[flag].mean() > 0.5:
            words.append(flag)
    if len(used) < MIN_FRAMES:
        words.append("few_frames")
    omega = float(omega_from_rpm(rpm))
    ar = used["aspect_ratio"].to_numpy(float)
    r0 = used["R0_um"].to_numpy(float)
    offs = used["offset_um"].to_numpy(float)
    offs = offs[np.isfinite(offs)]
    lost = {f: int(grp[f].sum()) if f in grp else 0 for f in flags.LOST_FRAME_FLAGS}
    row = {
        "recording": name,
        "rpm": float(rpm),
        "omega_rad_s": omega,
        "aspect_ratio": float(np.median(ar)) if ar.size else np.nan,
        "aspect_ratio_err": _se_median(ar),
        "d_max_um": float(used["d_max_um"].median()) if len(used) else np.nan,
        "d_min_um": float(used["d_min_um"].median()) if len(used) else np.nan,
        "R0_um": float(np.median(r0)) if r0.size else np.nan,
        "R0_err_um": _se_median(r0),
        "offset_um": float(np.median(offs)) if offs.size else np.nan,
        "delta0_um": float(delta0_um(sample, omega)),
        "n_frames": len(used),
        "n_transient": n_transient,
        "n_frames_dropped": sum(lost.values()),
    }
    words += offset_words(row, optics)
    if lost["unreadable"]:
        words.append("frames_dropped")
    if lost["missing"]:
        words.append("truncated")
    if n_transient and used.empty:
        words.append("not_steady")  # usable frames, none settled
    row["flags"] = flags.join(words)
    return row


def _steady_d(grp: pd.DataFrame) -> tuple[np.ndarray, float | None]:
    """A recording's steady frames' d in frame order, and the d of the usable frame before."""
    grp = grp.sort_values("frame")
    usable = grp[grp["usable"].astype(bool)]
    steady = usable["steady"].to_numpy(bool)
    d = usable["aspect_ratio"].to_numpy(float)
    before = d[: int(np.argmax(steady))] if steady.any() else d
    return d[steady], (float(before[-1]) if before.size and steady.any() else None)


def _monotone(d: np.ndarray) -> bool:
    """Whether a sequence only rises or only falls (two values always do)."""
    steps = np.sign(np.diff(d))
    return bool(steps.size) and (bool(np.all(steps > 0)) or bool(np.all(steps < 0)))


def _scatter_pool(frames_df: pd.DataFrame, *, settled_only: bool) -> float:
    """Robust relative σ of ``d`` per frame over the first non-empty group of recordings among:
    settled (not monotone) ones with ``MIN_FRAMES`` steady frames, settled ones with three, and
    (unless ``settled_only``) any with two."""
    tiers: list[list[np.ndarray]] = [[], [], []]
    for _, grp in frames_df.groupby(["recording", "rpm"], sort=False):
        d, _ = _steady_d(grp)
        if d.size < 2:
            continue
        dev = d / np.median(d) - 1.0
        if _monotone(d):
            tiers[2].append(dev)
        else:
            tiers[0 if d.size >= MIN_FRAMES else 1].append(dev)
    for pool in tiers[:2] if settled_only else tiers:
        if pool:
            return max(robust_sigma(np.concatenate(pool), centre=0.0), POOLED_REL_FLOOR)
    return np.nan


def pooled_scatter(frames_df: pd.DataFrame) -> float:
    """Robust relative scatter of ``d`` from frame to frame, pooled over a bead's recordings.

    The steady frames' deviations ``d / median − 1`` of the recordings that look settled (their
    steady frames do not only rise or only fall) with at least ``MIN_FRAMES`` steady frames, or
    with three when none has that many, or else of every recording with two, as one robust σ
    (1.4826 × MAD), floored at :data:`POOLED_REL_FLOOR`.

    Parameters
    ----------
    frames_df : DataFrame
        A bead's frame table (``recording``, ``rpm``, ``frame``, ``aspect_ratio``, ``usable``,
        ``steady``).

    Returns
    -------
    float
        The relative σ of one frame's ``d``; NaN when no recording has two steady frames.
    """
    return _scatter_pool(frames_df, settled_only=False)


def _still_changing(d: np.ndarray, before: float | None, sigma_rel: float) -> bool:
    """Whether steady frames ``d`` keep moving one way beyond the steady band and the noise
    (``sigma_rel``: the settled recordings' scatter; NaN when none looks settled)."""
    if d.size < 2 or not _monotone(d):
        return False
    change = d[-1] - d[0]
    ref = float(np.median(d))
    noise = NOT_STEADY_NSIGMA * np.sqrt(2.0) * sigma_rel * ref if np.isfinite(sigma_rel) else 0.0
    if abs(change) <= max(NOT_STEADY_REL * ref, noise):
        return False
    # two frames alone say little: the transient before them must lead the same way
    return d.size > 2 or (before is not None and np.sign(d[0] - before) == np.sign(change))


def _pool_and_settle(out: pd.DataFrame, frames_df: pd.DataFrame) -> None:
    """In place: ``not_steady`` for speeds whose steady frames still drift, and the pooled
    error bar for those with too few steady frames."""
    sigma_rel = pooled_scatter(frames_df)
    noise_rel = _scatter_pool(frames_df, settled_only=True)
    groups = dict(iter(frames_df.groupby(["recording", "rpm"], sort=False)))
    for i in out.index:
        grp = groups[(out.at[i, "recording"], out.at[i, "rpm"])]
        words = flags.split(out.at[i, "flags"])
        d, before = _steady_d(grp)
        if "not_steady" not in words and _still_changing(d, before, noise_rel):
            out.at[i, "flags"] = flags.join([*words, "not_steady"])
        n = int(out.at[i, "n_frames"])
        if 0 < n < MIN_FRAMES and np.isfinite(sigma_rel):
            factor = _MEDIAN_SE_FACTOR / np.sqrt(n) if n > 1 else 1.0
            pooled = factor * sigma_rel * abs(float(out.at[i, "aspect_ratio"]))
            own = float(out.at[i, "aspect_ratio_err"])
            out.at[i, "aspect_ratio_err"] = max(own, pooled) if np.isfinite(own) else pooled


def _add_bead_flags(out: pd.DataFrame, bead: BeadR0) -> None:
    """Add, in place, the flags that compare each speed with the whole bead: ``buoyancy`` (ω
    below the bead's buoyancy speed) and ``volume_drift`` (R0 off the bead's median)."""
    ref = bead.R0_um if bead.source == "volume" else float(np.nanmedian(out["R0_um"]))
    add_speed_flags(out, omega_buoyancy_rad_s=bead.omega_buoyancy_rad_s, R0_ref_um=ref)


def add_speed_flags(out: pd.DataFrame, *, omega_buoyancy_rad_s: float, R0_ref_um: float) -> None:
    """Add, in place, ``buoyancy`` (ω below ``omega_buoyancy_rad_s``) and ``volume_drift``
    (``R0_um`` off ``R0_ref_um`` by more than :data:`VOLUME_DRIFT_TOLERANCE`) to each row's
    flags (a bead's and a drop's rule; a NaN bound or reference flags nothing)."""
    for i in out.index:
        extra = []
        if np.isfinite(omega_buoyancy_rad_s) and out.at[i, "omega_rad_s"] < omega_buoyancy_rad_s:
            extra.append("buoyancy")
        r0 = out.at[i, "R0_um"]
        if (
            np.isfinite(r0)
            and np.isfinite(R0_ref_um)
            and abs(r0 / R0_ref_um - 1) > VOLUME_DRIFT_TOLERANCE
        ):
            extra.append("volume_drift")
        if extra:
            out.at[i, "flags"] = flags.join([out.at[i, "flags"], *extra])


def per_recording_table(
    frames_df: pd.DataFrame,
    row: Callable[[str, float, pd.DataFrame, Experiment], dict],
    columns: Sequence[str],
    *,
    experiment: Experiment,
) -> pd.DataFrame:
    """One ``row(recording, rpm, frames, experiment)`` per recording of ``frames_df`` (a bead's
    or a drop's per-rpm row), as a table of ``columns`` sorted by rpm then recording."""
    rows = [
        row(name, rpm, grp, experiment)
        for (name, rpm), grp in frames_df.groupby(["recording", "rpm"], sort=False)
    ]
    out = pd.DataFrame(rows, columns=columns)
    if out.empty:
        return out
    return out.sort_values(["rpm", "recording"], ignore_index=True)


def aggregate_recordings(frames_df: pd.DataFrame, *, experiment: Experiment) -> pd.DataFrame:
    """One row per recording from the steady, usable frames, with the quality flags.

    Parameters
    ----------
    frames_df : DataFrame
        Per-frame rows of one bead's recordings
        (:data:`~sdt_pipeline.measure.frame.FRAME_COLUMNS`), e.g. the concatenated outputs of
        :func:`~sdt_pipeline.measure.recording.analyze_recording`.
    experiment : Experiment, keyword-only

    Returns
    -------
    DataFrame
        Columns :data:`RPM_COLUMNS`, sorted by rpm. ``aspect_ratio`` is the median over the
        steady frames and ``aspect_ratio_err`` its standard error (``sqrt(π/2) σ/√n``; with
        fewer than ``MIN_FRAMES`` steady frames, at least that of the pooled scatter, see the
        module docstring).
    """
    out = per_recording_table(frames_df, _rpm_row, RPM_COLUMNS, experiment=experiment)
    if out.empty:
        return out
    _pool_and_settle(out, frames_df)
    _add_bead_flags(out, bead_R0(out, experiment=experiment))
    return out
