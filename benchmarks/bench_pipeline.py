"""The frame analysis as a user runs it, against decoding alone, on a full-size bead.

The bead (:mod:`pipeline_input`): three 2600 x 1950 colour MJPG recordings of 100 frames,
rendered once by ``sdt-synth`` and cached. In one run this prints, side by side:

1. decoding alone with OpenCV (colour, FFmpeg, one core: the reference), decoding alone as the
   pipeline decodes these files (the JPEG packets' luma by libjpeg: the floor of the analysis'
   decoding), and ``sdt-analyze DIR --no-fem --overlays none`` as a process with the default
   ``--jobs``, ``--jobs 1`` and ``--jobs 2``: wall time, CPU time (all processes), the ratio
   decode/analysis (colour decoding alone over the run: target >= 0.6, aim 0.8; in wall
   time, and in CPU time, which a loaded machine moves less), the peak
   memory (largest process, and all processes together); three rounds, each right after its
   own decoding-alone runs, and the median ratio;
   and the time from the end of each run's frame stage to its end (its log's line: the
   finish of its samples);
2. where a default run's time goes (imports, planning, frame stage, fit, checks, report);
3. the per-frame analysis on one core, by stage (decode, segmentation, walls, edges, shape),
   against the decoding cost (target: the analysis costs no more than decoding);
4. the frame stage in isolation (what ``bench_frames.py`` times) against the same stage inside
   the pipeline, and why they differ;
5. a liquid drop (two fluorescent recordings of 40 frames): decoding against ``sdt-analyze``,
   and the per-frame cost by stage (the Young-Laplace fits among them);
6. the peak memory for beads of 50 and 200 frames (flat in the number of frames).

Usage: ``python benchmarks/bench_pipeline.py [--quick] [--other SRC]`` (``--quick``: fewer runs,
no memory figures; ``--other SRC``: also run ``sdt-analyze`` from the source tree SRC, e.g. a
``git worktree`` of an earlier commit, for before/after figures), or ``python
benchmarks/bench_pipeline.py --bar [DIR] [--other SRC]`` (the bar ``frames-speed`` alone: 1
and 2 above, the per-frame split of 3; DIR: another video_dir than the rendered bead). Timings
on a shared machine move with its load (printed with them): compare the ratios, measured back
to back, rather than absolute times.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from pipeline_input import DROP_FRAMES, DROP_RPM, mjpg_bead  # noqa: E402  (the benchmark's helper)

# ``sdt-analyze`` as its console script runs it, from whichever source tree PYTHONPATH names
# (an earlier commit's, for ``--other``, may have no ``console()`` yet: its ``main()`` then;
# ``-P``: not the current folder first, which would shadow PYTHONPATH from a source tree)
ANALYZE = [
    sys.executable,
    "-P",
    "-c",
    "import sys, sdt_pipeline.cli.analyze as m; "
    "sys.exit(m.console() if hasattr(m, 'console') else m.main())",
]
FLAGS = ["--no-fem", "--overlays", "none", "--quiet"]
RATIO_TARGET, RATIO_AIM = 0.6, 0.8


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.1f} {five:.1f} {fifteen:.1f}"


def decode_only(bead: Path) -> tuple[float, float, int]:
    """Wall and CPU seconds to decode every recording with OpenCV (one thread), frames."""
    cv2.setNumThreads(1)
    wall, cpu, n = time.perf_counter(), time.process_time(), 0
    for path in sorted(bead.glob("*/*.avi")):
        cap = cv2.VideoCapture(str(path))
        while cap.read()[0]:
            n += 1
        cap.release()
    return time.perf_counter() - wall, time.process_time() - cpu, n


def decode_as_pipeline(bead: Path) -> tuple[float, str]:
    """Wall seconds to decode every recording as the frame stage does (its decoder, without
    the channel taken out or the analysis), and that decoder."""
    from sdt_pipeline.recordings.mjpeg import VideoFrames

    cv2.setNumThreads(1)
    wall, decoders = time.perf_counter(), set()
    for path in sorted(bead.glob("*/*.avi")):
        with VideoFrames(path, reuse=1) as video:
            decoders.add(video.decoder)
            while video.read() is not None:
                pass
    return time.perf_counter() - wall, "/".join(sorted(decoders))


def _tree_rss_kb(root: int) -> int:
    """Resident memory (kB) of ``root`` and all its descendants, found through each thread's
    ``/proc/<pid>/task/<tid>/children`` (a few files, ~0.25 ms: scanning all of ``/proc``
    took ~9 ms every 50 ms, ~16 % of a core taken from the run it measured, which decoding
    alone is not measured with)."""
    total, frontier, seen = 0, [root], set()
    while frontier:
        pid = frontier.pop()
        if pid in seen:
            continue
        seen.add(pid)
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
                    break
            for task in Path(f"/proc/{pid}/task").iterdir():
                frontier.extend(int(c) for c in (task / "children").read_text().split())
        except (OSError, ValueError):  # the process (or thread) has just ended
            continue
    return total


def run_measured(argv: list[str], *, env: dict | None = None, check: bool = True) -> dict:
    """Run a command; its wall time, CPU time (with its children), peak RSS of its largest
    process and of all its processes together (sampled)."""
    wrapper = (
        "import resource, subprocess, sys, time; t = time.perf_counter(); "
        "r = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL); "
        "u = resource.getrusage(resource.RUSAGE_CHILDREN); "
        "print(r.returncode, time.perf_counter() - t, u.ru_utime + u.ru_stime, u.ru_maxrss,"
        " time.time())"
    )
    err = None if check else subprocess.DEVNULL  # an expected failure need not be shown
    proc = subprocess.Popen(
        [sys.executable, "-c", wrapper, *argv],
        stdout=subprocess.PIPE,
        stderr=err,
        text=True,
        env=env,
    )
    peak = 0
    while proc.poll() is None:
        peak = max(peak, _tree_rss_kb(proc.pid))
        time.sleep(0.05)
    code, wall, cpu, maxrss, end = proc.stdout.read().split()
    if check and int(code) != 0:
        raise SystemExit(f"{' '.join(argv)} failed (exit {code})")
    mb = {"rss_mb": int(maxrss) / 1024, "tree_mb": peak / 1024}
    return {"wall": float(wall), "cpu": float(cpu), "end": float(end), **mb}


def after_frames_s(out: Path, end: float) -> float:
    """The time from the end of a run's frame stage (its log's line) to the end of the run
    (``end``, seconds since the epoch): the finish of its samples; nan where the log has no
    such line (an earlier version of the code)."""
    from sdt_pipeline.pipeline.execute import FRAME_STAGE_DONE

    for line in (out / "sdt-analyze.log").read_text(encoding="utf-8").splitlines():
        if FRAME_STAGE_DONE in line:
            stamp = datetime.datetime.strptime(line[:23], "%Y-%m-%d %H:%M:%S,%f")
            return end - stamp.timestamp()
    return math.nan


def analyze_runs(
    bead: Path, jobs_list: list[str], *, repeats: int = 1, other: Path | None = None
) -> float:
    """``sdt-analyze`` on ``bead`` with each ``--jobs`` (also with the source tree ``other``,
    another version of the code such as a git worktree of an earlier commit, when given),
    ``repeats`` times, each round right after decoding alone (the machine's load moves both
    alike): the round's ratio, then the median ratio per run. Returns the default run's."""
    _compile_sources([None, other] if other is not None else [None])
    print(f"\nsdt-analyze DIR {' '.join(FLAGS[:-1])} (a process; {_load()})")
    head = f"{'wall s':>8}{'CPU s':>8}{'decode/analysis':>17}{'CPU':>6}{'peak MB':>9}{'all MB':>8}"
    head += f"{'after frames':>14}"
    print(f"{'':<16}{head}")
    runs = [(label, None) for label in jobs_list]
    if other is not None:
        runs += [(label, other) for label in jobs_list]
    ratios: dict[str, list[float]] = {}
    cpu_ratios: dict[str, list[float]] = {}
    for round_no in range(1, repeats + 1):
        print(f"round {round_no} of {repeats} ({_load()})")
        decode_wall, decode_cpu, _n = decode_only(bead)
        print(f"{'decode only':<16}{decode_wall:>8.2f}{decode_cpu:>8.2f}{1.0:>17.2f}{1.0:>6.2f}")
        own_wall, decoder = decode_as_pipeline(bead)
        print(f"{'decode ' + decoder:<16}{own_wall:>8.2f}{'':>8}{decode_wall / own_wall:>17.2f}")
        for label, source in runs:
            extra = [] if label == "default" else ["--jobs", label]
            env = None if source is None else {**os.environ, "PYTHONPATH": str(source)}
            with tempfile.TemporaryDirectory() as out:
                m = run_measured([*ANALYZE, str(bead), "--out", out, *FLAGS, *extra], env=env)
                m["after_frames"] = after_frames_s(Path(out), m["end"])
            name = "default" if label == "default" else f"--jobs {label}"
            name = name if source is None else f"{name} (other)"
            ratios.setdefault(name, []).append(decode_wall / m["wall"])
            cpu_ratios.setdefault(name, []).append(decode_cpu / m["cpu"])
            print(
                f"{name:<16}{m['wall']:>8.2f}{m['cpu']:>8.2f}{decode_wall / m['wall']:>17.2f}"
                f"{decode_cpu / m['cpu']:>6.2f}{m['rss_mb']:>9.0f}{m['tree_mb']:>8.0f}"
                f"{m['after_frames']:>14.2f}"
            )
    if repeats > 1:
        for what, got in (("wall", ratios), ("CPU", cpu_ratios)):
            medians = ", ".join(f"{k} {statistics.median(v):.2f}" for k, v in got.items())
            print(f"median decode/analysis ({what}) over {repeats} rounds: {medians}")
    print("(decode only: one process, one thread, serial, as issue 28 defines the reference;")
    print(f" default: sdt-analyze's default --jobs, {_default_jobs()} on this machine's")
    print(f" {os.cpu_count()} cores; {_load()} at the end)")
    if other is not None:
        print(f"(other: the code in {other})")
    print(f"(target decode/analysis >= {RATIO_TARGET}, aim {RATIO_AIM})")
    return statistics.median(ratios["default"])


def _compile_sources(trees: list[Path | None]) -> None:
    """Compile the timed source trees' modules to bytecode first, as installing a package does
    (and as Python does on a first run): where ``PYTHONDONTWRITEBYTECODE`` is set (as on this
    machine) every run would otherwise compile ~150 modules again, ~0.45 s of CPU that no
    installed copy spends. None: the tree ``sdt_pipeline`` is imported from."""
    for tree in trees:
        env = None if tree is None else {**os.environ, "PYTHONPATH": str(tree)}
        code = (
            "import compileall, pathlib, sdt_pipeline, solver\n"
            "for pkg in (sdt_pipeline, solver):\n"
            "    compileall.compile_dir(pathlib.Path(pkg.__file__).parent, quiet=1)\n"
        )
        subprocess.run([sys.executable, "-P", "-c", code], env=env, check=True)
    print("(the source trees' modules compiled to bytecode first, as an install compiles them)")


def _default_jobs() -> int:
    from sdt_pipeline.measure.workers import default_jobs

    return default_jobs()


def _child(mode: str, *args: str) -> dict:
    """Run this script in a child process in ``mode``; its JSON result. One BLAS thread, as
    ``sdt-analyze`` sets before numpy is imported (this script imports numpy first)."""
    from sdt_pipeline.measure.workers import BLAS_THREAD_VARS

    env = {**os.environ, **dict.fromkeys(BLAS_THREAD_VARS, "1")}
    out = subprocess.run(
        [sys.executable, __file__, f"--{mode}", *args], capture_output=True, text=True, env=env
    )
    if out.returncode != 0:
        raise SystemExit(f"--{mode} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def print_phases(bead: Path) -> dict:
    r = _child("phases", str(bead))
    print(f"\nwhere a default run's time goes (in-process, {r['jobs']} job(s); wall s, CPU s of")
    print("this process; workers' CPU in 'frame stage')")
    for name, (wall, cpu) in r["phases"].items():
        print(f"  {name:<38}{wall:>7.2f}{cpu:>8.2f}")
    print(f"  {'total':<38}{r['total'][0]:>7.2f}{r['total'][1]:>8.2f}")
    return r


def print_stages(bead: Path) -> dict:
    r = _child("stages", str(bead))
    n = r["frames"]
    print(f"\nper-frame cost on one core, ms (ms CPU), {n} frames of {r['recording']}:")
    for name, ms in r["stages"].items():
        print(f"  {name:<58}{ms:>7.2f}")
    print(
        f"  {'analysis (all but decode)':<58}{r['analysis']:>7.2f}  = "
        f"{r['analysis'] / r['stages']['decode (+ channel)']:.2f} x decoding (target <= 1)"
    )
    return r


def print_isolation(bead: Path, stages: dict, decode_wall: float, n_frames: int) -> None:
    r = _child("isolated", str(bead))
    print("\nthe frame stage alone (as bench_frames.py times it: measure_recording on frames")
    print("read in this process, one core, no pipeline) against decoding alone:")
    print(
        f"  isolated: {r['wall']:.2f} s for {r['frames']} frames -> decode/analysis "
        f"{decode_wall * r['frames'] / n_frames / r['wall']:.2f}"
    )
    print("  the pipeline adds: process start and imports, planning (hashing the files for the")
    print("  cache key), worker start-up, the fit, the checks and the report (see 'where a")
    print("  default run's time goes'); it gains: decoding overlapped with analysis and the")
    print("  recordings spread over the cores.")


def print_drop(quick: bool) -> None:
    drop = mjpg_bead(DROP_FRAMES, n_recordings=len(DROP_RPM), drop=True)
    wall, cpu, n = decode_only(drop)
    print(
        f"\nliquid drop: {drop} ({len(DROP_RPM)} x {DROP_FRAMES} frames, fluorescent, colour MJPG)"
    )
    print(f"decoding alone: {wall:.2f} s wall, {cpu:.2f} s CPU, {n} frames")
    analyze_runs(drop, ["default"] if quick else ["default", "1"])
    r = _child("drop_stages", str(drop))
    print(
        f"per-frame cost of a drop on one core, ms CPU, {r['frames']} frames of {r['recording']}:"
    )
    for name, ms in r["stages"].items():
        print(f"  {name:<58}{ms:>7.2f}")
    decode = r["stages"]["decode (+ channel)"]
    print(
        f"  {'analysis (all but decode)':<58}{r['analysis']:>7.2f}  = {r['analysis'] / decode:.2f}"
    )
    print("  x decoding")


def print_memory(n_list: tuple[int, ...]) -> None:
    print(f"\npeak memory, one recording of N frames ({_load()}; the bead cannot be fitted from")
    print("one speed: the run fails after its frame stage, which is what is measured):")
    print(f"{'frames':>8}{'jobs':>6}{'largest MB':>12}{'all MB':>9}{'wall s':>8}")
    for n in n_list:
        bead = mjpg_bead(n, n_recordings=1)
        for jobs in ("1", "2"):
            with tempfile.TemporaryDirectory() as out:
                argv = [*ANALYZE, str(bead), "--out", out, *FLAGS, "--jobs", jobs]
                m = run_measured(argv, check=False)
            print(f"{n:>8}{jobs:>6}{m['rss_mb']:>12.0f}{m['tree_mb']:>9.0f}{m['wall']:>8.2f}")


def bar(argv: list[str]) -> int:
    """The bar ``frames-speed`` alone: three paired rounds of decoding alone and a default run
    (the median ratio), then where a default run's time goes, and per frame."""
    other = Path(argv[argv.index("--other") + 1]) if "--other" in argv else None
    dirs = [
        a for i, a in enumerate(argv) if a != "--other" and (i == 0 or argv[i - 1] != "--other")
    ]
    bead = Path(dirs[0]) if dirs else mjpg_bead()
    print(f"bar frames-speed: {bead} (colour MJPG); {os.cpu_count()} cores; {_load()}")
    median = analyze_runs(bead, ["default"], repeats=3, other=other)
    print(
        f"bar frames-speed: median decode/analysis {median:.2f} (target {RATIO_TARGET}, goal 1.0)"
    )
    phases = print_phases(bead)
    print_stages(bead)
    _, decode_cpu, _ = decode_only(bead)
    frame_cpu = phases["phases"]["frame stage (all processes' CPU)"][1]
    rest = phases["total"][1] - frame_cpu
    print(
        f"the run's CPU outside the frame stage: {rest:.2f} s against {decode_cpu:.2f} s of"
        f" decoding alone:\n  a frame stage costing nothing would give decode/analysis (CPU)"
        f" {decode_cpu / rest:.2f} at most"
    )
    return 0


