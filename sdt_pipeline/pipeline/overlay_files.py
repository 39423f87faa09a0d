"""A bead's overlay figures, ``<out>/<bead>/overlays/<recording>.png``: the measured and the
fitted outline drawn on a frame of each recording chosen (:func:`write_overlays`), and the
writer both sample kinds use (:func:`write_overlay_pngs`; a liquid drop's figures are
:mod:`~sdt_pipeline.drop.overlays`'). Every file is written atomically.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence

import pandas as pd

from sdt_pipeline.errors import RecordingError, SDTError
from sdt_pipeline.fit import FitResult
from sdt_pipeline.io import atomic_write_bytes
from sdt_pipeline.overlay import overlay_contours, render_overlay_png
from sdt_pipeline.pipeline.cache import safe_name
from sdt_pipeline.pipeline.plan import AnalyzeOptions, SamplePlan
from sdt_pipeline.recordings import Recording

__all__ = ["write_overlay_pngs", "write_overlays"]

log = logging.getLogger(__name__)


def _overlay_recordings(
    bead: SamplePlan, measurements: pd.DataFrame, options: AnalyzeOptions
) -> list[Recording]:
    """The recordings to overlay: all measured ones, or the most deformed fitted one."""
    measured = {str(r) for r in measurements["recording"]}
    chosen = [r for r in bead.recordings if r.name in measured]
    if options.overlays == "none" or not chosen:
        return []
    if options.overlays == "best":
        fitted = measurements[measurements["used_in_fit"]]
        if fitted.empty:
            fitted = measurements
        best = str(fitted.loc[fitted["aspect_ratio"].idxmax(), "recording"])
        chosen = [r for r in chosen if r.name == best]
    return chosen


def _overlay_png(
    bead: SamplePlan, recording: Recording, frames: pd.DataFrame, result: FitResult
) -> bytes:
    """The overlay of one recording, as PNG.

    Raises
    ------
    RecordingError
        Why it cannot be drawn (no usable frame, the frame cannot be read again).
    """
    experiment = bead.experiment
    rows = frames[frames["recording"].astype(str) == recording.name]
    data = overlay_contours(
        recording,
        rows,
        result,
        experiment.optics,
        capillary_diameter_mm=experiment.sample.capillary_diameter_mm,
    )
    if data is None:
        raise RecordingError("no usable frame")
    return render_overlay_png(
        data.image,
        detected_px_rc=data.detected_px_rc,
        predicted_px_rc=data.predicted_px_rc,
        pixel_size_um=experiment.optics.pixel_size_um,
        title=(
            f"{bead.name}, {recording.name}: {recording.rpm:g} rpm, frame {data.frame}; "
            f"d = {data.aspect_ratio:.3f} measured, {data.aspect_ratio_model:.3f} model"
        ),
    )


def write_overlays(
    bead: SamplePlan,
    frames: pd.DataFrame,
    measurements: pd.DataFrame,
    result: FitResult,
    options: AnalyzeOptions,
) -> tuple[list[tuple[str, bytes]], list[str]]:
    """Draw and write ``overlays/<recording>.png``; remove the overlays of earlier runs.

    Returns
    -------
    pngs : list of (str, bytes)
        (recording name, PNG content) pairs for the report.
    warnings : list of str
        One per overlay that could not be drawn, saying why.
    """
    recordings = _overlay_recordings(bead, measurements, options)
    return write_overlay_pngs(bead, recordings, lambda r: _overlay_png(bead, r, frames, result))


def write_overlay_pngs(
    bead: SamplePlan, recordings: Sequence[Recording], draw: Callable[[Recording], bytes]
) -> tuple[list[tuple[str, bytes]], list[str]]:
    """Write ``overlays/<recording>.png`` of each recording as ``draw`` makes it (a bead's or a
    drop's), a warning for each that raises an :class:`SDTError`; remove the other PNGs there.

    Returns
    -------
    pngs : list of (str, bytes)
        (recording name, PNG content) pairs for the report.
    warnings : list of str
        One per overlay that could not be drawn, saying why.
    """
    folder = bead.out_dir / "overlays"
    pngs, warnings = [], []
    written: set[str] = set()
    for recording in recordings:
        try:
            png = draw(recording)
        except SDTError as exc:
            warnings.append(f"overlay of {recording.name} not drawn: {exc}")
            log.warning("%s: overlay of %s not drawn: %s", bead.name, recording.name, exc)
            continue
        path = atomic_write_bytes(folder / f"{safe_name(recording.name)}.png", png)
        written.add(path.name)
        pngs.append((recording.name, png))
    # overlays of an earlier run with other settings or recordings would contradict the report
    if folder.is_dir():
        for old in folder.glob("*.png"):
            if old.name not in written:
                old.unlink()
    return pngs, warnings
