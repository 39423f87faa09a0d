"""What a run would analyse, as plain data: beads, recordings, rpm and their source, frame counts,
everything ignored with the reason (behind ``sdt-analyze --list``).

Nothing is decoded: frames are counted from the files (frame folders), the pages (TIFF) or the
video's header, so listing a large folder is quick.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from sdt_pipeline.config import load_experiment
from sdt_pipeline.config.load import settings_files
from sdt_pipeline.errors import SDTError
from sdt_pipeline.recordings.beads import search_beads
from sdt_pipeline.recordings.discover import duplicate_rpms, scan_recordings
from sdt_pipeline.recordings.formats import TIFF_SUFFIXES, VIDEO_SUFFIXES
from sdt_pipeline.recordings.readers import announced_frames, tiff_pages

__all__ = ["BeadListing", "RecordingListing", "RunListing", "describe_run"]


@dataclass(frozen=True)
class RecordingListing:
    """One recording that would be analysed.

    Attributes
    ----------
    name : str
    path : Path
    rpm : float
    rpm_source : str
        Where the rpm came from (``[videos] "B1_a.avi" in .../experiment.toml``, ``its name``).
    n_frames : int or None
        Frames it holds (None when its file cannot be opened: analysing it will say why).
    frames_counted_from : str
        ``"files"`` (frame folder), ``"pages"`` (TIFF), ``"image"`` (one image) or ``"header"``
        (a video's header, which decoding may contradict); for a truncated TIFF stack its
        ``ImageDescription`` and how many pages the file holds.
    """

    name: str
    path: Path
    rpm: float
    rpm_source: str
    n_frames: int | None
    frames_counted_from: str

    def to_dict(self) -> dict:
        """Plain JSON-able data."""
        return {
            "name": self.name,
            "path": str(self.path),
            "rpm": self.rpm,
            "rpm_source": self.rpm_source,
            "n_frames": self.n_frames,
            "frames_counted_from": self.frames_counted_from,
        }


@dataclass(frozen=True)
class BeadListing:
    """One bead of a run: its settings files, recordings, and what is left out and why.

    Attributes
    ----------
    name : str
        The bead's name (its results folder).
    path : Path
    settings_files : tuple[Path, ...]
        The ``experiment.toml`` files read, shared one first (empty when they failed).
    recordings : tuple[RecordingListing, ...]
        Sorted by rpm.
    ignored : tuple[tuple[Path, str], ...]
        Files and folders not taken as recordings or frames, with the reason.
    problems : tuple[str, ...]
        Recordings left out for a reason to resolve (no rpm, name against ``[videos]``).
    duplicates : tuple[str, ...]
        One line per rpm claimed by two or more recordings, naming them and their sources.
    error : str or None
        Why the bead cannot be analysed at all (its settings), else None.
    unmatched : tuple[str, ...]
        Settings entries (``[videos]``, ``[recordings] exclude``) that match no recording.
    """

    name: str
    path: Path
    settings_files: tuple[Path, ...]
    recordings: tuple[RecordingListing, ...]
    ignored: tuple[tuple[Path, str], ...]
    problems: tuple[str, ...]
    duplicates: tuple[str, ...]
    error: str | None = None
    unmatched: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        """Plain JSON-able data."""
        return {
            "name": self.name,
            "path": str(self.path),
            "settings_files": [str(p) for p in self.settings_files],
            "recordings": [r.to_dict() for r in self.recordings],
            "ignored": [{"path": str(p), "reason": why} for p, why in self.ignored],
            "problems": list(self.problems),
            "duplicates": list(self.duplicates),
            "error": self.error,
            "unmatched": list(self.unmatched),
        }


@dataclass(frozen=True)
class RunListing:
    """Everything a run of ``video_dir`` would analyse (:func:`describe_run`).

    ``ignored`` and ``note``: what of the top is left out and how the samples were chosen
    (:class:`~sdt_pipeline.recordings.beads.BeadSearch`).
    """

    video_dir: Path
    beads: tuple[BeadListing, ...]
    ignored: tuple[tuple[Path, str], ...] = ()
    note: str = ""

    def to_dict(self) -> dict:
        """Plain JSON-able data."""
        return {
            "video_dir": str(self.video_dir),
            "beads": [b.to_dict() for b in self.beads],
            "ignored": [{"path": str(p), "reason": why} for p, why in self.ignored],
            "note": self.note,
        }

    def lines(self) -> list[str]:
        """A plain-text rendering, one item per line (for a terminal listing)."""
        out = [f"note: {self.note}"] if self.note else []
        out.extend(f"ignored: {p}: {why}" for p, why in self.ignored)
        for bead in self.beads:
            files = ", ".join(str(p) for p in bead.settings_files) or "none"
            out.append(f"{bead.name}: {bead.path} (settings: {files})")
            if bead.error:
                out.append(f"  cannot be analysed: {bead.error}")
            for r in bead.recordings:
                frames = "?" if r.n_frames is None else str(r.n_frames)
                out.append(
                    f"  {r.name}: {r.rpm:g} rpm (from {r.rpm_source}), {frames} frames "
                    f"(counted from its {r.frames_counted_from})"
                )
            out.extend(f"  duplicate: {line}" for line in bead.duplicates)
            out.extend(f"  left out: {line}" for line in bead.problems)
            out.extend(f"  settings entry: {line}" for line in bead.unmatched)
            out.extend(f"  ignored: {p}: {why}" for p, why in bead.ignored)
        return out


def _counted_from(path: Path, n_frames: int | None) -> str:
    if path.is_dir():
        return "files"
    suffix = path.suffix.lower()
    if suffix in TIFF_SUFFIXES:
        pages = tiff_pages(path)
        if pages is None or n_frames is None or pages >= n_frames:
            return "pages"
        return f"ImageDescription; the file holds {pages} pages: truncated"
    return "header" if suffix in VIDEO_SUFFIXES else "image"


def _frame_count(recording) -> tuple[int | None, str]:
    """How many frames a recording has and what says so (a run's segment: its slice)."""
    piece = recording.run
    if piece is not None:
        span = f"run's frames {piece.first_frame} to {piece.stop_frame - 1}"
        return piece.stop_frame - piece.first_frame, span
    n_frames = announced_frames(recording.path)
    return n_frames, _counted_from(recording.path, n_frames)


def _inside(path: Path, folder: Path | None) -> bool:
    return folder is not None and path.resolve().is_relative_to(folder.resolve())


def _bead_listing(
    name: str, bead_dir: Path, video_dir: Path, shared_file: Path | None, out_dir: Path | None
) -> BeadListing:
    try:
        top = video_dir if shared_file is None else None
        experiment = load_experiment(bead_dir, top, shared_file=shared_file)
        scan = scan_recordings(bead_dir, experiment)
    except SDTError as exc:  # the files are still named, whatever fails to load in them
        return BeadListing(name, bead_dir, _files_named(bead_dir, top, shared_file), (), (), (), (),
                           error=str(exc))  # fmt: skip
    kept = [r for r in scan.recordings if not _inside(r.path, out_dir)]
    recordings = tuple(
        RecordingListing(r.name, r.path, r.rpm, r.rpm_source, *_frame_count(r)) for r in kept
    )
    duplicates = tuple(
        f"{group[0].rpm:g} rpm claimed by "
        + ", ".join(f"{r.name} (from {r.rpm_source})" for r in group)
        for group in duplicate_rpms(kept)
    )
    return BeadListing(
        name,
        bead_dir,
        experiment.sources,
        recordings,
        scan.ignored,
        tuple(str(p) for p in scan.left_out),
        duplicates,
        error=None if kept else f"{bead_dir}: no recording with a known rpm",
        unmatched=tuple(u.message for u in scan.unmatched),
    )


def _files_named(bead_dir: Path, top: Path | None, shared_file: Path | None) -> tuple[Path, ...]:
    try:
        return tuple(settings_files(bead_dir, top, shared_file))
    except (SDTError, ValueError):
        return ()


def describe_run(
    video_dir: str | Path,
    *,
    shared_file: str | Path | None = None,
    out_dir: str | Path | None = None,
) -> RunListing:
    """What ``sdt-analyze video_dir`` would analyse, without analysing anything.

    Parameters
    ----------
    video_dir : path
        A bead folder, or a folder of bead folders.
    shared_file : path, keyword-only, optional
        A shared settings file read instead of ``video_dir/experiment.toml`` (``--config``).
    out_dir : path, keyword-only, optional
        The results folder: beads and recordings inside it are left out (as ``sdt-analyze``).

    Returns
    -------
    RunListing
        One :class:`BeadListing` per bead; a bead whose settings fail has its ``error``.

    Raises
    ------
    RecordingError
        ``video_dir`` is not a folder or holds no recordings (the message says where deeper
        recordings were seen).
    """
    video_dir = Path(video_dir)
    shared = Path(shared_file) if shared_file is not None else None
    out = Path(out_dir) if out_dir is not None else None
    search = search_beads(video_dir, shared)
    left_out = {p for p, _ in search.ignored}
    beads = []
    for bead_dir in search.beads:
        if _inside(bead_dir, out):
            continue
        name = bead_dir.name if bead_dir.resolve() != video_dir.resolve() else video_dir.name
        bead = _bead_listing(name, bead_dir, video_dir, shared, out)
        ignored = tuple(item for item in bead.ignored if item[0] not in left_out)  # said above
        beads.append(replace(bead, ignored=ignored))
    return RunListing(video_dir, tuple(beads), search.ignored, search.note)
