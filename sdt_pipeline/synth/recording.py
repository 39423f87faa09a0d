"""Recordings (one per rpm) and the files of a synthetic bead: frames, experiment.toml, truth."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from sdt_pipeline.io import atomic_write, atomic_write_bytes, atomic_write_json, atomic_write_text
from sdt_pipeline.synth.geometry import SynthInputError, _aspect_ratio, _profile, contour_volume_um3
from sdt_pipeline.synth.render import RenderSettings, binned_settings, random_dust, render_frame
from sdt_pipeline.synth.shapes import (
    BeadShapes,
    bead_shapes,
    buoyancy_offset_um,
    dimensionless_load,
    omega_rad_s,
    stretched_contour,
)

__all__ = [
    "EXPERIMENT_NAME",
    "FORMATS",
    "FRAME_COLUMNS",
    "TRUTH_NAME",
    "SynthBead",
    "experiment_toml",
    "recording_name",
    "render_recording",
    "synthesize_bead",
    "write_recording",
]


# Each transient frame keeps this fraction of the previous frame's gap to the steady shape (and
# offset): the relaxation after a change of speed, sampled at about one frame per half-life.
TRANSIENT_DECAY = 0.5

# Columns of the per-frame truth table of a recording (true, unmagnified lengths).
FRAME_COLUMNS = (
    "frame",
    "transient",
    "aspect_ratio",
    "d_max_um",
    "d_min_um",
    "centre_row_px",
    "centre_col_px",
    "offset_um",
    "offset_apparent_um",
)


def _footprint(
    contours: list[NDArray],
    centres: list[NDArray],
    offsets: list[float],
    *,
    settings: RenderSettings,
    tilt_deg: float,
) -> NDArray:
    """Union of the frames' bead masks (where the exact path length is > 0)."""
    mask = np.zeros(settings.frame_shape, dtype=bool)
    for contour, centre, offset in zip(contours, centres, offsets, strict=True):
        img = render_frame(
            contour,
            settings=settings,
            centre_px_rc=tuple(centre),
            tilt_deg=tilt_deg,
            offset_um=offset,
            exact=True,
        )
        mask |= img > 0
    return mask


