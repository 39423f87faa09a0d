"""Keeping up: how many 2600 x 1950 frames per second ``sdt-analyze --watch`` follows.

A backlit liquid drop (the paper's camera, 2600 x 1950 px, 8-bit PNG; three distinct renders
cycled) is fed into a watched frame folder at ``RATE`` frames per second, each frame by rename,
while :func:`sdt_pipeline.watch.watch_folder` runs in this process (its worker processes
measure the frames; this one writes frames.csv, and the fit and report in a thread). Printed:
the rate fed, the rate the rows came out at, the delay from a frame's arrival to its row in
``frames.csv`` (median, 90th percentile, last), whether it kept up, what it said (when it fell
behind, when it caught up), the measuring's CPU time per frame (the workers': what a frame
costs whatever the load) and this process's, the machine's load average, and the memory (RSS)
per frame between the middle and the end of the feed (no frame is kept after its row: the
growth is the rows). Then the same with every frame there at once: the rate it measures at
when behind, i.e. the highest rate it keeps up with here and now.

On a shared machine the figures are noisy (other processes take turns on the two cores): read
them as an order of magnitude, and run it again when they matter.

Usage: ``python benchmarks/bench_watch.py [N_FRAMES [RATE]] [--binning B] [--fed-only]
[--trace] [--trim]`` (default 60 frames at 10 fps). ``--binning B``: frames B times smaller
per side (more frames per minute for a long run's memory); ``--fed-only``: the fed run alone;
``--trace``: the
fed run's memory also by :mod:`tracemalloc` (this process's Python allocations, the biggest
growths by line, between the middle and the end). The memory line gives this process's RSS and
its workers' (their sum) at a quarter, half and all of the rows, and the growth per frame
between the last two.
"""

from __future__ import annotations

import ctypes
import logging
import os
import sys
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from sdt_pipeline.physics import omega_from_rpm
from sdt_pipeline.pipeline import AnalyzeOptions
from sdt_pipeline.synth import (
    RenderSettings,
    binned_settings,
    drop_contour_rz_um,
    render_drop_frame,
)
from sdt_pipeline.synth.drop import drop_experiment_toml
from sdt_pipeline.watch import WatchOptions, watch_folder
from sdt_pipeline.watch.measuring import BEHIND_S

GAMMA_N_M, RADIUS_UM, RHO_DROP, RHO_FLUID, RPM = 7.0e-4, 500.0, 800.0, 1000.0, 6000.0
N_DISTINCT = 3
TRIM = False  # --trim


def _rss_kb(pid: int | str = "self") -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return float(line.split()[1])
    except OSError:  # gone
        pass
    return float("nan")


def _children_rss_kb() -> float:
    """The summed RSS of this process's children (the watch's workers)."""
    pids = []
    for task in Path("/proc/self/task").iterdir():
        with_children = task / "children"
        if with_children.is_file():
            pids += with_children.read_text().split()
    return float(np.nansum([_rss_kb(pid) for pid in pids])) if pids else 0.0


def _memory_at() -> tuple[float, float, object]:
    """This process's RSS, its workers', and a tracemalloc snapshot when tracing (kB); with
    ``--trim``, this process's RSS after glibc's ``malloc_trim`` (what is still in use, not
    what the allocator keeps from freed blocks)."""
    if TRIM:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    snap = tracemalloc.take_snapshot() if tracemalloc.is_tracing() else None
    return _rss_kb(), _children_rss_kb(), snap


def _frames(tmp: Path, binning: int = 1) -> list[bytes]:
    """PNG bytes of a few distinct renders of the drop."""
    settings = binned_settings(RenderSettings(), binning)
    contour, _, _ = drop_contour_rz_um(
        Gamma_N_m=GAMMA_N_M,
        delta_rho_kg_m3=RHO_FLUID - RHO_DROP,
        radius_um=RADIUS_UM,
        omega_rad_s=float(omega_from_rpm(RPM)),
    )
    rng = np.random.default_rng(0)
    out = []
    for _ in range(N_DISTINCT):
        frame = render_drop_frame(
            contour, imaging="brightfield", settings=settings, rng=rng, offset_um=3.0
        )
        ok, data = cv2.imencode(".png", frame)
        assert ok
        out.append(data.tobytes())
    toml = drop_experiment_toml(
        settings=settings,
        imaging="brightfield",
        fps=10.0,
        rho_drop_kg_m3=RHO_DROP,
        rho_fluid_kg_m3=RHO_FLUID,
        videos={"W1_6000rpm": (RPM, 0.0)},
    )
    (tmp / "experiment.toml").write_text(toml)
    return out


