"""Checks of a liquid drop's Γ across rotation speeds: is it independent of ω, and if not, why.

At equilibrium the interfacial tension of a liquid drop is a property of the liquid pair, so the
per-rpm values must agree. A trend with ω means that something in the measurement or the
sample is not what the analysis assumes. The candidates leave different fingerprints:

- **pixel size** (all lengths scale by ``s``): Γ ∝ ω² × length³ at fixed L/D, so Γ scales by
  ``s³`` at every rpm. It biases Γ but causes *no* trend (calibrate it with a liquid pair of
  known Γ).
- **rpm scale** (a tachometer calibration error): Γ ∝ ω², the same factor at every rpm, *no*
  trend.
- **refractive index n** (across-axis lengths are divided by ``n``): a wrong ``n`` changes the
  true D, so ``Γ ∝ D³ f(L/D)`` moves by ``d ln Γ / d ln n = -3 + g(L/D)`` with
  ``g = d ln f / d ln(L/D)``, which differs between short and long drops: a trend in L/D.
  :func:`~sdt_pipeline.drop.index_error.refractive_index_hypothesis` fits the one ``n`` error
  that would explain the points.
- **no equilibrium** (the tension still relaxing: surfactant adsorption, mass transfer): Γ
  follows the *time* of the recordings, not ω; see :func:`trend_test` against the recordings'
  times and the per-recording ``not_equilibrated`` flags.
- **elastic skin** (a rigid or viscoelastic interfacial film): the contour is not a
  Young–Laplace shape, so the full-contour Γ and the corrected Vonnegut Γ (from L and D only)
  disagree, increasingly with deformation (:func:`shape_consistency`).

Each check returns a :class:`Check` (name, status ``"ok"``, ``"warning"`` or ``"n/a"``, and a
sentence for the report).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from sdt_pipeline.drop.index_error import IndexHypothesis, index_sensitivity
from sdt_pipeline.drop.stats import (
    TREND_MIN_REL,
    TREND_P_VALUE,
    TrendTest,
    trend_test,
)

__all__ = [
    "SCALE_CHECKS",
    "SHAPE_CONSISTENCY_REL",
    "TREND_MIN_REL",
    "TREND_P_VALUE",
    "Check",
    "DropEvidence",
    "TrendTest",
    "drop_checks",
    "shape_consistency",
    "trend_test",
]

#: The full-contour Γ and the corrected Vonnegut Γ of a Young–Laplace shape agree; beyond this
#: relative difference (median over the frames of a speed) the contour is not one.
SHAPE_CONSISTENCY_REL = 0.01


@dataclass(frozen=True)
class Check:
    """One check of the drop's result, for fit.json and the report.

    Attributes
    ----------
    name : str
        Short name (``"omega_trend"``, ``"time_trend"``, ``"refractive_index"``...).
    status : {"ok", "warning", "n/a"}
        ``"warning"``: the check points at a problem; ``"n/a"``: it could not be made.
    text : str
        One or two sentences saying what was tested, what was found and what it means.
    """

    name: str
    status: str
    text: str

    def to_dict(self) -> dict[str, str]:
        """``{"name", "status", "text"}``."""
        return {"name": self.name, "status": self.status, "text": self.text}


def shape_consistency(
    gamma_contour: Sequence[float] | np.ndarray, gamma_corrected_vonnegut: Sequence[float]
) -> np.ndarray:
    """Per point, ``Γ_contour / Γ_corrected Vonnegut − 1`` (0 for a Young–Laplace shape).

    The full-contour fit uses the whole outline, the corrected Vonnegut value only L and D:
    both are exact for a Young–Laplace drop, so a difference beyond
    :data:`SHAPE_CONSISTENCY_REL` says the outline is not one (an elastic or viscous skin, a
    drop not at rest, a bad edge).
    """
    a = np.asarray(gamma_contour, dtype=float)
    b = np.asarray(gamma_corrected_vonnegut, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return a / b - 1.0


@dataclass(frozen=True)
class DropEvidence:
    """What :func:`drop_checks` judges: the tests on the points used for the drop's Γ.

    Attributes
    ----------
    omega_trend : TrendTest
        Γ against ω.
    constancy_p : float
        Upper-tail probability of the points' χ² about their weighted mean (nan without
        error bars or with one point): small when they disagree beyond their bars.
    time_trend : TrendTest or None
        Γ against the recordings' times (None when they are not known).
    omega_time_correlation : float
        Correlation coefficient of ω and time over the points (nan when unknown).
    index : IndexHypothesis
        The refractive-index error that would explain the points.
    shape_rel : ndarray
        Per point, :func:`shape_consistency` (nan where the contour fit fell back).
    aspect_ratio : ndarray
        Per point, L/D.
    volume_spread_rel : float
        ``(max − min) / median`` of the volume-equivalent radius over the points.
    not_equilibrated : tuple of str
        Recordings left out because Γ never reached a plateau.
    refractive_index : float
        The index used.
    wall_ratio : float
        The capillary walls' separation over ``n × D / pixel_size_um`` (nan when the walls were
        not seen or the diameter not given): :mod:`sdt_pipeline.wall_check`.
    walls_agree : bool
        Whether that ratio is within the walls check's tolerance (the walls confirm ``n``, the
        pixel size and the diameter together).
    edge_rel : ndarray
        Per point, the edge position's relative systematic error of Γ (empty: not known).
    """

    omega_trend: TrendTest
    constancy_p: float
    time_trend: TrendTest | None
    omega_time_correlation: float
    index: IndexHypothesis
    shape_rel: np.ndarray
    aspect_ratio: np.ndarray
    volume_spread_rel: float
    not_equilibrated: tuple[str, ...]
    refractive_index: float
    wall_ratio: float = math.nan
    walls_agree: bool = False
    edge_rel: np.ndarray = field(default_factory=lambda: np.empty(0))

    @property
    def inconsistent(self) -> bool:
        """Γ depends on the speed: a significant slope in ω, or a scatter beyond the bars."""
        return self.omega_trend.significant or self.constancy_p < TREND_P_VALUE


#: Beyond this |correlation| of ω and time the two cannot be told apart.
CONFOUNDED_CORRELATION = 0.9
#: Sensitivity spreads d ln Γ / d ln n below this: an index error makes no visible trend.
INDEX_SPREAD_MIN = 0.05
#: Index errors beyond this fraction are not a plausible explanation.
INDEX_PLAUSIBLE_REL = 0.05
#: The edge's systematic explains an index pattern up to this many times its largest part.
EDGE_EXPLAINS_SIGMA = 2.5
#: Relative spread of the volume-equivalent radius above which the drop's volume drifted.
VOLUME_SPREAD_REL = 0.01


def _omega_check(ev: DropEvidence) -> Check:
    t = ev.omega_trend
    if not math.isfinite(t.p_value):
        return Check("omega_trend", "n/a", f"Γ against ω needs 3 speeds or more ({t.n_points}).")
    found = (
        f"Γ changes by {100 * t.rel_change:+.2f} % across the speeds (slope p = {t.p_value:.2g})"
    )
    causes = (
        "A liquid drop at equilibrium has one Γ: no equilibrium, an elastic skin or a wrong "
        "refractive index can cause this; the checks below say which fits."
    )
    if t.significant:
        return Check("omega_trend", "warning", f"{found}. {causes}")
    if ev.constancy_p < TREND_P_VALUE:
        return Check(
            "omega_trend",
            "warning",
            f"The speeds' Γ disagree beyond their error bars (χ² p = {ev.constancy_p:.2g}), "
            f"though not along a straight line in ω ({found}). {causes}",
        )
    return Check("omega_trend", "ok", f"{found}: no trend, Γ does not depend on ω.")


def _equilibrium_check(ev: DropEvidence) -> Check:
    parts, status = [], "ok"
    if ev.not_equilibrated:
        status = "warning"
        parts.append(
            f"No equilibrium in {', '.join(ev.not_equilibrated)} (left out): Γ never reached "
            "a plateau (the tension still relaxing: dynamic tension) or, in a run's segment, "
            "the shape did not settle after the step; wait longer at each speed."
        )
    t = ev.time_trend
    if t is None:
        parts.append("Γ against the time of the recordings: their times are unknown.")
        if not ev.not_equilibrated:
            status = "n/a"
    elif not math.isfinite(t.p_value):
        parts.append(f"Γ against the time of the recordings needs 3 speeds or more ({t.n_points}).")
        if not ev.not_equilibrated:
            status = "n/a"
    elif t.significant:
        status = "warning"
        parts.append(
            f"Γ follows the time of the recordings ({100 * t.rel_change:+.2f} % over their "
            f"time span; p = {t.p_value:.2g}): the interface was not at equilibrium."
        )
    else:
        parts.append(f"No trend with the time of the recordings (p = {t.p_value:.2g}).")
    if abs(ev.omega_time_correlation) > CONFOUNDED_CORRELATION:
        if ev.inconsistent:
            status = "warning"
        parts.append(
            "The speeds were recorded in the order of time, so a trend with ω cannot be told "
            "from one with time: record them in a shuffled order to tell."
        )
    return Check("equilibrium", status, " ".join(parts))


def _walls_index_check(ev: DropEvidence) -> Check | None:
    """The walls' evidence on ``n``, weighed before any shape-based hypothesis (None: no walls)."""
    r = ev.wall_ratio
    if not math.isfinite(r):
        return None
    found = f"the capillary walls are {r:.4g}× n × D / pixel_size_um"
    if ev.walls_agree:
        return Check(
            "refractive_index",
            "ok",
            f"Confirmed by the walls: {found}, so n = {ev.refractive_index:.4g} (with the pixel "
            "size and the diameter) is not the cause of a trend.",
        )
    return Check(
        "refractive_index",
        "warning",
        f"The walls disagree: {found}; n = {ev.refractive_index * r:.4g} would fit them (or "
        "the pixel size, or the capillary diameter, is wrong): see the walls check.",
    )


