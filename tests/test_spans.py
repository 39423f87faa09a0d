"""The frame stage in spans: ranges of frames read as a full read reads them, a recording's
spans merged into the one-pass table (lost frames included), decoding ahead in a thread, and
the numpy pieces that keep scipy out of the workers."""

from __future__ import annotations

import concurrent.futures
import itertools
import os
import threading

import numpy as np
import pandas as pd
import pytest
from scipy.interpolate import CubicSpline
from scipy.ndimage import median_filter

from sdt_pipeline.config import load_experiment
from sdt_pipeline.image.spline import periodic_cubic
from sdt_pipeline.image.walls import WALL_HIGHPASS_PX, _highpass
from sdt_pipeline.measure import analyze_recording
from sdt_pipeline.measure import spans as S
from sdt_pipeline.measure import workers as W
from sdt_pipeline.measure.recording import finish_recording
from sdt_pipeline.pipeline import frame_tasks as F
from sdt_pipeline.pipeline.frame_tasks import SPAN_FRAMES, _n_spans
from sdt_pipeline.recordings import find_recordings, iter_frames
from sdt_pipeline.recordings.ahead import read_ahead
from sdt_pipeline.recordings.quiet import NativeStderr
from sdt_pipeline.recordings.ranges import frame_ranges, iter_range
from sdt_pipeline.synth import RenderSettings, synthesize_bead


@pytest.fixture(scope="module", params=["tiff", "png", "avi"])
def recording(request, tmp_path_factory):
    """One recording of 12 frames (4x4-binned) in each format that can be read in ranges."""
    bead = synthesize_bead(
        tmp_path_factory.mktemp(request.param),
        rpm=[9000],
        settings=RenderSettings(frame_shape=(1952, 2600)),  # even when binned (AVI)
        G0_Pa=8.0,
        Gamma_N_m=0.03,
        R0_um=730.0,
        source="table",
        binning=4,
        n_frames=12,
        n_transient=2,
        fmt=request.param,
        seed=5,
    )
    experiment = load_experiment(bead.bead_dir)
    (rec,) = find_recordings(bead.bead_dir, experiment)
    return rec, experiment


def _in_spans(rec, experiment, n_spans):
    head = S.measure_head(rec, experiment)
    assert head.error is None and head.ranges is not None
    bounds = S.split_spans(head.ranges, head.end, n_spans)
    spans = [S.Span(a, b, head.walls, head.ranges) for a, b in bounds]
    results = [(span, S.measure_span(rec, experiment, span)) for span in spans]
    return finish_recording(S.merge_spans(head, results, experiment), rec, experiment), bounds


def test_ranges_read_the_frames_a_full_read_gives(recording):
    rec, _ = recording
    full = list(iter_frames(rec.path, native=True))
    ranges = frame_ranges(rec.path, full[: S.HEAD_FRAMES])
    assert ranges is not None and ranges.n_slots == len(full)
    for start, stop in ((5, 8), (8, None), (11, 12)):
        part = list(iter_range(ranges, start, stop, native=True))
        assert [r.index for r in part] == list(range(start, stop or len(full)))
        for read in part:
            np.testing.assert_array_equal(read.image, full[read.index].image)


def test_spans_give_the_one_pass_table_however_cut(recording, monkeypatch):
    rec, experiment = recording
    whole = analyze_recording(rec, experiment)
    monkeypatch.setattr(S, "MIN_SPAN_FRAMES", 1)  # short spans, to cut this short recording
    for n_spans in (1, 3, 7):
        table, bounds = _in_spans(rec, experiment, n_spans)
        assert len(bounds) == min(n_spans, len(whole) - S.HEAD_FRAMES)
        pd.testing.assert_frame_equal(table, whole)


def test_a_truncated_video_loses_the_same_frames_in_spans(recording, tmp_path, monkeypatch):
    rec, experiment = recording
    if rec.path.is_dir():
        pytest.skip("only a file can be truncated (a video, a TIFF stack)")
    cut = tmp_path / rec.path.name
    data = rec.path.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.75)])
    truncated = type(rec)(cut, rec.rpm, rec.name)
    whole = analyze_recording(truncated, experiment)
    assert whole["missing"].any()
    monkeypatch.setattr(S, "MIN_SPAN_FRAMES", 1)
    table, _ = _in_spans(truncated, experiment, 3)
    pd.testing.assert_frame_equal(table, whole)


def test_a_video_that_ends_within_the_head_is_read_in_one_pass(recording, tmp_path):
    rec, experiment = recording
    if rec.path.is_dir():
        pytest.skip("only a file can be truncated (a video, a TIFF stack)")
    cut = tmp_path / rec.path.name
    data = rec.path.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.3)])  # 3 of its 12 frames left
    truncated = type(rec)(cut, rec.rpm, rec.name)
    whole = analyze_recording(truncated, experiment)
    assert 0 < (~whole["missing"]).sum() < S.HEAD_FRAMES
    head = S.measure_head(truncated, experiment)
    assert head.ranges is None  # nothing left to cut into spans
    pd.testing.assert_frame_equal(finish_recording(head.rows, truncated, experiment), whole)


def _tables(rec, experiment, tmp_path, jobs, n_tasks):
    tasks = [
        F.FrameTask("B1", rec, experiment, tmp_path / f"j{jobs}-{k}.csv") for k in range(n_tasks)
    ]
    outcomes = {}
    F.run_frame_tasks(tasks, jobs=jobs, done=lambda i, o: outcomes.setdefault(i, o))
    assert sorted(outcomes) == list(range(n_tasks))
    assert all(o.skipped is None and o.write_error is None for o in outcomes.values())
    return [pd.read_csv(t.cache_file) for t in tasks]


