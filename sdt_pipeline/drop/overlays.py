"""The overlays of a liquid drop: a plateau frame, its detected edge and its fitted
Young–Laplace contour (``<out>/<drop>/overlays/<recording>.png``)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd

from sdt_pipeline.drop.frame import drop_contour_px_rc, drop_frame_edges
from sdt_pipeline.drop.recording import frame_usable
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.measure.frame import frame_wall_options
from sdt_pipeline.overlay import render_overlay_png
from sdt_pipeline.pipeline.overlay_files import write_overlay_pngs
from sdt_pipeline.pipeline.plan import AnalyzeOptions, SamplePlan
from sdt_pipeline.recordings import Recording, read_frame

__all__ = ["representative_drop_frame", "write_drop_overlays"]

log = logging.getLogger(__name__)


def representative_drop_frame(frames: pd.DataFrame) -> pd.Series | None:
    """The plateau frame whose Γ is closest to the recording's median (a usable frame when
    none is on the plateau; None when none is usable)."""
    usable = frame_usable(frames)
    good = frames[usable & frames["steady"].to_numpy(bool)]
    if good.empty:
        good = frames[usable]
    if good.empty:
        return None
    gamma = good["Gamma_mN_m"].to_numpy(float)
    return good.iloc[int(np.argmin(np.abs(gamma - np.median(gamma))))]


def _closed(points_rc: np.ndarray) -> np.ndarray | None:
    """Edge points ordered by angle around their mean and closed, for drawing."""
    if len(points_rc) < 3:
        return None
    centre = points_rc.mean(axis=0)
    order = np.argsort(np.arctan2(points_rc[:, 0] - centre[0], points_rc[:, 1] - centre[1]))
    return np.vstack([points_rc[order], points_rc[order][:1]])


def _overlay_png(bead: SamplePlan, recording: Recording, frames: pd.DataFrame) -> bytes:
    """One recording's overlay; RecordingError when it cannot be drawn."""
    experiment = bead.experiment
    optics = experiment.optics
    row = representative_drop_frame(frames)
    if row is None:
        raise RecordingError("no usable frame")
    index = int(row["frame"])
    image = read_frame(Path(recording.path), index, native=True)
    edges = drop_frame_edges(
        image,
        optics=optics,
        imaging=optics.imaging,
        capillary_diameter_mm=experiment.sample.capillary_diameter_mm,
        **frame_wall_options(row),
    )
    contour = drop_contour_px_rc(row, optics=optics)
    fitted = len(contour) > 0
    title = (
        f"{bead.name}, {recording.name}: {recording.rpm:g} rpm, frame {index}; "
        f"Γ = {row['Gamma_mN_m']:.4g} mN/m ({row['method']}), L/D = {row['aspect_ratio']:.3f}"
    )
    return render_overlay_png(
        np.asarray(image, dtype=float),
        detected_px_rc=_closed(edges),
        predicted_px_rc=contour if fitted else None,
        pixel_size_um=optics.pixel_size_um,
        title=title,
        detected_label="detected edge",
        predicted_label="rotating Young–Laplace fit",
        predicted_colour="white" if optics.imaging == "fluorescence" else "#d62728",
    )


def _chosen(bead: SamplePlan, measurements: pd.DataFrame, options: AnalyzeOptions):
    """The recordings to overlay: all measured, the most deformed one used, or none."""
    measured = {str(r) for r in measurements["recording"]}
    chosen = [r for r in bead.recordings if r.name in measured]
    if options.overlays == "none" or not chosen:
        return []
    if options.overlays == "best":
        used = measurements[measurements["used"].astype(bool)]
        used = used if not used.empty else measurements
        best = str(used.loc[used["aspect_ratio"].idxmax(), "recording"])
        chosen = [r for r in chosen if r.name == best]
    return chosen


def write_drop_overlays(
    bead: SamplePlan, frames: pd.DataFrame, measurements: pd.DataFrame, options: AnalyzeOptions
) -> tuple[list[tuple[str, bytes]], list[str]]:
    """Draw and write ``overlays/<recording>.png``; remove the overlays of earlier runs.

    Parameters
    ----------
    measurements : DataFrame
        The per-rpm table with its ``used`` column.

    Returns
    -------
    pngs : list of (str, bytes)
        (recording name, PNG) for the report.
    warnings : list of str
        One per overlay that could not be drawn.
    """
    recordings = _chosen(bead, measurements, options)
    return write_overlay_pngs(
        bead,
        recordings,
        lambda r: _overlay_png(bead, r, frames[frames["recording"].astype(str) == r.name]),
    )
