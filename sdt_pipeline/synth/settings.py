"""Optics and camera of a synthetic SDT set-up, and the same camera read out with binning."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

from sdt_pipeline.synth.geometry import SynthInputError

__all__ = ["RenderSettings", "binned_settings"]


@dataclass(frozen=True)
class RenderSettings:
    """Optics and camera of a synthetic SDT set-up (defaults: the paper's camera and fluid).

    Parameters
    ----------
    pixel_size_um : float
        Object-side pixel size along the capillary axis (µm per pixel).
    frame_shape : tuple of int
        ``(rows, cols)`` of the frame.
    refractive_index : float
        Refractive index ``n`` of the outer fluid: the magnification across the axis.
    axis : {"horizontal", "vertical"}
        Orientation of the capillary axis in the image (horizontal = along the columns).
    capillary_diameter_um : float
        Inner diameter of the capillary; its walls are drawn at apparent heights ``±n R_c``.
    psf_sigma_um : float
        Standard deviation of the Gaussian PSF, object side (µm); 0 = no blur.
    bit_depth : {8, 16}
        Bits per pixel of the output frames.
    full_well_e : float
        Electrons at full scale (sets the gain ``full_well_e / (2**bit_depth − 1)`` e⁻/ADU and so
        the photon noise).
    read_noise_e : float
        Standard deviation of the Gaussian read noise (electrons).
    bead_peak_fraction : float
        Signal, as a fraction of full scale, of a path length equal to the diameter ``2 R0`` of the
        bead's volume-equivalent sphere (so the brightness per µm of bead is the same at every
        rpm). Above about 1 the bead's centre saturates.
    background_fraction : float
        Uniform background (dark level plus fluid fluorescence), fraction of full scale.
    illumination_gradient_fraction : float
        Relative change of the bead's brightness from the left to the right edge of the frame
        (uneven excitation; the bead's signal is multiplied by ``1 + f (col/(cols − 1) − ½)``).
    glow_fraction : float
        Peak of a broad Gaussian glow (uneven illumination), fraction of full scale.
    glow_centre_frac_rc : tuple of float
        Centre of the glow as fractions of ``(rows, cols)``.
    glow_sigma_frac : float
        Standard deviation of the glow as a fraction of the frame diagonal.
    wall_fraction : float
        Peak of the faint capillary-wall lines, fraction of full scale.
    wall_sigma_um : float
        Half-width (standard deviation) of the wall lines (µm, apparent).
    n_dust : int
        Number of random dust specks drawn when a frame's dust is not given.
    supersample : int
        Strips of constant ``z`` per pixel in the edge band (across ``y`` the pixel integral is
        exact).
    """

    pixel_size_um: float = 2.3
    frame_shape: tuple[int, int] = (1950, 2600)
    refractive_index: float = 1.299
    axis: Literal["horizontal", "vertical"] = "horizontal"
    capillary_diameter_um: float = 3250.0
    psf_sigma_um: float = 2.5
    bit_depth: int = 8
    full_well_e: float = 10000.0
    read_noise_e: float = 10.0
    bead_peak_fraction: float = 0.7
    background_fraction: float = 0.04
    illumination_gradient_fraction: float = 0.1
    glow_fraction: float = 0.05
    glow_centre_frac_rc: tuple[float, float] = (0.35, 0.6)
    glow_sigma_frac: float = 0.4
    wall_fraction: float = 0.04
    wall_sigma_um: float = 4.0
    n_dust: int = 6
    supersample: int = 32

    def __post_init__(self) -> None:
        rows, cols = self.frame_shape
        checks = [
            (self.pixel_size_um > 0, "pixel_size_um must be > 0"),
            (
                int(rows) == rows and int(cols) == cols and rows >= 8 and cols >= 8,
                "frame_shape must be two integers >= 8",
            ),
            (self.refractive_index >= 1.0, "refractive_index must be >= 1"),
            (self.axis in ("horizontal", "vertical"), "axis must be 'horizontal' or 'vertical'"),
            (self.capillary_diameter_um > 0, "capillary_diameter_um must be > 0"),
            (self.psf_sigma_um >= 0, "psf_sigma_um must be >= 0"),
            (self.bit_depth in (8, 16), "bit_depth must be 8 or 16"),
            (self.full_well_e > 0, "full_well_e must be > 0"),
            (self.read_noise_e >= 0, "read_noise_e must be >= 0"),
            (self.bead_peak_fraction > 0, "bead_peak_fraction must be > 0"),
            (self.background_fraction >= 0, "background_fraction must be >= 0"),
            (
                abs(self.illumination_gradient_fraction) < 2,
                "illumination_gradient_fraction must be in (-2, 2)",
            ),
            (self.glow_fraction >= 0, "glow_fraction must be >= 0"),
            (self.glow_sigma_frac > 0, "glow_sigma_frac must be > 0"),
            (self.wall_fraction >= 0, "wall_fraction must be >= 0"),
            (self.wall_sigma_um > 0, "wall_sigma_um must be > 0"),
            (int(self.n_dust) == self.n_dust and self.n_dust >= 0, "n_dust must be an int >= 0"),
            (
                int(self.supersample) == self.supersample and self.supersample >= 1,
                "supersample must be an int >= 1",
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise SynthInputError(f"RenderSettings: {message}")
        object.__setattr__(self, "frame_shape", (int(rows), int(cols)))

    @property
    def max_value(self) -> int:
        """Full-scale value of the output frames (``2**bit_depth − 1``)."""
        return 2**self.bit_depth - 1

    def to_dict(self) -> dict:
        """The settings as a JSON-ready dict (for ``truth.json``)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> RenderSettings:
        """Settings from :meth:`to_dict`'s output (e.g. ``truth.json``, where tuples are lists)."""
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise SynthInputError(f"RenderSettings: unknown keys {sorted(unknown)}")
        fixed = dict(data)
        for key in ("frame_shape", "glow_centre_frac_rc"):
            if key in fixed:
                fixed[key] = tuple(fixed[key])
        return cls(**fixed)


def binned_settings(settings: RenderSettings, binning: int) -> RenderSettings:
    """Settings of a camera read out with ``binning × binning`` pixels summed into one.

    The pixel size grows and the frame shrinks by ``binning``; the summed pixel collects
    ``binning²`` times the electrons and ``binning`` times the read noise, scaled back to the
    same bit depth (so the photon noise in ADU falls by ``binning``). Optical lengths (PSF, wall
    width) are object-side and unchanged.

    Parameters
    ----------
    settings : RenderSettings
        The unbinned camera.
    binning : int
        Pixels per side summed (1 = unchanged).

    Returns
    -------
    RenderSettings
    """
    if not (int(binning) == binning and binning >= 1):
        raise SynthInputError(f"binning: must be an int >= 1, got {binning!r}")
    b = int(binning)
    if b == 1:
        return settings
    rows, cols = settings.frame_shape
    return RenderSettings(
        **{
            **settings.to_dict(),
            "pixel_size_um": settings.pixel_size_um * b,
            "frame_shape": (rows // b, cols // b),
            "full_well_e": settings.full_well_e * b * b,
            "read_noise_e": settings.read_noise_e * b,
        }
    )