def _feed(folder: Path, frames: list[bytes], n: int, rate: float, arrivals: dict) -> None:
    folder.mkdir(exist_ok=True)
    start = time.monotonic()
    for i in range(n):
        if rate > 0:
            time.sleep(max(0.0, start + i / rate - time.monotonic()))
        tmp = folder / f".frame_{i + 1:05d}.png.part"
        tmp.write_bytes(frames[i % len(frames)])
        os.rename(tmp, folder / f"frame_{i + 1:05d}.png")
        arrivals[i] = time.monotonic()


def _poll(frames_csv: Path, seen: dict, stop: threading.Event, rss: dict, n: int) -> None:
    while not stop.is_set():
        try:
            table = pd.read_csv(frames_csv, usecols=["frame"])
        except (OSError, ValueError):
            table = None
        now = time.monotonic()
        if table is not None:
            for f in table["frame"]:
                seen.setdefault(int(f), now)
            for mark in (1, 2, 4):  # a quarter, half, all of the rows
                if len(seen) >= n * mark // 4 and mark not in rss:
                    rss[mark] = _memory_at()
        time.sleep(0.1)


def run(frames: list[bytes], toml: Path, n: int, rate: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        video, out = Path(tmp) / "W1", Path(tmp) / "out"
        video.mkdir()
        (video / "experiment.toml").write_text(toml.read_text())
        folder = video / "W1_6000rpm"
        if rate <= 0:
            _feed(folder, frames, n, 0.0, {})
        arrivals: dict = {}
        seen: dict = {}
        rss: dict = {}
        stop, done = threading.Event(), threading.Event()
        poller = threading.Thread(
            target=_poll, args=(out / "W1" / "frames.csv", seen, stop, rss, n)
        )
        poller.start()
        said: list[str] = []
        handler = logging.Handler()
        handler.emit = lambda record: said.append(record.getMessage())
        watch_log = logging.getLogger("sdt_pipeline.watch")
        watch_log.addHandler(handler)
        watch_log.setLevel(logging.DEBUG)  # the measuring's CPU per frame is a debug line

        def feed_then_wait() -> None:
            if rate > 0:
                _feed(folder, frames, n, rate, arrivals)
            while len(seen) < n and not done.is_set():
                time.sleep(0.05)
            cpu_at[0] = time.process_time()  # every row out (the batch run at the end not yet)
            done.set()

        cpu_at = [0.0]
        feeder = threading.Thread(target=feed_then_wait)
        t0, c0 = time.monotonic(), time.process_time()
        feeder.start()
        watch = WatchOptions()
        # the watch ends when every row is out (the batch run at its end is not timed here)
        threading.Thread(target=lambda: (done.wait(), time.sleep(0.5), stop.set())).start()
        watch_folder(video, out_dir=out, options=AnalyzeOptions(use_fem=False), watch=watch,
                     stop=_Both(stop, done))  # fmt: skip
        feeder.join()
        poller.join()
        cpu = (cpu_at[0] - c0) / n  # every thread of this process, until the last row
        watch_log.removeHandler(handler)
        rss.setdefault(4, _memory_at())
        if rate > 0:
            delays = np.array([seen[i] - arrivals[i] for i in arrivals if i in seen])
            fed = (n - 1) / (arrivals[n - 1] - arrivals[0])
            out_rate = (n - 1) / (max(seen.values()) - min(seen.values()))
            kept = out_rate >= 0.9 * fed and delays[-1] <= BEHIND_S
            print(
                f"fed {n} frames at {fed:.1f} fps: rows at {out_rate:.1f} fps; delay arrival -> "
                f"row: median {np.median(delays):.1f} s, 90 % {np.percentile(delays, 90):.1f} s,"
                f" last {delays[-1]:.1f} s: {'kept up' if kept else 'fell behind'}"
            )
        else:
            first, last = min(seen.values()), max(seen.values())
            print(
                f"{n} frames there at once: all rows after {last - t0:.1f} s; measured at "
                f"{(n - 1) / (last - first):.1f} fps once started (the rate it keeps up with)"
            )
        measuring = [m.split(": ", 1)[-1] for m in said if m.startswith("measuring: ")]
        load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
        print(
            f"  CPU: measuring {measuring[-1] if measuring else '?'};"
            f" this process {1e3 * cpu:.0f} ms per frame (frames.csv, the live fit and report);"
            f" load average {load}"
        )
        behind = [s for s in said if s.startswith(("behind", "caught up"))]
        print(f"  said: {'; '.join(behind) if behind else 'never behind'}")
        _print_memory(rss, n)


def _print_memory(rss: dict, n: int) -> None:
    """RSS at a quarter, half and all of the rows; growth per frame from half to all."""
    nan = (float("nan"), float("nan"), None)
    (q, qw, _), (h, hw, h_snap), (e, ew, e_snap) = (rss.get(m, nan) for m in (1, 2, 4))
    per = max(n - n // 2, 1)
    print(
        f"  memory: RSS this process {q / 1024:.0f} / {h / 1024:.0f} / {e / 1024:.0f} MB, "
        f"workers {qw / 1024:.0f} / {hw / 1024:.0f} / {ew / 1024:.0f} MB at 1/4, 1/2, all of "
        f"the rows: {(e - h) / per:+.1f} kB per frame here, {(ew - hw) / per:+.1f} kB per frame"
        f" in the workers (over the last {per} frames)"
    )
    if h_snap is not None and e_snap is not None:
        stats = e_snap.compare_to(h_snap, "lineno")
        total = sum(s.size_diff for s in stats) / 1024
        print(f"  tracemalloc: {total / per:+.1f} kB per frame; the biggest growths:")
        for stat in stats[:6]:
            print(f"    {stat.size_diff / 1024 / per:+.2f} kB per frame  {stat.traceback[0]}")


def measuring_alone(frames: list[bytes], toml: Path, n: int) -> None:
    """The frames measured as the watch measures them (its head, then spans of 8), nothing
    else: the rate the frame stage allows."""
    from sdt_pipeline.config import load_experiment
    from sdt_pipeline.recordings import frame_files, scan_recordings
    from sdt_pipeline.watch.frames import GrowingFolder
    from sdt_pipeline.watch.settle import file_sig

    with tempfile.TemporaryDirectory() as tmp:
        bead = Path(tmp) / "W1"
        bead.mkdir()
        (bead / "experiment.toml").write_text(toml.read_text())
        _feed(bead / "W1_6000rpm", frames, n, 0.0, {})
        experiment = load_experiment(bead, None)
        (recording,) = scan_recordings(bead, experiment).recordings
        folder = GrowingFolder.open("W1", Path(tmp) / "out", recording, experiment)
        folder.journal.parent.mkdir(parents=True)
        settled = [file_sig(p) for p in frame_files(recording.path).frames]
        t0, c0 = time.perf_counter(), time.process_time()
        while len(folder.rows) < n:
            folder.measure(settled, max_frames=8)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        print(
            f"measuring alone (one process: decode in a thread, measure in this one): "
            f"{n / wall:.1f} fps, "
            f"CPU {1e3 * cpu / n:.0f} ms per frame"
        )


class _Both:
    """An event set when either of two is (the watch's stop)."""

    def __init__(self, *events: threading.Event):
        self.events = events

    def is_set(self) -> bool:
        return any(e.is_set() for e in self.events)


def main(argv: list[str]) -> int:
    global TRIM
    flags = {a for a in argv if a in ("--fed-only", "--trace", "--trim")}
    TRIM = "--trim" in flags
    rest = [a for a in argv if a not in flags]
    binning = 1
    if "--binning" in rest:
        at = rest.index("--binning")
        binning = int(rest[at + 1])
        del rest[at : at + 2]
    n = int(rest[0]) if rest else 60
    rate = float(rest[1]) if len(rest) > 1 else 10.0
    from sdt_pipeline.measure.spans import HEAD_FRAMES

    if n <= HEAD_FRAMES:  # the watch measures a recording's head at once: no rate below it
        print(f"bench_watch: N_FRAMES {n} is too few: give more than {HEAD_FRAMES}")
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        frames = _frames(Path(tmp), binning)
        toml = Path(tmp) / "experiment.toml"
        shape = cv2.imdecode(np.frombuffer(frames[0], np.uint8), cv2.IMREAD_UNCHANGED).shape
        print(
            f"backlit drop, {shape[1]} x {shape[0]} px PNG ({len(frames[0]) / 1e6:.2f} MB each;"
            f" rendered in {time.perf_counter() - t0:.1f} s); {os.cpu_count()} cores, shared:"
            " figures noisy"
        )
        if "--trace" in flags:
            tracemalloc.start()
        run(frames, toml, n, rate)
        tracemalloc.stop()
        if "--fed-only" not in flags:
            run(frames, toml, n, 0.0)
            measuring_alone(frames, toml, n)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
