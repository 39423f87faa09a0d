"""The measuring side of a watch (:class:`Measuring`, a part of
:class:`~sdt_pipeline.watch.session.Session`): which frames are settled, what the worker
processes measure (:mod:`~sdt_pipeline.watch.workers`), the rows taken back in order, the
recordings measured whole, and whether the watch keeps up.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

from sdt_pipeline.measure.spans import HEAD_FRAMES
from sdt_pipeline.pipeline.cache import cache_path, prune_cache, recording_cache_key
from sdt_pipeline.pipeline.frame_tasks import FrameTask, run_frame_tasks
from sdt_pipeline.pipeline.plan import RunPlan, SamplePlan
from sdt_pipeline.pipeline.sample import SampleOutcome
from sdt_pipeline.recordings import Recording, frame_files
from sdt_pipeline.watch.frames import GrowingFolder
from sdt_pipeline.watch.live import Sample
from sdt_pipeline.watch.settle import Settler, file_sig
from sdt_pipeline.watch.workers import Workers

__all__ = [
    "BEHIND_S",
    "CAUGHT_UP_S",
    "DRAIN_S",
    "JOB_FRAMES",
    "WHOLE_AFTER_S",
    "Measuring",
    "WatchState",
    "WholeRecording",
]

log = logging.getLogger(__name__)

#: Frames of one job for a worker, at most (one each while the watch keeps up).
JOB_FRAMES = 8
#: A recording measured whole (a file, a folder no longer than its head) waits this long
#: without a change (a folder that short may still be growing).
WHOLE_AFTER_S = 3.0
#: Frames settled for longer than this and not yet measured: the watch is behind (said).
BEHIND_S = 5.0
#: The oldest frame waiting no longer than this: the watch caught up (said).
CAUGHT_UP_S = 2.0
#: Seconds a watch that stops waits, at most, for the frames its workers are measuring.
DRAIN_S = 60.0


@dataclass
class WholeRecording:
    """A recording measured whole (one file, or a short folder): what it was measured at."""

    sig: tuple = ()
    table: Path | None = None
    skipped: str | None = None


@dataclass
class WatchState:
    """What a watch knows: its plan, its folders, what waits, what changed, what it said."""

    plan: RunPlan | None = None
    folders: dict[tuple[str, str], GrowingFolder] = field(default_factory=dict)
    whole: dict[tuple[str, str], WholeRecording] = field(default_factory=dict)
    dirty_beads: set[str] = field(default_factory=set)
    samples: dict[str, Sample] = field(default_factory=dict)
    outcomes: dict[str, SampleOutcome] = field(default_factory=dict)
    waiting_since: dict[tuple[str, str], float] = field(default_factory=dict)
    settled_at: dict[tuple[str, str], dict[str, float]] = field(default_factory=dict)
    last_new: float = 0.0
    behind: bool = False
    said: set[str] = field(default_factory=set)
    replan: bool = True
    pending: dict[tuple[str, str], int] = field(default_factory=dict)
    fresh: set[tuple[str, str]] = field(default_factory=set)
    unsettled: set[tuple[str, str]] = field(default_factory=set)
    touched: set[str] = field(default_factory=set)
    looked: set[tuple[str, str]] = field(default_factory=set)
    new_rows: set[str] = field(default_factory=set)
    current: dict[str, str] = field(default_factory=dict)
    changed: set[str] = field(default_factory=set)


class Measuring:
    """The measuring methods of a watch's session (its ``state``, ``settler``, ``workers``,
    ``measured``, ``started`` and ``_say_once`` are the session's)."""

    state: WatchState
    settler: Settler
    workers: Workers
    measured: int
    started: float
    draining: bool = False

    def _say_once(self, text: str, level: int = logging.WARNING) -> None:
        if text not in self.state.said:
            self.state.said.add(text)
            log.log(level, "%s", text)

    def measure(self) -> int:
        """Take the rows the workers measured, and give them the settled frames not measured
        yet, oldest first; frames taken."""
        plan = self.state.plan
        if plan is None:
            return 0
        done = 0
        for bead in plan.samples:
            if bead.experiment is None:
                continue
            for rec in bead.recordings:
                n = self._measure_recording(bead, rec)
                if n:
                    done += n
                    self.state.dirty_beads.add(bead.name)
                    self.state.new_rows.add(bead.name)
                    self.state.fresh.add((bead.name, rec.name))
        return done

    def _measure_recording(self, bead: SamplePlan, rec: Recording) -> int:
        key = (bead.name, rec.name)
        path = Path(rec.path)
        folder = self.state.folders.get(key)
        if folder is not None and folder.incremental:
            n = self._take(key, folder)
            if self._quiet(key, str(path)) and not n:
                return 0  # nothing happened in it since it was last looked at
            files = frame_files(path).frames if path.is_dir() else ()
            self._check_measured(folder, files)
            new, complete = self.settler.settled_prefix(files[len(folder.files) :])
            self._note_unsettled(key, complete)
            settled = [*folder.files, *new]
            self._submit(key, folder, settled)
            self._note_waiting(key, folder, settled)
            if n:
                self.state.current[bead.name] = rec.name
            short = folder.head is None and len(files) <= HEAD_FRAMES  # measured whole, if so
            if folder.incremental and not (short and complete):
                return n
            if len(settled) == 0 or self.workers.queued(key):
                return n
        return self._measure_whole(bead, rec) if self._whole_due(key, path) else 0

    def _take(self, key: tuple[str, str], folder: GrowingFolder) -> int:
        """The rows of ``key``'s jobs the workers finished (in order); frames added."""
        n = 0
        for job, result in self.workers.ready(key):
            before = len(folder.rows)
            n += folder.take(job, result)
            self._say_lost(folder.rows[before:])
            if not folder.incremental:
                self.workers.forget(key)  # measured whole, as a batch run would
                break
        if n:
            path = Path(folder.recording.path)
            self.settler.forget(path / s.name for s in folder.files[-n:])
            self.measured += n
        return n

    def drain(self, timeout_s: float = DRAIN_S) -> None:
        """Take the rows of the frames the workers are measuring (waiting for them, at most
        ``timeout_s``), giving them nothing new: a watch that stops keeps what it measured."""
        self.draining = True
        deadline = time.monotonic() + timeout_s
        while self.workers.busy() and time.monotonic() < deadline:
            self.workers.wait(deadline - time.monotonic())
            self.measure()

    def _submit(self, key: tuple[str, str], folder: GrowingFolder, settled: list) -> None:
        """Give the workers ``key``'s settled frames not measured or being measured yet, in
        jobs of a few frames (one each while the watch keeps up)."""
        while self.workers.room() and not self.draining:
            queued = self.workers.queued(key)
            waiting = len(settled) - len(folder.files) - queued
            size = max(1, min(JOB_FRAMES, -(-waiting // max(self.workers.n, 1))))
            job = folder.next_job(settled, max_frames=size, queued=queued)
            if job is None:
                return
            self.workers.submit(key, job)

    def _quiet(self, key: tuple[str, str], path: str) -> bool:
        """Whether a frame folder need not be listed now: it was, no event came from it
        since, nothing in it waits to settle or to be measured."""
        if key not in self.state.looked:  # the first look: the files as the journal has them?
            self.state.looked.add(key)
            folder = self.state.folders[key]
            files = frame_files(path).frames
            folder.sync([file_sig(f) for f in files[: len(folder.files)]])
            return False
        if path in self.state.touched:
            self.state.touched.discard(path)
            return False
        return key not in self.state.unsettled and not self.state.pending.get(key)

    def _check_measured(self, folder: GrowingFolder, files) -> None:
        """A measured frame whose file vanished, or changed (an event said so), is measured
        again, with every frame after it."""
        names = [f.name for f in files]
        prefix = str(Path(folder.recording.path)) + "/"
        changed = {p[len(prefix) :] for p in self.state.changed if p.startswith(prefix)}
        self.state.changed -= {prefix + name for name in changed}
        for i, sig in enumerate(folder.files):
            if i >= len(names) or names[i] != sig.name:
                folder.forget_from(i, f"frame {sig.name} vanished (or another took its place)")
                return
            if sig.name in changed and file_sig(files[i]) != sig:
                folder.forget_from(i, f"frame {sig.name} changed after it was measured")
                return

    def _say_lost(self, rows: list[dict]) -> None:
        for row in rows:
            if row.get("read_error"):
                self._say_once(f"{row['read_error']} (that frame is left out)")

    def _note_unsettled(self, key: tuple[str, str], complete: bool) -> None:
        if complete:
            self.state.unsettled.discard(key)
        else:
            self.state.unsettled.add(key)

    def _note_waiting(self, key: tuple[str, str], folder: GrowingFolder, settled: list) -> None:
        """How many settled frames wait to be measured, and since when the oldest does."""
        pending = folder.pending(settled)
        self.state.pending[key] = pending
        names = [sig.name for sig in settled[len(settled) - pending :]] if pending else []
        now, since = time.monotonic(), self.state.settled_at.setdefault(key, {})
        for name in set(since) - set(names):
            del since[name]
        for name in names:
            since.setdefault(name, now)
        if names:
            self.state.waiting_since[key] = since[names[0]]
        else:
            self.state.waiting_since.pop(key, None)

    def _whole_due(self, key: tuple[str, str], path: Path) -> bool:
        """A recording measured whole: due when it is settled, unchanged for
        :data:`WHOLE_AFTER_S` (a folder no longer than its head may be growing), and not
        measured as it is."""
        files = frame_files(path).frames if path.is_dir() else (path,)
        sigs, complete = self.settler.settled_prefix(files)
        complete = complete and self.settler.quiet_s(files) >= WHOLE_AFTER_S
        self._note_unsettled(key, complete)
        if not complete or not sigs:
            return False
        return self.state.whole.get(key, WholeRecording()).sig != tuple(sigs)

    def _measure_whole(self, bead: SamplePlan, rec: Recording) -> int:
        key = (bead.name, rec.name)
        path = Path(rec.path)
        files = frame_files(path).frames if path.is_dir() else (path,)
        sigs, _ = self.settler.settled_prefix(files)
        cache_key = recording_cache_key(rec, bead.experiment)
        cached = cache_path(bead.out_dir, rec, cache_key)
        whole = WholeRecording(tuple(sigs), cached)
        if not cached.is_file():
            cached.parent.mkdir(parents=True, exist_ok=True)
            outcomes = []
            run_frame_tasks(
                [FrameTask(bead.name, rec, bead.experiment, cached)],
                jobs=1,
                done=lambda i, o: outcomes.append(o),
            )
            whole.skipped = outcomes[0].skipped or outcomes[0].write_error
            if whole.skipped is None:
                prune_cache(cached)
            else:
                self._say_once(f"{bead.name}: {rec.name}: {whole.skipped}")
        self.state.whole[key] = whole
        self.state.dirty_beads.add(bead.name)
        self.state.current[bead.name] = rec.name
        self.measured += len(sigs)
        return len(sigs)

    # -- results -------------------------------------------------------------------------

    def cpu_words(self) -> str:
        """The measuring's CPU time per frame so far (what a frame costs, whatever the load)."""
        w = self.workers
        per = 1e3 * w.cpu_s / w.frames if w.frames else float("nan")
        return f"{w.frames} by the workers, {per:.0f} ms CPU per frame"

    def behind_check(self) -> None:
        """Say when frames wait to be measured for longer than :data:`BEHIND_S`, and when the
        watch caught up."""
        now = time.monotonic()
        oldest = min(self.state.waiting_since.values(), default=now)
        if now - oldest > BEHIND_S and not self.state.behind:
            self.state.behind = True
            log.warning(
                "behind: %d settled frame(s) wait, the oldest for %.0f s (%.1f frames/s "
                "measured); catching up, none skipped",
                sum(self.state.pending.values()),
                now - oldest,
                self.measured / max(time.monotonic() - self.started, 1e-9),
            )
        elif self.state.behind and now - oldest <= CAUGHT_UP_S:
            self.state.behind = False
            log.warning("caught up: every frame that arrived is measured")
