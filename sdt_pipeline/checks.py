"""Consistency checks of a sample's settings against what its images measure.

On correct settings the pipeline is accurate to a fraction of a per cent; with a wrong setting
it would return a confident wrong number. The images can tell several settings wrong: each
check below compares a setting with what the images measure and returns :class:`Finding`
records whose message names the settings keys that could be wrong and the two values that
disagree, in one line. :func:`check_bead` runs them all. A ``failure`` means the bead's G0 and Γ
cannot be trusted (its result should not be reported as fitted); a ``warning`` means they may
be off and the user should look.

========================  =======================================================  ========
check                     what disagrees                                           severity
========================  =======================================================  ========
``long_axis``             an aspect ratio below 1 (beyond its error): the bead is  failure
                          shorter along ``[optics] axis`` than across it. Falling  (warning
                          with ω: the axis setting is across the bead; rising:     within
                          ``refractive_index`` too small (or images not            1 %)
                          magnified). The shape checks below are then skipped.
``walls``                 the capillary walls' apparent separation against         failure
                          ``refractive_index × capillary_diameter_mm /             beyond
                          pixel_size_um`` (names the value of each that would      10 %,
                          fit); without ``capillary_diameter_mm``, an inner        warning
                          diameter no SDT capillary has (warning)                  beyond 2 %
``R0``                    ``[sample] R0_um`` against the R0 of the bead's volume   failure
                          (median over the speeds; good to ~0.1 %), beyond 3 σ of  beyond
                          both                                                     10 %,
                                                                                   warning
                                                                                   beyond 2 %
``bead_size``             the R0 measured outside what an SDT holds, or the bead   failure
                          wider than ``capillary_diameter_mm`` (a wrong
                          ``pixel_size_um``); skipped when ``walls`` failed
``duplicate_rpm``         two recordings at one rpm: their shapes disagree (one    failure;
                          rpm is wrong) / agree (a repeated measurement)           warning
``rising``                a speed less elongated than the slower one before it,    warning
                          beyond their errors (d must rise with ω)
========================  =======================================================  ========

Not a check of the settings, and not a warning (the speed keeps its remaining frames and
its error bar; ``few_frames`` says when too few are left): :func:`frame_losses` gives one
line per recording that lost frames (unreadable, another size, a truncated video), naming
the files, for the log and the report.

What the images cannot tell: a wrong ``refractive_index`` when neither the walls with
``capillary_diameter_mm`` nor ``R0_um`` are there to compare with, unless a speed is slow
enough for the bead to be nearly round (then ``long_axis``); a ``pixel_size_um`` wrong by a
plausible factor without walls or ``R0_um``; a wrong density. Where a fit lies outside the
model's range is the fit's to say (its warnings).

A liquid drop gets the checks that apply (:func:`check_drop`, :data:`DROP_CHECKS`): the
walls (:mod:`sdt_pipeline.wall_check`, shared), ``long_axis``, ``duplicate_rpm``, ``rising``.

Thresholds are the module's constants, each with the reason for its value.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from sdt_pipeline import flags
from sdt_pipeline.config import Experiment
from sdt_pipeline.findings import Finding, Severity
from sdt_pipeline.measure import ASPECT_RATIO_REL_ACCURACY, BeadR0, bead_R0
from sdt_pipeline.recordings import rpm_source
from sdt_pipeline.wall_check import check_walls, pixel_size_unchecked

__all__ = [
    "CHECKS",
    "DROP_CHECKS",
    "Finding",
    "check_R0",
    "check_bead",
    "check_bead_size",
    "check_drop",
    "check_duplicate_rpm",
    "check_long_axis",
    "check_rising",
    "check_walls",
    "frame_losses",
    "frame_outliers",
]

#: Differences are significant beyond this many standard deviations (3 σ: one false alarm in
#: ~400 comparisons of correct data, while wrong settings are off by tens of σ).
NSIGMA = 3.0
#: ``[sample] R0_um`` may differ from the volume's R0 by this fraction before a warning (the
#: volume's R0 is good to ~0.1 %; an independent measurement, swelling: ~1 %), and by this
#: fraction before a failure (10 % in R0 is 20 % in G0 and 30 % in Γ: a wrong number).
R0_WARN_REL, R0_FAIL_REL = 0.02, 0.10
#: Accuracy of the R0 from the bead's volume on renders with known truth (README: 0.05 %;
#: doubled for real images).
VOLUME_R0_REL_ACCURACY = 1e-3
#: Radii (µm) of beads a spinning drop tensiometer can hold (capillaries of ~1-10 mm): outside,
#: the pixel size is wrong, not the bead.
R0_PLAUSIBLE_UM = (20.0, 5000.0)
#: An aspect ratio below ``1 −`` this is flagged: a warning beyond the measurement's noise at
#: d ≈ 1 (0.2 %, four times its accuracy), a failure beyond 1 % (no measurement error does that).
BELOW_ONE_WARN, BELOW_ONE_FAIL = 0.002, 0.01
#: Two recordings at one rpm disagree when their d differ by this fraction and NSIGMA: a typo
#: in an rpm (9000 for 9500) moves d by ~5 %, a repeated measurement by its noise.
DUPLICATE_REL = 0.01


def _finite(rpm_df: pd.DataFrame) -> pd.DataFrame:
    """The speeds with a measured aspect ratio, sorted by ω."""
    d = pd.to_numeric(rpm_df["aspect_ratio"], errors="coerce")
    return rpm_df[np.isfinite(d.to_numpy(float))].sort_values(["omega_rad_s", "recording"])


def _sigma_d(row: pd.Series) -> float:
    """1 σ of a speed's aspect ratio: its error bar and the measurement's accuracy."""
    err = float(row["aspect_ratio_err"]) if np.isfinite(row["aspect_ratio_err"]) else 0.0
    return float(np.hypot(err, ASPECT_RATIO_REL_ACCURACY * float(row["aspect_ratio"])))


def _label(row: pd.Series) -> str:
    return f"{row['recording']} ({row['rpm']:g} rpm)"


def check_long_axis(rpm_df: pd.DataFrame, experiment: Experiment) -> list[Finding]:
    """Aspect ratios below 1: ``[optics] axis`` across the bead, or ``refractive_index`` too small.

    Parameters
    ----------
    rpm_df : DataFrame
        The per-rpm table (``aspect_ratio``, ``aspect_ratio_err``, ``rpm``, ``omega_rad_s``,
        ``recording``).
    experiment : Experiment

    Returns
    -------
    list[Finding]
        At most one: ``failure`` when some d is below ``1 − BELOW_ONE_FAIL`` beyond its errors,
        ``warning`` below ``1 − BELOW_ONE_WARN``.
    """
    rows = _finite(rpm_df)
    if rows.empty:
        return []
    d = rows["aspect_ratio"].to_numpy(float)
    sigma = np.array([_sigma_d(r) for _, r in rows.iterrows()])
    fail = d < 1.0 - np.maximum(BELOW_ONE_FAIL, NSIGMA * sigma)
    warn = d < 1.0 - np.maximum(BELOW_ONE_WARN, NSIGMA * sigma)
    if not warn.any():
        return []
    optics = experiment.optics
    low, high = rows.iloc[0], rows.iloc[-1]
    falling = len(rows) > 1 and high["aspect_ratio"] < low["aspect_ratio"] - NSIGMA * np.hypot(
        _sigma_d(low), _sigma_d(high)
    )
    severity: Severity = "failure" if fail.any() else "warning"
    if falling:
        other = {"horizontal": "vertical", "vertical": "horizontal"}.get(optics.axis)
        advice = f"set it to '{other}' (or 'auto')" if other else "set it explicitly"
        message = (
            f"[optics] axis = '{optics.axis}' runs across the sample: its aspect ratio falls from "
            f"{low['aspect_ratio']:.3g} at {low['rpm']:g} rpm to {high['aspect_ratio']:.3g} at "
            f"{high['rpm']:g} rpm, below 1, while a spinning bead or drop lengthens along the "
            f"capillary; {advice}"
        )
        return [Finding("long_axis", severity, message, ("optics.axis",))]
    worst = rows.iloc[int(np.argmin(d))]
    needed = optics.refractive_index / float(worst["aspect_ratio"])
    message = (
        f"aspect ratio {worst['aspect_ratio']:.4g} < 1 at {_label(worst)}: a spinning bead or drop "
        f"is never shorter along the capillary than across it; the width is divided by [optics] "
        f"refractive_index = {optics.refractive_index:g}, which would have to be at least "
        f"{needed:.3g} (Fomblin Y: 1.299), or [optics] axis = '{optics.axis}' is wrong"
    )
    return [Finding("long_axis", severity, message, ("optics.refractive_index", "optics.axis"))]


def _measured_R0(rpm_df: pd.DataFrame, experiment: Experiment) -> BeadR0:
    """The bead's R0 from its volume, whatever ``[sample] R0_um`` says."""
    sample = dataclasses.replace(experiment.sample, R0_um=None, R0_err_um=None)
    return bead_R0(rpm_df, experiment=dataclasses.replace(experiment, sample=sample))


