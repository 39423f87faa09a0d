"""Synthetic spinning-drop-tensiometer frames and recordings with known truth.

Modules: :mod:`~sdt_pipeline.synth.geometry` (bodies of revolution), :mod:`~.settings` (optics
and camera, binning), :mod:`~.projection` (the pixel-averaged path length), :mod:`~.render` (one
frame), :mod:`~.shapes` (forward-model shapes per rpm), :mod:`~.recording` (the frames of one
recording), :mod:`~.files` (recording files, ``experiment.toml``), :mod:`~.spec` (a bead's
settings in groups) and :mod:`~.bead` (a bead's folder: :func:`synthesize`), :mod:`~.gel` (a
gel whose G0 changes, one recording at one speed: :func:`~.gel.synthesize_gel`); liquid drops:
:mod:`~.drop` (a drop's folder: :func:`synthesize_drop`, both imaging modes, Γ constant or
relaxing in time), :mod:`~.drop_spec` (its settings) and :mod:`~.brightfield` (a backlit
frame). Everything public is importable from ``sdt_pipeline.synth``.

The renderer is a forward model of the camera image of a fluorescent bead (a body of revolution
about the capillary axis) seen from the side through the liquid-filled capillary:

* fluorescence intensity is proportional to the path length through the bead along the line of
  sight, ``t(z, y) = 2 sqrt(r(z)² − y²)`` for a radius profile ``r(z)``;
* the capillary is a cylindrical lens that magnifies only across the axis, by the refractive
  index ``n`` of the outer fluid: a point at true height ``y`` (from the capillary axis) is seen
  at apparent height ``y_app = n y``;
* pixels integrate the image over their area (supersampled near the bead's edge, where the
  profile has a square-root edge), then a Gaussian PSF blurs it;
* the camera adds a uniform background, an uneven glow, faint capillary-wall lines, dust specks,
  photon (Poisson) and read noise, quantises to 8 or 16 bits and saturates at full scale.

Coordinates
-----------
Images are ``(row, col)`` arrays; pixel ``(i, j)`` covers ``[i − ½, i + ½] × [j − ½, j + ½]`` in
pixel units, so its centre is at ``(i, j)``. Physical coordinates are ``z`` along the capillary
axis and ``y`` across it, in µm, measured from the point of the capillary axis that the bead's
equator sits on. For ``axis="horizontal"`` and no tilt, ``+z`` points along increasing column and
``+y`` points *up* the image (decreasing row). A tilt rotates both counter-clockwise as seen on
screen. For ``axis="vertical"`` the picture is turned by −90°: ``+z`` points down the image
(increasing row) and ``+y`` along increasing column. The pixel size is object-side along the
axis; across the axis the image is magnified by ``n`` on top of it.
"""

from __future__ import annotations

from sdt_pipeline.synth.backlit_camera import RIM_MODELS, BacklitCamera, render_backlit_camera_frame
from sdt_pipeline.synth.bead import synthesize, synthesize_bead
from sdt_pipeline.synth.brightfield import BrightfieldLook, render_brightfield_frame
from sdt_pipeline.synth.drop import (
    IMAGING_MODES,
    DropSample,
    SynthDrop,
    drop_contour_rz_um,
    drop_experiment_toml,
    render_drop_frame,
    synthesize_drop,
)
from sdt_pipeline.synth.files import (
    EXPERIMENT_NAME,
    FORMATS,
    TRUTH_NAME,
    experiment_toml,
    recording_name,
    write_recording,
)
from sdt_pipeline.synth.geometry import (
    SynthInputError,
    contour_volume_um3,
    projected_thickness_um,
    spheroid_contour_rz,
)
from sdt_pipeline.synth.recording import FRAME_COLUMNS, render_recording
from sdt_pipeline.synth.render import random_dust, render_frame
from sdt_pipeline.synth.settings import RenderSettings, binned_settings
from sdt_pipeline.synth.shapes import (
    SHAPE_SOURCES,
    BeadShapes,
    bead_shapes,
    buoyancy_offset_um,
    dimensionless_load,
    omega_rad_s,
    stretched_contour,
)
from sdt_pipeline.synth.spec import (
    RecordingTiming,
    SynthBead,
    SynthCamera,
    SynthOutput,
    SynthSample,
)

__all__ = [
    "EXPERIMENT_NAME",
    "FORMATS",
    "FRAME_COLUMNS",
    "IMAGING_MODES",
    "RIM_MODELS",
    "SHAPE_SOURCES",
    "TRUTH_NAME",
    "BacklitCamera",
    "BeadShapes",
    "BrightfieldLook",
    "DropSample",
    "RecordingTiming",
    "RenderSettings",
    "SynthBead",
    "SynthCamera",
    "SynthDrop",
    "SynthInputError",
    "SynthOutput",
    "SynthSample",
    "bead_shapes",
    "binned_settings",
    "buoyancy_offset_um",
    "contour_volume_um3",
    "dimensionless_load",
    "drop_contour_rz_um",
    "drop_experiment_toml",
    "experiment_toml",
    "omega_rad_s",
    "projected_thickness_um",
    "random_dust",
    "recording_name",
    "render_backlit_camera_frame",
    "render_brightfield_frame",
    "render_drop_frame",
    "render_frame",
    "render_recording",
    "spheroid_contour_rz",
    "stretched_contour",
    "synthesize",
    "synthesize_bead",
    "synthesize_drop",
    "write_recording",
]