def main(argv: list[str]) -> int:
    if "--bar" in argv:
        return bar(argv[argv.index("--bar") + 1 :])
    quick = "--quick" in argv
    other = Path(argv[argv.index("--other") + 1]) if "--other" in argv else None
    bead = mjpg_bead()
    print(f"bead: {bead} (3 x 100 frames, 2600 x 1950 colour MJPG); {os.cpu_count()} cores")
    wall, cpu, n = decode_only(bead)
    print(f"decoding alone (OpenCV, one thread): {wall:.2f} s wall, {cpu:.2f} s CPU, {n} frames,")
    print(f"  {wall / n * 1e3:.1f} ms per frame ({_load()})")
    repeats = 1 if quick else 3
    jobs = ["default"] if quick else ["default", "1", "2"]
    analyze_runs(bead, jobs, repeats=repeats, other=other)
    print_phases(bead)
    stages = print_stages(bead)
    print_isolation(bead, stages, wall, n)
    print_drop(quick)
    if not quick:
        print_memory((50, 200))
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] in ("--phases", "--stages", "--isolated", "--drop_stages"):
        from pipeline_probes import PROBES

        print(json.dumps(PROBES[sys.argv[1][2:]](Path(sys.argv[2]))))
        sys.exit(0)
    sys.exit(main(sys.argv[1:]))