def check_R0(rpm_df: pd.DataFrame, experiment: Experiment) -> list[Finding]:
    """``[sample] R0_um`` against the R0 of the bead's volume at every speed.

    Returns
    -------
    list[Finding]
        At most one; nothing when ``R0_um`` is not given.
    """
    sample, optics = experiment.sample, experiment.optics
    if sample.R0_um is None or rpm_df.empty:
        return []
    measured = _measured_R0(rpm_df, experiment)
    if not np.isfinite(measured.R0_um):
        return []
    given = sample.R0_um
    errors = [
        sample.R0_err_um or 0.0,
        measured.R0_err_um if np.isfinite(measured.R0_err_um) else 0.0,
        VOLUME_R0_REL_ACCURACY * measured.R0_um,
    ]
    rel = given / measured.R0_um - 1.0
    if abs(rel) <= R0_WARN_REL or abs(given - measured.R0_um) <= NSIGMA * np.hypot.reduce(errors):
        return []
    severity: Severity = "failure" if abs(rel) > R0_FAIL_REL else "warning"
    r0 = pd.to_numeric(rpm_df["R0_um"], errors="coerce").to_numpy(float)
    r0 = r0[np.isfinite(r0)]
    ratio = given / measured.R0_um
    hint = " (the diameter for the radius?)" if abs(ratio - 2.0) < 0.05 else ""
    message = (
        f"[sample] R0_um = {given:g} µm but the bead's volume gives R0 = {measured.R0_um:.1f} µm "
        f"({r0.min():.1f}-{r0.max():.1f} over {r0.size} speeds), {ratio:.3g}×{hint}: check "
        f"R0_um, or [optics] pixel_size_um = {optics.pixel_size_um:g} and refractive_index = "
        f"{optics.refractive_index:g} (the measured R0 scales as pixel_size_um / "
        "refractive_index^(2/3))"
    )
    keys = ("sample.R0_um", "optics.pixel_size_um", "optics.refractive_index")
    return [Finding("R0", severity, message, keys)]


