"""The recordings of a bead: where they are, at which rpm, and their frames.

- :mod:`~sdt_pipeline.recordings.discover`: the bead folders of a ``video_dir``
  (:func:`find_beads`), their recordings and each one's rpm (:func:`scan_recordings`,
  :func:`find_recordings`, :class:`Recording`, :func:`rpm_from_name`);
- :mod:`~sdt_pipeline.recordings.readers`: the frames of a recording (:func:`read_frames`),
  through a table from file suffix to reader (:data:`READERS`: videos, multi-page TIFF, single
  images) plus folders of frames.
"""

from sdt_pipeline.recordings.discover import (
    IGNORED_DIRS,
    Recording,
    RecordingScan,
    find_beads,
    find_recordings,
    rpm_from_name,
    scan_recordings,
)
from sdt_pipeline.recordings.readers import (
    IMAGE_SUFFIXES,
    READERS,
    TIFF_SUFFIXES,
    VIDEO_SUFFIXES,
    Reader,
    count_frames,
    read_frames,
)

__all__ = [
    "IGNORED_DIRS",
    "IMAGE_SUFFIXES",
    "READERS",
    "TIFF_SUFFIXES",
    "VIDEO_SUFFIXES",
    "Reader",
    "Recording",
    "RecordingScan",
    "count_frames",
    "find_beads",
    "find_recordings",
    "read_frames",
    "rpm_from_name",
    "scan_recordings",
]
