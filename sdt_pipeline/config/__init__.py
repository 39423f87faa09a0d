"""Settings of an experiment, read from ``experiment.toml`` into frozen dataclasses.

A bead folder may hold its own ``experiment.toml``; the ``video_dir/`` above it may hold one
shared by all beads. Keys of the bead's file override the shared file's, key by key inside each
table; either file alone is enough. Layout (see README)::

    [optics]      pixel_size_um (required), refractive_index (required), axis = "auto",
                  roi_px = [row0, col0, row1, col1] (optional); imaging = "fluorescence"
                  | "brightfield", fps, pixel_size_err_um, refractive_index_err (optional)
    [sample]      kind = "bead" (default) | "drop";
                  a bead: rho_bead_kg_m3, rho_fluid_kg_m3 (required); rho_err_kg_m3,
                  R0_um, R0_err_um, capillary_diameter_mm, temperature_C (optional);
                  a drop: rho_drop_kg_m3, rho_fluid_kg_m3 (required); rho_err_kg_m3,
                  capillary_diameter_mm, temperature_C (optional);
                  either: density_reference_C with drho_bead_dT_kg_m3_K or
                  drho_drop_dT_kg_m3_K and drho_fluid_dT_kg_m3_K (optional: Δρ(T) of a run)
    [videos]      "file name" = rpm, or "file name" = {rpm = ..., start_s = ...}  (optional);
                  a run: "file name" = {rpm_log = "log.csv" | schedule = [[t, rpm], ...],
                  start_s = ...} (config.run; docs/run.md)
    [log]         time_column, rpm_column, temperature_column, separator, decimal, skip_rows
                  (optional: how a run's log is laid out, detected otherwise)
    [recordings]  exclude = ["name", "pattern*", ...], skip_frames = N or [i, j, ...]
                  (optional)
    [model]       law = "neo-hookean" | "mooney-rivlin" | "gent" | "auto", c2, Jm (optional)
    [instrument]  rpm_rel_err = 0.01 (optional: the rotation rate's relative accuracy)

Every number must be plausible for its key (:mod:`sdt_pipeline.config.ranges`: a density in
g/cm³, a pixel size in nm... is an error saying the value to write).

``roi_px`` is the region of interest of every frame: rows ``row0 <= r < row1`` and columns
``col0 <= c < col1`` (0-based pixels, as numpy slices); the rest of the frame is not looked at,
and positions in the results stay in full-frame pixels. ``exclude`` leaves recordings out
without moving files: each entry is a recording's file or folder name, with or without
extension, or a shell pattern (``*``, ``?``, ``[...]``) matched against both. ``skip_frames``
leaves frames of every recording out of the analysis: an integer ``N`` skips the first ``N``
frames, a list the frames of those numbers (0-based, the ``frame`` column of ``frames.csv``).

Liquid drops (``[sample] kind = "drop"``, :class:`DropSample`; docs/drop_analysis.md): in a
shared file the other kind's keys are left to its folders; in a folder's own file, an error.

Every problem is a :class:`~sdt_pipeline.errors.ConfigError` naming the file and the key.

Modules: :mod:`~sdt_pipeline.config.settings` (the frozen dataclasses: :class:`Optics`,
:class:`Sample`, :class:`DropSample`, :class:`FrameSkip`, :class:`ModelSettings`,
:class:`Instrument`,
:class:`Experiment`), :mod:`~sdt_pipeline.config.load` (reading and checking the files:
:func:`load_experiment`), :mod:`~sdt_pipeline.config.ranges` (the plausible value of each key).
"""

from sdt_pipeline.config.load import declared_kind, load_experiment
from sdt_pipeline.config.settings import (
    AXIS_CHOICES,
    CONFIG_NAME,
    IMAGING_CHOICES,
    SAMPLE_KINDS,
    DropSample,
    Experiment,
    FrameSkip,
    Instrument,
    ModelSettings,
    Optics,
    Sample,
)

__all__ = [
    "AXIS_CHOICES",
    "CONFIG_NAME",
    "IMAGING_CHOICES",
    "SAMPLE_KINDS",
    "DropSample",
    "Experiment",
    "FrameSkip",
    "Instrument",
    "ModelSettings",
    "Optics",
    "Sample",
    "declared_kind",
    "load_experiment",
]
