"""Flag words: the one list of them, what each means, and which leave a speed out of the fit.

Flags are stored in the ``flags`` columns of ``frames.csv`` and ``measurements.csv`` as short
words joined by ``;`` (:func:`join`, :func:`split`). The meaning of each word is in
:data:`FRAME_FLAGS` (a drop's frames also :data:`DROP_FRAME_FLAGS`) and :data:`RPM_FLAGS`; the
README's table is written from the same text.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "CARRIED_FRAME_FLAGS",
    "DROP_EXCLUDED_FLAGS",
    "DROP_FRAME_FLAGS",
    "DROP_UNUSABLE_FRAME_FLAGS",
    "EXCLUDED_FLAGS",
    "FRAME_FLAGS",
    "INFORMATIVE_FLAGS",
    "LOST_FRAME_FLAGS",
    "R0_EXCLUDED_FLAGS",
    "RPM_FLAGS",
    "SEPARATOR",
    "UNUSABLE_FRAME_FLAGS",
    "excluded",
    "join",
    "split",
]

SEPARATOR = ";"

#: Per-frame flags (a column of the same name in ``frames.csv``), in column order.
FRAME_FLAGS: dict[str, str] = {
    "no_bead": "nothing bright enough and large enough",
    "clipped": "the object touches the frame edge",
    "saturated": "part of the object at the sensor ceiling",
    "multiple": "another bright object about as strong",
    "low_contrast": "peak signal too close to the noise",
    "no_edge": "too few edge profiles could be fitted",
    "no_axis": "the capillary walls were not seen (offset unknown)",
    "unreadable": "the frame could not be decoded, or differs in size from the others (dropped)",
    "missing": "announced by the video's header but not in the file: truncated (dropped)",
    "skipped": "left out by [recordings] skip_frames (not measured)",
}

#: Per-frame flags of a liquid drop beyond :data:`FRAME_FLAGS` (a drop's ``frames.csv`` has a
#: column for each word of both, in that order: ``sdt_pipeline.measure.drop_frame``).
DROP_FRAME_FLAGS: dict[str, str] = {
    "touches_wall": "the drop touches a capillary wall (its shape is not free): not used",
    "imaging_mismatch": "the frame contradicts [optics] imaging (a bright object on a dark "
    "background is fluorescence, a dark silhouette on a bright one brightfield): not measured",
    "touches_object": "another object (a satellite droplet, a bubble, dust) touches the backlit "
    "drop's silhouette: cut off at its neck, the edge points near it left out",
}

#: Per-rpm flags beyond the frame flags carried by most frames.
RPM_FLAGS: dict[str, str] = {
    "transient": "frames dropped while the shape settled",
    "few_frames": "fewer steady frames than needed for a reliable error bar",
    "offset_large": "offset from the axis large against the width",
    "offset_inconsistent": "offset beyond the buoyancy bound",
    "buoyancy": "speed below that at which the buoyancy offset is negligible",
    "volume_drift": "volume-equivalent radius off the bead's median",
    "frames_dropped": "frames that could not be decoded or had another size were dropped "
    "(count in n_frames_dropped)",
    "truncated": "the video ends, or cannot be decoded further, before the frames its header "
    "announces (the frames decoded up to there are used; count in n_frames_dropped)",
    "not_steady": "the shape was still changing in its last frames (no steady state): not fitted",
    # liquid drops (sdt_pipeline.measure.drop_recording's plateau rule)
    "not_equilibrated": "a drop's tension reached no plateau in the recording (still relaxing: "
    "dynamic tension): left out of the drop's Γ",
}

#: Speeds carrying one of these are left out of the fit.
EXCLUDED_FLAGS: tuple[str, ...] = ("saturated", "multiple", "not_steady")
#: A liquid drop's speeds carrying one of these are left out of the drop's Γ.
DROP_EXCLUDED_FLAGS: tuple[str, ...] = ("multiple", "not_equilibrated")
#: Flags that say something about the data without casting doubt on the speed's point.
INFORMATIVE_FLAGS: tuple[str, ...] = ("transient",)

#: Frames carrying one of these give no shape (they enter no per-rpm value).
UNUSABLE_FRAME_FLAGS: tuple[str, ...] = (
    "no_bead",
    "clipped",
    "no_edge",
    "unreadable",
    "missing",
    "skipped",
)
#: Frames of a liquid drop carrying one of these give no shape and no Γ.
DROP_UNUSABLE_FRAME_FLAGS: tuple[str, ...] = (
    *UNUSABLE_FRAME_FLAGS,
    "touches_wall",
    "imaging_mismatch",
)
#: Frames without an image (the reader lost them): counted in ``n_frames_dropped``.
LOST_FRAME_FLAGS: tuple[str, ...] = ("unreadable", "missing")
#: Frame flags a speed carries when more than half of its frames used carry them.
CARRIED_FRAME_FLAGS: tuple[str, ...] = ("saturated", "multiple", "low_contrast", "no_axis")
#: Speeds carrying one of these are left out of the bead's R0 from the volume (the median over
#: the speeds): a cut, saturated or doubtful object biases the volume, and few frames make it
#: too uncertain. (All speeds are used when every one carries such a flag.)
R0_EXCLUDED_FLAGS: tuple[str, ...] = ("clipped", "saturated", "multiple", "few_frames")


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
