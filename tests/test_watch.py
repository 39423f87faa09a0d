"""``sdt-analyze --watch``: a folder fed frame by frame (each frame appearing by rename) gives,
while the frames arrive, rows soon after each frame, and at the end the batch run's results.

The fast tests feed D1 of sample_frames (its 5 frames per speed, then the same 5 again: 10 per
speed, so that each recording is measured a frame at a time after its head). The bar
``live-watch`` (a hidden backlit drop rendered by sdt-synth, 5 speeds x 10 frames, 0.3 s apart)
is the slow test.
"""

from __future__ import annotations

import itertools
import json
import logging
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sdt_pipeline.pipeline import AnalyzeOptions, plan_run, run_plan
from sdt_pipeline.watch import WatchOptions, watch_folder

ROOT = Path(__file__).resolve().parents[1]
D1 = ROOT / "sample_frames" / "D1"
# the console script, run from this source tree
ANALYZE = [sys.executable, "-c", "from sdt_pipeline.cli.analyze import console; console()"]


def _stretched_d1(dst: Path, repeat: int = 2, speeds: int = 3) -> Path:
    """D1 with each recording's frames repeated ``repeat`` times (frame_0001 .. 0010)."""
    dst.mkdir(parents=True)
    shutil.copy(D1 / "experiment.toml", dst / "experiment.toml")
    toml = (dst / "experiment.toml").read_text()
    recordings = sorted(p for p in D1.iterdir() if p.is_dir())
    kept = recordings[:speeds]
    for rec in recordings[speeds:]:  # fewer speeds: their [videos] entries go
        toml = "\n".join(line for line in toml.splitlines() if rec.name not in line) + "\n"
    (dst / "experiment.toml").write_text(toml)
    for rec in kept:
        (dst / rec.name).mkdir()
        frames = sorted(rec.glob("*.png")) * repeat
        for i, f in enumerate(frames, 1):
            shutil.copyfile(f, dst / rec.name / f"frame_{i:04d}.png")
    return dst


def _feed(src: Path, dst: Path, interval_s: float, arrivals: dict, skip=(), between=None) -> None:
    """Copy ``src`` (a sample folder) into ``dst`` frame by frame, each frame by rename
    (``between()`` called after each recording but the last)."""
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copy(src / "experiment.toml", dst / "experiment.toml")
    recordings = sorted((p for p in src.iterdir() if p.is_dir()), key=_rpm_order)
    for rec in recordings:
        (dst / rec.name).mkdir(exist_ok=True)
        for f in sorted(rec.glob("*.png")):
            target = dst / rec.name / f.name
            if target.exists() or f.name in skip:
                continue
            tmp = dst / rec.name / f".{f.name}.part"
            shutil.copyfile(f, tmp)
            os.rename(tmp, target)
            arrivals[(rec.name, int(f.stem.split("_")[-1]) - 1)] = time.time()
            time.sleep(interval_s)
        if between is not None and rec != recordings[-1]:
            between()


def _rpm_order(path: Path) -> float:
    return float("".join(c for c in path.name.split("_")[-1] if c.isdigit()))


def _batch(video_dir: Path, out: Path) -> Path:
    run_plan(plan_run(video_dir, out_dir=out, options=AnalyzeOptions(use_fem=False)))
    return out / video_dir.name


def _same_results(watched: Path, batch: Path) -> None:
    a = pd.read_csv(watched / "frames.csv")
    b = pd.read_csv(batch / "frames.csv")
    assert list(a["recording"]) == list(b["recording"]) and list(a["frame"]) == list(b["frame"])
    np.testing.assert_allclose(a["Gamma_mN_m"], b["Gamma_mN_m"], rtol=0, atol=1e-9)
    fa = json.loads((watched / "fit.json").read_text())
    fb = json.loads((batch / "fit.json").read_text())
    assert abs(fa["Gamma_mN_m"] - fb["Gamma_mN_m"]) <= 1e-9
    assert fa["status"] == fb["status"]