def check_bead_size(rpm_df: pd.DataFrame, experiment: Experiment, r0: BeadR0) -> list[Finding]:
    """A bead no SDT holds: R0 from the images out of :data:`R0_PLAUSIBLE_UM`, or wider than
    the capillary.

    ``r0`` is the bead's R0 as the fit uses it (the images' when it comes from the volume).
    """
    optics, sample = experiment.optics, experiment.sample
    out = []
    if r0.source == "volume":
        measured = r0.R0_um
    else:
        measured = _measured_R0(rpm_df, experiment).R0_um if not rpm_df.empty else np.nan
    lo, hi = R0_PLAUSIBLE_UM
    if np.isfinite(measured) and not lo <= measured <= hi:
        out.append(
            Finding(
                "bead_size",
                "failure",
                f"the bead's radius from the images is {measured:.4g} µm with [optics] "
                f"pixel_size_um = {optics.pixel_size_um:g} µm, outside the {lo:g}-{hi:g} µm of "
                "beads in a spinning drop tensiometer: pixel_size_um (the object-side size of a "
                "pixel, in µm) is probably wrong",
                ("optics.pixel_size_um",),
            )
        )
    rows = _finite(rpm_df)
    if sample.capillary_diameter_mm is not None and not rows.empty:
        widest = rows.iloc[int(np.nanargmax(rows["d_min_um"].to_numpy(float)))]
        if widest["d_min_um"] > sample.capillary_diameter_mm * 1e3:
            out.append(
                Finding(
                    "bead_size",
                    "failure",
                    f"the bead is {widest['d_min_um'] / 1e3:.3g} mm wide at {_label(widest)} in "
                    f"a capillary of [sample] capillary_diameter_mm = "
                    f"{sample.capillary_diameter_mm:g} mm: [optics] pixel_size_um = "
                    f"{optics.pixel_size_um:g} or refractive_index = "
                    f"{optics.refractive_index:g} is wrong, or capillary_diameter_mm",
                    (
                        "optics.pixel_size_um",
                        "optics.refractive_index",
                        "sample.capillary_diameter_mm",
                    ),
                )
            )
    return out


