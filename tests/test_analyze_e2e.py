"""`sdt-analyze` end to end on the shipped ``sample_frames/`` and on damaged copies of it.

One full run (the session fixture ``full_run`` of conftest.py) is checked against
``truth.json``; the other runs compare their files with it byte for byte (but what records the
run itself): a rerun from the cache, one with ``--force --jobs 2``, a run killed while
analysing whose resuming run is killed while fitting, then completed.
"""

from __future__ import annotations

import base64
import itertools
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sdt_pipeline import measure, pipeline
from sdt_pipeline.cli import analyze
from sdt_pipeline.cli._capture import LOG_NAME
from sdt_pipeline.config import load_experiment
from sdt_pipeline.fit import PAPER_MIN_ASPECT_RATIO, fit_measurements
from sdt_pipeline.pipeline.execute import FRAME_STAGE_DONE
from sdt_pipeline.recordings import find_recordings, read_frames

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "sample_frames"
SDT_ANALYZE = Path(sys.executable).parent / "sdt-analyze"

# Accuracy asked of the whole pipeline on the sample beads against their truth.json (the
# project asks 5 % on G0 and 15 % on Γ; the pipeline does better on these synthetic beads, so
# the tests hold it to it).
G0_REL_TOL = 0.02
GAMMA_REL_TOL = 0.05

MEASUREMENT_COLUMNS = {
    "rpm",
    "omega_rad_s",
    "aspect_ratio",
    "aspect_ratio_err",
    "d_max_um",
    "d_min_um",
    "R0_um",
    "offset_um",
    "n_frames",
    "flags",
}
RESULT_FILES = ("frames.csv", "measurements.csv", "fit.json", "report.html")
# Files about the run rather than its results.
RUN_FILES = (LOG_NAME, pipeline.LOCK_NAME)
# Killing the first run this long after its first cache file appears leaves it mid-way.
KILL_WAIT_S = 60.0

pytestmark = pytest.mark.skipif(
    not any(SHIPPED.glob("*/truth.json")), reason="sample_frames/ not shipped yet"
)


def _samples(sample: Path) -> list[Path]:
    """Every shipped folder: the beads and the liquid drop (tests/test_drop_e2e.py's)."""
    return sorted(p.parent for p in sample.glob("*/truth.json"))


def _beads(sample: Path) -> list[Path]:
    kinds = {
        b: json.loads((b / "truth.json").read_text()).get("kind", "bead") for b in _samples(sample)
    }
    return [b for b, kind in kinds.items() if kind == "bead"]


def _result_files(out: Path) -> dict[str, bytes]:
    """Every result file under ``out`` (not the cache, the run's log or its lock), by relative
    path; what records the run itself (fit.json's ``run``, summary.csv's ``run_id``) left out."""
    files = {}
    for path in sorted(out.rglob("*")):
        rel = path.relative_to(out)
        if path.is_file() and ".cache" not in rel.parts and path.name not in RUN_FILES:
            files[rel.as_posix()] = _without_run(path)
    return files


def _without_run(path: Path) -> bytes:
    if path.name == "fit.json":
        document = json.loads(path.read_text())
        assert set(document.pop("run")) == {"id", "started_utc", "version", "settings_hash"}
        return json.dumps(document).encode()
    if path.name == "summary.csv":
        summary = pd.read_csv(path, keep_default_na=False)
        assert summary["run_id"].nunique() == 1  # one run's beads only
        return summary.drop(columns="run_id").to_csv(index=False).encode()
    return path.read_bytes()


def _differing(a: dict[str, bytes], b: dict[str, bytes]) -> list[str]:
    """Relative paths present in only one of two result trees, or with different content."""
    return sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))


