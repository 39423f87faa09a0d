"""A synthetic liquid drop's folder: one recording per rpm, ``experiment.toml``, ``truth.json``.

The drop's shape at each speed is the exact rotating-drop profile (:class:`solver.DropModel`:
Γ, Δρ and the volume-equivalent radius ``a``, conserved as ω changes). Γ may relax in time,
``Γ(t) = Γ∞ + (Γ0 − Γ∞) exp(−t / τ)`` (dynamic interfacial tension, e.g. a surfactant
adsorbing), with frames ``1 / fps`` apart and the recordings back to back in increasing rpm from
``t = 0``; every frame then has its own shape. Both imaging modes: ``"fluorescence"`` (a dyed
drop: the path-length projection of :func:`~sdt_pipeline.synth.render_frame`, as for beads) and
``"brightfield"`` (backlit: :func:`~sdt_pipeline.synth.brightfield.render_brightfield_frame`).
The drop sits at the inviscid buoyancy offset above the axis, its centre jittering from frame to
frame.

``truth.json`` (``kind = "drop"``): ``Gamma_mN_m`` (the constant Γ, or Γ∞ of the law) and
``Gamma_law`` (None, or the law's parameters), ``radius_um``, the densities, ``imaging``,
``fps``, per rpm ``rpm``, ``aspect_ratio`` (true L/D at Γ, or at Γ∞), and ``recordings`` with
each frame's ``time_s``, Γ, L/D, L, D, centre and offset; the settings and the seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from sdt_pipeline.io import atomic_write_json, atomic_write_text
from sdt_pipeline.synth.backlit_camera import BacklitCamera, render_backlit_camera_frame
from sdt_pipeline.synth.brightfield import BrightfieldLook, render_brightfield_frame
from sdt_pipeline.synth.drop_spec import DropSample, SynthDrop
from sdt_pipeline.synth.drop_truth import drop_experiment_toml, drop_truth, recording_truth
from sdt_pipeline.synth.files import (
    EXPERIMENT_NAME,
    FORMATS,
    TRUTH_NAME,
    recorded_settings,
    recording_name,
    sample_folder,
    write_recording,
)
from sdt_pipeline.synth.geometry import SynthInputError
from sdt_pipeline.synth.projection import tilted_axis_vectors
from sdt_pipeline.synth.render import random_dust, render_frame
from sdt_pipeline.synth.settings import RenderSettings
from sdt_pipeline.synth.shapes import buoyancy_offset_um, omega_rad_s
from sdt_pipeline.synth.spec import SynthCamera
from solver.drop import DropShape
from solver.drop_model import DropModel

__all__ = [
    "DROP_FRAME_COLUMNS",
    "IMAGING_MODES",
    "DropSample",
    "SynthDrop",
    "check_fits",
    "drop_contour_rz_um",
    "drop_experiment_toml",
    "render_drop_frame",
    "synthesize_drop",
]

#: The imaging modes a drop can be rendered in.
IMAGING_MODES = ("fluorescence", "brightfield")
# Contour points handed to the renderers: dense, since the silhouette is their monotone cubic
# interpolant (129 rows would leave ~0.01 px of interpolation error on a millimetre drop).
DENSE_CONTOUR_POINTS = 2049
# The drop's footprint keeps this many px from the frame's border unless clipping is allowed.
BORDER_MARGIN_PX = 3.0

#: Columns of the per-frame truth table (true, unmagnified lengths).
DROP_FRAME_COLUMNS = (
    "frame",
    "time_s",
    "Gamma_mN_m",
    "aspect_ratio",
    "d_max_um",
    "d_min_um",
    "apex_radius_um",
    "alpha",
    "centre_row_px",
    "centre_col_px",
    "offset_um",
    "offset_apparent_um",
    "tilt_deg",
)


def drop_contour_rz_um(
    *,
    Gamma_N_m: float,
    delta_rho_kg_m3: float,
    radius_um: float,
    omega_rad_s: float,
    n_points: int = DENSE_CONTOUR_POINTS,
) -> tuple[NDArray, DropShape, float]:
    """The exact meridian of a drop at one ω: ``(contour_rz_um, shape, apex_radius_um)``.

    ``contour_rz_um`` is ``(n_points, 2)``: ``r, z`` in µm from the pole to the equator (the
    renderers' input); ``shape`` the dimensionless :class:`solver.drop.DropShape`.
    """
    model = DropModel(
        Gamma_N_m=Gamma_N_m, delta_rho_kg_m3=delta_rho_kg_m3, radius_m=radius_um * 1e-6
    )
    try:
        shape = model.shape(omega_rad_s, n_points=n_points)
    except ValueError as exc:
        raise SynthInputError(f"drop shape at omega = {omega_rad_s:.6g} rad/s: {exc}") from None
    apex_um = radius_um / shape.equivalent_radius
    return shape.contour_rz * apex_um, shape, apex_um


def render_drop_frame(
    contour_rz_um: ArrayLike,
    *,
    imaging: str,
    settings: RenderSettings,
    look: BrightfieldLook | BacklitCamera | None = None,
    centre_px_rc: tuple[float, float] | None = None,
    tilt_deg: float = 0.0,
    offset_um: float = 0.0,
    dust_px_rc: ArrayLike | None = None,
    rng: np.random.Generator | None = None,
    noise: bool = True,
) -> NDArray:
    """One camera frame of a drop in either imaging mode (parameters as the renderers'; a
    :class:`~.backlit_camera.BacklitCamera` look draws a backlit drop with that model)."""
    if imaging not in IMAGING_MODES:
        raise SynthInputError(f"imaging: expected one of {IMAGING_MODES}, got {imaging!r}")
    if isinstance(look, BacklitCamera):
        if imaging != "brightfield" or centre_px_rc is None:
            raise SynthInputError("a BacklitCamera look is for imaging = 'brightfield'")
        return render_backlit_camera_frame(
            contour_rz_um, settings=settings, look=look, centre_px_rc=centre_px_rc,
            tilt_deg=tilt_deg, offset_um=offset_um, dust_px_rc=dust_px_rc,
            rng=rng if noise else None,
        )  # fmt: skip
    common = {
        "settings": settings,
        "centre_px_rc": centre_px_rc,
        "tilt_deg": tilt_deg,
        "offset_um": offset_um,
        "rng": rng,
        "noise": noise,
    }
    if imaging == "brightfield":
        return render_brightfield_frame(contour_rz_um, look=look, dust_px_rc=dust_px_rc, **common)
    dust = np.empty((0, 4)) if dust_px_rc is None else dust_px_rc
    return render_frame(contour_rz_um, dust_px_rc=dust, **common)


def _corners(
    contour_um: NDArray, centre: NDArray, offset_um: float, s: RenderSettings, tilt_deg: float
) -> tuple[NDArray, NDArray, float, float]:
    """The drop's apparent bounding box (with the PSF and a margin): its low and high
    ``(row, col)`` corners, and its size along and across the axis (px)."""
    e_z, e_y = tilted_axis_vectors(s.axis, tilt_deg)
    half_z = float(np.max(contour_um[:, 1])) / s.pixel_size_um
    half_y = s.refractive_index * (float(np.max(contour_um[:, 0])) + abs(offset_um))
    half_y /= s.pixel_size_um
    pad = BORDER_MARGIN_PX + 3.0 * s.psf_sigma_um / s.pixel_size_um
    corners = [centre + a * half_z * e_z + b * half_y * e_y for a in (-1, 1) for b in (-1, 1)]
    return np.min(corners, axis=0) - pad, np.max(corners, axis=0) + pad, 2 * half_z, 2 * half_y


def check_fits(
    contour_um: NDArray, centre: NDArray, offset_um: float, s: RenderSettings, tilt_deg: float
) -> None:
    """Raise :class:`SynthInputError` unless the drop's apparent bounding box lies inside the
    frame (with a margin); callers skip it when the camera allows clipping.

    Parameters
    ----------
    contour_um : ndarray
        The drop's meridian (r, z), µm, as from :func:`drop_contour_rz_um`.
    centre : ndarray
        The capillary axis's centre in the frame (row, col), px.
    offset_um : float
        The drop's buoyancy offset from the axis.
    s : RenderSettings
        The (binned) optics and frame.
    tilt_deg : float
        Tilt of the capillary axis in the image.
    """
    lo, hi, length, width = _corners(contour_um, centre, offset_um, s, tilt_deg)
    if np.all(lo >= 0) and np.all(hi <= np.array(s.frame_shape) - 1):
        return
    raise SynthInputError(
        f"the drop ({length:.0f} x {width:.0f} px) does not fit in the "
        f"{s.frame_shape[0]} x {s.frame_shape[1]} px frame at {s.pixel_size_um} µm/px; use a "
        "larger frame, smaller pixels or allow_clipping"
    )


def _footprint(
    contour_um: NDArray, centre: NDArray, offset_um: float, s: RenderSettings, tilt_deg: float
) -> NDArray:
    """A frame mask covering the drop (its bounding box), for dust to keep away from."""
    lo, hi, _, _ = _corners(contour_um, centre, offset_um, s, tilt_deg)
    lo = np.clip(np.floor(lo).astype(int), 0, s.frame_shape)
    hi = np.clip(np.ceil(hi).astype(int) + 1, 0, s.frame_shape)
    mask = np.zeros(s.frame_shape, bool)
    mask[lo[0] : hi[0], lo[1] : hi[1]] = True
    return mask


@dataclass(frozen=True)
class _Recording:
    """What one speed's recording needs: its rpm, offset, frame times and seed."""

    rpm: float
    offset_um: float
    times_s: NDArray
    seed: np.random.SeedSequence


def _render_recording(
    rec: _Recording,
    sample: DropSample,
    *,
    imaging: str,
    settings: RenderSettings,
    look: BrightfieldLook | BacklitCamera,
    centre: NDArray,
    camera: SynthCamera,
    jitter_px: float,
    wobble_deg: float = 0.0,
) -> tuple[NDArray, list[dict]]:
    """The frames of one speed and their truth records."""
    rng = np.random.default_rng(rec.seed)
    omega = float(omega_rad_s(rec.rpm))
    gammas = sample.gamma_N_m(rec.times_s)
    cache: dict[float, tuple[NDArray, DropShape, float]] = {}
    frames, records = [], []
    dust = None
    for i, (t, gamma) in enumerate(zip(rec.times_s, gammas, strict=True)):
        key = float(gamma)
        if key not in cache:
            cache[key] = drop_contour_rz_um(
                Gamma_N_m=key,
                delta_rho_kg_m3=sample.delta_rho_kg_m3,
                radius_um=sample.radius_um,
                omega_rad_s=omega,
            )
        contour = cache[key][0]
        if dust is None:  # the same specks in every frame, on the capillary, not on the drop
            avoid = _footprint(contour, centre, rec.offset_um, settings, camera.tilt_deg)
            dust = random_dust(settings, rng, avoid_mask=avoid)
        c = centre + rng.normal(0.0, jitter_px, size=2) if jitter_px > 0 else centre.copy()
        tilt = camera.tilt_deg + (rng.uniform(-wobble_deg, wobble_deg) if wobble_deg else 0.0)
        if not camera.allow_clipping:
            check_fits(contour, c, rec.offset_um, settings, camera.tilt_deg)
        frames.append(
            render_drop_frame(
                contour,
                imaging=imaging,
                settings=settings,
                look=look,
                centre_px_rc=(float(c[0]), float(c[1])),
                tilt_deg=tilt,
                offset_um=rec.offset_um,
                dust_px_rc=dust,
                rng=rng,
            )
        )
        records.append(_frame_record(i, float(t), key, cache[key], c, tilt, rec, settings))
    return np.stack(frames), records


def _frame_record(
    i: int,
    t: float,
    gamma_N_m: float,
    drawn: tuple[NDArray, DropShape, float],
    c: NDArray,
    tilt: float,
    rec: _Recording,
    settings: RenderSettings,
) -> dict:
    """The truth of frame ``i`` at time ``t``: its tension, the shape drawn (contour, shape,
    apex radius), where (centre ``c``, ``tilt``) and the speed's offset
    (:data:`DROP_FRAME_COLUMNS`)."""
    _, shape, apex_um = drawn
    return {
        "frame": i,
        "time_s": t,
        "Gamma_mN_m": 1e3 * gamma_N_m,
        "aspect_ratio": shape.aspect_ratio,
        "d_max_um": shape.length * apex_um,
        "d_min_um": shape.diameter * apex_um,
        "apex_radius_um": apex_um,
        "alpha": shape.alpha,
        "centre_row_px": float(c[0]),
        "centre_col_px": float(c[1]),
        "offset_um": rec.offset_um,
        "offset_apparent_um": settings.refractive_index * rec.offset_um,
        "tilt_deg": tilt,
    }


def _drop_dir(out_dir: str | Path, name: str, overwrite: bool) -> Path:
    if not name or any(ch in name for ch in '/\\"') or name.startswith("."):
        raise SynthInputError(f"name: {name!r} is not a usable folder name")
    return sample_folder(out_dir, name, overwrite=overwrite)


def _recordings(
    rpm: ArrayLike, sample: DropSample, *, n_frames: int, fps: float | None, seed: int
) -> tuple[list[_Recording], np.random.SeedSequence]:
    """One :class:`_Recording` per speed in increasing rpm (frames back to back from t = 0)."""
    speeds = np.asarray(rpm, dtype=float).ravel()
    if speeds.size == 0 or not np.all(speeds > 0) or np.unique(speeds).size != speeds.size:
        raise SynthInputError(f"rpm: need distinct speeds > 0, got {speeds.tolist()}")
    if not (int(n_frames) == n_frames and n_frames >= 1):
        raise SynthInputError(f"n_frames: must be an int >= 1, got {n_frames!r}")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise SynthInputError(f"fps: must be > 0, got {fps!r}")
    if sample.dynamic and fps is None:
        raise SynthInputError("a tension that relaxes in time needs the frame rate (fps)")
    offsets = buoyancy_offset_um(
        speeds, rho_bead_kg_m3=sample.rho_drop_kg_m3, rho_fluid_kg_m3=sample.rho_fluid_kg_m3
    )
    seeds = np.random.SeedSequence(seed).spawn(speeds.size + 1)
    order = np.argsort(speeds, kind="stable")
    frame = np.arange(int(n_frames), dtype=float)
    out = []
    for k, i in enumerate(order):
        times = (
            (k * int(n_frames) + frame) / fps if fps is not None else np.full(frame.size, np.nan)
        )
        out.append(_Recording(float(speeds[i]), float(offsets[i]), times, seeds[k + 1]))
    return out, seeds[0]


def synthesize_drop(
    out_dir: str | Path, *, rpm: ArrayLike, sample: DropSample, imaging: str = "fluorescence",
    camera: SynthCamera | None = None, look: BrightfieldLook | BacklitCamera | None = None,
    n_frames: int = 6, fps: float | None = None, jitter_px: float = 0.3, wobble_deg: float = 0.0,
    name: str = "D1", fmt: str = "png", seed: int = 0, overwrite: bool = False,
) -> SynthDrop:  # fmt: skip
    """Render one drop's recordings (one per rpm) with ``experiment.toml`` and ``truth.json``.

    Parameters
    ----------
    out_dir : str or Path
        The ``video_dir``; the drop's files go to ``out_dir/name/``.
    rpm : array_like
        Rotation speeds (rendered in increasing order, back to back in time).
    sample : DropSample
        The drop, the fluid and Γ (constant, or relaxing in time: then ``fps`` is needed).
    imaging : {"fluorescence", "brightfield"}, optional
        How the drop is seen (see the module docstring).
    camera : SynthCamera, optional
        Settings before binning, binning, axis tilt, whether the drop may leave the frame.
    look : BrightfieldLook or BacklitCamera, optional
        The backlit look: the ray-angle model's rim, core, light and walls, or the camera-like
        model (:mod:`~.backlit_camera`: rim models, camera response, satellite); brightfield
        only.
    n_frames : int, optional
        Frames per recording.
    fps : float, optional
        Frame rate: frame ``i`` of the ``k``-th speed is at ``(k n_frames + i) / fps``;
        written to ``[optics] fps`` and, per recording, its ``start_s``.
    jitter_px : float, optional
        Standard deviation of the centre's frame-to-frame jitter (px).
    wobble_deg : float, optional
        The axis wobbles from frame to frame, uniformly within ``± wobble_deg`` of the tilt.
    name, fmt, seed, overwrite : optional
        Folder name, recording format, seed of ``numpy.random.SeedSequence`` (child 0: the
        sub-pixel centre; child ``k + 1``: the ``k``-th speed's noise, dust and jitter), and
        whether an existing non-empty folder may be written into.

    Returns
    -------
    SynthDrop
    """
    _check_modes(imaging, fmt)
    camera = camera if camera is not None else SynthCamera()
    look = look if look is not None else BrightfieldLook()
    s = recorded_settings(camera.settings, camera.binning, fmt)
    recs, centre_seed = _recordings(rpm, sample, n_frames=n_frames, fps=fps, seed=seed)
    drop_dir = _drop_dir(out_dir, name, overwrite)
    centre = _centre(s, centre_seed)
    render = dict(imaging=imaging, settings=s, look=look, centre=centre, camera=camera,
                  jitter_px=jitter_px, wobble_deg=wobble_deg)  # fmt: skip
    written = [_write_speed(rec, sample, drop_dir / recording_name(name, rec.rpm), fmt, render)
               for rec in recs]  # fmt: skip
    truth = drop_truth(
        sample, [w.record for w in written], imaging=imaging, camera=camera, settings=s,
        look=look, fps=fps, name=name, fmt=fmt, seed=seed, centre=centre, jitter_px=jitter_px,
    )  # fmt: skip
    videos = {w.video: (w.rpm, w.start_s if fps is not None else None) for w in written}
    _write_drop_files(drop_dir, truth, s, imaging=imaging, fps=fps, sample=sample, videos=videos)
    return SynthDrop(drop_dir, truth, pd.concat([w.table for w in written], ignore_index=True))


def _check_modes(imaging: str, fmt: str) -> None:
    if imaging not in IMAGING_MODES:
        raise SynthInputError(f"imaging: expected one of {IMAGING_MODES}, got {imaging!r}")
    if fmt not in FORMATS:
        raise SynthInputError(f"format: expected one of {FORMATS}, got {fmt!r}")


def _centre(s: RenderSettings, seed: np.random.SeedSequence) -> NDArray:
    """The drop's mean centre: the frame's, moved by up to half a pixel each way."""
    rows, cols = s.frame_shape
    centre = np.array([(rows - 1) / 2.0, (cols - 1) / 2.0])
    return centre + np.random.default_rng(seed).uniform(-0.5, 0.5, 2)


@dataclass(frozen=True)
class _Written:
    """One speed's recording as written: its file's name, rpm, start, truth and frame table."""

    video: str
    rpm: float
    start_s: float
    record: dict
    table: pd.DataFrame


def _write_speed(
    rec: _Recording, sample: DropSample, stem: Path, fmt: str, render: dict
) -> _Written:
    """Render one speed's frames (``render``: :func:`_render_recording`'s keywords) and write
    its recording."""
    frames, frame_records = _render_recording(rec, sample, **render)
    path = write_recording(stem, frames, fmt=fmt)
    truth = recording_truth(
        rec, path.name, frame_records, sample, render["settings"].refractive_index
    )
    table = pd.DataFrame(frame_records, columns=list(DROP_FRAME_COLUMNS))
    return _Written(
        video=path.name,
        rpm=rec.rpm,
        start_s=float(rec.times_s[0]),
        record={"name": stem.name, **truth},
        table=table.assign(recording=stem.name, rpm=rec.rpm),
    )


def _write_drop_files(
    drop_dir: Path,
    truth: dict,
    s: RenderSettings,
    *,
    imaging: str,
    fps: float | None,
    sample: DropSample,
    videos: dict[str, tuple[float, float | None]],
) -> None:
    """The drop's ``experiment.toml`` and ``truth.json``."""
    atomic_write_text(
        drop_dir / EXPERIMENT_NAME,
        drop_experiment_toml(
            settings=s,
            imaging=imaging,
            fps=fps,
            rho_drop_kg_m3=sample.rho_drop_kg_m3,
            rho_fluid_kg_m3=sample.rho_fluid_kg_m3,
            videos=videos,
        ),
    )
    atomic_write_json(drop_dir / TRUTH_NAME, truth)