def _touches_border(mask: NDArray) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def render_recording(
    contour_rz_um: ArrayLike,
    *,
    rng: np.random.Generator,
    settings: RenderSettings | None = None,
    n_frames: int = 6,
    n_transient: int = 2,
    start_aspect_ratio: float = 1.0,
    centre_px_rc: tuple[float, float] | None = None,
    tilt_deg: float = 0.0,
    offset_um: float = 0.0,
    transient_offset_um: float = 20.0,
    jitter_px: float = 0.3,
    dust_px_rc: ArrayLike | None = None,
    allow_clipping: bool = False,
) -> tuple[NDArray, pd.DataFrame]:
    """Render the frames of one recording at one rotation speed.

    The first ``n_transient`` frames show the bead still settling: its aspect ratio relaxes from
    ``start_aspect_ratio`` towards the steady one, frame ``i`` keeping ``TRANSIENT_DECAY**(i+1)``
    of the gap (volume kept, see :func:`stretched_contour`), and it sits ``transient_offset_um``
    times the same factor further off the axis. Every frame's centre jitters by a Gaussian of
    ``jitter_px`` in row and column. Dust is the same in every frame.

    Parameters
    ----------
    contour_rz_um : (N, 2) array_like
        Steady meridian contour (µm, ``r, z``, pole to equator).
    rng : numpy.random.Generator
        Source of all randomness.
    settings : RenderSettings, optional
        Optics and camera (default ``RenderSettings()``).
    n_frames, n_transient : int, optional
        Frames in the recording, of which the first ``n_transient`` are transient.
    start_aspect_ratio : float, optional
        Aspect ratio the transient starts from (the previous speed's, 1 from rest).
    centre_px_rc : (float, float), optional
        Mean ``(row, col)`` of the image of the axis point at the bead's equator (default the
        frame centre).
    tilt_deg : float, optional
        Tilt of the axis (see :func:`render_frame`).
    offset_um : float, optional
        Steady true offset of the bead from the axis (e.g. :func:`buoyancy_offset_um`).
    transient_offset_um : float, optional
        Extra offset of the transient frames before decay.
    jitter_px : float, optional
        Standard deviation of the centre's frame-to-frame jitter (px).
    dust_px_rc : (K, 4) array_like, optional
        Dust specks (see :func:`render_frame`); default :func:`random_dust` away from the bead.
    allow_clipping : bool, optional
        Allow the bead to touch the frame's border (otherwise :class:`SynthInputError`).

    Returns
    -------
    frames : ndarray, shape (n_frames, rows, cols)
        ``uint8``/``uint16`` frames, each ``(row, col)``.
    truth : pandas.DataFrame
        One row per frame, columns ``FRAME_COLUMNS`` (true geometry of each frame).
    """
    s = settings if settings is not None else RenderSettings()
    if not (int(n_frames) == n_frames and n_frames >= 1):
        raise SynthInputError(f"n_frames: must be an int >= 1, got {n_frames!r}")
    if not (int(n_transient) == n_transient and 0 <= n_transient < n_frames):
        raise SynthInputError(f"n_transient: must be an int in [0, n_frames), got {n_transient!r}")
    if not start_aspect_ratio >= 1.0:
        raise SynthInputError(f"start_aspect_ratio: must be >= 1, got {start_aspect_ratio!r}")
    if not jitter_px >= 0:
        raise SynthInputError(f"jitter_px: must be >= 0, got {jitter_px!r}")
    steady = np.asarray(contour_rz_um, dtype=float)
    d_steady = _aspect_ratio(steady)
    rows, cols = s.frame_shape
    base = (
        np.array([(rows - 1) / 2.0, (cols - 1) / 2.0])
        if centre_px_rc is None
        else np.asarray(centre_px_rc, dtype=float)
    )
    contours, centres, offsets, records = [], [], [], []
    for i in range(n_frames):
        transient = i < n_transient
        if transient:
            remaining = TRANSIENT_DECAY ** (i + 1)
            d = d_steady + (start_aspect_ratio - d_steady) * remaining
            contour = stretched_contour(steady, d)
            offset = offset_um + transient_offset_um * remaining
        else:
            contour, offset = steady, offset_um
        centre = base + rng.normal(0.0, jitter_px, size=2) if jitter_px > 0 else base.copy()
        prof = _profile(contour)
        contours.append(contour)
        centres.append(centre)
        offsets.append(offset)
        records.append(
            {
                "frame": i,
                "transient": transient,
                "aspect_ratio": prof.half_length_um / prof.r_max_um,
                "d_max_um": 2.0 * prof.half_length_um,
                "d_min_um": 2.0 * prof.r_max_um,
                "centre_row_px": centre[0],
                "centre_col_px": centre[1],
                "offset_um": offset,
                "offset_apparent_um": s.refractive_index * offset,
            }
        )
    footprint = _footprint(contours, centres, offsets, settings=s, tilt_deg=tilt_deg)
    if not allow_clipping and _touches_border(footprint):
        raise SynthInputError(
            f"the bead (d = {d_steady:.3g}, length {records[-1]['d_max_um']:.0f} µm) does not fit "
            f"in the {rows} x {cols} px frame at {s.pixel_size_um} µm/px; use a larger frame, "
            "smaller pixels or allow_clipping"
        )
    dust = (
        random_dust(s, rng, avoid_mask=footprint)
        if dust_px_rc is None
        else np.asarray(dust_px_rc, dtype=float).reshape(-1, 4)
    )
    frames = np.stack(
        [
            render_frame(
                contour,
                settings=s,
                centre_px_rc=tuple(centre),
                tilt_deg=tilt_deg,
                offset_um=offset,
                dust_px_rc=dust,
                rng=rng,
            )
            for contour, centre, offset in zip(contours, centres, offsets, strict=True)
        ]
    )
    return frames, pd.DataFrame.from_records(records, columns=list(FRAME_COLUMNS))


# Recording formats (all lossless), and the names of a bead folder's two text files.
FORMATS = ("png", "tiff", "avi")
TRUTH_NAME = "truth.json"
EXPERIMENT_NAME = "experiment.toml"
# A lossless AVI codec that OpenCV's FFmpeg writes and reads back bit for bit (8-bit grey,
# even frame sizes); other codecs (MJPG, ...) would bias sub-pixel edges.
AVI_FOURCC = "FFV1"
AVI_FPS = 10.0  # nominal: the analysis does not use time


