"""Read the frames of a recording: its frame slots, from a file or a folder of frames.

A recording is one of

- a video file (``.avi``, ``.mp4``, ``.mov``, ``.mkv``; read by OpenCV and decoded by FFmpeg,
  or its JPEG packets' luma by libjpeg-turbo: :mod:`~sdt_pipeline.recordings.mjpeg`),
- a TIFF file (``.tif``, ``.tiff``; one frame per page, read by tifffile), or another single
  image (``.png``, ``.bmp``, ``.jpg``, ``.jpeg``: a one-frame recording),
- a *frame folder*: a folder of image files (PNG/TIFF/BMP/JPEG; JPEG frames read as their luma
  where it carries the signal) named in one numbering pattern
  (``frame_0001.png`` ...), read in natural order (:func:`frame_files`; other files in it are
  ignored and listed).

:data:`~sdt_pipeline.recordings.formats.READERS` maps each file suffix to its reader
(:mod:`~sdt_pipeline.recordings.formats`); a new format is a reader function and an entry there.
Frames are 2-D arrays indexed ``(row, col)``. A colour recording is reduced to the channel that
carries the fluorescence (the one with the largest spread between background and bright pixels,
chosen once per recording on its first frame), not to a grey average.

Losing a frame does not lose the recording: :func:`iter_frames` yields one :class:`FrameRead`
per frame slot, with the image or the reason it has none (``unreadable``: cannot be decoded or
has another size than the recording's frames; ``missing``: announced by a video's header or a
TIFF stack's ImageDescription but not in the file, i.e. truncated). :func:`read_frames` is the
strict form (an error at the first loss). What the decoding libraries print (libpng, libjpeg,
ffmpeg) is kept off the terminal: it goes to the ``sdt_pipeline.recordings.readers`` logger and
into the reason of the frame it concerns.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from sdt_pipeline.errors import RecordingError
from sdt_pipeline.recordings.ahead import READ_AHEAD_FRAMES, read_ahead
from sdt_pipeline.recordings.formats import (
    IMAGE_SUFFIXES,
    READERS,
    TIFF_SUFFIXES,
    VIDEO_SUFFIXES,
    ChannelPicker,
    FrameRead,
    folder_image,
    folder_luma,
    open_tiff,
    own_channel,
    tiff_announced,
    tiff_page_count,
    video_reads,
)
from sdt_pipeline.recordings.naming import frame_sequence, is_apple_double, is_hidden
from sdt_pipeline.recordings.quiet import NativeStderr, quiet_ffmpeg

__all__ = [
    "FolderFrames",
    "announced_frames",
    "check_size",
    "count_frames",
    "frame_files",
    "iter_frames",
    "iter_frames_ahead",
    "read_frame",
    "read_frames",
    "tiff_pages",
]

log = logging.getLogger(__name__)

# The frame size of a recording is the most common one among its first few decoded frames
# (so that one odd first frame does not make every other frame "of another size").
_SHAPE_VOTE_FRAMES = 3


@dataclass(frozen=True)
class FolderFrames:
    """The files of a frame folder: its frames and what is ignored in it.

    Attributes
    ----------
    frames : tuple[Path, ...]
        The image files that follow the folder's numbering pattern, in natural order.
    template : str
        That pattern (``frame_#.png``; digit runs as ``#``), ``""`` when there is none.
    ignored : tuple[tuple[Path, str], ...]
        Every other entry of the folder, with the reason it is not a frame.
    """

    frames: tuple[Path, ...]
    template: str
    ignored: tuple[tuple[Path, str], ...]


def frame_files(folder: str | Path) -> FolderFrames:
    """The frames of a frame folder: the images that follow its dominant naming pattern.

    Hidden files and macOS AppleDouble files (``._frame_0001.png``) are never frames; of the
    other images, those sharing the most common name template (``frame_#.png``) are the frames;
    anything else (a ``preview.avi``, a ``snapshot_9000rpm.png``, sub-folders) is ignored.

    Parameters
    ----------
    folder : path

    Returns
    -------
    FolderFrames
    """
    folder = Path(folder)
    images, ignored = {}, []
    for p in sorted(folder.iterdir()):
        if is_apple_double(p.name):
            ignored.append((p, "macOS metadata file (AppleDouble '._' copy), not an image"))
        elif is_hidden(p.name):
            ignored.append((p, "hidden file"))
        elif p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES:
            images[p.name] = p
        else:
            what = "a folder" if p.is_dir() else f"not an image of the frames ({p.suffix or 'no'}"
            what += "" if p.is_dir() else " suffix)"
            ignored.append((p, f"{what} inside a folder of frames"))
    seq = frame_sequence(images)
    for name in seq.others:
        ignored.append((images[name], f"does not follow the frames' naming '{seq.template}'"))
    ignored.sort(key=lambda item: item[0].name)
    return FolderFrames(tuple(images[n] for n in seq.frames), seq.template, tuple(ignored))


def _iter_folder(path: Path, files: tuple[Path, ...]) -> Iterator[np.ndarray | FrameRead]:
    """The frames (``files``) of a frame folder; a file that cannot be read is one lost frame,
    whatever its decoder raises (a decoder's refusal, out of memory, a library's own error)."""
    if not files:
        raise RecordingError(f"{path}: the folder holds no PNG/TIFF/BMP/JPEG image")
    pick = ChannelPicker(path)
    luma = folder_luma(files)
    for i, f in enumerate(files):
        try:
            frame = pick(folder_image(f, luma=luma))
        except RecordingError as exc:
            yield FrameRead(i, None, "unreadable", str(exc))
            continue
        except Exception as exc:  # any decoder failure costs one frame only
            reason = f"{f}: cannot be decoded ({type(exc).__name__}: {exc})"
            yield FrameRead(i, None, "unreadable", reason)
            continue
        yield frame


def _same_size(
    items: Iterator[np.ndarray | FrameRead], label: Callable[[int], str]
) -> Iterator[FrameRead]:
    """Number the frames and make a frame of another size than the recording's a lost one.

    The recording's size is the most common among its first :data:`_SHAPE_VOTE_FRAMES` decoded
    frames (those are held back until then). ``label(i)`` names frame ``i`` in messages.
    """
    held: list[FrameRead] = []
    shape = None
    for i, item in enumerate(items):
        read = item if isinstance(item, FrameRead) else FrameRead(i, item)
        if shape is not None:
            yield check_size(read, shape, label)
            continue
        held.append(read)
        shapes = [h.image.shape for h in held if h.image is not None]
        if len(shapes) >= _SHAPE_VOTE_FRAMES:
            shape = Counter(shapes).most_common(1)[0][0]
            yield from (check_size(h, shape, label) for h in held)
            held = []
    shapes = [h.image.shape for h in held if h.image is not None]
    last = Counter(shapes).most_common(1)[0][0] if shapes else None
    yield from (check_size(h, last, label) for h in held)


def check_size(
    read: FrameRead, shape: tuple[int, ...] | None, label: Callable[[int], str]
) -> FrameRead:
    """``read``, or a lost frame when its image is not of ``shape``."""
    if read.image is None or shape is None or read.image.shape == shape:
        return read
    reason = f"{label(read.index)}: size {read.image.shape} differs from the other frames {shape}"
    return FrameRead(read.index, None, "unreadable", reason)


def iter_frames(path: str | Path, *, native: bool = False) -> Iterator[FrameRead]:
    """Every frame slot of a recording: its image, or why it was lost.

    Parameters
    ----------
    path : path
        Video file, TIFF (one frame per page), single image, or frame folder.
    native : bool, keyword-only
        Keep the stored dtype (``uint8``/``uint16``...) instead of ``float64``: saves a
        full-frame conversion when the caller does not need floats.

    Yields
    ------
    FrameRead
        In order, ``index`` 0, 1, ...: the frame (2-D, the fluorescence channel for colour
        data), or no image with ``loss`` ``"unreadable"`` (a frame that cannot be decoded, or of
        another size than the recording's) or ``"missing"`` (announced by a video's header but
        not decodable: the file is truncated) and the ``reason`` naming the file.

    Raises
    ------
    RecordingError
        The recording as a whole cannot be read: no such file, an empty (0-byte) file, unknown
        type, not a video/TIFF/image, no frame at all. Naming the file.
    """
    return _iter_frames(Path(path), native=native, ahead=0)


def iter_frames_ahead(
    path: str | Path, *, native: bool = False, depth: int = READ_AHEAD_FRAMES
) -> Iterator[FrameRead]:
    """The frame slots of :func:`iter_frames`, decoded up to ``depth`` ahead by a thread while
    the caller measures the current one (:func:`~sdt_pipeline.recordings.ahead.read_ahead`).

    A video's frames are decoded into a ring of arrays and reduced to their fluorescence
    channel in the caller's thread: taking the channel out (~2 ms of a 2600x1950 colour frame)
    then falls on the measuring side, which costs less per frame than the decoding (the two
    run at once, so the slower sets the pace). Other recordings are read wholly in the thread.
    The slots are those :func:`iter_frames` gives; closing the iterator stops the thread.
    """
    return _iter_frames(Path(path), native=native, ahead=max(1, depth))


def _iter_frames(path: Path, *, native: bool, ahead: int) -> Iterator[FrameRead]:
    """:func:`iter_frames` (``ahead`` 0) and :func:`iter_frames_ahead` (decoding ``ahead``
    frames ahead)."""

    def label(i: int) -> str:
        return f"{path}: frame {i}"

    reads = None
    if path.is_dir():
        files = frame_files(path).frames
        items = _iter_folder(path, files)

        def label(i: int) -> str:
            return str(files[i])

    elif not path.is_file():
        raise RecordingError(f"{path}: no such file or folder")
    elif path.suffix.lower() not in READERS:
        raise RecordingError(f"{path}: unknown recording type '{path.suffix}'")
    elif path.stat().st_size == 0:
        raise RecordingError(f"{path}: empty file (0 bytes)")
    elif ahead and path.suffix.lower() in VIDEO_SUFFIXES:
        # the frame decoded, the ones queued, the one the caller takes its channel from
        ring = ahead + 2
        reads = read_ahead(video_reads(path, None, reuse=ring), depth=ahead)
        items = _own_channels(reads, ChannelPicker(path), ring)
    else:
        items = READERS[path.suffix.lower()].frames(path)
        if ahead:
            reads = items = read_ahead(items, depth=ahead)
    try:
        for read in _same_size(items, label):
            if read.image is not None and not native:
                read = FrameRead(read.index, read.image.astype(np.float64))
            yield read
    finally:
        if reads is not None:
            reads.close()  # stops the decoding thread


def _own_channels(
    reads: Iterator[FrameRead], pick: ChannelPicker, reused: int
) -> Iterator[FrameRead]:
    """Decoded video frames reduced to their channel, each as soon as it arrives (before the
    next is asked for: the decoder writes into its array again ``reused`` frames later)."""
    for read in reads:
        if read.image is not None:
            read = FrameRead(read.index, own_channel(read.image, pick, reused))
        yield read


def read_frames(path: str | Path, *, native: bool = False) -> Iterator[np.ndarray]:
    """Yield the frames of a recording, one 2-D ``(row, col)`` array each; strict.

    Parameters
    ----------
    path : path
        Video file, TIFF (one frame per page), single image, or folder of images.
    native : bool, keyword-only
        Yield the stored dtype (``uint8``/``uint16``...) instead of ``float64``.

    Yields
    ------
    ndarray
        One frame, ``float64`` by default, the fluorescence channel for colour data.

    Raises
    ------
    RecordingError
        At the first frame that cannot be read (see :func:`iter_frames`, which goes on past
        it), and whenever :func:`iter_frames` raises. For a video the error may come after the
        frames that could be decoded.
    """
    for read in iter_frames(path, native=native):
        if read.image is None:
            raise RecordingError(read.reason)
        yield read.image


def read_frame(path: str | Path, index: int, *, native: bool = False) -> np.ndarray:
    """Frame ``index`` of a recording (numbered as :func:`iter_frames` numbers them).

    Raises
    ------
    RecordingError
        The recording has no such frame, or that frame cannot be read.
    """
    for read in iter_frames(path, native=native):
        if read.index == index:
            if read.image is None:
                raise RecordingError(read.reason)
            return read.image
    raise RecordingError(f"{path}: no frame {index}")


def count_frames(path: str | Path) -> int:
    """Number of frames of a recording that can be decoded (counted by decoding them)."""
    return sum(1 for read in iter_frames(path, native=True) if read.image is not None)


def tiff_pages(path: str | Path) -> int | None:
    """The pages a TIFF file holds (fewer than it announces when truncated: see
    :func:`announced_frames`); None when it cannot be opened."""
    try:
        with open_tiff(path) as tif:
            return tiff_page_count(tif)
    except Exception:  # a listing must survive any damaged file; reading it will say why
        return None


def announced_frames(path: str | Path) -> int | None:
    """Number of frames a recording holds, without decoding them.

    Frame folder: its frame files; TIFF: its pages, or the frames its ImageDescription
    announces when more (a truncated stack); other image: 1; video: the count its header
    announces (can be wrong: only decoding tells). None when the file cannot be opened.
    """
    path = Path(path)
    try:
        if path.is_dir():
            return len(frame_files(path).frames)
        suffix = path.suffix.lower()
        if path.stat().st_size == 0 or suffix not in READERS:
            return None
        if suffix in TIFF_SUFFIXES:
            with open_tiff(path) as tif:
                return max(tiff_page_count(tif), tiff_announced(tif) or 0) or None
        if suffix in IMAGE_SUFFIXES:
            return 1
        quiet_ffmpeg()
        with NativeStderr(path):
            cap = cv2.VideoCapture(str(path))
            count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else None
            cap.release()
        return count if count is None or count >= 0 else None
    except Exception:  # a listing must survive any damaged file; reading it will say why
        return None