def _index_check(ev: DropEvidence) -> Check:
    if (walls := _walls_index_check(ev)) is not None:
        return walls
    h, trend = ev.index, ev.inconsistent
    s_text = f"d ln Γ/d ln n varies by {h.sensitivity_spread:.2g} across these L/D"
    if not math.isfinite(h.sensitivity_spread) or ev.aspect_ratio.size < 3:
        return Check("refractive_index", "n/a", "Too few speeds to test the refractive index.")
    if not trend:
        return Check(
            "refractive_index",
            "ok",
            f"Nothing to explain ({s_text}); an error of n still scales Γ (about -3 times "
            "it): it is in the systematic error.",
        )
    if h.sensitivity_spread < INDEX_SPREAD_MIN:
        return Check(
            "refractive_index",
            "ok",
            f"Not the cause: the drops are long ({s_text}), so a wrong n scales Γ without a trend.",
        )
    eps = f"an index {100 * h.rel_error:+.1f} ± {100 * h.rel_error_err:.1f} % off"
    if h.p_value >= TREND_P_VALUE and abs(h.rel_error) <= INDEX_PLAUSIBLE_REL:
        if edge := _edge_explains(ev, eps):
            return edge
        return Check(
            "refractive_index",
            "warning",
            f"Fits: {eps} (n = {h.n_suggested:.4g} instead of {ev.refractive_index:.4g}) "
            f"explains the points (p = {h.p_value:.2g}). Check n of the outer fluid at the "
            "temperature of the measurement.",
        )
    why = "implausibly large" if abs(h.rel_error) > INDEX_PLAUSIBLE_REL else "a poor fit"
    return Check(
        "refractive_index",
        "ok",
        f"Unlikely: the best index error ({eps}, p = {h.p_value:.2g}) is {why}.",
    )


