"""Read any range of a recording's frames exactly as reading the whole recording reads them.

A long recording is measured in ranges of frames, several at once (one per process). A range
must give the frames :func:`~sdt_pipeline.recordings.iter_frames` gives for those slots: the
same fluorescence channel (chosen on the recording's first colour frame), the same frame size
(the recording's, voted on its first frames), the same losses. :func:`frame_ranges` finds out,
from the recording and the first frames read in order, whether its later frames can be read
directly and how (:class:`FrameRanges`); :func:`iter_range` then reads a range.

Direct access is used where it is exact: multi-page TIFF files of one frame per page, frame
folders, and AVI videos in intra-frame codecs (MJPG, FFV1, uncompressed) whose header counts
the frames; other videos (inter-frame codecs, where seeking is approximate) are read in one
pass.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sdt_pipeline.errors import RecordingError
from sdt_pipeline.recordings.channels import fluorescence_channel
from sdt_pipeline.recordings.formats import (
    READERS,
    TIFF_SUFFIXES,
    ChannelPicker,
    FrameRead,
    folder_image,
    folder_luma,
    open_tiff,
    rgb_page,
    tiff_announced,
    tiff_page_count,
    tiff_page_image,
    video_slot,
)
from sdt_pipeline.recordings.mjpeg import VideoFrames
from sdt_pipeline.recordings.readers import check_size, frame_files

if TYPE_CHECKING:
    import tifffile

__all__ = ["SEEKABLE_FOURCCS", "FrameRanges", "frame_ranges", "iter_range"]

#: Video codecs (AVI FourCC) whose frames OpenCV reaches exactly by seeking: intra-frame
#: codecs, and uncompressed frames (FourCC 0, "DIB ", "Y800", "GREY").
SEEKABLE_FOURCCS = frozenset({"MJPG", "FFV1", "DIB ", "Y800", "GREY", "\0\0\0\0"})
_SEEKABLE_CONTAINERS = frozenset({".avi"})


@dataclass(frozen=True)
class FrameRanges:
    """How to read ranges of one recording's frames directly.

    Attributes
    ----------
    path : Path
        The recording (video, TIFF or frame folder).
    kind : str
        ``"video"``, ``"tiff"`` or ``"folder"``.
    n_slots : int
        Frame slots the recording announces (video header, TIFF pages, folder frames).
    shape : tuple[int, ...]
        The size of its frames (a frame of another size is lost, as in a full read).
    channel : int or None
        The channel of colour frames that carries the fluorescence (None: grey frames).
    decoder : str
        How a video's frames are decoded (the decision its full read makes: one of
        :data:`~sdt_pipeline.recordings.mjpeg.DECODERS`); ``"luma"`` for a JPEG folder read as
        its luma (:func:`~sdt_pipeline.recordings.formats.folder_luma`), ``""`` otherwise.
    """

    path: Path
    kind: str
    n_slots: int
    shape: tuple[int, ...]
    channel: int | None
    decoder: str = ""


def _video_layout(path: Path) -> tuple[int, int | None, str] | None:
    """``(frames announced, fluorescence channel, decoder)`` of a video whose frames can be
    sought exactly, else None."""
    if path.suffix.lower() not in _SEEKABLE_CONTAINERS:
        return None
    with VideoFrames(path) as video:  # decides how to decode as iter_frames does
        if not video.opened or video.codec.upper() not in SEEKABLE_FOURCCS:
            return None
        first = video.read()  # the frame iter_frames chose the channel on
    if video.announced <= 0 or not isinstance(first, np.ndarray):
        return None
    return video.announced, _channel_of(first), video.decoder


def _channel_of(frame: np.ndarray) -> int | None:
    """The channel :class:`ChannelPicker` chooses on this (first colour) frame."""
    if frame.ndim != 3 or frame.shape[2] not in (3, 4):
        return None
    return fluorescence_channel(frame[:, :, :3])


def _one_frame_page(page: tifffile.TiffPage) -> bool:
    """A page holding exactly one frame (not an ImageJ-style stack in one page)."""
    shape = tuple(page.shape)
    if len(shape) == 2:
        return True
    planar = rgb_page(page) and shape[0] in (3, 4)
    return len(shape) == 3 and (shape[-1] in (3, 4) or planar)


def _tiff_layout(path: Path) -> tuple[int, int | None, str] | None:
    """``(frames announced, fluorescence channel, "")`` of a TIFF of one frame per page, else
    None; the frames announced are its pages, or more when its ImageDescription says so (a
    truncated stack: reading stops after its pages, the rest are missing). A page whose IFD
    cannot be read ends the pages looked at (the read loses it as the full read does)."""
    with open_tiff(path) as tif:
        n_pages = tiff_page_count(tif)
        pages = []
        for i in range(n_pages):
            try:
                pages.append(tif.pages[i])
            except Exception:  # a cut-off IFD
                break
        if not pages or not all(_one_frame_page(p) for p in pages):
            return None
        n_slots = max(n_pages, tiff_announced(tif) or 0)
        for page in pages:  # the first page that decodes is the one the channel was chosen on
            try:
                return n_slots, _channel_of(tiff_page_image(page)), ""
            except Exception:  # a damaged page: as the full read, try the next one
                continue
    return None


def _folder_layout(path: Path) -> tuple[int, int | None, str] | None:
    """``(frames, fluorescence channel, "luma" or "")`` of a frame folder."""
    files = frame_files(path).frames
    if folder_luma(files):
        return len(files), None, "luma"
    for f in files:
        try:
            return len(files), _channel_of(READERS[f.suffix.lower()].image(f)), ""
        except RecordingError:
            continue
    return None


def frame_ranges(path: str | Path, head: Sequence[FrameRead]) -> FrameRanges | None:
    """How the frames after ``head`` can be read directly, or None (read them in one pass).

    Parameters
    ----------
    path : path
        The recording.
    head : sequence of FrameRead
        Its first frame slots as :func:`~sdt_pipeline.recordings.iter_frames` gave them; at
        least three decoded frames (so that the recording's frame size is settled), and not
        the end of the file (no ``missing`` slot).

    Returns
    -------
    FrameRanges or None
    """
    path = Path(path)
    images = [r.image for r in head if r.image is not None]
    if len(images) < 3:  # iter_frames settles the frame size on three decoded frames
        return None
    if any(r.loss == "missing" for r in head):
        # the file ended within the head (truncated there): nothing after it to read, and
        # only the one-pass read counts its header's missing frames as it says
        return None
    try:
        if path.is_dir():
            kind, layout = "folder", _folder_layout(path)
        elif path.suffix.lower() in TIFF_SUFFIXES:
            kind, layout = "tiff", _tiff_layout(path)
        else:
            kind, layout = "video", _video_layout(path)
    except Exception:  # a damaged file: the one-pass read says what is wrong with it
        return None
    if layout is None or layout[0] <= len(head):
        return None
    n_slots, channel, decoder = layout
    return FrameRanges(path, kind, n_slots, tuple(images[0].shape), channel, decoder)


def _video_range(ranges: FrameRanges, start: int, stop: int | None) -> Iterator[FrameRead]:
    with VideoFrames(ranges.path, decoder=ranges.decoder, reuse=1) as video:
        if not video.seek(start):
            return  # past the decodable end: nothing read (a truncated video)
        pick = ChannelPicker(ranges.path, ranges.channel)
        for i in itertools.count(start) if stop is None else range(start, stop):
            frame = video.read()
            if frame is None:
                return  # the end of what the file holds
            yield video_slot(i, frame, pick, video.reuses_frames)


def _tiff_range(ranges: FrameRanges, start: int, stop: int | None) -> Iterator[FrameRead]:
    path = ranges.path
    pick = ChannelPicker(path, ranges.channel)
    with open_tiff(path) as tif:
        n_pages = tiff_page_count(tif)
        end = n_pages if stop is None else min(stop, n_pages)
        for i in range(start, end):
            try:
                data = tiff_page_image(tif.pages[i])
            except Exception as exc:  # as readers: a page that cannot be decoded is lost
                yield FrameRead(
                    i, None, "unreadable", f"{path}: page {i} cannot be decoded ({exc})"
                )
                continue
            yield FrameRead(i, pick(data))


def _folder_range(ranges: FrameRanges, start: int, stop: int | None) -> Iterator[FrameRead]:
    files = frame_files(ranges.path).frames
    pick = ChannelPicker(ranges.path, ranges.channel)
    for i in range(start, len(files) if stop is None else min(stop, len(files))):
        f = files[i]
        try:
            yield FrameRead(i, pick(folder_image(f, luma=ranges.decoder == "luma")))
        except RecordingError as exc:
            yield FrameRead(i, None, "unreadable", str(exc))


_RANGE_READERS = {"video": _video_range, "tiff": _tiff_range, "folder": _folder_range}


def iter_range(
    ranges: FrameRanges, start: int, stop: int | None, *, native: bool = False
) -> Iterator[FrameRead]:
    """Frame slots ``start`` to ``stop`` (exclusive; None: to the end) of a recording.

    The slots are those :func:`~sdt_pipeline.recordings.iter_frames` yields for these indices.
    A video may end before ``stop`` (fewer frames can be decoded than its header announced):
    the slots then stop there, and the caller accounts for the frames missing from that point
    on as a full read does.

    Parameters
    ----------
    ranges : FrameRanges
        From :func:`frame_ranges`.
    start, stop : int, int or None
        The range of frame indices.
    native : bool, keyword-only
        Keep the stored dtype instead of ``float64`` (as :func:`iter_frames`).

    Yields
    ------
    FrameRead
    """
    path = ranges.path
    files = frame_files(path).frames if ranges.kind == "folder" else ()

    def label(i: int) -> str:
        return str(files[i]) if files else f"{path}: frame {i}"

    for read in _RANGE_READERS[ranges.kind](ranges, start, stop):
        read = check_size(read, ranges.shape, label)
        if read.image is not None and not native:
            read = FrameRead(read.index, read.image.astype(np.float64))
        yield read
