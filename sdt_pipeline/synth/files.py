"""The files of a synthetic bead: lossless recordings (PNG folders, TIFF, AVI) and the
``experiment.toml`` that describes them."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import tifffile
from numpy.typing import NDArray

from sdt_pipeline.io import atomic_write, atomic_write_bytes
from sdt_pipeline.synth.geometry import SynthInputError
from sdt_pipeline.synth.settings import RenderSettings, binned_settings

__all__ = [
    "EXPERIMENT_NAME",
    "FORMATS",
    "TRUTH_NAME",
    "experiment_toml",
    "recorded_settings",
    "recording_name",
    "sample_folder",
    "write_recording",
]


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


def recorded_settings(settings: RenderSettings, binning: int, fmt: str) -> RenderSettings:
    """The settings of the frames as recorded: binned (:func:`binned_settings`) and, for an AVI
    of a binned camera, cut to an even size (FFV1 holds only even ones).

    The binned frame loses its last row and/or column (as a camera's region of interest one
    binned pixel smaller): the pixel size and every pixel's position stay, so a centre given
    in the recorded frame is the true one. An unbinned frame of odd size is not cut (the size
    asked for): :func:`write_recording` refuses it for AVI.

    Parameters
    ----------
    settings : RenderSettings
        The unbinned camera.
    binning : int
        Pixels per side summed (1 = unchanged).
    fmt : {"png", "tiff", "avi"}
        The recording's format.

    Returns
    -------
    RenderSettings
    """
    s = binned_settings(settings, binning)
    if fmt != "avi" or binning == 1:
        return s
    rows, cols = s.frame_shape
    return RenderSettings(**{**s.to_dict(), "frame_shape": (rows - rows % 2, cols - cols % 2)})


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
    if fmt not in FORMATS:
        raise SynthInputError(f"format: expected one of {FORMATS}, got {fmt!r}")
    frames = np.asarray(frames)
    if frames.ndim != 3 or frames.dtype not in (np.uint8, np.uint16):
        raise SynthInputError("frames: expected an (n, rows, cols) uint8 or uint16 array")
    writers = {"png": _write_png, "tiff": _write_tiff, "avi": _write_avi}
    return writers[fmt](Path(stem), frames)


def _write_png(stem: Path, frames: NDArray) -> Path:
    """A folder ``stem/`` of ``frame_0001.png``, ..."""
    # on noisy frames the "sub" filter at level 6 compresses best (30 % smaller than the
    # adaptive default) and ~20 times faster than level 9, which LZ77 matching cannot help
    png_params = [
        cv2.IMWRITE_PNG_FILTER,
        cv2.IMWRITE_PNG_FILTER_SUB,
        cv2.IMWRITE_PNG_COMPRESSION,
        6,
    ]
    folder = stem
    folder.mkdir(parents=True, exist_ok=True)
    for i, frame in enumerate(frames, start=1):
        ok, buf = cv2.imencode(".png", frame, png_params)
        if not ok:
            raise SynthInputError(f"{folder}: OpenCV could not encode frame {i} as PNG")
        atomic_write_bytes(folder / f"frame_{i:04d}.png", buf.tobytes())
    return folder


def _write_tiff(stem: Path, frames: NDArray) -> Path:
    """A multi-page ``stem.tif`` (deflate with a horizontal predictor)."""
    path = stem.with_name(stem.name + ".tif")
    atomic_write(
        path,
        lambda p: tifffile.imwrite(
            p, frames, compression="zlib", predictor=True, photometric="minisblack"
        ),
    )
    return path


def _write_avi(stem: Path, frames: NDArray) -> Path:
    """``stem.avi`` in :data:`AVI_FOURCC`, decoded again and checked to be lossless."""
    path = stem.with_name(stem.name + ".avi")
    rows, cols = frames.shape[1:]
    if frames.dtype != np.uint8:
        raise SynthInputError(
            f"{path}: AVI ({AVI_FOURCC}) holds 8-bit frames only, got {frames.dtype}; use "
            "--bit-depth 8, or --format png or tiff"
        )
    if rows % 2 or cols % 2:
        raise SynthInputError(
            f"{path}: AVI ({AVI_FOURCC}) holds frames of even size only, got {rows} x {cols}; "
            "give an even --frame-shape, or --format png or tiff"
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


def sample_folder(out_dir: str | Path, name: str, *, overwrite: bool) -> Path:
    """The folder ``out_dir/name`` of a synthetic bead or drop, created; refused when it holds
    files and ``overwrite`` is off."""
    folder = Path(out_dir) / name
    if not overwrite and folder.is_dir() and any(folder.iterdir()):
        raise SynthInputError(
            f"{folder}: exists and is not empty (sdt-synth --overwrite, or overwrite=True, "
            "writes into it)"
        )
    folder.mkdir(parents=True, exist_ok=True)
    return folder