def test_this_process_and_a_worker_give_the_one_process_tables(recording, tmp_path, monkeypatch):
    rec, experiment = recording
    if rec.path.suffix != ".avi":
        pytest.skip("one format is enough for the scheduling")
    monkeypatch.setattr(S, "MIN_SPAN_FRAMES", 1)  # spans of these short recordings
    n_tasks = -(-F.MIN_POOL_FRAMES // 12)  # 12 frames each: just enough for the pool
    here = []

    class Noting(concurrent.futures.ThreadPoolExecutor):  # this process's share
        def submit(self, fn, *args):
            here.append(fn.__name__)
            return super().submit(fn, *args)

    monkeypatch.setattr(concurrent.futures, "ThreadPoolExecutor", Noting)
    two = _tables(rec, experiment, tmp_path, 2, n_tasks)
    assert "measure_head" in here and "measure_span" in here  # this process measured too
    one = _tables(rec, experiment, tmp_path, 1, n_tasks)
    for a, b in zip(one, two, strict=True):
        pd.testing.assert_frame_equal(a, b)
    # a run this short stays in one process
    assert F._few_frames([F.FrameTask("B1", rec, experiment, tmp_path / "x.csv")])


def test_the_workers_started_early_measure_the_run(recording, tmp_path, monkeypatch):
    # sdt-analyze starts its workers before it plans (measure.workers.start_early): the frame
    # stage takes them, already up, and the tables are the one-process ones
    rec, experiment = recording
    if rec.path.suffix != ".avi":
        pytest.skip("one format is enough for the scheduling")
    monkeypatch.setattr(S, "MIN_SPAN_FRAMES", 1)
    n_tasks = -(-F.MIN_POOL_FRAMES // 12)
    W.start_early(2)
    (pool,) = [p for _, p, _ in W._early]
    taken = []
    monkeypatch.setattr(F, "take_early", lambda jobs: taken.append(W.take_early(jobs)) or taken[-1])
    early = _tables(rec, experiment, tmp_path, 2, n_tasks)
    assert taken == [pool] and not W._early
    one = _tables(rec, experiment, tmp_path, 1, n_tasks)
    for a, b in zip(one, early, strict=True):
        pd.testing.assert_frame_equal(a, b)


def test_long_recordings_are_cut_for_every_worker():
    assert _n_spans(1000, 2) == -(-1000 // SPAN_FRAMES)
    assert _n_spans(60, 4) == max(-(-60 // SPAN_FRAMES), 60 // S.MIN_SPAN_FRAMES)
    assert _n_spans(5, 2) == 1
    # the last recording's spans end the run: short ones, so that the processes end together
    assert _n_spans(1000, 2, last=True) == -(-1000 // S.MIN_SPAN_FRAMES) > _n_spans(1000, 2)


def test_read_ahead_keeps_order_raises_where_the_source_does_and_stops_early():
    assert list(read_ahead(iter(range(50)), depth=2)) == list(range(50))

    def failing():
        yield 1
        yield 2
        raise ValueError("frame 3 unreadable")

    got = []
    with pytest.raises(ValueError, match="frame 3"):
        for item in read_ahead(failing()):
            got.append(item)
    assert got == [1, 2]
    closed = []

    def endless():
        try:
            yield from itertools.count()
        finally:
            closed.append(True)

    ahead = read_ahead(endless())
    assert [next(ahead) for _ in range(3)] == [0, 1, 2]
    ahead.close()
    assert closed == [True]  # the source closed in its thread when the consumer stops


def test_periodic_spline_is_scipys():
    rng = np.random.default_rng(2)
    angle = np.sort(rng.uniform(0.0, 2 * np.pi, 90))
    pts = np.column_stack([700 * np.cos(angle), 250 * np.sin(angle)]) + rng.normal(0, 0.05, (90, 2))
    step = np.linalg.norm(np.diff(pts, axis=0, append=pts[:1]), axis=1)
    knots = np.concatenate([[0.0], np.cumsum(step)])
    closed = np.vstack([pts, pts[:1]])
    at = np.linspace(0.0, knots[-1], 777, endpoint=False)
    expected = CubicSpline(knots, closed, bc_type="periodic")(at)
    np.testing.assert_allclose(periodic_cubic(knots, closed, at), expected, rtol=0, atol=1e-9)


def test_wall_highpass_is_scipys_median_filter():
    profiles = np.random.default_rng(3).normal(size=(500, 7)).cumsum(axis=0)
    expected = np.column_stack(
        [p - median_filter(p, size=WALL_HIGHPASS_PX, mode="nearest") for p in profiles.T]
    )
    np.testing.assert_array_equal(_highpass(profiles), expected)


def test_native_stderr_is_shared_by_threads_and_restored():
    """Two threads' blocks overlap in a fixed order (events, no timing luck): the block that
    ends while the other thread's line is half written takes its own whole line only, and the
    half line goes, completed, to the last block; fd 2 then points where it did."""
    before = os.fstat(2).st_ino
    mine, theirs = NativeStderr("source A"), NativeStderr("source B")
    half_written, a_closed = threading.Event(), threading.Event()

    def other_thread():
        with theirs:
            os.write(2, b"B's line, ")
            half_written.set()
            a_closed.wait(10)
            os.write(2, b"written in two pieces\n")

    with mine:
        os.write(2, b"A's line\n")
        t = threading.Thread(target=other_thread)
        t.start()
        assert half_written.wait(10)  # A's block ends in the middle of B's line
    a_closed.set()
    t.join()
    assert os.fstat(2).st_ino == before  # fd 2 points where it did
    assert mine.text == "A's line\n"  # its whole line, not the other's half line
    assert theirs.text == "B's line, written in two pieces\n"  # the last block took the rest