def test_sample_frames_end_to_end(sample, full_run):
    code, out = full_run
    assert code == 0
    # the log says where the frame stage ended (benchmarks/bench_pipeline.py reads it)
    assert re.search(
        rf"DEBUG \S+ {FRAME_STAGE_DONE} \d+ recording\(s\) in [\d.]+ s",
        (out / LOG_NAME).read_text(),
    )
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["bead"]) == [b.name for b in _samples(sample)]
    assert (summary["status"] == "fitted").all(), summary["message"].tolist()
    for bead_dir in _beads(sample):
        truth = json.loads((bead_dir / "truth.json").read_text())
        bead_out = out / bead_dir.name
        for name in RESULT_FILES:
            assert (bead_out / name).is_file(), name
        frames = pd.read_csv(bead_out / "frames.csv")
        assert len(frames) >= len(truth["recordings"])
        measurements = pd.read_csv(bead_out / "measurements.csv")
        assert set(measurements.columns) >= MEASUREMENT_COLUMNS
        assert sorted(measurements["rpm"]) == sorted(r["rpm"] for r in truth["recordings"])
        fit = json.loads((bead_out / "fit.json").read_text())
        assert {"bead", "inputs", "settings", "version", "solver", "points", "warnings"} <= set(fit)
        assert fit["G0_err_Pa"] > 0 and fit["Gamma_err_mN_m"] > 0
        # the bead-level checks: R0 from the volume is steady, and the buoyancy speed is reported
        assert 0 <= fit["inputs"]["R0_spread_rel"] < 0.005
        delta_rho = truth["rho_fluid_kg_m3"] - truth["rho_bead_kg_m3"]
        omega_b = fit["inputs"]["omega_buoyancy_negligible_rad_s"]
        # delta0(omega_b) = delta_rho g / (rho_fluid omega_b^2) is the "negligible" offset
        delta0_um = 1e6 * delta_rho * 9.80665 / (truth["rho_fluid_kg_m3"] * omega_b**2)
        assert 0 < delta0_um < 0.05 * truth["R0_um"]
        G0, Gamma = fit["G0_Pa"], fit["Gamma_mN_m"]
        assert abs(G0 / truth["G0_Pa"] - 1) < G0_REL_TOL, (G0, truth["G0_Pa"])
        assert abs(Gamma / truth["Gamma_mN_m"] - 1) < GAMMA_REL_TOL, (Gamma, truth["Gamma_mN_m"])
        row = summary.set_index("bead").loc[bead_dir.name]
        assert row["G0_Pa"] == pytest.approx(G0) and row["Gamma_mN_m"] == pytest.approx(Gamma)
        assert row["G0_err_Pa"] > 0 and row["Gamma_err_mN_m"] > 0
        page = (bead_out / "report.html").read_text()
        images = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
        overlays = sorted((bead_out / "overlays").glob("*.png"))
        assert len(overlays) == len(truth["recordings"])
        assert len(images) == 3 + len(overlays)
        assert all(base64.b64decode(i)[:4] == b"\x89PNG" for i in images)
        assert "G0" in page and "mN/m" in page
        assert "volume check" in page and "negligible above" in page
    assert not list(out.rglob("*.tmp"))


def test_rerun_uses_the_cache_and_gives_identical_files(sample, full_run, tmp_path, caplog):
    _, out = full_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    before = _result_files(copy)
    caplog.set_level("DEBUG", logger="sdt_pipeline")
    assert analyze.main([str(sample), "--out", str(copy)]) == 0
    messages = [r.getMessage() for r in caplog.records]
    n_recordings = sum(
        len(json.loads((b / "truth.json").read_text())["recordings"]) for b in _samples(sample)
    )
    # each in the log; one line on the terminal (INFO) for them all
    assert sum("using cached analysis" in m for m in messages) == n_recordings
    infos = [r.getMessage() for r in caplog.records if r.levelname == "INFO"]
    assert f"{n_recordings} of {n_recordings} recording(s) from the cache" in " ".join(infos)
    assert not any("using cached analysis" in m for m in infos)
    assert sum("results up to date" in m for m in messages) == len(_samples(sample))
    assert _differing(_result_files(copy), before) == []
    # --force redoes everything, to the same result; in 2 processes, so this is also the check
    # that --jobs 2 gives the files of full_run's default (1 or 2 processes on 2 cores, by the
    # load: measure.workers.default_jobs)
    caches = {p: p.stat().st_mtime_ns for p in copy.rglob(".cache/*")}
    caplog.clear()
    assert analyze.main([str(sample), "--out", str(copy), "--force", "--jobs", "2"]) == 0
    assert not any("using cached" in r.getMessage() for r in caplog.records)
    assert all(p.stat().st_mtime_ns > t for p, t in caches.items() if p.exists())
    assert _differing(_result_files(copy), before) == []


