"""A synthetic drop's ``experiment.toml`` and ``truth.json`` (see :mod:`~.drop`)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sdt_pipeline import __version__
from sdt_pipeline.synth.drop_spec import DropSample
from sdt_pipeline.synth.settings import RenderSettings
from sdt_pipeline.synth.shapes import omega_rad_s
from sdt_pipeline.synth.spec import SynthCamera
from solver.drop_model import DropModel

__all__ = ["drop_experiment_toml", "drop_truth", "recording_truth"]


def drop_experiment_toml(
    *,
    settings: RenderSettings,
    imaging: str,
    fps: float | None,
    rho_drop_kg_m3: float,
    rho_fluid_kg_m3: float,
    videos: dict[str, tuple[float, float | None]],
) -> str:
    """Text of a drop's ``experiment.toml`` (``[sample] kind = "drop"``).

    Parameters
    ----------
    settings : RenderSettings
        The optics as rendered.
    imaging : str
        ``[optics] imaging``.
    fps : float or None
        ``[optics] fps`` (written when given).
    rho_drop_kg_m3, rho_fluid_kg_m3 : float
        Densities.
    videos : dict of str to (rpm, start_s)
        Recording name -> its rpm and the time of its first frame (None: not written).
    """
    lines = [
        "# Synthetic recordings made by sdt-synth (sdt-pipeline); the truth is in truth.json.",
        "[optics]",
        f"pixel_size_um = {settings.pixel_size_um!r}",
        f"refractive_index = {settings.refractive_index!r}",
        f'axis = "{settings.axis}"',
        f'imaging = "{imaging}"',
    ]
    if fps is not None:
        lines.append(f"fps = {float(fps)!r}")
    lines += [
        "",
        "[sample]",
        'kind = "drop"',
        f"rho_drop_kg_m3 = {float(rho_drop_kg_m3)!r}",
        f"rho_fluid_kg_m3 = {float(rho_fluid_kg_m3)!r}",
        f"capillary_diameter_mm = {settings.capillary_diameter_um / 1000.0!r}",
        "",
        "[videos]",
    ]
    for name, (rpm, start) in videos.items():
        if start is None:
            lines.append(f'"{name}" = {float(rpm):g}')
        else:
            lines.append(f'"{name}" = {{rpm = {float(rpm):g}, start_s = {float(start)!r}}}')
    return "\n".join(lines) + "\n"


def recording_truth(
    rec, path: str, frames: list[dict], sample: DropSample, refractive_index: float
) -> dict:
    """One recording's entry in a drop's ``truth.json`` (``rec``: its ``rpm, offset_um,
    times_s``)."""
    omega = float(omega_rad_s(rec.rpm))
    model = DropModel(
        Gamma_N_m=sample.equilibrium_N_m,
        delta_rho_kg_m3=sample.delta_rho_kg_m3,
        radius_m=sample.radius_um * 1e-6,
    )
    return {
        "path": path,
        "rpm": rec.rpm,
        "omega_rad_s": omega,
        "start_s": None if not np.isfinite(rec.times_s[0]) else float(rec.times_s[0]),
        "aspect_ratio": float(model.aspect_ratio(omega)),
        "offset_um": rec.offset_um,
        "offset_apparent_um": refractive_index * rec.offset_um,
        "n_frames": len(frames),
        "frames": frames,
    }


def drop_truth(
    sample: DropSample,
    recordings: list[dict],
    *,
    imaging: str,
    camera: SynthCamera,
    settings: RenderSettings,
    look,
    fps: float | None,
    name: str,
    fmt: str,
    seed: int,
    centre: NDArray,
    jitter_px: float,
) -> dict:
    """The content of a drop's ``truth.json`` (see :mod:`~.drop`)."""
    return {
        "synthetic": True,
        "generator": f"sdt_pipeline.synth (sdt-pipeline {__version__})",
        "kind": "drop",
        "drop": name,
        "Gamma_mN_m": 1e3 * sample.equilibrium_N_m,
        "Gamma_N_m": sample.equilibrium_N_m,
        "Gamma_law": sample.law(),
        "radius_um": float(sample.radius_um),
        "volume_um3": 4.0 * math.pi * float(sample.radius_um) ** 3 / 3.0,
        "rho_drop_kg_m3": float(sample.rho_drop_kg_m3),
        "rho_fluid_kg_m3": float(sample.rho_fluid_kg_m3),
        "delta_rho_kg_m3": float(sample.delta_rho_kg_m3),
        "imaging": imaging,
        "fps": None if fps is None else float(fps),
        "rpm": [rec["rpm"] for rec in recordings],
        "aspect_ratio": [rec["aspect_ratio"] for rec in recordings],
        "seed": int(seed),
        "format": fmt,
        "binning": int(camera.binning),
        "settings": settings.to_dict(),
        "settings_before_binning": camera.settings.to_dict(),
        "brightfield_look": look.to_dict() if imaging == "brightfield" else None,
        "tilt_deg": float(camera.tilt_deg),
        "centre_px_rc": centre.tolist(),
        "jitter_px": float(jitter_px),
        "recordings": recordings,
    }
