"""The in-process measurements of ``bench_pipeline.py``, each run in a child process.

``phases``: a default ``sdt-analyze`` run with its stages timed (the library's functions wrapped
where the pipeline calls them); ``stages``: the per-frame analysis on one core, by stage;
``isolated``: the frame stage alone, as ``bench_frames.py`` times it. Each returns a dict (printed
as JSON by ``bench_pipeline.py``).
"""

from __future__ import annotations

import collections
import functools
import itertools
import os
import resource
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

STAGE_FRAMES = 40  # frames of one recording timed by stage
HEAD_FRAMES = 5  # frames that search the capillary walls (measure.spans.HEAD_FRAMES)


def _clock() -> tuple[float, float]:
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.perf_counter(), time.process_time() + children.ru_utime + children.ru_stime


def _wrap(module, name: str, label: str, acc: dict) -> None:
    """Accumulate the wall and CPU time of ``module.name`` under ``label``."""
    fn = getattr(module, name)

    @functools.wraps(fn)
    def timed(*args, **kwargs):
        w0, c0 = _clock()
        try:
            return fn(*args, **kwargs)
        finally:
            w1, c1 = _clock()
            acc[label][0] += w1 - w0
            acc[label][1] += c1 - c0

    setattr(module, name, timed)


# The kinds' steps timed as phases (kinds.Step names): imported where the run first calls them,
# as sdt-analyze does (the finish modules in the background while the frames are measured).
_STEP_PHASES = {
    "aggregate_recordings": "per-rpm table",
    "check_bead": "checks",
    "fit_bead": "fit (model table)",
    "report_bead": "report (figures and their files, HTML)",
}


def _wrap_steps(acc: dict) -> None:
    """Accumulate the time of the kinds' steps named in :data:`_STEP_PHASES`."""
    from sdt_pipeline import kinds

    call = kinds.Step.__call__

    def timed(step, *args, **kwargs):
        label = _STEP_PHASES.get(step.name)
        if label is None:
            return call(step, *args, **kwargs)
        w0, c0 = _clock()
        try:
            return call(step, *args, **kwargs)
        finally:
            w1, c1 = _clock()
            acc[label][0] += w1 - w0
            acc[label][1] += c1 - c0

    kinds.Step.__call__ = timed


def phases(bead: Path) -> dict:
    """A default ``sdt-analyze bead --no-fem --overlays none`` in this process, by phase."""
    start = _clock()
    from sdt_pipeline.cli import analyze  # the command's own import cost

    imported = _clock()
    # what the command imports when it builds its parser (the pipeline, the fit), here first;
    # the finish steps' modules are imported where the run imports them (see _STEP_PHASES)
    analyze.build_parser()
    from sdt_pipeline.pipeline import execute, session

    pipeline_imported = _clock()

    acc: dict[str, list[float]] = collections.defaultdict(lambda: [0.0, 0.0])
    # sdt-analyze plans and runs through pipeline.session.analyze_folder
    _wrap(session, "plan_run", "planning (find beads, settings)", acc)
    jobs_used = [0]
    run_plan = session.run_plan

    def run_noting_jobs(plan, **kwargs):
        jobs_used[0] = plan.options.jobs
        return run_plan(plan, **kwargs)

    session.run_plan = run_noting_jobs
    _wrap(execute, "_cached_analyses", "cache keys (hashing the files)", acc)
    _wrap(execute, "_run_tasks", "frame stage (all processes' CPU)", acc)
    _wrap_steps(acc)
    with tempfile.TemporaryDirectory() as out:
        code = analyze.main([str(bead), "--out", out, "--no-fem", "--overlays", "none", "--quiet"])
    end = _clock()
    if code != 0:
        raise SystemExit(f"sdt-analyze exit {code}")
    result = {
        "imports (sdt_pipeline.cli.analyze)": [imported[i] - start[i] for i in (0, 1)],
        "imports (the pipeline, the fit)": [pipeline_imported[i] - imported[i] for i in (0, 1)],
    }
    result.update(acc)
    accounted = [sum(v[i] for v in result.values()) for i in (0, 1)]
    total = [end[0] - start[0], end[1] - start[1]]
    result["rest (locks, CSV, fit.json, summary)"] = [total[i] - accounted[i] for i in (0, 1)]
    return {"phases": result, "total": total, "jobs": jobs_used[0]}


def _one_core() -> None:
    import cv2

    cv2.setNumThreads(1)
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def _timed_reads(reads, clock: list[float]):
    """``reads`` (an iterator) with the CPU time of producing each item added to ``clock[0]``
    (the frames are decoded one at a time, as the pipeline decodes them: holding them all
    would cost page faults decoding does not)."""
    while True:
        c0 = time.process_time()
        try:
            item = next(reads)
        except StopIteration:
            return
        finally:
            clock[0] += time.process_time() - c0
        yield item


def _stage_split(frame_mod, labels: dict[str, str], run_rows) -> tuple[dict, float, float, int]:
    """Per-frame CPU ms by stage of ``run_rows(frames)`` over the timed reads."""
    acc: dict[str, list[float]] = collections.defaultdict(lambda: [0.0, 0.0])
    for name, label in labels.items():
        if hasattr(frame_mod, name):
            _wrap(frame_mod, name, label, acc)
    run_rows(warm_up=True)  # one-time set-up (the edge model's tables) is not a per-frame cost
    acc.clear()
    decode = [0.0]
    c0 = time.process_time()
    n = run_rows(clock=decode)
    total = time.process_time() - c0
    per = {k: v[1] * 1e3 / n for k, v in acc.items()}
    return per, decode[0] * 1e3 / n, (total - decode[0]) * 1e3 / n, n