def _poll_rows(frames_csv: Path, seen: dict, stop: threading.Event) -> None:
    """Note when each (recording, frame) row first appears in ``frames_csv``."""
    while not stop.is_set():
        try:
            table = pd.read_csv(frames_csv, usecols=["recording", "frame"])
        except (OSError, ValueError, pd.errors.EmptyDataError):
            table = None
        now = time.time()
        if table is not None:
            for key in zip(table["recording"], table["frame"], strict=True):
                seen.setdefault((str(key[0]), int(key[1])), now)
        time.sleep(0.1)


def _watch_while_feeding(
    src: Path, tmp_path: Path, interval_s: float, idle_s: float = 3.0, wait_rows: bool = False
):
    """Run ``sdt-analyze --watch`` in a subprocess while ``src`` is fed in; the exit code, the
    arrival and row times, the output folder and the terminal output. With ``wait_rows``, the
    feed waits after the first recording until rows are out (however busy the machine)."""
    video, out = tmp_path / "live", tmp_path / "out"
    video.mkdir()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [*ANALYZE, str(video), "--out", str(out)]
    command += ["--watch", "--until-idle", str(idle_s), "--no-fem"]
    proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    arrivals, rows, stop = {}, {}, threading.Event()
    poller = threading.Thread(target=_poll_rows, args=(out / video.name / "frames.csv", rows, stop))
    poller.start()
    try:
        deadline = time.time() + 120  # the watch starts on an empty folder
        while not (out / "live.html").exists() and time.time() < deadline:
            time.sleep(0.1)  # watching (its page says so)

        def rows_out() -> None:
            wait_until = time.time() + 120
            while not rows and time.time() < wait_until:
                time.sleep(0.1)

        _feed(src, video, interval_s, arrivals, between=rows_out if wait_rows else None)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        stop.set()
        poller.join()
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, arrivals, rows, video, out, stdout.decode(), stderr.decode()


def _delays(arrivals: dict, rows: dict) -> list[float]:
    return [rows[k] - t for k, t in arrivals.items() if k in rows]


def _delay_figures(delays: list[float], out: Path) -> str:
    """The delays' distribution, the measuring's CPU per frame (from the run's log) and the
    machine's load: what tells a slow design from a busy machine."""
    cpu = re.findall(r"(\d+) ms CPU per frame", (out / "sdt-analyze.log").read_text())
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    return (
        f"delay frame -> row: median {np.median(delays):.2f} s, "
        f"90 % {np.percentile(delays, 90):.2f} s, max {max(delays):.2f} s over {len(delays)} "
        f"frames; measuring {cpu[-1] if cpu else '?'} ms CPU per frame; "
        f"load average {load} on {os.cpu_count()} cores"
    )


def test_watch_fed_frame_by_frame_ends_as_the_batch_run(tmp_path):
    src = _stretched_d1(tmp_path / "src" / "D1")
    code, arrivals, rows, video, out, stdout, stderr = _watch_while_feeding(
        src, tmp_path, 0.3, wait_rows=True
    )
    assert code == 0, stderr
    delays = _delays(arrivals, rows)
    assert len(delays) == len(arrivals) == 30
    # how soon a row follows its frame is the benchmark's (bench_watch.py) and the slow bar
    # test's figure, not a unit test's: here, rows appeared while frames still arrived (the
    # feed waits for the first ones after its first recording: no timing, a busy machine
    # passes; a watch that writes no row before the end fails)
    assert min(rows.values()) < max(arrivals.values())
    _same_results(out / video.name, _batch(video, tmp_path / "batch"))
    assert not (out / "INCOMPLETE").exists()
    assert 'http-equiv="refresh"' not in (out / video.name / "report.html").read_text()
    assert "plateau since" in stdout + stderr
    assert "error" not in stderr.lower(), stderr


