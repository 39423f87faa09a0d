"""Read the frames of a recording: one reader per file suffix, and folders of frames.

A recording is one of

- a video file (``.avi``, ``.mp4``, ``.mov``, ``.mkv``; read by OpenCV and decoded by FFmpeg,
  or from its JPEG packets by libjpeg-turbo: :mod:`~sdt_pipeline.recordings.mjpeg`),
- a TIFF file (``.tif``, ``.tiff``; one frame per page, read by tifffile), or another single
  image (``.png``, ``.bmp``: a one-frame recording),
- a *frame folder*: a folder of image files (PNG/TIFF/BMP) named in one numbering pattern
  (``frame_0001.png`` ...), read in natural order (:func:`frame_files`; other files in it are
  ignored and listed).

:data:`READERS` maps each file suffix to its :class:`Reader`; a new format is a reader function
and an entry there. Frames are 2-D arrays indexed ``(row, col)``. A colour recording is reduced
to the channel that carries the fluorescence (the one with the largest spread between
background and bright pixels, chosen once per recording on its first frame), not to a grey
average.

Losing a frame does not lose the recording: :func:`iter_frames` yields one :class:`FrameRead`
per frame slot, with the image or the reason it has none (``unreadable``: cannot be decoded or
has another size than the recording's frames; ``missing``: announced by a video's header but
not in the file, i.e. truncated). :func:`read_frames` is the strict form (an error at the first
loss). What the decoding libraries print (libpng, libjpeg, ffmpeg) is kept off the terminal: it
goes to the ``sdt_pipeline.recordings.readers`` logger and into the reason of the frame it
concerns.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import tifffile

from sdt_pipeline.errors import RecordingError
from sdt_pipeline.recordings.ahead import READ_AHEAD_FRAMES, read_ahead
from sdt_pipeline.recordings.mjpeg import VideoFrames
from sdt_pipeline.recordings.naming import frame_sequence, is_apple_double, is_hidden
from sdt_pipeline.recordings.quiet import NativeStderr, quiet_ffmpeg
from sdt_pipeline.recordings.quiet import native_said as _said

__all__ = [
    "IMAGE_SUFFIXES",
    "READERS",
    "TIFF_SUFFIXES",
    "VIDEO_SUFFIXES",
    "FolderFrames",
    "FrameRead",
    "Reader",
    "announced_frames",
    "count_frames",
    "frame_files",
    "iter_frames",
    "iter_frames_ahead",
    "read_frame",
    "read_frames",
    "truncated_reason",
]

log = logging.getLogger(__name__)

# Percentiles of a channel giving its background level and its bright (bead) level.
_CHANNEL_LOW_PCT, _CHANNEL_HIGH_PCT = 50.0, 99.5
# The frame size of a recording is the most common one among its first few decoded frames
# (so that one odd first frame does not make every other frame "of another size").
_SHAPE_VOTE_FRAMES = 3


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


def _fluorescence_channel(frame: np.ndarray) -> int:
    """Index of the channel with the largest background-to-bright spread."""
    step = max(1, min(frame.shape[:2]) // 256)  # a subsample is enough to rank channels
    sub = frame[::step, ::step].reshape(-1, frame.shape[2]).astype(np.float32)
    lo, hi = np.percentile(sub, [_CHANNEL_LOW_PCT, _CHANNEL_HIGH_PCT], axis=0)
    return int(np.argmax(hi - lo))


class _ChannelPicker:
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
            self.channel = _fluorescence_channel(frame[:, :, :3])  # alpha is never the one
        # a contiguous copy: later full-frame passes on a strided view cost far more; OpenCV's
        # copy of a camera's 8/16-bit channel costs a third of numpy's
        if frame.dtype in (np.uint8, np.uint16) and frame.flags.c_contiguous:
            return cv2.extractChannel(frame, self.channel)
        return np.ascontiguousarray(frame[:, :, self.channel])


def truncated_reason(path: Path, *, decoded: int, announced: int, frame: int) -> str:
    """Why frame ``frame`` of a truncated video is missing (its header announced ``announced``
    frames; ``decoded`` could be decoded). Decoding also stops at a frame FFmpeg cannot decode
    inside the file: the frames it gives after one are not to be trusted (concealed, shifted)."""
    return (
        f"{path}: truncated or damaged video (decoding stopped after {decoded} of the "
        f"{announced} frames its header announces; frame {frame} is missing)"
    )


def _video_slot(
    index: int, frame: np.ndarray | str, pick: _ChannelPicker | None, reused: int
) -> FrameRead:
    """Frame slot ``index`` of a video from what ``video.read()`` gave: its channel in an array
    of its own (``pick``), or the frame as decoded (None; the decoder writes into it again
    ``reused`` reads later), or why it was lost."""
    if isinstance(frame, str):
        return FrameRead(index, None, "unreadable", frame)
    return FrameRead(index, frame if pick is None else _own_channel(frame, pick, reused))


def _own_channel(frame: np.ndarray, pick: _ChannelPicker, reused: int) -> np.ndarray:
    """The fluorescence channel of ``frame`` in an array of its own (the decoder writes into
    ``frame`` again ``reused`` reads later, when not 0)."""
    image = pick(frame)
    if reused and np.may_share_memory(image, frame):
        image = image.copy()  # a grey frame is its own channel
    return image


def _video_reads(path: Path, pick: _ChannelPicker | None, reuse: int) -> Iterator[FrameRead]:
    """The frame slots of a video file (decoded as :mod:`~sdt_pipeline.recordings.mjpeg`
    says; reduced to their channel by ``pick``, or as decoded when None: then each stays valid
    for ``reuse`` - 1 more reads), then one loss per frame its header announced that is not in
    the file (a truncated file)."""
    with VideoFrames(path, reuse=reuse) as video:
        if not video.opened:
            raise RecordingError(f"{path}: cannot be opened as a video{_said(video.stderr.text)}")
        n = 0
        while (frame := video.read()) is not None:
            yield _video_slot(n, frame, pick, video.reuses_frames)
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
    return _video_reads(path, _ChannelPicker(path), reuse=1)


def _tiff_pages(path: Path) -> Iterator[np.ndarray | FrameRead]:
    """The frames of a TIFF file: one per page (several per page for ImageJ-style stacks); a
    page that cannot be decoded is one lost frame."""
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
                reason = f"{path}: page {i} cannot be decoded ({exc})"
                yield FrameRead(n, None, "unreadable", reason)
                n += 1
                continue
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
    frames = list(_tiff_pages(path))
    if len(frames) != 1:
        raise RecordingError(f"{path}: a frame of a folder must be a single image")
    if isinstance(frames[0], FrameRead):
        raise RecordingError(frames[0].reason)
    return frames[0]


def _read_opencv_image(path: Path) -> np.ndarray:
    """One PNG/BMP image, colour channels in RGB(A) order like tifffile's."""
    if path.stat().st_size == 0:
        raise RecordingError(f"{path}: empty file (0 bytes)")
    with NativeStderr(path) as stderr:
        try:
            data = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        except cv2.error as exc:  # OpenCV refuses some files by raising (e.g. > 2^30 pixels)
            reason = str(exc).strip().splitlines()[-1].split("error: ")[-1]
            raise RecordingError(f"{path}: cannot be decoded as an image ({reason})") from None
    if data is None:
        raise RecordingError(f"{path}: cannot be read as an image{_said(stderr.text)}")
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
        ``(row, col, channel)`` reduced by the reader to the fluorescence channel), and a
        :class:`FrameRead` without image for each frame lost on the way.
    image : callable or None
        ``image(path)`` reads one such file as one frame of a frame folder (a colour frame may
        be returned as such: the folder's reader picks one channel for all its frames); None
        for formats that are recordings only (videos).
    """

    frames: Callable[[Path], Iterator[np.ndarray | FrameRead]]
    image: Callable[[Path], np.ndarray] | None = None


_VIDEO = Reader(frames=_iter_video)
_TIFF = Reader(frames=_tiff_pages, image=_read_tiff_image)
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
        raise RecordingError(f"{path}: the folder holds no PNG/TIFF/BMP image")
    pick = _ChannelPicker(path)
    for i, f in enumerate(files):
        try:
            frame = pick(READERS[f.suffix.lower()].image(f))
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
            yield _check_size(read, shape, label)
            continue
        held.append(read)
        shapes = [h.image.shape for h in held if h.image is not None]
        if len(shapes) >= _SHAPE_VOTE_FRAMES:
            shape = Counter(shapes).most_common(1)[0][0]
            yield from (_check_size(h, shape, label) for h in held)
            held = []
    shapes = [h.image.shape for h in held if h.image is not None]
    last = Counter(shapes).most_common(1)[0][0] if shapes else None
    yield from (_check_size(h, last, label) for h in held)


def _check_size(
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
        reads = read_ahead(_video_reads(path, None, reuse=ring), depth=ahead)
        items = _own_channels(reads, _ChannelPicker(path), ring)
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
    reads: Iterator[FrameRead], pick: _ChannelPicker, reused: int
) -> Iterator[FrameRead]:
    """Decoded video frames reduced to their channel, each as soon as it arrives (before the
    next is asked for: the decoder writes into its array again ``reused`` frames later)."""
    for read in reads:
        if read.image is not None:
            read = FrameRead(read.index, _own_channel(read.image, pick, reused))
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


def announced_frames(path: str | Path) -> int | None:
    """Number of frames a recording holds, without decoding them.

    Frame folder: its frame files; TIFF: its pages; other image: 1; video: the count its header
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
            with tifffile.TiffFile(path) as tif:
                return len(tif.pages)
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
