"""Read the frames of a recording: one reader per file suffix, and folders of frames.

A recording is one of

- a video file (``.avi``, ``.mp4``, ``.mov``, ``.mkv``; decoded by OpenCV),
- a TIFF file (``.tif``, ``.tiff``; one frame per page, read by tifffile), or another single
  image (``.png``, ``.bmp``: a one-frame recording),
- a *frame folder*: a folder of image files (PNG/TIFF/BMP, read in natural order).

:data:`READERS` maps each file suffix to its :class:`Reader`; a new format is a reader function
and an entry there. Frames are 2-D arrays indexed ``(row, col)``. A colour recording is reduced
to the channel that carries the fluorescence (the one with the largest spread between
background and bright pixels, chosen once per recording on its first frame), not to a grey
average.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import tifffile

from sdt_pipeline.errors import RecordingError

__all__ = [
    "IMAGE_SUFFIXES",
    "READERS",
    "TIFF_SUFFIXES",
    "VIDEO_SUFFIXES",
    "Reader",
    "count_frames",
    "read_frames",
]

# Percentiles of a channel giving its background level and its bright (bead) level.
_CHANNEL_LOW_PCT, _CHANNEL_HIGH_PCT = 50.0, 99.5
# A video decoding fewer than this fraction of the frames its header announces is truncated.
_TRUNCATED_FRACTION = 0.9


def _fluorescence_channel(frame: np.ndarray) -> int:
    """Index of the channel with the largest background-to-bright spread."""
    step = max(1, min(frame.shape[:2]) // 256)  # a subsample is enough to rank channels
    sub = frame[::step, ::step].reshape(-1, frame.shape[2]).astype(np.float32)
    lo, hi = np.percentile(sub, [_CHANNEL_LOW_PCT, _CHANNEL_HIGH_PCT], axis=0)
    return int(np.argmax(hi - lo))


class _ChannelPicker:
    """Reduce colour frames to one channel, chosen on the first colour frame."""

    def __init__(self, path: Path):
        self.path, self.channel = path, None

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        if frame.ndim == 2:
            return frame
        if frame.ndim != 3 or frame.shape[2] not in (3, 4):
            raise RecordingError(f"{self.path}: unsupported frame shape {frame.shape}")
        if frame.shape[2] == 4:  # drop alpha
            frame = frame[:, :, :3]
        if self.channel is None:
            self.channel = _fluorescence_channel(frame)
        # a contiguous copy: later full-frame passes on a strided view cost far more
        return np.ascontiguousarray(frame[:, :, self.channel])


def _iter_video(path: Path) -> Iterator[np.ndarray]:
    """The frames of a video file, decoded by OpenCV (colour reduced to one channel)."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise RecordingError(f"{path}: cannot be opened as a video")
        announced = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        pick = _ChannelPicker(path)
        n = 0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            n += 1
            yield pick(frame)
        if n == 0:
            raise RecordingError(f"{path}: no frame could be decoded (unreadable or empty video)")
        # The header count can be off by a frame or so; a large shortfall means truncation.
        if announced > 0 and n < announced * _TRUNCATED_FRACTION:
            raise RecordingError(
                f"{path}: truncated video (decoded {n} of the {announced} frames announced)"
            )
    finally:
        cap.release()


def _iter_tiff(path: Path) -> Iterator[np.ndarray]:
    """The frames of a TIFF file: one per page (several per page for ImageJ-style stacks)."""
    try:
        tif = tifffile.TiffFile(path)
    except Exception as exc:  # tifffile raises many types for a damaged file
        raise RecordingError(f"{path}: cannot be read as a TIFF ({exc})") from None
    with tif:
        pick = _ChannelPicker(path)
        n = 0
        for i, page in enumerate(tif.pages):
            try:
                data = page.asarray()
            except Exception as exc:
                raise RecordingError(f"{path}: page {i} cannot be decoded ({exc})") from None
            rgb = page.photometric == tifffile.PHOTOMETRIC.RGB
            if rgb and data.ndim == 3 and data.shape[0] in (3, 4) and data.shape[-1] not in (3, 4):
                data = np.moveaxis(data, 0, -1)  # planar (channel-first) colour
            # ImageJ-style stacks may put several frames in one page array
            frames = data if data.ndim == 3 and data.shape[-1] not in (3, 4) else [data]
            for frame in frames:
                n += 1
                yield pick(np.asarray(frame))
        if n == 0:
            raise RecordingError(f"{path}: the TIFF holds no image")