def test_watch_in_a_thread_resumes_from_its_journal(tmp_path):
    """A watch stopped mid-way (its stop event) and a second one on the same folder: the second
    measures only the new frames and still ends as the batch run."""
    src = _stretched_d1(tmp_path / "src" / "D1", speeds=1)
    video, out = tmp_path / "live", tmp_path / "out"
    arrivals: dict = {}
    _feed(src, video, 0.0, arrivals, skip={f"frame_{i:04d}.png" for i in range(8, 11)})
    stop = threading.Event()
    options, watch = AnalyzeOptions(use_fem=False), WatchOptions(settle_s=0.2, update_s=0.5)
    lines: list[list[str]] = []

    def stop_when_measured():
        journal = next(iter((out / "live" / ".cache" / "live").glob("*.jsonl")), None)
        while journal is None or len(journal.read_text().splitlines()) < 2 + 7:
            time.sleep(0.1)
            journal = next(iter((out / "live" / ".cache" / "live").glob("*.jsonl")), None)
        stop.set()

    stopper = threading.Thread(target=stop_when_measured, daemon=True)
    stopper.start()
    watch_folder(video, out_dir=out, options=options, watch=watch, show=lines.append, stop=stop)
    journal = next((out / "live" / ".cache" / "live").glob("*.jsonl"))
    assert len(journal.read_text().splitlines()) == 2 + 7
    assert any("frames" in line for block in lines for line in block)
    _feed(src, video, 0.0, arrivals)  # the last three frames
    # a torn last line (a kill while writing) costs only that line
    with open(journal, "a") as handle:
        handle.write('{"file": ["frame_00')
    watch = WatchOptions(until_idle_s=0.5, settle_s=0.2, update_s=0.5)
    result = watch_folder(video, out_dir=out, options=options, watch=watch)
    assert result.samples[0].status in ("fitted", "fitted_with_warnings")
    assert len(journal.read_text().splitlines()) == 2 + 10
    _same_results(out / "live", _batch(video, tmp_path / "batch"))


def test_a_damaged_frame_costs_that_frame_said_once(tmp_path, caplog):
    src = _stretched_d1(tmp_path / "src" / "D1", speeds=1)
    video, out = tmp_path / "live", tmp_path / "out"
    _feed(src, video, 0.0, {})
    (rec,) = (p for p in video.iterdir() if p.is_dir())
    (rec / "frame_0008.png").write_bytes(b"\x89PNG\r\n\x1a\n damaged")
    watch = WatchOptions(until_idle_s=0.0, settle_s=0.2, update_s=0.5)
    with caplog.at_level(logging.WARNING, logger="sdt_pipeline.watch"):
        watch_folder(video, out_dir=out, options=AnalyzeOptions(use_fem=False), watch=watch)
    said = [r for r in caplog.records if "frame_0008.png" in r.getMessage()]
    assert len(said) == 1 and "left out" in said[0].getMessage(), caplog.text
    frames = pd.read_csv(out / "live" / "frames.csv")
    assert frames.loc[frames["frame"] == 7, "flags"].str.contains("unreadable").all()
    _same_results(out / "live", _batch(video, tmp_path / "batch"))


def test_a_vanished_frame_costs_that_frame_said_once(tmp_path, caplog):
    src = _stretched_d1(tmp_path / "src" / "D1", speeds=1)
    video, out = tmp_path / "live", tmp_path / "out"
    _feed(src, video, 0.0, {})
    (rec,) = (p for p in video.iterdir() if p.is_dir())
    journal = out / "live" / ".cache" / "live" / f"{rec.name}.jsonl"
    stop = threading.Event()

    def remove_one_when_measured() -> None:
        deadline = time.time() + 120
        while time.time() < deadline and not (
            journal.exists() and len(journal.read_text().splitlines()) == 2 + 10
        ):
            time.sleep(0.1)
        (rec / "frame_0009.png").unlink()
        time.sleep(2.0)
        stop.set()

    threading.Thread(target=remove_one_when_measured, daemon=True).start()
    watch = WatchOptions(settle_s=0.2, update_s=0.5)
    with caplog.at_level(logging.WARNING, logger="sdt_pipeline.watch"):
        watch_folder(video, out_dir=out, options=AnalyzeOptions(use_fem=False), watch=watch,
                     stop=stop)  # fmt: skip
    said = [r for r in caplog.records if "frame_0009.png" in r.getMessage()]
    assert len(said) == 1 and "vanished" in said[0].getMessage(), caplog.text
    assert len(journal.read_text().splitlines()) == 2 + 9
    _same_results(out / "live", _batch(video, tmp_path / "batch"))


