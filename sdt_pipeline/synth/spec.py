"""The settings of a synthetic bead, grouped by what they describe, and what was written.

:class:`SynthSample` (the bead and the fluid), :class:`SynthCamera` (the camera and the axis in
its frame), :class:`RecordingTiming` (each recording's frames over time) and
:class:`SynthOutput` (what is written) are the arguments of :func:`~sdt_pipeline.synth.synthesize`;
:class:`SynthBead` is its result.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from sdt_pipeline.synth.settings import RenderSettings

__all__ = ["RecordingTiming", "SynthBead", "SynthCamera", "SynthOutput", "SynthSample"]


@dataclass(frozen=True)
class SynthSample:
    """The bead and the outer fluid: the truth an analysis should recover.

    Attributes
    ----------
    G0_Pa, Gamma_N_m, R0_um : float or None
        Shear modulus, interfacial energy and rest radius (needed unless the shapes are given;
        with explicit shapes ``R0_um`` defaults to their volume's).
    rho_bead_kg_m3, rho_fluid_kg_m3 : float
        Densities (default water in Fomblin Y).
    viscosity_Pa_s : float or None
        Outer fluid's viscosity for the buoyancy offset (``None``: the inviscid limit).
    law : str
        The bead's strain-energy law (a name of :data:`solver.LAWS`; default neo-Hookean).
    law_params : dict
        Its parameters (``{"Jm": 15.0}``; defaults for the missing ones).
    """

    G0_Pa: float | None = None
    Gamma_N_m: float | None = None
    R0_um: float | None = None
    rho_bead_kg_m3: float = 997.0
    rho_fluid_kg_m3: float = 1900.0
    viscosity_Pa_s: float | None = None
    law: str = "neo-hookean"
    law_params: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class SynthCamera:
    """The camera and how the capillary lies in its frame.

    Attributes
    ----------
    settings : RenderSettings
        Optics and camera before binning (default the paper's set-up).
    binning : int
        Camera binning (see :func:`binned_settings`).
    tilt_deg : float
        Tilt of the capillary axis in the image.
    allow_clipping : bool
        Allow the bead or drop to leave the frame (else one that does not fit is an error).
    """

    settings: RenderSettings = field(default_factory=RenderSettings)
    binning: int = 1
    tilt_deg: float = 0.0
    allow_clipping: bool = False


@dataclass(frozen=True)
class RecordingTiming:
    """The frames of each recording over time (see :func:`render_recording`).

    Attributes
    ----------
    n_frames, n_transient : int
        Frames per recording and how many of them (the first) are transient.
    jitter_px : float
        Standard deviation of the centre's frame-to-frame jitter (px).
    transient_offset_um : float
        Extra offset of the transient frames before decay.
    """

    n_frames: int = 6
    n_transient: int = 2
    jitter_px: float = 0.3
    transient_offset_um: float = 20.0


@dataclass(frozen=True)
class SynthOutput:
    """What is written, and where in ``out_dir``.

    Attributes
    ----------
    name : str
        Bead name (folder and recording prefix).
    fmt : {"png", "tiff", "avi"}
        Recording format (see :func:`write_recording`).
    write_R0 : bool
        Write ``R0_um`` (and ``R0_err_um``) into ``experiment.toml`` as if measured at rest;
        otherwise the analysis must measure it from the bead's volume.
    R0_err_um : float or None
        Uncertainty written with ``R0_um``.
    overwrite : bool
        Write into an existing, non-empty bead folder (same-named files are replaced, others
        left alone); otherwise such a folder is an error, so that stale recordings of another
        run cannot mix with these.
    """

    name: str = "B1"
    fmt: str = "png"
    write_R0: bool = True
    R0_err_um: float | None = None
    overwrite: bool = False


@dataclass(frozen=True)
class SynthBead:
    """What :func:`synthesize_bead` wrote.

    Attributes
    ----------
    bead_dir : Path
        The bead's folder (recordings, ``experiment.toml``, ``truth.json``).
    truth : dict
        The content of ``truth.json``.
    frames : pandas.DataFrame
        One row per frame of every recording: ``recording, rpm`` and ``FRAME_COLUMNS``.
    """

    bead_dir: Path
    truth: dict
    frames: pd.DataFrame