def _edge_explains(ev: DropEvidence, eps: str) -> Check | None:
    """Weighed before an index is suggested: the edge position's systematic, when it could make
    the pattern the index fit finds (the Γ change across the speeds that the index error would
    cause, at most :data:`EDGE_EXPLAINS_SIGMA` times the largest edge part), else None."""
    edge = ev.edge_rel[np.isfinite(ev.edge_rel)] if ev.edge_rel.size else ev.edge_rel
    s = index_sensitivity(ev.aspect_ratio)
    pattern = abs(ev.index.rel_error) * float(np.ptp(s))
    if edge.size == 0 or not pattern <= EDGE_EXPLAINS_SIGMA * float(np.max(edge)):
        return None
    return Check(
        "refractive_index",
        "ok",
        f"Not evidence for n: {eps} would explain the points, but so would the edge's position "
        f"within its systematic error (the pattern is {100 * pattern:.2g} % of Γ across the "
        f"speeds, the edge's part up to {100 * float(np.max(edge)):.2g} % at these L/D). Keep n "
        "unless the walls or a liquid of known Γ say otherwise.",
    )


def _shape_check(ev: DropEvidence) -> Check:
    rel = ev.shape_rel
    ok = np.isfinite(rel)
    if not ok.any():
        return Check(
            "shape",
            "n/a",
            "No full-contour fit to compare with L and D (long drops: corrected Vonnegut).",
        )
    worst = int(np.nanargmax(np.abs(np.where(ok, rel, np.nan))))
    found = (
        f"the full-contour Γ and the corrected Vonnegut Γ (L and D only) differ by up to "
        f"{100 * rel[worst]:+.2f} % (L/D = {ev.aspect_ratio[worst]:.3g})"
    )
    if abs(rel[worst]) > SHAPE_CONSISTENCY_REL:
        return Check(
            "shape",
            "warning",
            f"Not a Young–Laplace outline: {found}. An elastic or viscous skin on the "
            "interface, or a drop not at rest, deforms it so.",
        )
    return Check("shape", "ok", f"Young–Laplace outlines: {found}.")


