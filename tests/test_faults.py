"""Faults during a run: one bead, not the run; one run per output folder; library output kept off
the terminal; a closed pipe; a failed ``sdt-synth``; odd command lines."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tifffile
from helpers import BEAD_TOML as TOML

from sdt_pipeline import pipeline
from sdt_pipeline.cli import analyze, synth
from sdt_pipeline.cli._capture import LOG_NAME
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.measure import spans
from sdt_pipeline.pipeline import bead as bead_module
from sdt_pipeline.pipeline import bead_report, outputs
from sdt_pipeline.pipeline.frame_tasks import MIN_POOL_FRAMES

BIN = Path(sys.executable).parent
FAST = ["--no-fem", "--overlays", "none", "--quiet"]
# How long a helper process may take to start (imports) before the test gives up.
START_TIMEOUT_S = 60.0


def _noise_bead(folder: Path, rpms=(6000, 9000), frames: int = 2) -> Path:
    """A bead folder whose recordings hold noise (every recording is skipped: no bead)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "experiment.toml").write_text(TOML)
    rng = np.random.default_rng(0)
    for rpm in rpms:
        stack = rng.integers(0, 255, size=(frames, 8, 8), dtype=np.uint8)
        tifffile.imwrite(folder / f"{folder.name}_{rpm}rpm.tif", stack)
    return folder


@pytest.fixture
def copied_run(full_run, tmp_path) -> Path:
    copy = tmp_path / "results"
    shutil.copytree(full_run[1], copy)
    return copy


def test_a_bead_folder_that_cannot_be_written_fails_that_bead_only(sample, copied_run, capsys):
    shutil.rmtree(copied_run / "B2")
    (copied_run / "B2").write_text("a file where the bead's folder should be")
    assert analyze.main([str(sample), "--out", str(copied_run), "--quiet"]) == 1
    captured = capsys.readouterr()
    (line,) = [x for x in captured.err.splitlines() if x.startswith("B2:")]
    assert line.startswith("B2: failed: cannot write its results: Not a directory")
    assert "Traceback" not in captured.err
    summary = pd.read_csv(copied_run / "summary.csv").set_index("bead")
    assert summary.loc["B1", "status"] == "fitted" and summary.loc["B2", "status"] == "failed"


def test_a_full_disk_fails_the_bead_being_written(sample, copied_run, monkeypatch, capsys):
    real = outputs.atomic_write_json
    full = copied_run / "B1" / "fit.json"

    def atomic_write_json(path, obj):
        if Path(path) == full:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(path, obj)

    monkeypatch.setattr(outputs, "atomic_write_json", atomic_write_json)
    assert analyze.main([str(sample), "--out", str(copied_run), *FAST]) == 1
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    assert f"B1: failed: cannot write its results: No space left on device ({full})" in (
        captured.err
    )
    assert captured.out.startswith("B2: fitted: ")
    summary = pd.read_csv(copied_run / "summary.csv").set_index("bead")
    assert list(summary.loc[["B1", "B2"], "status"]) == ["failed", "fitted"]
    assert not full.exists()  # no fit of an earlier run left beside the failure


LOCK_HOLDER = """
import sys, time
from pathlib import Path
from sdt_pipeline.pipeline import lock_output
with lock_output(Path(sys.argv[1])):
    print("locked", flush=True)
    time.sleep(120)
"""


def test_one_run_per_output_folder_and_a_dead_runs_lock_is_taken_over(tmp_path, capsys):
    video_dir = tmp_path / "vd"
    _noise_bead(video_dir / "B1")
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", LOCK_HOLDER, str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert analyze.main([str(video_dir), "--out", str(out), *FAST]) == 2
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert "another sdt-analyze run is writing here" in line
        assert f"(pid {holder.pid} on " in line and not (out / LOG_NAME).exists()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    # the holder died with its lock in place: the next run takes it over and says so once
    assert json.loads((out / pipeline.LOCK_NAME).read_text())["pid"] == holder.pid
    assert analyze.main([str(video_dir), "--out", str(out), *FAST]) == 1  # noise: no bead
    err = capsys.readouterr().err
    assert err.count("an earlier run did not finish") == 1 and str(holder.pid) in err
    assert not (out / pipeline.LOCK_NAME).exists()
    assert not (out / pipeline.INCOMPLETE_NAME).exists()