@pytest.mark.slow
def test_a_killed_watch_leaves_whole_files_and_the_next_one_resumes(tmp_path):
    src = _stretched_d1(tmp_path / "src" / "D1", speeds=1)
    video, out = tmp_path / "live", tmp_path / "out"
    _feed(src, video, 0.0, {})
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [*ANALYZE, str(video), "--out", str(out)]
    proc = subprocess.Popen([*command, "--watch", "--no-fem"], env=env, stderr=subprocess.PIPE)
    frames_csv, fit_json = out / "live" / "frames.csv", out / "live" / "fit.json"
    report = out / "live" / "report.html"

    def live_report() -> bool:  # the last file a live update writes: a report that reloads
        return report.exists() and 'http-equiv="refresh"' in report.read_text()

    deadline = time.time() + 120
    while not live_report() and time.time() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (out / "INCOMPLETE").exists()
    pd.read_csv(frames_csv)  # whole, not torn
    json.loads(fit_json.read_text())
    assert list((out / "live" / ".cache" / "live").glob("*.jsonl"))  # what it measured
    done = subprocess.run(
        [*command, "--watch", "--until-idle", "0", "--no-fem"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert not (out / "INCOMPLETE").exists()
    _same_results(out / "live", _batch(video, tmp_path / "batch"))


def test_ctrl_c_ends_the_watch_as_the_batch_run(tmp_path):
    src = _stretched_d1(tmp_path / "src" / "D1", speeds=1)
    video, out = tmp_path / "live", tmp_path / "out"
    _feed(src, video, 0.0, {})
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [*ANALYZE, str(video), "--out", str(out), "--watch", "--no-fem"]
    proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while not (out / "live" / "fit.json").exists() and time.time() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert "summary:" in stdout.decode() and not (out / "INCOMPLETE").exists()
    _same_results(out / "live", _batch(video, tmp_path / "batch"))


def test_a_live_report_reloads_itself_once(tmp_path):
    from sdt_pipeline.watch.live import make_report_refresh

    report = tmp_path / "report.html"
    report.write_text("<!DOCTYPE html><html><head><title>x</title></head><body><h1>B</h1></body>")
    make_report_refresh(report)
    make_report_refresh(report)
    text = report.read_text()
    assert text.count('<meta http-equiv="refresh" content="5">') == 1
    assert text.count("live page") == 1 and text.index("live page") > text.index("<body>")


def test_until_idle_needs_watch(capsys):
    from sdt_pipeline.cli.analyze import main

    with pytest.raises(SystemExit) as stopped:
        main([str(D1), "--until-idle", "3"])
    assert stopped.value.code == 2
    assert "--until-idle S needs --watch" in capsys.readouterr().err


@pytest.mark.slow
def test_bar_live_watch_hidden_backlit_drop(tmp_path):
    """Bar ``live-watch``: a hidden backlit drop, 5 speeds x 10 PNG frames, 0.3 s apart, each
    by rename: exit 0; rows while frames arrive, median delay <= 5 s; Γ as the batch run's."""
    from sdt_pipeline.cli.synth import main as synth

    src = tmp_path / "src"
    words = "--kind drop --name H1 --Gamma-mN-m 2.2 --radius-um 300 --rho-drop 730 "
    words += "--rho-fluid 998 --refractive-index 1.333 --rpm 5000 6500 8000 9500 11000 "
    words += "--imaging brightfield --frames 10 --fps 4 --binning 2 --frame-shape 1950 800"
    assert synth([str(src), *words.split(), "--seed", "11"]) == 0
    code, arrivals, rows, video, out, _, stderr = _watch_while_feeding(src / "H1", tmp_path, 0.3)
    assert code == 0, stderr
    delays = _delays(arrivals, rows)
    assert len(delays) == len(arrivals) == 50
    figures = _delay_figures(delays, out)
    print(f"\nbar live-watch: {figures}")
    assert float(np.median(delays)) <= 5.0, figures
    assert min(rows.values()) < max(arrivals.values())
    _same_results(out / video.name, _batch(video, tmp_path / "batch"))
    truth = json.loads((src / "H1" / "truth.json").read_text())
    fit = json.loads((out / video.name / "fit.json").read_text())
    assert abs(fit["Gamma_mN_m"] / truth["Gamma_mN_m"] - 1) < 0.01


def test_no_frame_is_kept_after_its_row(tmp_path):
    """Memory grows by the rows only: measuring 20 more frames of 975 x 500 px (0.5 MB each)
    adds far less than one frame."""
    import tracemalloc

    from sdt_pipeline.config import load_experiment
    from sdt_pipeline.recordings import frame_files, scan_recordings
    from sdt_pipeline.watch.frames import GrowingFolder
    from sdt_pipeline.watch.settle import file_sig

    bead = _stretched_d1(tmp_path / "D1", repeat=6, speeds=1)
    experiment = load_experiment(bead, None)
    (recording,) = scan_recordings(bead, experiment).recordings
    folder = GrowingFolder.open("D1", tmp_path / "out", recording, experiment)
    folder.journal.parent.mkdir(parents=True)
    settled = [file_sig(p) for p in frame_files(recording.path).frames]
    while len(folder.rows) < 10:
        folder.measure(settled, max_frames=5)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        while len(folder.rows) < 30:
            folder.measure(settled, max_frames=5)
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert len(folder.rows) == 30
    assert grown / 20 < 50_000, f"{grown / 20:.0f} bytes per frame"


def test_a_png_that_ends_whole_is_read_at_once_a_torn_one_waits(tmp_path):
    """A frame moved in whole is settled on its first look; one still being written (cut
    before its last chunk) only once it stayed unchanged for the settle time."""
    from sdt_pipeline.watch.settle import Settler, ends_whole

    whole = sorted((D1 / "D1_9000rpm").glob("*.png"))[0].read_bytes()
    (tmp_path / "a.png").write_bytes(whole)
    (tmp_path / "b.png").write_bytes(whole[:-20])
    (tmp_path / "c.tif").write_bytes(b"II*\x00" + bytes(100))
    assert ends_whole(tmp_path / "a.png") and not ends_whole(tmp_path / "b.png")
    assert not ends_whole(tmp_path / "c.tif") and not ends_whole(tmp_path / "gone.png")
    now = [0.0]
    settler = Settler(1.0, clock=lambda: now[0])
    paths = [tmp_path / "a.png", tmp_path / "b.png"]
    sigs, complete = settler.settled_prefix(paths)
    assert [s.name for s in sigs] == ["a.png"] and not complete
    now[0] = 0.5
    assert settler.settled(tmp_path / "b.png") is None
    now[0] = 1.2
    sigs, complete = settler.settled_prefix(paths)
    assert [s.name for s in sigs] == ["a.png", "b.png"] and complete
    assert settler.quiet_s(paths) == pytest.approx(1.2)


def test_the_live_line_says_frames_value_and_plateau():
    from sdt_pipeline.watch.live import sample_line

    frames = pd.DataFrame(
        {
            "recording": ["R1"] * 3 + ["R2"] * 3,
            "rpm": [5000.0] * 3 + [8000.0] * 3,
            "frame": [0, 1, 2] * 2,
            "time_s": [0.0, 0.5, 1.0, 2.0, 2.5, 3.0],
            "steady": [False, True, True, False, True, True],
            "Gamma_mN_m": [2.1, 2.2, 2.2, 2.3, 2.2, 2.21],
            "d_min_um": [500.0, 498.0, 497.5, 480.0, 479.0, 478.25],
        }
    )
    m = pd.DataFrame(
        {
            "recording": ["R1", "R2"],
            "Gamma_mN_m": [2.2, 2.205],
            "Gamma_err_mN_m": [0.01, 0.012],
            "plateau_start_s": [0.5, 2.5],
            "aspect_ratio": [1.1, 1.3],
            "aspect_ratio_err": [0.001, 0.002],
            "d_min_um": [497.7, 478.5],
            "flags": ["", ""],
        }
    )
    drop = sample_line("D1", frames, m, "drop", "R2")
    assert drop == (
        "D1: 6 frames, 2 speeds; 8000 rpm: Γ = 2.21 mN/m; plateau since t = 2.5 s: "
        "Γ = 2.205 ± 0.012 mN/m, you can change speed"
    )
    bead = sample_line("B1", frames, m, "bead", "R1")
    assert bead.startswith("B1: 6 frames, 2 speeds; 5000 rpm: d_min = 497.5 µm; plateau since t = ")
    assert "t = 0.5 s: d = 1.1000 ± 0.001, d_min = 497.7 µm, you can change speed" in bead
    waiting = sample_line("D1", frames, m.assign(flags=["not_equilibrated", ""]), "drop", "R1")
    assert waiting.endswith("no plateau yet (Γ = 2.200 ± 0.01 mN/m so far): wait")
    assert sample_line("D1", None, None, "drop", None) == "D1: waiting for frames"


def test_head_frames_go_one_by_one_and_back_to_one_pass_when_one_fails(tmp_path):
    """The head's frames are jobs of their own from the 4th settled frame; one that fails (a
    lost frame, another reading) drops the others and the head goes in one pass."""
    from sdt_pipeline.config import load_experiment
    from sdt_pipeline.measure.spans import SpanRows
    from sdt_pipeline.recordings import frame_files, iter_frames, scan_recordings
    from sdt_pipeline.recordings.ranges import frame_ranges
    from sdt_pipeline.watch.frames import GrowingFolder
    from sdt_pipeline.watch.settle import file_sig

    bead = _stretched_d1(tmp_path / "D1", speeds=1)
    experiment = load_experiment(bead, None)
    (recording,) = scan_recordings(bead, experiment).recordings
    folder = GrowingFolder.open("D1", tmp_path / "out", recording, experiment)
    settled = [file_sig(p) for p in frame_files(recording.path).frames]
    assert folder.next_job(settled[:3], max_frames=1) is None  # not readable in ranges yet
    first = folder.next_job(settled[:4], max_frames=1)
    assert (first.kind, first.start) == ("head_frame", 0)
    assert folder.next_job(settled[:4], max_frames=1, queued=1) is None  # the first reads
    reads = iter_frames(recording.path, native=True)  # how it reads the folder, once known
    folder.head_ranges = frame_ranges(recording.path, list(itertools.islice(reads, 3)))
    reads.close()
    second = folder.next_job(settled[:4], max_frames=1, queued=1)
    assert (second.kind, second.start, second.args[-1]) == ("head_frame", 1, folder.head_ranges)
    assert folder.next_job(settled[:4], max_frames=1, queued=4) is None  # the 5th not there
    assert folder.pending(settled[:4]) == 4
    assert folder.take(second, SpanRows()) == 0  # not next: dropped
    assert folder.take(first, SpanRows(error="boom")) == 0 and not folder.by_frame
    assert folder.take(second, SpanRows()) == 0 and not folder.head_parts  # stale
    assert folder.next_job(settled[:5], max_frames=1) is None  # one pass needs a 6th
    whole = folder.next_job(settled, max_frames=1)
    assert (whole.kind, whole.start, whole.stop) == ("head", 0, 5)