def recording_name(bead: str, rpm: float) -> str:
    """File or folder stem of a recording.

    Parameters
    ----------
    bead : str
        Bead name.
    rpm : float
        Rotation speed.

    Returns
    -------
    str
        ``<bead>_<rpm>rpm`` (so the rpm can also be read from the name).
    """
    return f"{bead}_{rpm:g}rpm"


def write_recording(stem: Path, frames: NDArray, *, fmt: str) -> Path:
    """Write ``frames`` ((n, rows, cols) uint8/uint16) losslessly as one recording.

    Parameters
    ----------
    stem : Path
        Path without extension: ``stem/frame_0001.png``... (``"png"``), ``stem.tif``
        (``"tiff"``: multi-page, deflate with a horizontal predictor) or ``stem.avi``
        (``"avi"``: FFV1, 8-bit, even frame sizes only).
    frames : ndarray
        The frames, ``(row, col)`` each.
    fmt : {"png", "tiff", "avi"}
        Format.

    Returns
    -------
    Path
        The recording's file or folder.
    """
    import cv2
    import tifffile

    if fmt not in FORMATS:
        raise SynthInputError(f"format: expected one of {FORMATS}, got {fmt!r}")
    frames = np.asarray(frames)
    if frames.ndim != 3 or frames.dtype not in (np.uint8, np.uint16):
        raise SynthInputError("frames: expected an (n, rows, cols) uint8 or uint16 array")
    if fmt == "png":
        # on noisy frames the "sub" filter at level 6 compresses best (30 % smaller than the
        # adaptive default) and ~20 times faster than level 9, which LZ77 matching cannot help
        png_params = [
            cv2.IMWRITE_PNG_FILTER,
            cv2.IMWRITE_PNG_FILTER_SUB,
            cv2.IMWRITE_PNG_COMPRESSION,
            6,
        ]
        folder = Path(stem)
        folder.mkdir(parents=True, exist_ok=True)
        for i, frame in enumerate(frames, start=1):
            ok, buf = cv2.imencode(".png", frame, png_params)
            if not ok:
                raise SynthInputError(f"{folder}: OpenCV could not encode frame {i} as PNG")
            atomic_write_bytes(folder / f"frame_{i:04d}.png", buf.tobytes())
        return folder
    if fmt == "tiff":
        path = Path(stem).with_name(Path(stem).name + ".tif")
        atomic_write(
            path,
            lambda p: tifffile.imwrite(
                p, frames, compression="zlib", predictor=True, photometric="minisblack"
            ),
        )
        return path
    path = Path(stem).with_name(Path(stem).name + ".avi")
    rows, cols = frames.shape[1:]
    if frames.dtype != np.uint8 or rows % 2 or cols % 2:
        raise SynthInputError(
            f"{path}: AVI ({AVI_FOURCC}) needs 8-bit frames of even size, got "
            f"{frames.dtype} {rows} x {cols}; use png or tiff"
        )

    def write_avi(tmp: Path) -> None:
        video = tmp.with_name(tmp.name + ".avi")  # OpenCV picks the container by extension
        try:
            writer = cv2.VideoWriter(
                str(video),
                cv2.CAP_FFMPEG,
                cv2.VideoWriter_fourcc(*AVI_FOURCC),
                AVI_FPS,
                (cols, rows),
                False,
            )
            if not writer.isOpened():
                raise SynthInputError(f"{path}: this OpenCV cannot write {AVI_FOURCC} AVI")
            for frame in frames:
                writer.write(frame)
            writer.release()
            _check_lossless(video, frames)
            video.replace(tmp)
        finally:
            video.unlink(missing_ok=True)

    atomic_write(path, write_avi)
    return path


def _check_lossless(video: Path, frames: NDArray) -> None:
    """Decode ``video`` and require it to equal ``frames`` exactly."""
    import cv2

    cap = cv2.VideoCapture(str(video))
    try:
        for i, frame in enumerate(frames):
            ok, got = cap.read()
            if not ok:
                raise SynthInputError(f"{video}: frame {i + 1} cannot be read back")
            if got.ndim == 3:
                got = got[:, :, 0]
            if not np.array_equal(got, frame):
                raise SynthInputError(f"{video}: the codec altered frame {i + 1}; use png/tiff")
    finally:
        cap.release()