def test_killed_run_then_rerun_is_complete_and_identical(sample, full_run, tmp_path, capsys):
    """A run killed once the first recording is cached; the run resuming it killed once the
    first bead's fit is written (its overlays, report and the other samples still to come);
    then a run that completes: its files are those of one uninterrupted run."""
    _, out = full_run
    target = tmp_path / "killed"
    first = _beads(sample)[0].name
    signs = {
        "analysing": lambda: any((target / first / ".cache").glob("*.csv")),
        "fitting": lambda: (target / first / "fit.json").exists(),
    }
    for when, sign in signs.items():
        proc = subprocess.Popen(
            [str(SDT_ANALYZE), str(sample), "--out", str(target), "--quiet"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + KILL_WAIT_S
        while time.monotonic() < deadline and proc.poll() is None:
            if (target / first).is_dir() and sign():
                break
            time.sleep(0.05)
        assert proc.poll() is None, f"the run finished before it could be interrupted ({when})"
        # one run per output folder: a second one is refused while the first is at work
        assert analyze.main([str(sample), "--out", str(target), "--quiet"]) == 2
        refused = capsys.readouterr().err
        assert f"another sdt-analyze run is writing here (pid {proc.pid} on" in refused
        assert len(refused.strip().splitlines()) == 1
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        assert not (target / "summary.csv").exists()
        assert (target / pipeline.INCOMPLETE_NAME).is_file()
        assert (target / pipeline.LOCK_NAME).is_file()
    assert analyze.main([str(sample), "--out", str(target), "--quiet"]) == 0
    # the dead run's lock is taken over, said once
    assert capsys.readouterr().err.count("an earlier run did not finish") == 1
    assert _differing(_result_files(target), _result_files(out)) == []
    assert not (target / pipeline.INCOMPLETE_NAME).exists()
    assert not (target / pipeline.LOCK_NAME).exists()
    assert not list(target.rglob("*.tmp"))


def test_corrupt_recording_and_unreadable_config(sample, tmp_path, capsys):
    first, second = _beads(sample)[:2]
    video_dir = tmp_path / "videos"
    shutil.copytree(first, video_dir / first.name)
    shutil.copytree(second, video_dir / second.name)
    corrupt = video_dir / first.name / f"{first.name}_11000rpm.avi"
    corrupt.write_bytes(b"RIFF\x00\x00\x00\x00AVI garbage, not a video")
    bad_toml = video_dir / second.name / "experiment.toml"
    bad_toml.write_text("[optics]\npixel_size_um = 2.3\nrefractive_index = \n")
    results = tmp_path / "results"
    code = analyze.main([str(video_dir), "--out", str(results), "--quiet", "--no-fem"])
    captured = capsys.readouterr()
    assert code == 1
    # each problem once, naming the file
    assert captured.err.count(str(corrupt)) == 1 and captured.err.count(str(bad_toml)) == 1
    assert f"{second.name}: failed: {bad_toml}" in captured.err
    summary = pd.read_csv(results / "summary.csv").set_index("bead")
    assert summary.loc[first.name, "status"] == "fitted"
    assert corrupt.name in summary.loc[first.name, "message"]
    assert summary.loc[second.name, "status"] == "failed"
    assert str(bad_toml) in summary.loc[second.name, "message"]
    # the good bead is complete; the failed one has a report saying why
    for name in RESULT_FILES:
        assert (results / first.name / name).is_file()
    assert "failed" in (results / second.name / "report.html").read_text()
    truth = json.loads((first / "truth.json").read_text())
    G0 = json.loads((results / first.name / "fit.json").read_text())["G0_Pa"]
    assert abs(G0 / truth["G0_Pa"] - 1) < G0_REL_TOL
    assert f"{first.name}:" in captured.out and "report" in captured.out


BLOCK_FEM = (
    "import sys\n"
    "for m in ('dolfinx', 'dolfinx_solver', 'petsc4py', 'mpi4py', 'ufl', 'basix'):\n"
    "    sys.modules[m] = None\n"
)


def test_without_dolfinx_paper_method_best_overlay(sample, full_run, tmp_path):
    _, out = full_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)  # the per-recording cache is reused; the fits are redone
    code = BLOCK_FEM + (
        "from sdt_pipeline.cli.analyze import main\n"
        f"sys.exit(main([{str(sample)!r}, '--out', {str(copy)!r}, '--method', 'paper',"
        " '--overlays', 'best', '--quiet']))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "DOLFINx is not available: using the model table only" in done.stderr
    for bead_dir in _beads(sample):
        fit = json.loads((copy / bead_dir.name / "fit.json").read_text())
        assert fit["settings"] == {"method": "paper", "overlays": "best", "use_fem": False}
        assert fit["method"] == "paper" and fit["solver"]["fe_check"] is False
        measurements = pd.read_csv(copy / bead_dir.name / "measurements.csv")
        (overlay,) = (copy / bead_dir.name / "overlays").glob("*.png")  # stale ones removed
        used = measurements[measurements["aspect_ratio"] >= PAPER_MIN_ASPECT_RATIO]
        assert overlay.stem == used.loc[used["aspect_ratio"].idxmax(), "recording"]
        page = (copy / bead_dir.name / "report.html").read_text()
        assert "paper" in page and page.count("data:image/png;base64,") == 4


# The predicted contour must sit on the bead: within a pixel of every detected edge point
# (it is ~0.3 px on the sample beads; a missed refraction correction would be ~100 px off).
CONTOUR_MAX_DISTANCE_PX = 1.0


def _distances_to_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    closed = np.vstack([polygon, polygon[:1]])
    t = np.linspace(0.0, 1.0, 20)[:, None, None]
    dense = (closed[:-1][None] * (1 - t) + closed[1:][None] * t).reshape(-1, 2)
    return np.sqrt(((points[:, None, :] - dense[None]) ** 2).sum(-1)).min(axis=1)


def test_predicted_contour_sits_on_the_detected_bead(sample, full_run):
    _, out = full_run
    for bead_dir in _beads(sample):
        experiment = load_experiment(bead_dir, sample)
        frames = pipeline.read_table(out / bead_dir.name / "frames.csv")
        measurements = pipeline.read_table(out / bead_dir.name / "measurements.csv")
        saved = json.loads((out / bead_dir.name / "fit.json").read_text())
        result = fit_measurements(
            measurements,
            R0_um=saved["inputs"]["R0_um"],
            R0_err_um=saved["inputs"]["R0_err_um"],
            rho_bead_kg_m3=experiment.sample.rho_bead_kg_m3,
            rho_fluid_kg_m3=experiment.sample.rho_fluid_kg_m3,
            fe_check=False,  # the model table's contours
        )
        assert result.G0_Pa == pytest.approx(saved["G0_Pa"], rel=1e-9)
        for recording in find_recordings(bead_dir, experiment):
            rows = frames[frames["recording"] == recording.name]
            capillary_mm = experiment.sample.capillary_diameter_mm
            data = pipeline.overlay_contours(
                recording, rows, result, experiment.optics, capillary_diameter_mm=capillary_mm
            )
            assert data.detected_px_rc is not None and len(data.detected_px_rc) > 50
            # the overlay draws the edge points the frame's measurement used
            (row,) = [r for _, r in rows.iterrows() if r["frame"] == data.frame]
            native = next(
                itertools.islice(read_frames(recording.path, native=True), data.frame, None)
            )
            options = measure.frame_wall_options(row)
            settings = {"optics": experiment.optics, "capillary_diameter_mm": capillary_mm}
            remeasured = measure.measure_frame(native, **settings, **options)
            assert remeasured["aspect_ratio"] == row["aspect_ratio"]
            edges = measure.frame_edges(native, **settings, **options)
            assert np.array_equal(data.detected_px_rc[0], data.detected_px_rc[-1])  # closed
            assert len(data.detected_px_rc) == len(edges) + 1
            drawn = data.detected_px_rc[:-1]
            np.testing.assert_array_equal(np.unique(drawn, axis=0), np.unique(edges, axis=0))
            distance = _distances_to_polygon(data.detected_px_rc, data.predicted_px_rc)
            assert distance.max() < CONTOUR_MAX_DISTANCE_PX, (recording.name, distance.max())
            assert data.aspect_ratio_model == pytest.approx(data.aspect_ratio, rel=0.01)