def stages(bead: Path) -> dict:
    """Per-frame ms (CPU) by stage, on one core, for the first frames of the most deformed
    recording."""
    _one_core()
    from sdt_pipeline.config import load_experiment
    from sdt_pipeline.measure import frame as frame_mod
    from sdt_pipeline.measure.spans import measure_frame_rows
    from sdt_pipeline.recordings import find_recordings, iter_frames

    bead_dir = bead / "B1"
    experiment = load_experiment(bead_dir)
    recording = max(find_recordings(bead_dir, experiment), key=lambda r: r.rpm)

    def run_rows(*, warm_up: bool = False, clock: list[float] | None = None) -> int:
        reads = itertools.islice(iter_frames(recording.path, native=True), STAGE_FRAMES)
        frames = itertools.islice(reads, 1) if warm_up else _timed_reads(reads, clock)
        rows = measure_frame_rows(
            frames,
            optics=experiment.optics,
            rpm=recording.rpm,
            capillary_diameter_mm=experiment.sample.capillary_diameter_mm,
        )
        return sum(1 for _ in rows)

    labels = {
        "segment_bead": "segmentation",
        "_image_quality": "segmentation",
        "find_walls": "walls",
        "fit_edges": "edges",
        "bead_shape": "shape",
    }
    per, decode, analysis, n = _stage_split(frame_mod, labels, run_rows)
    walls_per_search = per.get("walls", 0.0) * n / HEAD_FRAMES
    walls_amortised = walls_per_search * HEAD_FRAMES / 100  # a recording of 100 frames
    out = {"decode (+ channel)": decode}
    out["segmentation (+ image quality)"] = per.get("segmentation", 0.0)
    label = f"walls ({walls_per_search:.1f} ms in each of {HEAD_FRAMES} frames; per frame of 100)"
    out[label] = walls_amortised
    out["edges"] = per.get("edges", 0.0)
    out["shape"] = per.get("shape", 0.0)
    out["other (rows, flags)"] = analysis - sum(per.values())
    total = analysis - per.get("walls", 0.0) + walls_amortised
    return {"stages": out, "analysis": total, "frames": n, "recording": recording.name}


def drop_stages(drop: Path) -> dict:
    """Per-frame ms (CPU) of a liquid drop's frames by stage, on one core."""
    _one_core()
    from sdt_pipeline.config import load_experiment
    from sdt_pipeline.drop import frame as drop_frame
    from sdt_pipeline.drop.recording import drop_frame_rows
    from sdt_pipeline.recordings import find_recordings, iter_frames

    drop_dir = drop / "D1"
    experiment = load_experiment(drop_dir)
    recording = max(find_recordings(drop_dir, experiment), key=lambda r: r.rpm)

    def run_rows(*, warm_up: bool = False, clock: list[float] | None = None) -> int:
        reads = itertools.islice(iter_frames(recording.path, native=True), STAGE_FRAMES)
        frames = itertools.islice(reads, 1) if warm_up else _timed_reads(reads, clock)
        rows = drop_frame_rows(frames, experiment=experiment, rpm=recording.rpm)
        return sum(1 for _ in rows)

    labels = {
        "coarse_residual": "polarity and segmentation",
        "detect_polarity": "polarity and segmentation",
        "segment_bead": "polarity and segmentation",
        "segment_silhouette": "polarity and segmentation",
        "find_walls": "walls (first frames only)",
        "fit_edges": "edges",
        "fit_step_edges": "edges",
        "fit_projection_edges": "edges, second pass (shape-aware)",
        "bead_shape": "model-free shape",
        "fit_young_laplace": "Young-Laplace fits",
    }
    per, decode, analysis, n = _stage_split(drop_frame, labels, run_rows)
    out = {"decode (+ channel)": decode, **per, "other": analysis - sum(per.values())}
    return {"stages": out, "analysis": analysis, "frames": n, "recording": recording.name}


def isolated(bead: Path) -> dict:
    """``measure_recording(read_frames(...))`` over every recording, one core (bench_frames)."""
    _one_core()
    from sdt_pipeline.config import load_experiment
    from sdt_pipeline.measure import measure_recording
    from sdt_pipeline.recordings import find_recordings, read_frames

    bead_dir = bead / "B1"
    experiment = load_experiment(bead_dir)
    recordings = find_recordings(bead_dir, experiment)
    measure_recording(
        itertools.islice(read_frames(recordings[0].path, native=True), 1),
        optics=experiment.optics,
        rpm=recordings[0].rpm,
    )
    w0 = time.perf_counter()
    n = 0
    for rec in recordings:
        df = measure_recording(
            read_frames(rec.path, native=True),
            optics=experiment.optics,
            rpm=rec.rpm,
            capillary_diameter_mm=experiment.sample.capillary_diameter_mm,
        )
        n += len(df)
    return {"wall": time.perf_counter() - w0, "frames": n}


PROBES: dict[str, Callable[[Path], dict]] = {
    "phases": phases,
    "stages": stages,
    "isolated": isolated,
    "drop_stages": drop_stages,
}

if __name__ == "__main__":
    print(PROBES[sys.argv[1]](Path(sys.argv[2])))