def _volume_check(ev: DropEvidence) -> Check:
    spread = ev.volume_spread_rel
    if not math.isfinite(spread):
        return Check("volume", "n/a", "The drop's volume was not measured at two speeds.")
    text = f"the volume-equivalent radius varies by {100 * spread:.2g} % across the speeds"
    if spread > VOLUME_SPREAD_REL:
        return Check(
            "volume",
            "warning",
            f"The drop's volume changed: {text} (dissolution, evaporation, or satellite "
            "drops lost).",
        )
    return Check("volume", "ok", f"Volume conserved: {text}.")


#: What the data cannot show, stated once (scales of Γ, propagated as systematic errors).
SCALE_CHECKS = (
    Check(
        "pixel_size",
        "n/a",
        "A pixel-size error s scales every length, so Γ by s³ at every speed: no trend, "
        "invisible here. It is in the systematic error; calibrate it with a liquid of known Γ.",
    ),
    Check(
        "rpm_scale",
        "n/a",
        "A common error of the rotation rate scales Γ by its square at every speed: no trend. "
        "It is in the systematic error.",
    ),
)


def _scale_checks(ev: DropEvidence) -> tuple[Check, ...]:
    """:data:`SCALE_CHECKS`, the pixel size's said by the walls when they were seen."""
    if not math.isfinite(ev.wall_ratio):
        return SCALE_CHECKS
    status = "ok" if ev.walls_agree else "warning"
    verb = "confirm" if ev.walls_agree else "contradict"
    pixel = Check(
        "pixel_size",
        status,
        f"The capillary walls {verb} the pixel size (with n and the diameter): they are "
        f"{ev.wall_ratio:.4g}× n × D / pixel_size_um. A pixel-size error s scales Γ by s³ at "
        "every speed (no trend); what remains of it is in the systematic error.",
    )
    return (pixel, *SCALE_CHECKS[1:])


def drop_checks(ev: DropEvidence) -> tuple[Check, ...]:
    """The checks of a drop's per-rpm Γ, in the order the report lists them.

    Parameters
    ----------
    ev : DropEvidence

    Returns
    -------
    tuple of Check
        ``omega_trend``, ``equilibrium``, ``refractive_index``, ``shape``, ``volume``, then
        :data:`SCALE_CHECKS` (what the data cannot show).
    """
    return (
        _omega_check(ev),
        _equilibrium_check(ev),
        _index_check(ev),
        _shape_check(ev),
        _volume_check(ev),
        *_scale_checks(ev),
    )