def check_duplicate_rpm(rpm_df: pd.DataFrame, experiment: Experiment) -> list[Finding]:
    """Recordings claiming one rpm: a failure when their shapes disagree, else a warning."""
    out = []
    rows = _finite(rpm_df)
    for rpm, group in rows.groupby("rpm", sort=True):
        if len(group) < 2:
            continue
        group = group.sort_values("aspect_ratio")
        a, b = group.iloc[0], group.iloc[-1]
        names = ", ".join(
            f"{r['recording']} (from {rpm_source(str(r['recording']), experiment)})"
            for _, r in group.iterrows()
        )
        diff = float(b["aspect_ratio"] - a["aspect_ratio"])
        sigma = float(np.hypot(_sigma_d(a), _sigma_d(b)))
        shapes = f"d = {a['aspect_ratio']:.4f} ({a['recording']}) and {b['aspect_ratio']:.4f}"
        shapes += f" ({b['recording']})"
        if diff > NSIGMA * sigma and diff > DUPLICATE_REL * float(a["aspect_ratio"]):
            message = (
                f"{len(group)} recordings claim {rpm:g} rpm: {names}, but their shapes differ "
                f"({shapes}, {diff / sigma:.0f} σ apart): one rpm is wrong; correct it in "
                "[videos] or in the file name"
            )
            out.append(Finding("duplicate_rpm", "failure", message, ("videos",)))
        else:
            message = (
                f"{len(group)} recordings claim {rpm:g} rpm: {names}; their shapes agree "
                f"({shapes}), so they are fitted as repeated measurements of one speed"
            )
            out.append(Finding("duplicate_rpm", "warning", message, ("videos",)))
    return out


def check_rising(rpm_df: pd.DataFrame, experiment: Experiment) -> list[Finding]:
    """A speed less elongated than the slower speed before it, beyond their errors."""
    rows = _finite(rpm_df)
    keep = [not flags.excluded(cell) for cell in rows["flags"]]
    rows = rows[np.asarray(keep, dtype=bool)] if len(rows) else rows
    out = []
    previous = None
    for _, row in rows.iterrows():
        if previous is not None and row["rpm"] > previous["rpm"]:
            drop = float(previous["aspect_ratio"] - row["aspect_ratio"])
            sigma = float(np.hypot(_sigma_d(previous), _sigma_d(row)))
            if drop > NSIGMA * sigma:
                src_a = rpm_source(str(previous["recording"]), experiment)
                src_b = rpm_source(str(row["recording"]), experiment)
                message = (
                    f"{_label(row)} is less elongated than {_label(previous)}: d = "
                    f"{row['aspect_ratio']:.4f} against {previous['aspect_ratio']:.4f} "
                    f"({drop / sigma:.0f} σ), while d rises with ω; one of the rpm values may be "
                    f"wrong ({row['recording']}: from {src_b}; {previous['recording']}: from "
                    f"{src_a}), or a shape was not steady"
                )
                out.append(Finding("rising", "warning", message, ("videos",)))
        if previous is None or row["rpm"] > previous["rpm"]:
            previous = row
    return out


def frame_losses(frames_df: pd.DataFrame) -> list[str]:
    """One line per recording that lost frames, naming the first file or frame lost.

    Parameters
    ----------
    frames_df : DataFrame
        The frame table (``recording``, the flags ``unreadable`` and ``missing``,
        ``read_error``).

    Returns
    -------
    list[str]
        E.g. ``"B1_9000rpm: 1 frame(s) dropped (.../frame_0003.png: cannot be read as an image
        (libpng error: Read Error)); the other frames are used"``.
    """
    if "read_error" not in frames_df or not any(f in frames_df for f in flags.LOST_FRAME_FLAGS):
        return []
    out = []
    for name, grp in frames_df.groupby("recording", sort=False):
        unreadable = grp[grp["unreadable"].astype(bool)] if "unreadable" in grp else grp[:0]
        missing = grp[grp["missing"].astype(bool)] if "missing" in grp else grp[:0]
        parts = []
        if len(unreadable):
            first = str(unreadable["read_error"].iloc[0])
            more = f"; and {len(unreadable) - 1} more" if len(unreadable) > 1 else ""
            parts.append(f"{len(unreadable)} frame(s) dropped ({first}{more})")
        if len(missing):
            parts.append(
                f"truncated: {len(missing)} of the {len(grp)} frames its header announces are "
                f"missing ({missing['read_error'].iloc[0]})"
            )
        if parts:
            out.append(f"{name}: {'; '.join(parts)}; the other frames are used")
    return out