def experiment_toml(
    *,
    settings: RenderSettings,
    rho_bead_kg_m3: float,
    rho_fluid_kg_m3: float,
    videos: dict[str, float],
    R0_um: float | None = None,
    R0_err_um: float | None = None,
) -> str:
    """Text of an ``experiment.toml`` (the README's format) describing synthetic recordings.

    Parameters
    ----------
    settings : RenderSettings
        The optics as rendered (pixel size, refractive index, axis, capillary diameter).
    rho_bead_kg_m3, rho_fluid_kg_m3 : float
        Densities.
    videos : dict of str to float
        Recording file or folder name -> rpm (the ``[videos]`` table).
    R0_um, R0_err_um : float, optional
        The rest radius and its uncertainty, written only when given.

    Returns
    -------
    str
        TOML text.
    """
    lines = [
        "# Synthetic recordings made by sdt-synth (sdt-pipeline); the truth is in truth.json.",
        "[optics]",
        f"pixel_size_um = {settings.pixel_size_um!r}",
        f"refractive_index = {settings.refractive_index!r}",
        f'axis = "{settings.axis}"',
        "",
        "[sample]",
        f"rho_bead_kg_m3 = {float(rho_bead_kg_m3)!r}",
        f"rho_fluid_kg_m3 = {float(rho_fluid_kg_m3)!r}",
    ]
    if R0_um is not None:
        lines.append(f"R0_um = {float(R0_um)!r}")
    if R0_err_um is not None:
        lines.append(f"R0_err_um = {float(R0_err_um)!r}")
    lines += [f"capillary_diameter_mm = {settings.capillary_diameter_um / 1000.0!r}", ""]
    lines.append("[videos]")
    lines += [f'"{name}" = {float(rpm):g}' for name, rpm in videos.items()]
    return "\n".join(lines) + "\n"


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


