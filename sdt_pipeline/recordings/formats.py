"""How each file format is read: the frames of a video, of a TIFF, of a single image.

:data:`READERS` maps each file suffix to its :class:`Reader` (a new format is a reader function
and an entry there); a colour frame is reduced to the channel that carries the fluorescence
(:class:`ChannelPicker`, :func:`~sdt_pipeline.recordings.channels.fluorescence_channel`), or
a JPEG to its luma where the luma carries it (MJPG videos: :mod:`~sdt_pipeline.recordings.mjpeg`;
JPEG frame folders: :func:`folder_luma`); each frame slot is a :class:`FrameRead`
(its image, or why it was lost). Reading a recording as a whole (folders of frames, frames of
another size, reading ahead) is :mod:`~sdt_pipeline.recordings.readers`'.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from sdt_pipeline.errors import RecordingError
from sdt_pipeline.recordings.channels import fluorescence_channel, luma_carries
from sdt_pipeline.recordings.mjpeg import VideoFrames, jpeg_luma
from sdt_pipeline.recordings.quiet import NativeStderr
from sdt_pipeline.recordings.quiet import native_said as _said

if TYPE_CHECKING:  # imported where a TIFF is opened (open_tiff)
    import tifffile

__all__ = [
    "IMAGE_SUFFIXES",
    "READERS",
    "TIFF_SUFFIXES",
    "VIDEO_SUFFIXES",
    "ChannelPicker",
    "FrameRead",
    "Reader",
    "folder_image",
    "folder_luma",
    "open_tiff",
    "own_channel",
    "rgb_page",
    "tiff_announced",
    "tiff_page_count",
    "tiff_page_image",
    "truncated_reason",
    "video_reads",
    "video_slot",
]

# What tifffile says of a damaged file ("invalid page offset") goes to the log of a run (its
# records still propagate) but never to a bare terminal: the frames' reasons say it in a line.
logging.getLogger("tifffile").addHandler(logging.NullHandler())


@dataclass(frozen=True)
class FrameRead:
    """One frame slot of a recording: its image, or why it has none.

    Attributes
    ----------
    index : int
        Position in the recording (0-based; the ``frame`` column of the frame table).
    image : ndarray or None
        The frame, or None when it was lost.
    loss : str or None
        ``"unreadable"`` or ``"missing"`` (frame flag words) when lost.
    reason : str
        Why it was lost, naming the file (empty when not lost).
    """

    index: int
    image: np.ndarray | None
    loss: str | None = None
    reason: str = ""


class ChannelPicker:
    """Reduce colour frames to one channel, chosen on the first colour frame (or given: the
    recording's, when reading a range of its frames)."""

    def __init__(self, path: Path, channel: int | None = None):
        self.path, self.channel = path, channel

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        if frame.ndim == 2:
            return frame
        if frame.ndim != 3 or frame.shape[2] not in (3, 4):
            raise RecordingError(f"{self.path}: unsupported frame shape {frame.shape}")
        if self.channel is None:
            self.channel = fluorescence_channel(frame[:, :, :3])  # alpha is never the one
        # a contiguous copy: later full-frame passes on a strided view cost far more; OpenCV's
        # copy of a camera's 8/16-bit channel costs a third of numpy's
        if frame.dtype in (np.uint8, np.uint16) and frame.flags.c_contiguous:
            return cv2.extractChannel(frame, self.channel)
        return np.ascontiguousarray(frame[:, :, self.channel])


def truncated_reason(path: Path, *, decoded: int, announced: int, frame: int) -> str:
    """Why frame ``frame`` of a truncated recording is missing (its header announced
    ``announced`` frames; ``decoded`` could be decoded). Decoding a video also stops at a frame
    FFmpeg cannot decode inside the file: the frames it gives after one are not to be trusted
    (concealed, shifted). A TIFF stack's count is its ImageDescription's
    (:func:`tiff_announced`)."""
    if path.suffix.lower() in TIFF_SUFFIXES:
        return (
            f"{path}: truncated TIFF stack (it ends after {decoded} of the {announced} frames its "
            f"ImageDescription announces; frame {frame} is missing)"
        )
    return (
        f"{path}: truncated or damaged video (decoding stopped after {decoded} of the "
        f"{announced} frames its header announces; frame {frame} is missing)"
    )


def tiff_announced(tif: tifffile.TiffFile) -> int | None:
    """The frames a TIFF stack's own metadata announces, or None when it announces none.

    tifffile's ImageDescription (``{"shape": [5, 487, 650]}``: one per series, over frames of
    its first page's shape) or ImageJ's (``images=5``). A truncated file loses pages, not this
    count: frames it announces beyond its pages are missing.
    """
    try:
        if (imagej := tif.imagej_metadata) and isinstance(imagej.get("images"), int):
            return int(imagej["images"])
        shaped = tif.shaped_metadata
        if not shaped or not tif.pages:
            return None
        per_frame = int(np.prod(tif.pages[0].shape))
        sizes = [int(np.prod(meta["shape"])) for meta in shaped]
    except Exception:  # a damaged description announces nothing
        return None
    if per_frame <= 0 or any(size % per_frame for size in sizes):
        return None
    return sum(size // per_frame for size in sizes)


def video_slot(
    index: int, frame: np.ndarray | str, pick: ChannelPicker | None, reused: int
) -> FrameRead:
    """Frame slot ``index`` of a video from what ``video.read()`` gave: its channel in an array
    of its own (``pick``), or the frame as decoded (None; the decoder writes into it again
    ``reused`` reads later), or why it was lost."""
    if isinstance(frame, str):
        return FrameRead(index, None, "unreadable", frame)
    return FrameRead(index, frame if pick is None else own_channel(frame, pick, reused))


def own_channel(frame: np.ndarray, pick: ChannelPicker, reused: int) -> np.ndarray:
    """The fluorescence channel of ``frame`` in an array of its own (the decoder writes into
    ``frame`` again ``reused`` reads later, when not 0)."""
    image = pick(frame)
    if reused and np.may_share_memory(image, frame):
        image = image.copy()  # a grey frame is its own channel
    return image


def video_reads(path: Path, pick: ChannelPicker | None, reuse: int) -> Iterator[FrameRead]:
    """The frame slots of a video file (decoded as :mod:`~sdt_pipeline.recordings.mjpeg`
    says; reduced to their channel by ``pick``, or as decoded when None: then each stays valid
    for ``reuse`` - 1 more reads), then one loss per frame its header announced that is not in
    the file (a truncated file)."""
    with VideoFrames(path, reuse=reuse) as video:
        if not video.opened:
            raise RecordingError(f"{path}: cannot be opened as a video{_said(video.stderr.text)}")
        n = 0
        while (frame := video.read()) is not None:
            yield video_slot(n, frame, pick, video.reuses_frames)
            n += 1
        if n == 0:
            raise RecordingError(
                f"{path}: no frame could be decoded (unreadable video){_said(video.stderr.text)}"
            )
        for i in range(n, video.announced):
            reason = truncated_reason(path, decoded=n, announced=video.announced, frame=i)
            yield FrameRead(i, None, "missing", reason)


def _iter_video(path: Path) -> Iterator[FrameRead]:
    """The frames of a video file, each reduced to its fluorescence channel as it is decoded."""
    return video_reads(path, ChannelPicker(path), reuse=1)


def tiff_page_count(tif: tifffile.TiffFile) -> int:
    """The pages a TIFF file's chain of IFD offsets reaches (a page among them may still be
    unreadable: its IFD or its data cut off); 0 when even that cannot be read."""
    try:
        return len(tif.pages)
    except Exception:  # tifffile raises many types for a damaged file
        return 0


def open_tiff(path: str | Path) -> tifffile.TiffFile:
    """A TIFF file opened by tifffile, imported here when a TIFF is first opened (~0.04 s that
    a process reading videos does not spend: the frame stage's workers start sooner)."""
    import tifffile

    return tifffile.TiffFile(path)


def rgb_page(page: tifffile.TiffPage) -> bool:
    """Whether a TIFF page holds RGB colour (tifffile's photometric interpretation)."""
    import tifffile

    return page.photometric == tifffile.PHOTOMETRIC.RGB


def tiff_page_image(page: tifffile.TiffPage) -> np.ndarray:
    """One page's data as a frame (planar, channel-first colour moved last)."""
    data = page.asarray()
    rgb = rgb_page(page)
    if rgb and data.ndim == 3 and data.shape[0] in (3, 4) and data.shape[-1] not in (3, 4):
        data = np.moveaxis(data, 0, -1)
    return np.asarray(data)


def _tiff_pages(path: Path) -> Iterator[np.ndarray | FrameRead]:
    """The frames of a TIFF file: one per page (several per page for ImageJ-style stacks); a
    page that cannot be read or decoded is one lost frame, and the frames its
    ImageDescription announces beyond its pages are ``missing`` (a truncated file)."""
    try:
        tif = open_tiff(path)
    except Exception as exc:  # tifffile raises many types for a damaged file
        raise RecordingError(f"{path}: cannot be read as a TIFF ({exc})") from None
    with tif:
        pick = ChannelPicker(path)
        n = 0
        for i in range(tiff_page_count(tif)):
            try:
                data = tiff_page_image(tif.pages[i])
            except Exception as exc:  # a cut-off IFD or data: one frame lost
                reason = f"{path}: page {i} cannot be decoded ({exc})"
                yield FrameRead(n, None, "unreadable", reason)
                n += 1
                continue
            # ImageJ-style stacks may put several frames in one page array
            frames = data if data.ndim == 3 and data.shape[-1] not in (3, 4) else [data]
            for frame in frames:
                n += 1
                yield pick(np.asarray(frame))
        if n == 0:
            raise RecordingError(f"{path}: the TIFF holds no image")
        announced = tiff_announced(tif) or 0
        for i in range(n, announced):  # pages a truncated file lost
            reason = truncated_reason(path, decoded=n, announced=announced, frame=i)
            yield FrameRead(i, None, "missing", reason)


def _read_tiff_image(path: Path) -> np.ndarray:
    """The one image of a TIFF file that is a frame of a folder."""
    frames = list(_tiff_pages(path))
    if len(frames) != 1:
        raise RecordingError(f"{path}: a frame of a folder must be a single image")
    if isinstance(frames[0], FrameRead):
        raise RecordingError(frames[0].reason)
    return frames[0]


def _opencv_image(path: Path, flags: int) -> np.ndarray:
    """``cv2.imread(path, flags)``, or a one-line error naming the file."""
    if path.stat().st_size == 0:
        raise RecordingError(f"{path}: empty file (0 bytes)")
    with NativeStderr(path) as stderr:
        try:
            data = cv2.imread(str(path), flags)
        except cv2.error as exc:  # OpenCV refuses some files by raising (e.g. > 2^30 pixels)
            reason = str(exc).strip().splitlines()[-1].split("error: ")[-1]
            raise RecordingError(f"{path}: cannot be decoded as an image ({reason})") from None
    if data is None:
        raise RecordingError(f"{path}: cannot be read as an image{_said(stderr.text)}")
    return data


def _read_jpeg_luma(path: Path) -> np.ndarray:
    """A JPEG image's luma, decoded alone by libjpeg (stored orientation, as a colour read;
    :func:`~sdt_pipeline.recordings.mjpeg.jpeg_luma`, then OpenCV's reading of the file
    for one it refuses: its errors, named)."""
    luma = None
    if path.stat().st_size > 0:
        with NativeStderr(path):
            try:
                luma = jpeg_luma(np.fromfile(path, np.uint8))
            except cv2.error:
                luma = None
    if luma is not None:
        return luma
    return _opencv_image(path, cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION)


def _read_opencv_image(path: Path) -> np.ndarray:
    """One PNG/BMP/JPEG image as stored, colour channels in RGB(A) order like tifffile's."""
    data = _opencv_image(path, cv2.IMREAD_UNCHANGED)
    if data.ndim == 3:  # OpenCV gives BGR(A); make it RGB(A) like tifffile
        data = data[:, :, [2, 1, 0, *range(3, data.shape[2])]]
    return data


def _iter_single_image(path: Path) -> Iterator[np.ndarray]:
    """A one-frame recording."""
    yield ChannelPicker(path)(_read_opencv_image(path))


def _iter_jpeg_image(path: Path) -> Iterator[np.ndarray]:
    """A one-frame JPEG recording: its luma where it carries the signal, as a frame folder's."""
    yield ChannelPicker(path)(folder_image(path, luma=folder_luma([path])))


@dataclass(frozen=True)
class Reader:
    """How a file of one suffix is read.

    Attributes
    ----------
    frames : callable
        ``frames(path)`` yields the frames of a recording stored in such a file (2-D, or colour
        ``(row, col, channel)`` reduced by the reader to the fluorescence channel), and a
        :class:`FrameRead` without image for each frame lost on the way.
    image : callable or None
        ``image(path)`` reads one such file as one frame of a frame folder (a colour frame may
        be returned as such: the folder's reader picks one channel for all its frames); None
        for formats that are recordings only (videos).
    luma : callable or None
        ``luma(path)`` decodes one such file's luma alone, for formats that store it (JPEG):
        a frame folder is read so when the luma carries the signal (:func:`folder_luma`).
    """

    frames: Callable[[Path], Iterator[np.ndarray | FrameRead]]
    image: Callable[[Path], np.ndarray] | None = None
    luma: Callable[[Path], np.ndarray] | None = None


_VIDEO = Reader(frames=_iter_video)
_TIFF = Reader(frames=_tiff_pages, image=_read_tiff_image)
_OPENCV_IMAGE = Reader(frames=_iter_single_image, image=_read_opencv_image)
_JPEG = Reader(frames=_iter_jpeg_image, image=_read_opencv_image, luma=_read_jpeg_luma)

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
    ".jpg": _JPEG,
    ".jpeg": _JPEG,
}
#: Suffixes of files that are recordings only (never a frame of a folder).
VIDEO_SUFFIXES = frozenset(s for s, r in READERS.items() if r.image is None)
#: Suffixes of images: a one-frame (or multi-page TIFF) recording, or a frame of a folder.
IMAGE_SUFFIXES = frozenset(s for s, r in READERS.items() if r.image is not None)
TIFF_SUFFIXES = frozenset(s for s, r in READERS.items() if r is _TIFF)


def folder_luma(files: Sequence[Path]) -> bool:
    """Whether a frame folder's frames are read as their luma: JPEG frames whose luma carries
    the signal (:func:`~sdt_pipeline.recordings.channels.luma_carries`), decided on the first
    frame that can be read, so that every frame (and every range of them) is read the same."""
    for f in files:
        reader = READERS[f.suffix.lower()]
        if reader.luma is None:
            return False
        try:
            return luma_carries(reader.image(f), reader.luma(f))
        except RecordingError:  # a damaged frame: lost when read, the next one decides
            continue
    return False


def folder_image(path: Path, *, luma: bool) -> np.ndarray:
    """One frame of a frame folder: its luma (``luma``, when its format stores one) or the
    image as stored."""
    reader = READERS[path.suffix.lower()]
    return reader.luma(path) if luma and reader.luma is not None else reader.image(path)
