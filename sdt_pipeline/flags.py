"""Flag words: the one table of them (:data:`FLAGS`), what each means, where it is set and what
it does to a frame, a speed, a bead or a drop.

Flags are stored in the ``flags`` columns of ``frames.csv`` and ``measurements.csv`` as short
words joined by ``;`` (:func:`join`, :func:`split`). Each word is one :class:`Flag` record of
:data:`FLAGS`; every rule about flags is a field of those records, and the tuples and dicts the
rest of the package uses (:data:`FRAME_FLAGS`, :data:`EXCLUDED_FLAGS`, :data:`NEUTRAL_FLAGS`,
...) are derived from the table here. The README's table is written from the same records
(``sdt_pipeline.pipeline.status.flags_markdown``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

__all__ = [
    "ADVICE",
    "BEAD",
    "BOTH",
    "CARRIED_FRAME_FLAGS",
    "DROP",
    "DROP_EXCLUDED_FLAGS",
    "DROP_FRAME_FLAGS",
    "DROP_UNUSABLE_FRAME_FLAGS",
    "EXCLUDED_FLAGS",
    "FLAGS",
    "FRAME_FLAGS",
    "INFORMATIVE_FLAGS",
    "LOST_FRAME_FLAGS",
    "NEUTRAL_FLAGS",
    "R0_EXCLUDED_FLAGS",
    "RPM_FLAGS",
    "SEPARATOR",
    "UNUSABLE_FRAME_FLAGS",
    "Flag",
    "excluded",
    "join",
    "split",
]

SEPARATOR = ";"
#: The sample kinds a flag can concern.
BOTH: tuple[str, ...] = ("bead", "drop")
BEAD: tuple[str, ...] = ("bead",)
DROP: tuple[str, ...] = ("drop",)


@dataclass(frozen=True)
class Flag:
    """One flag word and every rule about it.

    Attributes
    ----------
    word : str
        The word in the ``flags`` cells (and a boolean column of a frame flag's name).
    level : {"frame", "speed"}
        Set on a frame (``frames.csv``) or on a speed (``measurements.csv``).
    meaning : str
        What it says (the README's table).
    kinds : tuple of str
        The sample kinds it is set on: ``("bead", "drop")``, ``("bead",)`` or ``("drop",)``.
    excludes_frame : tuple of str
        The kinds whose frame carrying it gives no shape (it enters no per-rpm value).
    excludes_speed : tuple of str
        The kinds whose speed carrying it is left out: of the fit (a bead), of the drop's Γ.
    severity : {"warning", "info", "informative"}
        What a speed carrying it is worth: ``"warning"`` changes what the numbers are worth
        (a fitted bead is ``fitted_with_warnings``), ``"info"`` informs only (the speed is
        fitted as it is), ``"informative"`` says something about the data without casting doubt
        on the speed's point (not even listed as a speed's warning).
    carried : bool
        A frame flag that a speed carries when more than half of its frames used carry it.
    lost : bool
        A frame without an image (the reader lost it): counted in ``n_frames_dropped``.
    excludes_r0 : bool
        A speed carrying it is left out of the bead's R0 from the volume (the median over the
        speeds): a cut, saturated or doubtful object biases the volume, and few frames make it
        too uncertain (all speeds are used when every one carries such a flag).
    advice : str
        What to change in the recording when a speed is left out for it (added to the
        speed's warning; empty: nothing beyond the meaning).
    """

    word: str
    level: str
    meaning: str
    kinds: tuple[str, ...] = BOTH
    excludes_frame: tuple[str, ...] = ()
    excludes_speed: tuple[str, ...] = ()
    severity: str = "warning"
    carried: bool = False
    lost: bool = False
    excludes_r0: bool = False
    advice: str = ""


def _frame(word: str, meaning: str, **rules) -> Flag:
    return Flag(word, "frame", meaning, **rules)


def _speed(word: str, meaning: str, **rules) -> Flag:
    return Flag(word, "speed", meaning, **rules)


#: Every flag word, in the order of the frame table's columns (a bead's frame flags, then a
#: drop's), then the speeds' words.
FLAGS: tuple[Flag, ...] = (
    _frame("no_bead", "nothing bright enough and large enough", excludes_frame=BOTH),
    _frame("clipped", "the object touches the frame edge", excludes_frame=BOTH, excludes_r0=True),
    _frame(
        "saturated",
        "part of the object at the sensor ceiling",
        excludes_speed=BEAD,
        carried=True,
        excludes_r0=True,
        advice="part of the bead at the sensor's ceiling: lower the exposure, the gain or the"
        " excitation light",
    ),
    _frame(
        "multiple",
        "another bright object about as strong",
        excludes_speed=BOTH,
        carried=True,
        excludes_r0=True,
    ),
    _frame("low_contrast", "peak signal too close to the noise", carried=True),
    _frame("no_edge", "too few edge profiles could be fitted", excludes_frame=BOTH),
    _frame(
        "no_axis",
        "the capillary walls were not seen (offset unknown)",
        severity="info",
        carried=True,
    ),
    _frame(
        "unreadable",
        "the frame could not be decoded, or differs in size from the others (dropped)",
        excludes_frame=BOTH,
        lost=True,
    ),
    _frame(
        "missing",
        "announced by the video's header (a TIFF stack's ImageDescription) but not in the "
        "file: truncated (dropped)",
        excludes_frame=BOTH,
        lost=True,
    ),
    _frame("skipped", "left out by [recordings] skip_frames (not measured)", excludes_frame=BOTH),
    _frame(
        "outlier",
        "a steady frame far from the rest of its speed (robust σ: a frame from another speed, "
        "a bad shape): not used",
        excludes_frame=BOTH,  # set on a bead's frames only (a drop has its plateau rule)
    ),
    _frame(
        "poles_missing",
        "the edge points do not reach one of the bead's poles (no outline normal near the "
        "axis at that end: its cap's profiles failed), so its length d_max comes out short",
        kinds=BEAD,
        excludes_speed=BEAD,
        carried=True,
        excludes_r0=True,
        advice="the bead's poles were not found: too coarse pixels? bin less or magnify more",
    ),
    # a liquid drop's frames (sdt_pipeline.drop.frame)
    _frame(
        "touches_wall",
        "the drop touches a capillary wall (its shape is not free): not used",
        kinds=DROP,
        excludes_frame=DROP,
    ),
    _frame(
        "imaging_mismatch",
        "the frame contradicts [optics] imaging (a bright object on a dark "
        "background is fluorescence, a dark silhouette on a bright one brightfield): not measured",
        kinds=DROP,
        excludes_frame=DROP,
    ),
    _frame(
        "touches_object",
        "another object (a satellite droplet, a bubble, dust) touches the backlit drop's "
        "silhouette: cut off at its neck, the edge points near it left out",
        kinds=DROP,
    ),
    _speed("transient", "frames dropped while the shape settled", severity="informative"),
    _speed(
        "few_frames",
        "fewer steady frames than needed for a reliable error bar",
        # its error bar is then at least that of the bead's pooled frame-to-frame scatter
        # (measure.aggregate)
        severity="info",
        excludes_r0=True,
    ),
    _speed(
        "offset_large",
        "offset from the axis that the buoyancy does not explain (beyond the buoyancy bound "
        "δ0 and the measurement's tolerance), large against the width",
    ),
    _speed(
        "offset_inconsistent",
        "offset beyond the buoyancy bound δ0 by more than the measurement's tolerance",
    ),
    _speed(
        "buoyancy",
        "speed below that at which the buoyancy offset is negligible",
        # the offset checks flag an offset that matters
        kinds=BEAD,
        severity="info",
    ),
    _speed("volume_drift", "volume-equivalent radius off the bead's median", kinds=BEAD),
    _speed(
        "frames_dropped",
        "frames that could not be decoded or had another size were dropped "
        "(count in n_frames_dropped)",
        severity="info",
    ),
    _speed(
        "truncated",
        "the video (TIFF stack) ends, or cannot be decoded further, before the frames its header "
        "announces (the frames decoded up to there are used; count in n_frames_dropped)",
        severity="info",
    ),
    _speed(
        "not_steady",
        "the shape was still changing in its last frames (no steady state): not fitted",
        kinds=BEAD,
        excludes_speed=BEAD,
    ),
    # liquid drops (sdt_pipeline.drop.recording's plateau rule)
    _speed(
        "not_equilibrated",
        "a drop not at equilibrium in the recording: its Γ reached no plateau (dynamic "
        "tension), or a run's segment whose shape did not settle after the step: left out of "
        "the drop's Γ",
        kinds=DROP,
        excludes_speed=DROP,
    ),
    # a run's segments (sdt_pipeline.measure.run_segments)
    _speed("rpm_wander", "the logged rpm of a run's segment wanders by more than 0.5 %"),
)


def _words(keep) -> tuple[str, ...]:
    return tuple(f.word for f in FLAGS if keep(f))


#: Per-frame flags (a column of the same name in ``frames.csv``), in column order: word ->
#: meaning.
FRAME_FLAGS: dict[str, str] = {
    f.word: f.meaning for f in FLAGS if f.level == "frame" and "bead" in f.kinds
}
#: Per-frame flags of a liquid drop beyond :data:`FRAME_FLAGS` (a drop's ``frames.csv`` has a
#: column for each word of both, in that order: ``sdt_pipeline.drop.frame``).
DROP_FRAME_FLAGS: dict[str, str] = {
    f.word: f.meaning for f in FLAGS if f.level == "frame" and f.kinds == DROP
}
#: Per-rpm flags beyond the frame flags carried by most frames.
RPM_FLAGS: dict[str, str] = {f.word: f.meaning for f in FLAGS if f.level == "speed"}

#: Speeds carrying one of these are left out of the fit.
EXCLUDED_FLAGS: tuple[str, ...] = _words(lambda f: "bead" in f.excludes_speed)
#: A liquid drop's speeds carrying one of these are left out of the drop's Γ.
DROP_EXCLUDED_FLAGS: tuple[str, ...] = _words(lambda f: "drop" in f.excludes_speed)
#: Flags that say something about the data without casting doubt on the speed's point.
INFORMATIVE_FLAGS: tuple[str, ...] = _words(lambda f: f.severity == "informative")
#: Flags that do not change what the numbers are worth: the speed is fitted as it is and the
#: flag only informs (``sdt_pipeline.pipeline.status``).
NEUTRAL_FLAGS: tuple[str, ...] = _words(lambda f: f.severity in ("informative", "info"))

#: Frames carrying one of these give no shape (they enter no per-rpm value).
UNUSABLE_FRAME_FLAGS: tuple[str, ...] = _words(lambda f: "bead" in f.excludes_frame)
#: Frames of a liquid drop carrying one of these give no shape and no Γ.
DROP_UNUSABLE_FRAME_FLAGS: tuple[str, ...] = _words(lambda f: "drop" in f.excludes_frame)
#: Frames without an image (the reader lost them): counted in ``n_frames_dropped``.
LOST_FRAME_FLAGS: tuple[str, ...] = _words(lambda f: f.lost)
#: Frame flags a speed carries when more than half of its frames used carry them.
CARRIED_FRAME_FLAGS: tuple[str, ...] = _words(lambda f: f.carried)
#: What to change in the recording when a speed is left out for a word (words with advice).
ADVICE: dict[str, str] = {f.word: f.advice for f in FLAGS if f.advice}
#: Speeds carrying one of these are left out of the bead's R0 from the volume
#: (:attr:`Flag.excludes_r0`).
R0_EXCLUDED_FLAGS: tuple[str, ...] = _words(lambda f: f.excludes_r0)


def split(flags: object) -> list[str]:
    """The words of a ``;``-joined flags cell (empty, NaN or None: no word)."""
    if flags is None or (isinstance(flags, float) and flags != flags):
        return []
    return [f for f in str(flags).split(SEPARATOR) if f]


def join(words: Iterable[str]) -> str:
    """One ``;``-joined cell of the words given (empty words dropped, order kept)."""
    return SEPARATOR.join(w for w in words if w)


def excluded(flags: object) -> list[str]:
    """The words of ``flags`` that leave the speed out of the fit, sorted."""
    return sorted(set(split(flags)) & set(EXCLUDED_FLAGS))
