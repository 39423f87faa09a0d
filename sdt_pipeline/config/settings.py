"""The settings of an experiment as frozen dataclasses (what ``experiment.toml`` says; read by
:mod:`sdt_pipeline.config.load`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from sdt_pipeline.config.run import LogFormat, RunSource, ThermalDensities
from sdt_pipeline.kinds import KINDS
from sdt_pipeline.physics import RPM_RELATIVE_ACCURACY, density_difference_err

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
]

CONFIG_NAME = "experiment.toml"
AXIS_CHOICES = ("horizontal", "vertical", "auto")
IMAGING_CHOICES = ("fluorescence", "brightfield")
#: The ``[sample] kind`` values: the kinds of :data:`sdt_pipeline.kinds.KINDS`.
SAMPLE_KINDS = tuple(KINDS)


@dataclass(frozen=True)
class Optics:
    """Imaging settings.

    Attributes
    ----------
    pixel_size_um : float
        Size of a pixel on the object side, along the capillary axis (µm). Pixels are square.
    refractive_index : float
        Refractive index ``n`` of the outer fluid; the capillary magnifies the image across its
        axis by ``n``. ``1.0`` means the images are already corrected.
    axis : str
        Direction of the capillary axis in the image: ``"horizontal"`` (along the columns),
        ``"vertical"`` (along the rows) or ``"auto"`` (found from the images).
    roi_px : tuple[int, int, int, int] or None
        Region of interest ``(row0, col0, row1, col1)``: only rows ``row0 <= r < row1`` and
        columns ``col0 <= c < col1`` of each frame are analysed; None (default): all of it.
    imaging : {"fluorescence", "brightfield"}
        How the sample is seen: fluorescence (bright on dark; beads and drops) or brightfield
        (backlit: a dark silhouette on a bright background; drops only).
    fps : float or None
        Acquisition frame rate (frames per second); None: a video's own rate, none for images.
    pixel_size_err_um, refractive_index_err : float
        1-sigma errors of the pixel size and of ``n`` (drops: systematic errors of Γ).
    camera_gamma : float or None
        The camera's response exponent (recorded value ∝ light^γ; 1 linear, 0.45 sRGB-like);
        a backlit frame is linearised with it before its edge is fitted. None: not declared
        (taken as linear, and the edge's systematic error covers the unknown response).
    """

    pixel_size_um: float
    refractive_index: float
    axis: str = "auto"
    roi_px: tuple[int, int, int, int] | None = None
    imaging: str = "fluorescence"
    fps: float | None = None
    pixel_size_err_um: float = 0.0
    refractive_index_err: float = 0.0
    camera_gamma: float | None = None


@dataclass(frozen=True)
class Sample:
    """The bead and the outer fluid.

    Attributes
    ----------
    rho_bead_kg_m3, rho_fluid_kg_m3 : float
        Densities of the bead and of the (denser) outer fluid.
    rho_err_kg_m3 : float
        1-sigma error of each density (independent; ``sqrt(2)`` times it on their difference).
    R0_um, R0_err_um : float or None
        Radius of the bead at rest and its uncertainty when measured independently; ``None``
        means it is measured from the bead's volume in the recordings.
    capillary_diameter_mm, temperature_C : float or None
        Informative; the capillary diameter bounds the plausible bead size.
    """

    rho_bead_kg_m3: float
    rho_fluid_kg_m3: float
    rho_err_kg_m3: float = 0.0
    R0_um: float | None = None
    R0_err_um: float | None = None
    capillary_diameter_mm: float | None = None
    temperature_C: float | None = None

    @property
    def delta_rho_kg_m3(self) -> float:
        """Density difference ``rho_fluid - rho_bead`` (positive)."""
        return self.rho_fluid_kg_m3 - self.rho_bead_kg_m3

    @property
    def delta_rho_err_kg_m3(self) -> float:
        """1-sigma error of the difference (two independent densities)."""
        return density_difference_err(self.rho_err_kg_m3)

    @property
    def kind(self) -> str:
        """``"bead"``."""
        return "bead"


@dataclass(frozen=True)
class DropSample:
    """A liquid drop and the outer fluid (``[sample] kind = "drop"``).

    Attributes
    ----------
    rho_drop_kg_m3, rho_fluid_kg_m3 : float
        Densities of the drop and of the (denser) outer fluid.
    rho_err_kg_m3 : float
        1-sigma error of each density (independent; ``sqrt(2)`` times it on their difference).
    capillary_diameter_mm, temperature_C : float or None
        Informative; the capillary diameter tells the walls from the drop.
    """

    rho_drop_kg_m3: float
    rho_fluid_kg_m3: float
    rho_err_kg_m3: float = 0.0
    capillary_diameter_mm: float | None = None
    temperature_C: float | None = None

    @property
    def delta_rho_kg_m3(self) -> float:
        """Density difference ``rho_fluid - rho_drop`` (positive)."""
        return self.rho_fluid_kg_m3 - self.rho_drop_kg_m3

    @property
    def delta_rho_err_kg_m3(self) -> float:
        """1-sigma error of the difference (two independent densities)."""
        return density_difference_err(self.rho_err_kg_m3)

    @property
    def kind(self) -> str:
        """``"drop"``."""
        return "drop"


@dataclass(frozen=True)
class Instrument:
    """``[instrument]``: the tensiometer itself.

    Attributes
    ----------
    rpm_rel_err : float
        Relative 1-sigma accuracy of its rotation rate, one scale error common to every speed
        (a systematic of G0 and Γ; default 1 %, the paper's instrument).
    """

    rpm_rel_err: float = RPM_RELATIVE_ACCURACY


@dataclass(frozen=True)
class FrameSkip:
    """The frames of every recording left out of the analysis (``[recordings] skip_frames``).

    Attributes
    ----------
    first : int
        The first ``first`` frames are skipped.
    frames : tuple[int, ...]
        These frame numbers (0-based, sorted) are skipped too.
    """

    first: int = 0
    frames: tuple[int, ...] = ()

    def __contains__(self, index: object) -> bool:
        """Whether frame ``index`` is skipped."""
        return isinstance(index, int) and (index < self.first or index in self.frames)

    def __bool__(self) -> bool:
        return self.first > 0 or bool(self.frames)


@dataclass(frozen=True)
class ModelSettings:
    """``[model]``: the strain-energy law (None: the fit's default) and its fixed parameters."""

    law: str | None = None
    law_params: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Experiment:
    """Everything ``experiment.toml`` says about one bead.

    Attributes
    ----------
    optics : Optics
    sample : Sample or DropSample
        A bead's or a liquid drop's (``[sample] kind``; :attr:`kind`).
    videos : dict[str, float]
        Recording file (or folder) name -> rpm, from the ``[videos]`` table.
    sources : tuple[Path, ...]
        The ``experiment.toml`` files read, shared one first.
    exclude : tuple[str, ...]
        Recordings left out (``[recordings] exclude``): names or shell patterns.
    skip_frames : FrameSkip
        Frames of every recording left out (``[recordings] skip_frames``).
    start_times_s : dict[str, float]
        Recording name -> time of its first frame (``[videos] "name" = {start_s = ...}``).
    model : ModelSettings
        The bead's strain-energy law and fixed law parameters (``[model]``).
    instrument : Instrument
        The tensiometer's rotation-rate accuracy (``[instrument]``).
    runs : dict[str, RunSource]
        Recording name -> where its speeds come from, for a run (one recording with speed
        steps: ``[videos] "name" = {rpm_log = ..., start_s = ...}`` or ``{schedule = ...}``).
    log_format : LogFormat
        How the instrument's logs are laid out (``[log]``; detected where not said).
    thermal : ThermalDensities or None
        The densities' thermal coefficients (``[sample] density_reference_C`` ...).
    """

    optics: Optics
    sample: Sample | DropSample
    videos: dict[str, float] = field(default_factory=dict)
    sources: tuple[Path, ...] = ()
    exclude: tuple[str, ...] = ()
    skip_frames: FrameSkip = field(default_factory=FrameSkip)
    start_times_s: dict[str, float] = field(default_factory=dict)
    model: ModelSettings = field(default_factory=ModelSettings)
    instrument: Instrument = field(default_factory=Instrument)
    runs: dict[str, RunSource] = field(default_factory=dict)
    log_format: LogFormat = field(default_factory=LogFormat)
    thermal: ThermalDensities | None = None

    @property
    def kind(self) -> str:
        """``"bead"`` or ``"drop"`` (``[sample] kind``)."""
        return self.sample.kind
