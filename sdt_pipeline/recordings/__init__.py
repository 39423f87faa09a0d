"""The recordings of a bead: where they are, at which rpm, and their frames.

- :mod:`~sdt_pipeline.recordings.beads`: the bead folders of a ``video_dir``
  (:func:`find_beads`; :func:`search_beads`, with what of its top is left out and why);
- :mod:`~sdt_pipeline.recordings.discover`: the recordings of a bead folder and each one's rpm
  (:func:`scan_recordings`, :func:`find_recordings`, :class:`Recording`, :func:`rpm_source`,
  :func:`duplicate_rpms`);
- :mod:`~sdt_pipeline.recordings.naming`: what names say (:func:`rpm_from_name`, the numbering
  pattern of frames);
- :mod:`~sdt_pipeline.recordings.readers`: the frames of a recording (:func:`iter_frames`, every
  frame slot with its image or why it was lost; :func:`read_frames`, strict), from a file or a
  folder of frames (:func:`frame_files`);
- :mod:`~sdt_pipeline.recordings.formats`: how each file format is read, a table from file
  suffix to reader (:data:`READERS`: videos, multi-page TIFF, single images), and the colour
  channel kept;
- :mod:`~sdt_pipeline.recordings.describe`: what a run would analyse, as plain data
  (:func:`describe_run`, behind ``sdt-analyze --list``).
"""

from sdt_pipeline.recordings.beads import BeadSearch, search_beads
from sdt_pipeline.recordings.describe import (
    BeadListing,
    RecordingListing,
    RunListing,
    describe_run,
)
from sdt_pipeline.recordings.discover import (
    RPM_REFINEMENT_REL,
    Recording,
    RecordingScan,
    duplicate_rpms,
    find_beads,
    find_recordings,
    rpm_from_name,
    rpm_source,
    scan_recordings,
)
from sdt_pipeline.recordings.folders import IGNORED_DIRS
from sdt_pipeline.recordings.formats import (
    IMAGE_SUFFIXES,
    READERS,
    TIFF_SUFFIXES,
    VIDEO_SUFFIXES,
    FrameRead,
    Reader,
)
from sdt_pipeline.recordings.readers import (
    FolderFrames,
    announced_frames,
    count_frames,
    frame_files,
    iter_frames,
    iter_frames_ahead,
    read_frame,
    read_frames,
)

__all__ = [
    "IGNORED_DIRS",
    "IMAGE_SUFFIXES",
    "READERS",
    "RPM_REFINEMENT_REL",
    "TIFF_SUFFIXES",
    "VIDEO_SUFFIXES",
    "BeadListing",
    "BeadSearch",
    "FolderFrames",
    "FrameRead",
    "Reader",
    "Recording",
    "RecordingListing",
    "RecordingScan",
    "RunListing",
    "announced_frames",
    "count_frames",
    "describe_run",
    "duplicate_rpms",
    "find_beads",
    "find_recordings",
    "frame_files",
    "iter_frames",
    "iter_frames_ahead",
    "read_frame",
    "read_frames",
    "rpm_from_name",
    "rpm_source",
    "scan_recordings",
    "search_beads",
]
