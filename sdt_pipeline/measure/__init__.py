"""The bead measured: per frame, per recording, per rotation speed.

- :mod:`~sdt_pipeline.measure.frame`: one frame -> one row of the frame table
  (:func:`measure_frame`, :data:`FRAME_COLUMNS`; :func:`frame_edges`, the edge points it
  fitted; :func:`frame_wall_options`, the arguments a recording gave a frame);
- :mod:`~sdt_pipeline.measure.recording`: one recording -> its frame table, steady frames
  marked (:func:`measure_recording`, :func:`analyze_recording`, :func:`mark_steady`);
- :mod:`~sdt_pipeline.measure.aggregate`: a bead's frame tables -> one row per rpm with the
  quality flags (:func:`aggregate_recordings`, :data:`RPM_COLUMNS`; :func:`pooled_scatter`,
  the error model of speeds with few frames) and the bead's radius (:func:`bead_R0`,
  :class:`BeadR0`; :func:`delta0_um`, :func:`buoyancy_omega_rad_s`);
- :mod:`~sdt_pipeline.measure.accuracy`: the stated accuracy of a measured d, growing at
  coarse pixels (:func:`aspect_ratio_rel_accuracy`, :data:`ASPECT_RATIO_REL_ACCURACY`);
- :mod:`~sdt_pipeline.measure.shared`: what a bead's and a drop's recording rules share
  (:func:`median_walls`, :data:`MIN_FRAMES`).

The image analysis itself is :mod:`sdt_pipeline.image`'s; the flag words and their meaning are
:mod:`sdt_pipeline.flags`'.

Each name is imported from its module when first used (:mod:`sdt_pipeline._lazy`), so that
using one module does not import the others.
"""

from typing import TYPE_CHECKING

from sdt_pipeline._lazy import lazy_exports

if TYPE_CHECKING:
    from sdt_pipeline.measure.accuracy import (
        ASPECT_RATIO_REL_ACCURACY,
        EDGE_BIAS_PER_PIXEL,
        aspect_ratio_rel_accuracy,
    )
    from sdt_pipeline.measure.aggregate import (
        BUOYANCY_REL_TOLERANCE,
        NOT_STEADY_REL,
        OFFSET_LARGE_FRACTION,
        OFFSET_TOLERANCE_PX,
        RPM_COLUMNS,
        VOLUME_DRIFT_TOLERANCE,
        BeadR0,
        aggregate_recordings,
        bead_R0,
        buoyancy_omega_rad_s,
        delta0_um,
        pooled_scatter,
    )
    from sdt_pipeline.measure.frame import (
        FRAME_COLUMNS,
        LOW_SNR,
        MIN_EDGE_POINTS,
        SATURATED_FLAG_FRACTION,
        SATURATED_UNUSABLE_FRACTION,
        WALL_SEARCH_FRAMES,
        blank_frame_row,
        frame_edges,
        frame_wall_options,
        frame_walls,
        measure_frame,
    )
    from sdt_pipeline.measure.recording import (
        STEADY_NSIGMA,
        STEADY_REL_TOL,
        STEADY_RUN,
        analyze_recording,
        mark_steady,
        measure_recording,
    )
    from sdt_pipeline.measure.shared import MIN_FRAMES, median_walls

# name -> the module that defines it (imported when the name is first used)
_EXPORTS = {
    "ASPECT_RATIO_REL_ACCURACY": "accuracy",
    "EDGE_BIAS_PER_PIXEL": "accuracy",
    "aspect_ratio_rel_accuracy": "accuracy",
    "BUOYANCY_REL_TOLERANCE": "aggregate",
    "NOT_STEADY_REL": "aggregate",
    "OFFSET_LARGE_FRACTION": "aggregate",
    "OFFSET_TOLERANCE_PX": "aggregate",
    "RPM_COLUMNS": "aggregate",
    "VOLUME_DRIFT_TOLERANCE": "aggregate",
    "BeadR0": "aggregate",
    "aggregate_recordings": "aggregate",
    "bead_R0": "aggregate",
    "buoyancy_omega_rad_s": "aggregate",
    "delta0_um": "aggregate",
    "pooled_scatter": "aggregate",
    "FRAME_COLUMNS": "frame",
    "LOW_SNR": "frame",
    "MIN_EDGE_POINTS": "frame",
    "SATURATED_FLAG_FRACTION": "frame",
    "SATURATED_UNUSABLE_FRACTION": "frame",
    "WALL_SEARCH_FRAMES": "frame",
    "blank_frame_row": "frame",
    "frame_edges": "frame",
    "frame_wall_options": "frame",
    "frame_walls": "frame",
    "measure_frame": "frame",
    "MIN_FRAMES": "shared",
    "median_walls": "shared",
    "STEADY_NSIGMA": "recording",
    "STEADY_REL_TOL": "recording",
    "STEADY_RUN": "recording",
    "analyze_recording": "recording",
    "mark_steady": "recording",
    "measure_recording": "recording",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())

__all__ = [
    "ASPECT_RATIO_REL_ACCURACY",
    "BUOYANCY_REL_TOLERANCE",
    "EDGE_BIAS_PER_PIXEL",
    "FRAME_COLUMNS",
    "LOW_SNR",
    "MIN_EDGE_POINTS",
    "MIN_FRAMES",
    "NOT_STEADY_REL",
    "OFFSET_LARGE_FRACTION",
    "OFFSET_TOLERANCE_PX",
    "RPM_COLUMNS",
    "SATURATED_FLAG_FRACTION",
    "SATURATED_UNUSABLE_FRACTION",
    "STEADY_NSIGMA",
    "STEADY_REL_TOL",
    "STEADY_RUN",
    "VOLUME_DRIFT_TOLERANCE",
    "WALL_SEARCH_FRAMES",
    "BeadR0",
    "aggregate_recordings",
    "analyze_recording",
    "aspect_ratio_rel_accuracy",
    "bead_R0",
    "blank_frame_row",
    "buoyancy_omega_rad_s",
    "delta0_um",
    "frame_edges",
    "frame_wall_options",
    "frame_walls",
    "mark_steady",
    "measure_frame",
    "measure_recording",
    "median_walls",
    "pooled_scatter",
]