def test_a_taken_over_lock_names_its_new_holder(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    holder = {"pid": int(dead.stdout), "host": socket.gethostname(), "started_utc": "earlier"}
    (tmp_path / pipeline.LOCK_NAME).write_text(json.dumps(holder) + "\n")
    with pipeline.lock_output(tmp_path) as lock:
        assert f"pid {holder['pid']}" in lock.took_over
        # a third run is told who holds it (the old holder's text is gone, no NUL bytes before)
        assert json.loads((tmp_path / pipeline.LOCK_NAME).read_text())["pid"] == os.getpid()


def test_a_killed_force_rerun_leaves_no_summary_and_says_incomplete(sample, copied_run):
    old_ids = set(pd.read_csv(copied_run / "summary.csv")["run_id"])
    proc = subprocess.Popen(
        [str(BIN / "sdt-analyze"), str(sample), "--out", str(copied_run), "--force", *FAST],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline and proc.poll() is None:
        if (copied_run / pipeline.INCOMPLETE_NAME).exists() and not (
            copied_run / "summary.csv"
        ).exists():
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the run finished before it could be interrupted"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # no summary mixing the earlier run's beads with this one's; the folder says it is partial
    assert not (copied_run / "summary.csv").exists()
    marker = (copied_run / pipeline.INCOMPLETE_NAME).read_text()
    assert marker.startswith("run ") and not any(i in marker for i in old_ids)


def _library_noise(frames, recording, experiment, walls):
    """A frame analysis that makes the noise libraries make, then skips the recording."""
    os.write(2, b"libpng error: IDAT: incorrect data check\n")
    warnings.warn("overflow encountered in exp", RuntimeWarning, stacklevel=1)
    raise RecordingError(f"{recording.path}: frame 2 unreadable")
    yield  # a generator of rows, as the frame analysis is


def test_library_output_goes_to_the_log_not_the_terminal(tmp_path, monkeypatch, capfd):
    video_dir = tmp_path / "vd"
    _noise_bead(video_dir / "B1")
    out = tmp_path / "out"
    monkeypatch.setattr(spans, "recording_rows", _library_noise)
    # in this process (--jobs 1), where the patched analysis runs
    assert analyze.main([str(video_dir), "--out", str(out), "--no-fem", "--jobs", "1"]) == 1
    err = capfd.readouterr().err
    (note,) = [x for x in err.splitlines() if "library output kept in" in x]
    others = [x for x in err.splitlines() if x != note]
    assert not any("libpng" in x or "RuntimeWarning" in x for x in others), others
    log = (out / LOG_NAME).read_text()
    assert log.count("libpng error: IDAT: incorrect data check") == 2
    assert "B1/B1_6000rpm: RuntimeWarning: overflow encountered in exp" in log
    assert "2 line(s) from libpng (damaged PNG frames)" in note and "RuntimeWarning" in note
    assert err.count("frame 2 unreadable") == 2  # each skipped recording said once


WORKER_NOISE = """
import os, sys
NOISE = b"[ffv1 @ 0x55d0c0ffee00] a worker's decoder message\\n"
if "--multiprocessing-fork" in sys.argv:  # a worker started fresh ("spawn")
    os.write(2, NOISE)
else:  # the program forks its workers (measure.workers.worker_pool): in each, as it starts
    os.register_at_fork(after_in_child=lambda: os.write(2, NOISE))
"""


def test_worker_processes_output_goes_to_the_log(tmp_path):
    video_dir = tmp_path / "vd"
    # enough frames for worker processes (fewer stay in this process: no worker to hear)
    _noise_bead(video_dir / "B1", frames=MIN_POOL_FRAMES // 2)
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(textwrap.dedent(WORKER_NOISE))
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = tmp_path / "out"
    argv = [str(BIN / "sdt-analyze"), str(video_dir), "--out", str(out), "--jobs", "2"]
    done = subprocess.run(argv + FAST, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 1, done.stderr  # noise: no bead
    assert "a worker's decoder message" not in done.stderr
    assert "a worker's decoder message" in (out / LOG_NAME).read_text()
    assert "from ffmpeg (damaged or truncated video data)" in done.stderr


def test_a_closed_pipe_ends_quietly():
    alphas = ",".join(f"{a:.2f}" for a in np.linspace(0.1, 20.0, 400))
    proc = subprocess.Popen(
        [str(BIN / "sdt-model"), "biaxial", "--beta", "1", "--alpha", alphas],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.readline()
    proc.stdout.close()  # as `| head -1` does
    proc.wait(timeout=120)
    assert proc.stderr.read() == b""


def test_a_failed_synth_leaves_no_bead_folder(tmp_path, capsys):
    out = tmp_path / "new" / "videos"
    argv = [str(out), "--G0-Pa", "6", "--Gamma-mN-m", "28", "--R0-um", "800", "--rpm", "6000"]
    # the render fails after the bead's folder was made (more transient frames than frames)
    assert synth.main([*argv, "--source", "table", "--frames", "2"]) == 2
    assert "n_transient" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


def test_a_file_given_as_the_video_folder(tmp_path, capsys):
    video = tmp_path / "B1_6000rpm.avi"
    video.write_bytes(b"not a folder")
    assert analyze.main([str(video)]) == 2
    err = capsys.readouterr().err
    assert f"{video}: is a file, not a folder" in err and len(err.splitlines()) == 1


def test_list_shows_what_would_be_analysed_and_analyses_nothing(sample, capsys):
    assert analyze.main([str(sample), "--list"]) == 0
    out = capsys.readouterr().out
    assert "B1_6000rpm: 6000 rpm (from" in out and "B2_15000rpm: 15000 rpm" in out
    assert not (sample / pipeline.DEFAULT_OUT_NAME).exists()


def test_an_output_folder_inside_a_folder_of_frames_is_refused(tmp_path, capsys):
    from sample_copies import copy_bead

    bead = copy_bead(tmp_path / "B1")
    frames = bead / "B1_6000rpm"
    assert analyze.main([str(tmp_path), "--out", str(frames / "res"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"inside {frames.resolve()}, a folder of frames" in err and "--out" in err
    assert not (frames / "res").exists()  # nothing written there


def test_list_exits_as_the_run_would_when_a_bead_cannot_be_analysed(tmp_path, capsys):
    from sample_copies import copy_bead

    copy_bead(tmp_path / "B1", edit=lambda text: text.replace("[sample]", "[sample]\nbogus = 1"))
    run_code = analyze.main([str(tmp_path), "--out", str(tmp_path / "out"), "--quiet"])
    assert analyze.main([str(tmp_path), "--list"]) == run_code == 2
    assert "cannot be analysed" in capsys.readouterr().out


def test_a_bead_rewritten_in_part_is_not_taken_as_up_to_date(tmp_path, monkeypatch, frame_tables):
    from sample_copies import copy_bead

    video_dir = tmp_path / "vd"
    toml = copy_bead(video_dir / "B1") / "experiment.toml"
    out = frame_tables(tmp_path / "out", "B1")  # the first run measures no frame again
    argv = [str(video_dir), "--out", str(out), *FAST]
    assert analyze.main(argv) == 0
    first = (out / "B1" / "measurements.csv").read_bytes()
    original = toml.read_text()
    toml.write_text(original.replace("refractive_index = 1.299", "refractive_index = 1.33"))

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt  # Ctrl-C once frames.csv and measurements.csv are rewritten

    with monkeypatch.context() as patch:
        patch.setattr(bead_report, "write_report", interrupted)
        assert analyze.main(argv) == 130
    assert (out / "B1" / "measurements.csv").read_bytes() != first
    toml.write_text(original)  # back to the first run's settings: its record's key again
    assert analyze.main(argv) == 0
    assert (out / "B1" / "measurements.csv").read_bytes() == first
    assert "results up to date" not in (out / LOG_NAME).read_text()


def test_a_bug_in_one_samples_fit_fails_that_sample_only(sample, copied_run, monkeypatch, capsys):
    real = bead_module.speeds_to_fit

    def broken(measurements):
        if str(measurements["recording"].iloc[0]).startswith("B1"):
            raise AttributeError("a bug")
        return real(measurements)

    monkeypatch.setattr(bead_module, "speeds_to_fit", broken)
    assert analyze.main([str(sample), "--out", str(copied_run), *FAST]) == 1
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    assert "B1: failed: unexpected error (AttributeError: a bug)" in captured.err
    summary = pd.read_csv(copied_run / "summary.csv").set_index("bead")
    assert list(summary.loc[["B1", "B2"], "status"]) == ["failed", "fitted"]
    assert "AttributeError: a bug" in (copied_run / "sdt-analyze.log").read_text()
