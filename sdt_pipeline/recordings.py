"""Find the beads and recordings in a folder, give each recording its rpm, and read its frames.

A recording is one of

- a video file (``.avi``, ``.mp4``, ``.mov``, ``.mkv``; decoded by OpenCV),
- a TIFF file (``.tif``, ``.tiff``; one frame per page, read by tifffile), or another single
  image (``.png``, ``.bmp``: a one-frame recording),
- a *frame folder*: a sub-folder holding image files (PNG/TIFF/BMP, read in natural order) and
  nothing that makes it a bead folder (no ``experiment.toml``, no video, no image whose name
  carries an rpm or is listed in ``[videos]``).

A *bead folder* is a folder holding recordings. ``find_beads(video_dir)`` returns ``video_dir``
itself when it holds recordings, else each sub-folder that does.

The rpm of a recording is taken from the ``[videos]`` table of ``experiment.toml`` (key: the file
or folder name, with or without extension) or, failing that, from its name (``B1_6000rpm.avi``,
``6000 RPM.tif``, case-insensitive).

Frames are 2-D arrays indexed ``(row, col)``. A colour recording is reduced to the channel that
carries the fluorescence (the one with the largest spread between background and bright pixels,
chosen once per recording on its first frame), not to a grey average.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sdt_pipeline.config import CONFIG_NAME, Experiment
from sdt_pipeline.errors import RecordingError

__all__ = [
    "IMAGE_SUFFIXES",
    "VIDEO_SUFFIXES",
    "Recording",
    "RecordingScan",
    "count_frames",
    "find_beads",
    "find_recordings",
    "read_frames",
    "rpm_from_name",
    "scan_recordings",
]

VIDEO_SUFFIXES = frozenset({".avi", ".mp4", ".mov", ".mkv"})
TIFF_SUFFIXES = frozenset({".tif", ".tiff"})
IMAGE_SUFFIXES = frozenset({".png", ".bmp"}) | TIFF_SUFFIXES
# Folders the pipeline itself writes into a video_dir; never recordings.
IGNORED_DIRS = frozenset({"sdt_results", "__pycache__"})

_RPM_RE = re.compile(r"(\d+(?:\.\d+)?)\s*[-_]?\s*rpm(?![a-z])", re.IGNORECASE)
# Percentiles of a channel giving its background level and its bright (bead) level.
_CHANNEL_LOW_PCT, _CHANNEL_HIGH_PCT = 50.0, 99.5


@dataclass(frozen=True)
class Recording:
    """One recording of a bead at one rotation speed.

    Attributes
    ----------
    path : Path
        Video file, TIFF/image file or frame folder.
    rpm : float
        Rotation speed in revolutions per minute.
    name : str
        Short name (file name without extension, or folder name).
    """

    path: Path
    rpm: float
    name: str

    @property
    def omega_rad_s(self) -> float:
        """Angular velocity ``2 π rpm / 60`` in rad/s."""
        return 2.0 * np.pi * self.rpm / 60.0


@dataclass(frozen=True)
class RecordingScan:
    """The recordings of a bead folder that can be analysed, and the problems met on the way.

    Attributes
    ----------
    recordings : tuple[Recording, ...]
        Recordings with an rpm, sorted by rpm then name.
    problems : tuple[RecordingError, ...]
        One error per recording that was left out (each message names the file).
    """

    recordings: tuple[Recording, ...]
    problems: tuple[RecordingError, ...] = field(default=())


def rpm_from_name(name: str) -> float | None:
    """The rpm written in a file or folder name (``B1_6000rpm.avi``, ``6000 RPM``), or ``None``.

    Raises
    ------
    RecordingError
        The name carries two different rpm values.
    """
    values = {float(m.group(1)) for m in _RPM_RE.finditer(name)}
    if len(values) > 1:
        raise RecordingError(f"{name}: the name carries several rpm values {sorted(values)}")
    return values.pop() if values else None


def _visible(path: Path) -> bool:
    return not path.name.startswith(".")


def _is_frame_folder(folder: Path, videos: dict[str, float] | None = None) -> bool:
    if not folder.is_dir() or folder.name in IGNORED_DIRS or not _visible(folder):
        return False
    listed = set(videos or {})
    images = 0
    for p in folder.iterdir():
        if not _visible(p):
            continue
        if p.name == CONFIG_NAME or p.suffix.lower() in VIDEO_SUFFIXES:
            return False
        if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES:
            if p.name in listed or p.stem in listed or _RPM_RE.search(p.stem):
                return False
            images += 1
    return images > 0


def _recording_paths(folder: Path, videos: dict[str, float] | None = None) -> list[Path]:
    """Recordings directly in ``folder`` (files and frame folders), sorted by name."""
    if _is_frame_folder(folder, videos):
        return []  # a folder of frames is a recording, not a bead
    out = []
    for p in sorted(folder.iterdir()):
        if not _visible(p):
            continue
        is_file = p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES | IMAGE_SUFFIXES
        if is_file or _is_frame_folder(p, videos):
            out.append(p)
    return out


def find_beads(video_dir: str | Path) -> list[Path]:
    """The bead folders of ``video_dir``.

    Parameters
    ----------
    video_dir : path
        A bead folder itself, or a folder of bead sub-folders.

    Returns
    -------
    list[Path]
        ``[video_dir]`` when it holds recordings, else its sub-folders that do (sorted).

    Raises
    ------
    RecordingError
        ``video_dir`` is not a folder or holds no recording at all.
    """
    video_dir = Path(video_dir)
    if not video_dir.is_dir():
        raise RecordingError(f"{video_dir}: not a folder")
    if _recording_paths(video_dir):
        return [video_dir]
    beads = [
        p
        for p in sorted(video_dir.iterdir())
        if p.is_dir() and _visible(p) and p.name not in IGNORED_DIRS and _recording_paths(p)
    ]
    if not beads:
        raise RecordingError(
            f"{video_dir}: no recordings found (videos, TIFF stacks or folders of frames)"
        )
    return beads


def _name_of(path: Path) -> str:
    return path.name if path.is_dir() else path.stem


def scan_recordings(bead_dir: str | Path, experiment: Experiment) -> RecordingScan:
    """Find the recordings of a bead and their rpm, collecting the problems instead of stopping.

    Parameters
    ----------
    bead_dir : path
        A bead folder (see :func:`find_beads`).
    experiment : Experiment
        Its settings; ``experiment.videos`` maps file names to rpm.

    Returns
    -------
    RecordingScan
        The good recordings, plus one :class:`RecordingError` per recording without an rpm and
        per ``[videos]`` entry that matches no file.
    """
    bead_dir = Path(bead_dir)
    videos = experiment.videos
    good, problems, used = [], [], set()
    for path in _recording_paths(bead_dir, videos):
        key = path.name if path.name in videos else _name_of(path)
        try:
            if key in videos:
                rpm = videos[key]
                used.add(key)
            else:
                rpm = rpm_from_name(_name_of(path))
        except RecordingError as exc:
            problems.append(RecordingError(f"{path}: {str(exc).split(': ', 1)[-1]}"))
            continue
        if rpm is None:
            problems.append(
                RecordingError(
                    f"{path}: no rpm (not in the [videos] table of {CONFIG_NAME} and none in "
                    "the name, e.g. 'B1_6000rpm.avi')"
                )
            )
            continue
        good.append(Recording(path=path, rpm=float(rpm), name=_name_of(path)))
    for key in sorted(set(videos) - used):
        src = experiment.sources[-1] if experiment.sources else bead_dir / CONFIG_NAME
        problems.append(
            RecordingError(f"{src}: [videos] '{key}' matches no recording in {bead_dir}")
        )
    good.sort(key=lambda r: (r.rpm, r.name))
    return RecordingScan(recordings=tuple(good), problems=tuple(problems))


def find_recordings(
    bead_dir: str | Path, experiment: Experiment, *, strict: bool = False
) -> list[Recording]:
    """The recordings of a bead with their rpm, sorted by rpm.

    Parameters
    ----------
    bead_dir : path
        A bead folder.
    experiment : Experiment
        Its settings (for the ``[videos]`` table).
    strict : bool, keyword-only
        When true, raise the first problem (a recording without rpm, a ``[videos]`` entry with
        no file); when false (default) leave such recordings out. Use :func:`scan_recordings`
        to get the good recordings *and* the list of problems.

    Raises
    ------
    RecordingError
        ``strict`` and a problem was found, or the folder holds no recording with an rpm.
    """
    scan = scan_recordings(bead_dir, experiment)
    if strict and scan.problems:
        raise scan.problems[0]
    if not scan.recordings:
        detail = f" ({scan.problems[0]})" if scan.problems else ""
        raise RecordingError(f"{bead_dir}: no recording with a known rpm{detail}")
    return list(scan.recordings)


# --- frame readers ------------------------------------------------------------------------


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
    import cv2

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


# A video decoding fewer than this fraction of the frames its header announces is truncated.
_TRUNCATED_FRACTION = 0.9


def _iter_tiff(path: Path) -> Iterator[np.ndarray]:
    import tifffile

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


def _natural_key(path: Path):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", path.name)]


def _read_image(path: Path) -> np.ndarray:
    if path.suffix.lower() in TIFF_SUFFIXES:
        frames = list(_iter_tiff(path))
        if len(frames) != 1:
            raise RecordingError(f"{path}: a frame of a folder must be a single image")
        return frames[0]
    import cv2

    data = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if data is None:
        raise RecordingError(f"{path}: cannot be read as an image")
    if data.ndim == 3:  # OpenCV gives BGR(A); make it RGB(A) like tifffile
        data = data[:, :, [2, 1, 0, *range(3, data.shape[2])]]
    return data


def _iter_folder(path: Path) -> Iterator[np.ndarray]:
    files = sorted(
        (p for p in path.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES),
        key=_natural_key,
    )
    if not files:
        raise RecordingError(f"{path}: the folder holds no PNG/TIFF/BMP image")
    pick = _ChannelPicker(path)
    shape = None
    for f in files:
        frame = pick(_read_image(f))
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
    elif path.suffix.lower() in VIDEO_SUFFIXES:
        frames = _iter_video(path)
    elif path.suffix.lower() in TIFF_SUFFIXES:
        frames = _iter_tiff(path)
    elif path.suffix.lower() in IMAGE_SUFFIXES:
        frames = iter([_ChannelPicker(path)(_read_image(path))])
    else:
        raise RecordingError(f"{path}: unknown recording type '{path.suffix}'")
    for frame in frames:
        yield frame if native else frame.astype(np.float64)


def count_frames(path: str | Path) -> int:
    """Number of frames of a recording, counted by decoding (headers can be wrong)."""
    return sum(1 for _ in read_frames(path, native=True))