def _read_tiff_image(path: Path) -> np.ndarray:
    """The one image of a TIFF file that is a frame of a folder."""
    frames = list(_iter_tiff(path))
    if len(frames) != 1:
        raise RecordingError(f"{path}: a frame of a folder must be a single image")
    return frames[0]


def _read_opencv_image(path: Path) -> np.ndarray:
    """One PNG/BMP image, colour channels in RGB(A) order like tifffile's."""
    data = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if data is None:
        raise RecordingError(f"{path}: cannot be read as an image")
    if data.ndim == 3:  # OpenCV gives BGR(A); make it RGB(A) like tifffile
        data = data[:, :, [2, 1, 0, *range(3, data.shape[2])]]
    return data


def _iter_single_image(path: Path) -> Iterator[np.ndarray]:
    """A one-frame recording."""
    yield _ChannelPicker(path)(_read_opencv_image(path))


@dataclass(frozen=True)
class Reader:
    """How a file of one suffix is read.

    Attributes
    ----------
    frames : callable
        ``frames(path)`` yields the frames of a recording stored in such a file (2-D, or colour
        ``(row, col, channel)`` reduced by the reader to the fluorescence channel).
    image : callable or None
        ``image(path)`` reads one such file as one frame of a frame folder (a colour frame may
        be returned as such: the folder's reader picks one channel for all its frames); None
        for formats that are recordings only (videos).
    """

    frames: Callable[[Path], Iterator[np.ndarray]]
    image: Callable[[Path], np.ndarray] | None = None


_VIDEO = Reader(frames=_iter_video)
_TIFF = Reader(frames=_iter_tiff, image=_read_tiff_image)
_OPENCV_IMAGE = Reader(frames=_iter_single_image, image=_read_opencv_image)

#: File suffix (lower case) -> its reader.
READERS: dict[str, Reader] = {
    ".avi": _VIDEO,
    ".mp4": _VIDEO,
    ".mov": _VIDEO,
    ".mkv": _VIDEO,
    ".tif": _TIFF,
    ".tiff": _TIFF,
    ".png": _OPENCV_IMAGE,
    ".bmp": _OPENCV_IMAGE,
}
#: Suffixes of files that are recordings only (never a frame of a folder).
VIDEO_SUFFIXES = frozenset(s for s, r in READERS.items() if r.image is None)
#: Suffixes of images: a one-frame (or multi-page TIFF) recording, or a frame of a folder.
IMAGE_SUFFIXES = frozenset(s for s, r in READERS.items() if r.image is not None)
TIFF_SUFFIXES = frozenset(s for s, r in READERS.items() if r is _TIFF)


def _natural_key(path: Path) -> list[int | str]:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", path.name)]


def _iter_folder(path: Path) -> Iterator[np.ndarray]:
    """The frames of a frame folder: its images in natural order, all of one size."""
    files = sorted(
        (p for p in path.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES),
        key=_natural_key,
    )
    if not files:
        raise RecordingError(f"{path}: the folder holds no PNG/TIFF/BMP image")
    pick = _ChannelPicker(path)
    shape = None
    for f in files:
        frame = pick(READERS[f.suffix.lower()].image(f))
        if shape is not None and frame.shape != shape:
            raise RecordingError(f"{f}: size {frame.shape} differs from the other frames {shape}")
        shape = frame.shape
        yield frame


def read_frames(path: str | Path, *, native: bool = False) -> Iterator[np.ndarray]:
    """Yield the frames of a recording, one 2-D ``(row, col)`` array each.

    Parameters
    ----------
    path : path
        Video file, TIFF (one frame per page), single image, or folder of images.
    native : bool, keyword-only
        Yield the stored dtype (``uint8``/``uint16``...) instead of ``float64``: saves a full-frame
        conversion when the caller does not need floats.

    Yields
    ------
    ndarray
        One frame, ``float64`` by default, the fluorescence channel for colour data.

    Raises
    ------
    RecordingError
        Unreadable, empty or truncated file, a frame of another size (naming the file). For a
        video the error may come after the frames that could be decoded.
    """
    path = Path(path)
    if path.is_dir():
        frames = _iter_folder(path)
    elif not path.is_file():
        raise RecordingError(f"{path}: no such file or folder")
    elif path.suffix.lower() in READERS:
        frames = READERS[path.suffix.lower()].frames(path)
    else:
        raise RecordingError(f"{path}: unknown recording type '{path.suffix}'")
    for frame in frames:
        yield frame if native else frame.astype(np.float64)


def count_frames(path: str | Path) -> int:
    """Number of frames of a recording, counted by decoding (headers can be wrong)."""
    return sum(1 for _ in read_frames(path, native=True))
