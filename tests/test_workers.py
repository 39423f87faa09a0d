"""The frame stage's workers started before the run needs them (:mod:`sdt_pipeline.measure.
workers`), and when ``sdt-analyze`` starts them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sdt_pipeline.cli import analyze
from sdt_pipeline.measure import workers as W


@pytest.fixture(autouse=True)
def _none_left():
    yield
    W.discard_early()


def _edge_tables_built() -> bool:
    from sdt_pipeline.image import edge_model

    return edge_model._node_table.cache_info().currsize == 1


def test_workers_started_early_are_up_when_taken():
    W.start_early(2)
    pool = W.take_early(2)
    assert pool is not None
    try:
        assert len(pool._processes) == 1  # started by start_early, not by the first task
        assert pool.submit(os.getpid).result(timeout=120) != os.getpid()
        # set up before its first frames: the edge model's tables are there
        assert pool.submit(_edge_tables_built).result(timeout=120)
    finally:
        pool.shutdown()
    assert W.take_early(2) is None  # taken once


def test_what_workers_started_early_write_waits_for_the_run(capfd):
    # their standard error goes where this process's points once the frame stage takes them
    # (sdt-analyze's log by then), not where it pointed when they started (the terminal)
    W.start_early(2)
    (pool,) = [p for _, p, _ in W._early]
    pool.submit(os.write, 2, b"a worker's decoder message\n").result(timeout=120)
    time.sleep(0.2)
    assert "decoder message" not in capfd.readouterr().err  # kept
    assert W.take_early(2) is pool
    time.sleep(0.2)
    assert "a worker's decoder message" in capfd.readouterr().err
    pool.submit(os.write, 2, b"and the next\n").result(timeout=120)
    time.sleep(0.2)
    assert "and the next" in capfd.readouterr().err
    pool.shutdown()


KILLED_PARENT = """
import os, signal, sys
from sdt_pipeline.measure import workers
if __name__ == "__main__":
    workers.start_early(2)
    pool = workers._early[0][1]
    pool.submit(os.getpid).result(timeout=120)
    print(*pool._processes, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_worker_ends_when_the_program_is_killed(tmp_path):
    script = tmp_path / "killed.py"
    script.write_text(KILLED_PARENT)
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=180
    )
    (pid,) = [int(w) for w in done.stdout.split()]
    deadline = time.monotonic() + 10 * W.PARENT_POLL_S + 10
    while time.monotonic() < deadline and _alive(pid):
        time.sleep(0.2)
    assert not _alive(pid)  # no orphan waiting for tasks for ever


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = (
        Path(f"/proc/{pid}/stat").read_text().split()[2] if Path(f"/proc/{pid}").exists() else ""
    )
    return state != "Z"  # a zombie has ended (its parent, init, reaps it)


def test_workers_of_another_number_are_discarded():
    W.start_early(3)
    assert W.take_early(2) is None
    assert not W._early
    W.start_early(1)  # one process: no worker
    assert not W._early


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["DIR"], "default"),
        (["DIR", "--jobs", "3"], 3),
        (["DIR", "--jobs=1", "--no-fem"], 1),
        (["DIR", "--list"], None),
        (["DIR", "--watch"], None),
        (["--help"], None),
        (["DIR", "--jobs", "many"], None),  # the parser says why, later
    ],
)
def test_sdt_analyze_starts_workers_for_a_batch_run(monkeypatch, argv, expected):
    started = []
    monkeypatch.setattr(W, "start_early", lambda jobs, **kw: started.append(jobs))
    analyze._start_workers_early(argv, 2)
    assert started == ([] if expected is None else [2 if expected == "default" else expected])


def test_sdt_analyze_decides_its_default_jobs_once(monkeypatch):
    # a second look would count the workers started early as other work
    answers, started, ran = [2, 1], [], []
    monkeypatch.setattr(W, "default_jobs", lambda: answers.pop(0))
    monkeypatch.setattr(W, "start_early", lambda jobs, **kw: started.append(jobs))
    monkeypatch.setattr(analyze, "_run_main", lambda argv, jobs: ran.append(jobs) or 0)
    assert analyze._main(["DIR"]) == 0
    assert started == ran == [2]
    assert answers == [1]  # asked once


@pytest.mark.parametrize(
    ("load", "running", "busy"),
    [
        (3.0, 1, False),  # the load of a run that just ended: only this process runs now
        (3.0, 3, True),  # two other tasks on the two cores, for the last minute too
        (0.5, 5, False),  # a burst of short tasks on cores idle over the last minute
        (3.0, None, True),  # no instantaneous count: the load average says
        (1.5, None, False),
    ],
)
def test_cores_are_busy_when_other_work_keeps_them_busy_over_a_minute_and_now(
    monkeypatch, load, running, busy
):
    monkeypatch.setattr(W.os, "getloadavg", lambda: (load, load, load))
    monkeypatch.setattr(W, "_running_now", lambda: running)
    assert W.cores_busy(2) is busy


def test_the_running_count_is_read_where_the_system_gives_it():
    running = W._running_now()
    if sys.platform.startswith("linux"):
        assert running is not None and running >= 1  # this process at least


FORK_OR_SPAWN = """
import sys, threading
import sdt_pipeline.measure.workers as W
def method(fork):
    pool = W.worker_pool(1, fork=fork)  # no process until a task comes
    try:
        return pool._mp_context.get_start_method()
    finally:
        pool.shutdown()
assert method(False) == "spawn"
assert method(True) == ("fork" if sys.platform == "linux" else "spawn")
stop = threading.Event()
other = threading.Thread(target=stop.wait)  # its locks would be handed down held
other.start()
assert not W.can_fork_workers() and method(True) == "spawn"
stop.set()
other.join()
"""


def test_workers_are_forked_only_where_asked_and_safe():
    # in a fresh interpreter: this one may have other threads (or MPI) by now
    done = subprocess.run(
        [sys.executable, "-c", FORK_OR_SPAWN], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr


PROGRAM = """
import os, sys
import sdt_pipeline.measure.workers as w
pool = w.worker_pool
def noted(*args, **kwargs):
    p = pool(*args, **kwargs)
    with open(os.environ["SDT_TEST_METHOD"], "a") as f:
        f.write(p._mp_context.get_start_method())
    return p
w.worker_pool = noted
import sdt_pipeline.cli.analyze as m
sys.exit(m.console())
"""


@pytest.mark.skipif(sys.platform != "linux", reason="workers are forked on Linux only")
def test_the_program_forks_its_workers_and_they_measure_as_it_does(tmp_path):
    # sdt-analyze (console()) forks its workers at its first step; the frames they measure
    # are those this process measures alone (--jobs 1), bit for bit
    data = tmp_path / "in"
    shutil.copytree(Path(__file__).parents[1] / "sample_frames" / "B1", data / "B1")
    tables = {}
    for jobs in ("2", "1"):
        note = tmp_path / f"method{jobs}"
        argv = [str(data), "--out", str(tmp_path / jobs), "--jobs", jobs, "--no-fem"]
        argv += ["--overlays", "none", "--figures", "none", "--quiet"]
        env = {**os.environ, "SDT_TEST_METHOD": str(note)}
        done = subprocess.run(
            [sys.executable, "-c", PROGRAM, *argv],
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert done.returncode == 0, done.stderr
        tables[jobs] = (tmp_path / jobs / "B1" / "frames.csv").read_bytes()
        method = note.read_text() if note.exists() else ""
        assert method == ("fork" if jobs == "2" else ""), method
    assert tables["2"] == tables["1"]