def synthesize_bead(
    out_dir: str | Path,
    *,
    rpm: ArrayLike | None = None,
    G0_Pa: float | None = None,
    Gamma_N_m: float | None = None,
    R0_um: float | None = None,
    rho_bead_kg_m3: float = 997.0,
    rho_fluid_kg_m3: float = 1900.0,
    shapes: BeadShapes | None = None,
    source: str = "auto",
    mesh: str | int = "default",
    name: str = "B1",
    settings: RenderSettings | None = None,
    binning: int = 1,
    n_frames: int = 6,
    n_transient: int = 2,
    fmt: str = "png",
    seed: int = 0,
    tilt_deg: float = 0.0,
    jitter_px: float = 0.3,
    transient_offset_um: float = 20.0,
    viscosity_Pa_s: float | None = None,
    write_R0: bool = True,
    R0_err_um: float | None = None,
    allow_clipping: bool = False,
    overwrite: bool = False,
) -> SynthBead:
    """Render one bead's recordings (one per rpm) with ``experiment.toml`` and ``truth.json``.

    The shapes come from the forward model for ``(G0_Pa, Gamma_N_m, R0_um, rho_bead_kg_m3,
    rho_fluid_kg_m3, rpm)`` (see :func:`bead_shapes`) or are given as ``shapes``. Speeds are
    rendered in increasing order, each recording's transient starting from the previous speed's
    shape (the first from rest). The steady offset is the inviscid (or viscous) buoyancy offset
    (:func:`buoyancy_offset_um`). Everything random derives from ``seed``: with
    ``children = numpy.random.SeedSequence(seed).spawn(n_rpm + 1)``, ``children[0]`` draws the
    bead's sub-pixel centre and ``children[k + 1]`` the ``k``-th speed's recording (in increasing
    rpm) through :func:`render_recording`, so each recording can be re-rendered alone from
    ``truth.json``.

    Parameters
    ----------
    out_dir : str or Path
        The ``video_dir``; the bead's files go to ``out_dir/name/``.
    rpm : array_like, optional
        Rotation speeds (required unless ``shapes`` is given).
    G0_Pa, Gamma_N_m, R0_um : float, optional
        Shear modulus, interfacial energy and rest radius (required unless ``shapes``).
    rho_bead_kg_m3, rho_fluid_kg_m3 : float, optional
        Densities (default water in Fomblin Y).
    shapes : BeadShapes, optional
        Explicit shapes; ``R0_um`` is then taken from their volume unless given.
    source, mesh : optional
        Shape source and FE mesh for :func:`bead_shapes`.
    name : str, optional
        Bead name (folder and recording prefix).
    settings : RenderSettings, optional
        Camera and optics before binning (default the paper's set-up).
    binning : int, optional
        Camera binning (see :func:`binned_settings`).
    n_frames, n_transient : int, optional
        Frames per recording and how many of them are transient.
    fmt : {"png", "tiff", "avi"}, optional
        Recording format (see :func:`write_recording`).
    seed : int, optional
        Seed of ``numpy.random.SeedSequence``.
    tilt_deg : float, optional
        Tilt of the capillary axis in the image.
    jitter_px, transient_offset_um : float, optional
        See :func:`render_recording`.
    viscosity_Pa_s : float, optional
        Outer fluid's viscosity for the buoyancy offset (``None``: inviscid limit).
    write_R0 : bool, optional
        Write ``R0_um`` (and ``R0_err_um``) into ``experiment.toml`` as if measured at rest;
        otherwise the analysis must measure it from the bead's volume.
    R0_err_um : float, optional
        Uncertainty written with ``R0_um``.
    allow_clipping : bool, optional
        Allow the bead to leave the frame.
    overwrite : bool, optional
        Write into an existing, non-empty bead folder (same-named files are replaced, others
        left alone); otherwise such a folder is an error, so that stale recordings of another
        run cannot mix with these.

    Returns
    -------
    SynthBead
    """
    if not name or any(ch in name for ch in '/\\"') or name.startswith("."):
        raise SynthInputError(f"name: {name!r} is not a usable folder name")
    base_settings = settings if settings is not None else RenderSettings()
    s = binned_settings(base_settings, binning)
    if fmt not in FORMATS:
        raise SynthInputError(f"format: expected one of {FORMATS}, got {fmt!r}")
    if shapes is None:
        if rpm is None or G0_Pa is None or Gamma_N_m is None or R0_um is None:
            raise SynthInputError(
                "synthesize_bead: give rpm, G0_Pa, Gamma_N_m and R0_um, or shapes"
            )
        shapes = bead_shapes(
            rpm,
            G0_Pa=G0_Pa,
            Gamma_N_m=Gamma_N_m,
            R0_um=R0_um,
            rho_bead_kg_m3=rho_bead_kg_m3,
            rho_fluid_kg_m3=rho_fluid_kg_m3,
            source=source,
            mesh=mesh,
        )
    elif rpm is not None and tuple(np.asarray(rpm, float).ravel()) != shapes.rpm:
        raise SynthInputError("synthesize_bead: rpm disagrees with shapes.rpm")
    volumes = np.array([contour_volume_um3(c) for c in shapes.contours_rz_um])
    r0_volume_um = float((3.0 * volumes.mean() / (4.0 * np.pi)) ** (1.0 / 3.0))
    r0 = float(R0_um) if R0_um is not None else r0_volume_um
    if G0_Pa is not None and Gamma_N_m is not None:
        alpha, beta = dimensionless_load(
            shapes.rpm,
            G0_Pa=G0_Pa,
            Gamma_N_m=Gamma_N_m,
            R0_um=r0,
            rho_bead_kg_m3=rho_bead_kg_m3,
            rho_fluid_kg_m3=rho_fluid_kg_m3,
        )
    else:
        alpha = np.array(shapes.alpha) if shapes.alpha is not None else None
        beta = shapes.beta
    offsets = buoyancy_offset_um(
        shapes.rpm,
        rho_bead_kg_m3=rho_bead_kg_m3,
        rho_fluid_kg_m3=rho_fluid_kg_m3,
        R0_um=r0,
        viscosity_Pa_s=viscosity_Pa_s,
    )
    bead_dir = Path(out_dir) / name
    if not overwrite and bead_dir.is_dir() and any(bead_dir.iterdir()):
        raise SynthInputError(f"{bead_dir}: exists and is not empty (use overwrite)")
    bead_dir.mkdir(parents=True, exist_ok=True)
    seeds = np.random.SeedSequence(seed).spawn(len(shapes.rpm) + 1)
    bead_rng = np.random.default_rng(seeds[0])
    rows, cols = s.frame_shape
    centre = np.array([(rows - 1) / 2.0, (cols - 1) / 2.0]) + bead_rng.uniform(-0.5, 0.5, 2)

    order = np.argsort(shapes.rpm, kind="stable")
    previous_d = 1.0
    videos: dict[str, float] = {}
    recordings: list[dict] = []
    tables = []
    for k in order:
        rpm_k = shapes.rpm[k]
        contour = shapes.contours_rz_um[k]
        frames, table = render_recording(
            contour,
            rng=np.random.default_rng(seeds[k + 1]),
            settings=s,
            n_frames=n_frames,
            n_transient=n_transient,
            start_aspect_ratio=previous_d,
            centre_px_rc=tuple(centre),
            tilt_deg=tilt_deg,
            offset_um=float(offsets[k]),
            transient_offset_um=transient_offset_um,
            jitter_px=jitter_px,
            allow_clipping=allow_clipping,
        )
        stem = recording_name(name, rpm_k)
        path = write_recording(bead_dir / stem, frames, fmt=fmt)
        videos[path.name] = rpm_k
        prof = _profile(contour)
        recordings.append(
            {
                "name": stem,
                "path": path.name,
                "rpm": rpm_k,
                "omega_rad_s": float(omega_rad_s(rpm_k)),
                "alpha": None if alpha is None else float(alpha[k]),
                "aspect_ratio": prof.half_length_um / prof.r_max_um,
                "d_max_um": 2.0 * prof.half_length_um,
                "d_min_um": 2.0 * prof.r_max_um,
                "volume_um3": prof.volume_um3,
                "offset_um": float(offsets[k]),
                "offset_apparent_um": s.refractive_index * float(offsets[k]),
                "n_frames": int(n_frames),
                "n_transient": int(n_transient),
                "frames": table.to_dict(orient="records"),
                "contour_rz_um": np.asarray(contour).tolist(),
            }
        )
        tables.append(table.assign(recording=stem, rpm=rpm_k))
        previous_d = _aspect_ratio(contour)

    truth = {
        "synthetic": True,
        "generator": f"sdt_pipeline.synth (sdt-pipeline {_version()})",
        "bead": name,
        "G0_Pa": G0_Pa,
        "Gamma_N_m": Gamma_N_m,
        "Gamma_mN_m": None if Gamma_N_m is None else 1e3 * Gamma_N_m,
        "R0_um": r0,
        "R0_from_volume_um": r0_volume_um,
        "rho_bead_kg_m3": float(rho_bead_kg_m3),
        "rho_fluid_kg_m3": float(rho_fluid_kg_m3),
        "delta_rho_kg_m3": float(rho_fluid_kg_m3 - rho_bead_kg_m3),
        "beta": None if beta is None else float(beta),
        "rpm": [float(r) for r in sorted(shapes.rpm)],
        "aspect_ratio": [float(shapes.aspect_ratio[i]) for i in order],
        "alpha": None if alpha is None else [float(alpha[i]) for i in order],
        "shape_source": shapes.source,
        "shape_detail": shapes.detail,
        "seed": int(seed),
        "format": fmt,
        "binning": int(binning),
        "settings": s.to_dict(),
        "settings_before_binning": base_settings.to_dict(),
        "tilt_deg": float(tilt_deg),
        "centre_px_rc": centre.tolist(),
        "jitter_px": float(jitter_px),
        "transient_offset_um": float(transient_offset_um),
        "transient_decay": TRANSIENT_DECAY,
        "viscosity_Pa_s": viscosity_Pa_s,
        "R0_written": bool(write_R0),
        "R0_err_um": R0_err_um if write_R0 else None,
        "recordings": recordings,
    }
    atomic_write_text(
        bead_dir / EXPERIMENT_NAME,
        experiment_toml(
            settings=s,
            rho_bead_kg_m3=rho_bead_kg_m3,
            rho_fluid_kg_m3=rho_fluid_kg_m3,
            videos=videos,
            R0_um=r0 if write_R0 else None,
            R0_err_um=R0_err_um if write_R0 else None,
        ),
    )
    atomic_write_json(bead_dir / TRUTH_NAME, truth)
    frames_df = pd.concat(tables, ignore_index=True)
    return SynthBead(bead_dir=bead_dir, truth=truth, frames=frames_df)


def _version() -> str:
    from sdt_pipeline import __version__

    return __version__
