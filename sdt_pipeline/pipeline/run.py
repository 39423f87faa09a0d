"""One run per output folder: the lock, the run's identity, and the mark of an unfinished run.

- ``<out>/.lock`` (:class:`OutputLock`): held (``flock``) for the whole run, with the pid, host
  and start time of its holder. A second run on the same folder is refused
  (:class:`OutputLockedError`); a lock left by a run that died is taken over, and said once.
- ``<out>/INCOMPLETE``: written when a run starts, removed when its ``summary.csv`` is written.
  While it is there, the folder may hold results of an earlier run next to this one's.
- :class:`RunIdentity`: written into each bead's ``fit.json`` (``run``) and ``summary.csv``
  (``run_id``), so that every result file says which run wrote it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import hashlib
import json
import logging
import os
import socket
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from sdt_pipeline import __version__
from sdt_pipeline.errors import SDTError
from sdt_pipeline.io import atomic_write_text
from sdt_pipeline.pipeline.plan import RunPlan

try:  # POSIX; elsewhere the lock relies on the pid check alone
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None

__all__ = [
    "INCOMPLETE_NAME",
    "LOCK_NAME",
    "OutputLock",
    "OutputLockedError",
    "RunIdentity",
    "lock_output",
    "mark_complete",
    "mark_incomplete",
]

log = logging.getLogger(__name__)

LOCK_NAME = ".lock"
INCOMPLETE_NAME = "INCOMPLETE"
# Hex digits of the settings hash kept (64 bits: to tell settings apart, not for security).
SETTINGS_HASH_HEX = 16


class OutputLockedError(SDTError):
    """Another run is writing into the same output folder."""


@dataclass(frozen=True)
class RunIdentity:
    """Who wrote a result: ``id`` (start time and a random part), ``started_utc`` (ISO 8601),
    ``version`` (sdt-pipeline's), ``settings_hash`` (options and every bead's settings)."""

    id: str
    started_utc: str
    version: str
    settings_hash: str

    @classmethod
    def start(cls, plan: RunPlan) -> RunIdentity:
        """A new identity for a run of ``plan`` starting now."""
        now = datetime.datetime.now(datetime.UTC)
        return cls(
            id=f"{now:%Y%m%dT%H%M%SZ}-{uuid.uuid4().hex[:8]}",
            started_utc=now.isoformat(timespec="seconds"),
            version=__version__,
            settings_hash=settings_hash(plan),
        )

    def to_dict(self) -> dict:
        """The identity as a JSON object (``fit.json``'s ``run``)."""
        return dataclasses.asdict(self)


def settings_hash(plan: RunPlan) -> str:
    """Hash of what a run's results depend on besides the images: the options and, for every
    bead, its settings and recordings (names, rpm)."""
    options = plan.options
    parts = {
        "options": [options.method, options.overlays, options.use_fem],
        "beads": [
            {
                "name": b.name,
                "settings": dataclasses.asdict(b.experiment) if b.experiment else None,
                "recordings": [[r.name, float(r.rpm)] for r in b.recordings],
            }
            for b in plan.samples
        ],
    }
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:SETTINGS_HASH_HEX]


def _holder() -> dict:
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def _describe(holder: dict) -> str:
    return (
        f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}, "
        f"started {holder.get('started_utc', '?')}"
    )


def _pid_alive(pid: object) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


class OutputLock:
    """The lock of an output folder, held from :meth:`acquire` to :meth:`release`.

    Attributes
    ----------
    path : Path
        ``<out>/.lock``.
    took_over : str or None
        The holder of a stale lock taken over (a run that died), described; else None.
    """

    def __init__(self, out_dir: Path):
        self.path = Path(out_dir) / LOCK_NAME
        self.took_over: str | None = None
        self._fd: int | None = None

    def acquire(self) -> None:
        """Take the lock, or raise :class:`OutputLockedError` naming the run that holds it."""
        for _ in range(3):  # the holder may remove the file between our open and flock
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                if fcntl is not None:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_holder(fd)
                os.close(fd)
                raise OutputLockedError(
                    f"{self.path.parent}: another sdt-analyze run is writing here "
                    f"({_describe(holder)}); wait for it to finish or choose another --out"
                ) from None
            if _same_file(fd, self.path):
                break
            os.close(fd)
        else:
            raise OutputLockedError(f"{self.path}: the lock file keeps changing")
        previous = _read_holder(fd)
        # Without flock (or where a file system ignores it), a live holder on this host still
        # shows through its pid.
        if (
            previous.get("host") == socket.gethostname()
            and previous.get("pid") != os.getpid()
            and _pid_alive(previous.get("pid"))
        ):
            os.close(fd)
            raise OutputLockedError(
                f"{self.path.parent}: another sdt-analyze run is writing here "
                f"({_describe(previous)}); wait for it to finish or choose another --out"
            )
        if previous:
            self.took_over = _describe(previous)
            log.warning(
                "%s: an earlier run did not finish (%s); this run takes its place and "
                "completes or replaces its results",
                self.path.parent,
                self.took_over,
            )
        os.ftruncate(fd, 0)
        # from the start: reading the previous holder left the offset past its (gone) text,
        # which would write after a run of NUL bytes that no later run could read
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, (json.dumps(_holder()) + "\n").encode())
        os.fsync(fd)
        self._fd = fd

    def release(self) -> None:
        """Remove the lock file and let go of the lock."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink()
        os.close(self._fd)
        self._fd = None


def _read_holder(fd: int) -> dict:
    os.lseek(fd, 0, os.SEEK_SET)
    text = os.read(fd, 4096).decode("utf-8", "replace").strip()
    if not text:
        return {}
    try:
        holder = json.loads(text)
    except json.JSONDecodeError:
        return {"pid": "?", "host": "?", "started_utc": "?"}
    return holder if isinstance(holder, dict) else {}


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except FileNotFoundError:
        return False


# Locks this process holds, by folder: a caller (the CLI) may take the lock before run_plan,
# which then finds it held.
_HELD: dict[Path, OutputLock] = {}


@contextlib.contextmanager
def lock_output(out_dir: Path) -> Iterator[OutputLock]:
    """Hold the lock of ``out_dir`` inside the block (re-entrant within one process).

    Raises
    ------
    OutputLockedError
        Another process holds it.
    """
    key = Path(out_dir).resolve()
    if key in _HELD:
        yield _HELD[key]
        return
    lock = OutputLock(Path(out_dir))
    lock.acquire()
    _HELD[key] = lock
    try:
        yield lock
    finally:
        del _HELD[key]
        lock.release()


def mark_incomplete(out_dir: Path, run: RunIdentity, *, lock: OutputLock) -> None:
    """Write ``<out>/INCOMPLETE`` for ``run`` (saying so once when an earlier run left one and
    the lock did not already say it)."""
    marker = Path(out_dir) / INCOMPLETE_NAME
    if marker.is_file() and lock.took_over is None:
        log.warning(
            "%s: an earlier run did not finish (%s); this run completes or replaces its results",
            out_dir,
            marker.read_text(encoding="utf-8", errors="replace").splitlines()[0],
        )
    atomic_write_text(
        marker,
        f"run {run.id} (started {run.started_utc}, sdt-pipeline {run.version})\n"
        "This folder is being written, or its run was interrupted: its files may mix two runs.\n"
        "Run sdt-analyze again on it to complete it; this file goes when a run finishes.\n",
    )


def mark_complete(out_dir: Path) -> None:
    """Remove ``<out>/INCOMPLETE`` (the run has written its summary)."""
    (Path(out_dir) / INCOMPLETE_NAME).unlink(missing_ok=True)
