"""The capillary walls against the optics: one check for every sample kind (beads and drops).

The walls' apparent separation is ``refractive_index × capillary_diameter_mm / pixel_size_um``
(the across-axis magnification of the cylinder is ``n``). The frames that search the walls
record the separation of the lines they saw (``wall_lines_separation_px``), also when those do
not match the settings (then the walls are not used for the axis, a frame flagged
``no_axis``): :func:`wall_evidence` takes their median, :func:`check_walls` compares it with
the settings and names the value of each key that would fit. A drop's refractive-index
hypothesis weighs this evidence before any shape-based one
(:mod:`sdt_pipeline.drop.checks`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from sdt_pipeline import flags
from sdt_pipeline.config import Experiment
from sdt_pipeline.findings import Finding, Severity
from sdt_pipeline.measure import WALL_SEARCH_FRAMES
from sdt_pipeline.physics import robust_sigma

__all__ = [
    "CAPILLARY_PLAUSIBLE_MM",
    "PLAUSIBLE_N",
    "WALL_FAIL_REL",
    "WALL_LINES_REL_ACCURACY",
    "WALL_SEEN_FRACTION",
    "WALL_SPREAD_REL",
    "WALL_WARN_REL",
    "WallEvidence",
    "check_walls",
    "pixel_size_unchecked",
    "wall_evidence",
]

#: The walls' separation may differ from ``n D / pixel`` by this fraction before a warning (a
#: capillary's bore is known to ~1 %; the wall lines to a pixel or two in ~900), and by this
#: before a failure (twice the measurement's own acceptance, 5 %: a wrong setting).
WALL_FAIL_REL, WALL_WARN_REL = 0.10, 0.02
#: The wall lines' accuracy (a few px in ~900): a setting 10 % off gives a ratio of 1.10 to
#: within it, which fails (the failure rule is ``|ratio − 1| > WALL_FAIL_REL − this``).
WALL_LINES_REL_ACCURACY = 0.005
#: Wall lines count as seen when at least this fraction of the frames that searched saw them,
#: agreeing to this relative spread (else they may be other lines, and nothing is said).
WALL_SEEN_FRACTION, WALL_SPREAD_REL = 0.5, 0.02
#: Inner diameters (mm) of SDT capillaries; a bore implied by the walls outside is implausible.
CAPILLARY_PLAUSIBLE_MM = (0.5, 12.0)
#: Refractive indices a check may suggest (liquids in an SDT: water 1.33 to Fomblin 1.30, oils
#: up to ~1.6).
PLAUSIBLE_N = (1.0, 1.8)
_KEYS = ("optics.pixel_size_um", "optics.refractive_index", "sample.capillary_diameter_mm")


@dataclass(frozen=True)
class WallEvidence:
    """The wall lines the frames saw, against the settings.

    Attributes
    ----------
    separation_px : float
        Median separation of the lines seen (px).
    expected_px : float
        ``n D / pixel_size_um`` (nan without ``capillary_diameter_mm``).
    used : bool
        Whether any frame used the walls for the axis (they matched the settings within the
        wall finder's acceptance).
    """

    separation_px: float
    expected_px: float
    used: bool

    @property
    def ratio(self) -> float:
        """``separation_px / expected_px`` (nan without a diameter)."""
        return self.separation_px / self.expected_px


def _wall_lines(frames_df: pd.DataFrame) -> float | None:
    """Median separation (px) of the wall lines the frames' own searches saw consistently."""
    if "wall_lines_separation_px" not in frames_df:
        return None
    search = frames_df[frames_df["frame"].to_numpy(int) < WALL_SEARCH_FRAMES]
    lost = search[[f for f in flags.LOST_FRAME_FLAGS if f in search]].any(axis=1)
    search = search[~lost.to_numpy(bool)]
    lines = pd.to_numeric(search["wall_lines_separation_px"], errors="coerce").to_numpy(float)
    lines = lines[np.isfinite(lines)]
    if lines.size == 0 or lines.size < WALL_SEEN_FRACTION * len(search):
        return None
    sep = float(np.median(lines))
    if robust_sigma(lines) > WALL_SPREAD_REL * sep:
        return None
    return sep


def wall_evidence(frames_df: pd.DataFrame, experiment: Experiment) -> WallEvidence | None:
    """The walls the frames saw against ``n × D / pixel_size_um``; None when not seen.

    Parameters
    ----------
    frames_df : DataFrame
        The frame table (``frame``, ``wall_lines_separation_px``, ``wall_separation_px``).
    experiment : Experiment
    """
    sep = _wall_lines(frames_df)
    if sep is None:
        return None
    optics, diameter = experiment.optics, experiment.sample.capillary_diameter_mm
    expected = math.nan
    if diameter is not None:
        expected = optics.refractive_index * diameter * 1e3 / optics.pixel_size_um
    used = bool(np.isfinite(pd.to_numeric(frames_df["wall_separation_px"], errors="coerce")).any())
    return WallEvidence(sep, expected, used)


def _no_diameter(sep: float, experiment: Experiment) -> list[Finding]:
    """Without ``capillary_diameter_mm``: a bore no SDT capillary has (a warning)."""
    px, n = experiment.optics.pixel_size_um, experiment.optics.refractive_index
    bore_mm = sep * px / n / 1e3
    lo, hi = CAPILLARY_PLAUSIBLE_MM
    if lo <= bore_mm <= hi:
        return []
    message = (
        f"the capillary walls are {sep:.1f} px apart: an inner diameter of {bore_mm:.3g} mm "
        f"with [optics] pixel_size_um = {px:g} and refractive_index = {n:g}, outside the "
        f"{lo:g}-{hi:g} mm of SDT capillaries; check pixel_size_um (and give [sample] "
        "capillary_diameter_mm to check the optics against the walls)"
    )
    return [Finding("walls", "warning", message, ("optics.pixel_size_um",))]


def check_walls(frames_df: pd.DataFrame, experiment: Experiment) -> list[Finding]:
    """The capillary walls' apparent separation against ``n × D / pixel_size_um``.

    Parameters
    ----------
    frames_df : DataFrame
        The frame table (``frame``, ``wall_lines_separation_px``, ``wall_separation_px``).
    experiment : Experiment

    Returns
    -------
    list[Finding]
        At most one: a failure beyond :data:`WALL_FAIL_REL`, a warning beyond
        :data:`WALL_WARN_REL`; nothing when the walls were not seen.
    """
    ev = wall_evidence(frames_df, experiment)
    if ev is None:
        return []
    if not math.isfinite(ev.expected_px):
        return _no_diameter(ev.separation_px, experiment)
    optics, diameter = experiment.optics, experiment.sample.capillary_diameter_mm
    px, n, ratio = optics.pixel_size_um, optics.refractive_index, ev.ratio
    if abs(ratio - 1.0) <= WALL_WARN_REL:
        return []
    off = abs(ratio - 1.0)
    severity: Severity = "failure" if off > WALL_FAIL_REL - WALL_LINES_REL_ACCURACY else "warning"
    fits = [f"pixel_size_um = {px / ratio:.4g}"]
    if PLAUSIBLE_N[0] <= n * ratio <= PLAUSIBLE_N[1]:
        fits.append(f"refractive_index = {n * ratio:.4g}")
    fits.append(f"capillary_diameter_mm = {diameter * ratio:.4g}")
    message = (
        f"the capillary walls are {ev.separation_px:.1f} px apart, but [optics] refractive_index "
        f"× [sample] capillary_diameter_mm / [optics] pixel_size_um = {n:g} × {diameter:g} mm / "
        f"{px:g} µm = {ev.expected_px:.1f} px ({ratio:.4g}×): one of them is wrong; the walls "
        f"fit {', or '.join(fits)}" + ("" if ev.used else " (the walls were not used for the axis)")
    )
    short = f"walls {ratio:.3g}× n D / pixel_size_um"
    return [Finding("walls", severity, message, _KEYS, short)]


def pixel_size_unchecked(experiment: Experiment) -> list[Finding]:
    """Without ``capillary_diameter_mm``, a note (severity "info") that nothing checked the pixel
    size: a drop's Γ scales as its cube at every speed, which no trend in the images shows.

    Parameters
    ----------
    experiment : Experiment

    Returns
    -------
    list[Finding]
        One info finding when ``[sample] capillary_diameter_mm`` is not given, else none.
    """
    if experiment.sample.capillary_diameter_mm is not None:
        return []
    message = (
        "pixel size not checked against the capillary walls: give [sample] "
        "capillary_diameter_mm (the walls in view then check pixel_size_um and "
        "refractive_index; a pixel-size error s scales Γ by s³, which the images cannot show)"
    )
    short = "pixel size unchecked (no capillary_diameter_mm)"
    keys = ("sample.capillary_diameter_mm", "optics.pixel_size_um")
    return [Finding("walls", "info", message, keys, short)]