def frame_outliers(frames_df: pd.DataFrame) -> list[str]:
    """One line per recording with ``outlier`` frames, naming them and how far they are.

    E.g. ``"B1_9000rpm: frame 3 is an outlier (d = 2.321 against 2.861 of the other steady
    frames): not used"``.
    """
    if "outlier" not in frames_df or not frames_df["outlier"].astype(bool).any():
        return []
    out = []
    for name, grp in frames_df.groupby("recording", sort=False):
        odd = grp[grp["outlier"].astype(bool)]
        if odd.empty:
            continue
        rest = grp[grp["steady"].astype(bool) & grp["usable"].astype(bool)]["aspect_ratio"]
        ref = f" against {float(rest.median()):.4g} of the other steady frames" if len(rest) else ""
        which = ", ".join(
            f"{int(r['frame'])} (d = {r['aspect_ratio']:.4g})" for _, r in odd.iterrows()
        )
        out.append(
            f"{name}: frame(s) {which} far from the rest of the speed{ref}: outlier, not used "
            "(a frame from another speed, or a bad shape?)"
        )
    return out


#: The checks :func:`check_drop` runs on a liquid drop: those of a bead that apply (a drop
#: has no ``R0_um`` to compare, and its size is the Young–Laplace fit's).
DROP_CHECKS = ("long_axis", "walls", "duplicate_rpm", "rising")


def check_drop(
    frames_df: pd.DataFrame, rpm_df: pd.DataFrame, experiment: Experiment
) -> list[Finding]:
    """Every check of a bead that applies to a liquid drop (:data:`DROP_CHECKS`), by the same
    rules: the walls against ``n × D / pixel_size_um``, a wrong axis or index from L/D < 1, two
    recordings claiming one rpm, a speed less elongated than a slower one.

    Parameters
    ----------
    frames_df, rpm_df : DataFrame
        The drop's frame table and per-rpm table (``aspect_ratio``, ``aspect_ratio_err``,
        ``rpm``, ``omega_rad_s``, ``recording``, ``flags``).
    experiment : Experiment

    Returns
    -------
    list[Finding]
        Failures first, then warnings and notes (without ``capillary_diameter_mm``, that the
        pixel size went unchecked: :func:`~sdt_pipeline.wall_check.pixel_size_unchecked`).
    """
    findings = check_long_axis(rpm_df, experiment)
    findings += check_walls(frames_df, experiment)
    if not any(f.severity == "failure" for f in findings):
        findings += check_rising(rpm_df, experiment)
    findings += check_duplicate_rpm(rpm_df, experiment)
    findings += pixel_size_unchecked(experiment)
    return sorted(findings, key=lambda f: f.severity != "failure")


#: The checks :func:`check_bead` runs, by name, with their severity (see the module docstring).
CHECKS: dict[str, str] = {
    "long_axis": "failure (warning within 1 %)",
    "walls": "failure beyond 10 %, warning beyond 2 %",
    "R0": "failure beyond 10 %, warning beyond 2 %",
    "bead_size": "failure",
    "duplicate_rpm": "failure when the shapes disagree, else warning",
    "rising": "warning",
}


def check_bead(
    frames_df: pd.DataFrame, rpm_df: pd.DataFrame, experiment: Experiment, r0: BeadR0
) -> list[Finding]:
    """Every check of a bead's settings against its images (see the module docstring).

    Parameters
    ----------
    frames_df : DataFrame
        The bead's frame table (``frames.csv``).
    rpm_df : DataFrame
        Its per-rpm table (``measurements.csv``).
    experiment : Experiment
        Its settings.
    r0 : BeadR0
        The R0 the fit uses (:func:`sdt_pipeline.measure.bead_R0`).

    Returns
    -------
    list[Finding]
        Failures first, then warnings; empty when the settings and the images agree.
    """
    findings = check_long_axis(rpm_df, experiment)
    axis_failed = bool(findings) and findings[0].severity == "failure"
    walls = check_walls(frames_df, experiment)
    findings += walls
    walls_failed = any(f.severity == "failure" for f in walls)
    # A wrong axis makes every shape wrong, a wrong pixel size or index every size: the
    # checks on shapes and sizes would say the same again, in other words.
    if not axis_failed:
        if not walls_failed:
            findings += check_R0(rpm_df, experiment)
            findings += check_bead_size(rpm_df, experiment, r0)
        findings += check_rising(rpm_df, experiment)
    findings += check_duplicate_rpm(rpm_df, experiment)
    return sorted(findings, key=lambda f: f.severity != "failure")
