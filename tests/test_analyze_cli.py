"""`sdt-analyze` usage errors, planning and the per-recording cache key (no frame analysis)."""

from __future__ import annotations

import dataclasses
import importlib.util
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tifffile
from helpers import BEAD_TOML as TOML

from sdt_pipeline import pipeline
from sdt_pipeline.cli import analyze
from sdt_pipeline.config import load_experiment
from sdt_pipeline.errors import ConfigError
from sdt_pipeline.pipeline import cache, code_graph
from sdt_pipeline.recordings import find_recordings


def _bead(folder: Path, rpms=(6000, 9000), toml: str = TOML) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "experiment.toml").write_text(toml)
    rng = np.random.default_rng(0)
    for rpm in rpms:
        stack = rng.integers(0, 255, size=(2, 8, 8), dtype=np.uint8)
        tifffile.imwrite(folder / f"{folder.name}_{rpm}rpm.tif", stack)
    return folder


def test_help_lists_every_option(capsys):
    with pytest.raises(SystemExit) as exc:
        analyze.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for option in (
        "--out",
        "--jobs",
        "--method",
        "--config",
        "--overlays",
        "--no-fem",
        "--force",
        "--quiet",
        "--strict",
        "--list",
        "VIDEO_DIR",
    ):
        assert option in out
    assert "Exit status: 0" in " ".join(out.split())


@pytest.mark.parametrize(
    "argv_tail",
    [
        ["--method", "magic"],
        ["--overlays", "some"],
        ["--jobs", "x"],
        ["--jobs", "0"],
        ["--law-param", "c2=0.2"],  # without --law
    ],
)
def test_bad_option_values_are_usage_errors(tmp_path, argv_tail):
    with pytest.raises(SystemExit) as exc:
        analyze.main([str(tmp_path), *argv_tail])
    assert exc.value.code == 2


def test_usage_errors_exit_2_with_one_line(tmp_path, capsys):
    assert analyze.main([str(tmp_path / "nowhere"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nowhere" in err[0] and "no such folder" in err[0]

    empty = tmp_path / "empty"
    empty.mkdir()
    assert analyze.main([str(empty), "--quiet"]) == 2
    assert "no recordings found" in capsys.readouterr().err

    _bead(tmp_path / "vd" / "B1")
    with pytest.raises(SystemExit) as exc:
        analyze.main([str(tmp_path / "vd"), "--jobs", "0", "--quiet"])
    assert exc.value.code == 2
    assert "--jobs" in capsys.readouterr().err
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert analyze.main([str(tmp_path / "vd"), "--out", str(blocker / "out"), "--quiet"]) == 2
    assert "cannot create the output folder" in capsys.readouterr().err
    assert analyze.main([str(tmp_path / "vd"), "--out", str(blocker), "--quiet"]) == 2
    assert f"{blocker}: is a file, not a folder" in capsys.readouterr().err
    missing = tmp_path / "missing.toml"
    assert analyze.main([str(tmp_path / "vd"), "--config", str(missing), "--quiet"]) == 2
    assert "missing.toml" in capsys.readouterr().err


def test_invalid_shared_config_is_a_usage_error(tmp_path, capsys):
    video_dir = tmp_path / "vd"
    _bead(video_dir / "B1")
    (video_dir / "experiment.toml").write_text("[optics\npixel_size_um = ")
    assert analyze.main([str(video_dir), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(video_dir / "experiment.toml") in err and "TOML" in err


def test_no_configurable_bead_is_a_usage_error(tmp_path, capsys):
    video_dir = tmp_path / "vd"
    _bead(video_dir / "B1", toml=TOML.replace("pixel_size_um = 2.3", "pixel_size_um = -1"))
    assert analyze.main([str(video_dir), "--quiet"]) == 2
    assert "pixel_size_um" in capsys.readouterr().err


def test_plan_finds_beads_skips_results_and_keeps_bad_beads(tmp_path):
    video_dir = tmp_path / "vd"
    _bead(video_dir / "B1")
    _bead(video_dir / "B2", toml="[optics]\n")  # missing keys: this bead fails, not the run
    (video_dir / "B1" / "notes_norpm.tif").write_bytes(b"not read at planning time")
    plan = pipeline.plan_run(video_dir)
    assert plan.out_dir == video_dir / "sdt_results"
    assert [b.name for b in plan.samples] == ["B1", "B2"]
    b1, b2 = plan.samples
    assert [r.rpm for r in b1.recordings] == [6000.0, 9000.0]
    assert any("notes_norpm" in p and "no rpm" in p for p in b1.problems)
    assert b2.experiment is None and "pixel_size_um" in b2.error
    assert plan.n_steps == 2 + 2
    # an output folder inside VIDEO_DIR is never taken for a bead or a recording
    (plan.out_dir / "B1" / "overlays").mkdir(parents=True)
    tifffile.imwrite(plan.out_dir / "B1" / "9000rpm.tif", np.zeros((4, 4), np.uint8))
    assert [b.name for b in pipeline.plan_run(video_dir).samples] == ["B1", "B2"]


def test_config_option_replaces_the_shared_file(tmp_path):
    video_dir = tmp_path / "vd"
    bead = _bead(video_dir / "B1", toml="[sample]\nR0_um = 700\n")
    shared = tmp_path / "lab settings.toml"
    shared.write_text(TOML)
    plan = pipeline.plan_run(video_dir, options=pipeline.AnalyzeOptions(config=shared))
    experiment = plan.samples[0].experiment
    assert experiment.optics.pixel_size_um == 2.3 and experiment.sample.R0_um == 700
    assert bead.name == plan.samples[0].name
    assert experiment.sources == (shared, bead / "experiment.toml")
    assert not (plan.out_dir / ".config").exists()  # the file is read where it is
    # errors name the user's file
    shared.write_text(TOML + "[optics2]\n")
    with pytest.raises(ConfigError, match=r"lab settings\.toml"):
        pipeline.plan_run(video_dir, options=pipeline.AnalyzeOptions(config=shared))


def test_options_are_validated():
    # the library names its own arguments, not the command line's flags
    with pytest.raises(ConfigError, match=r"^method: .*'fast'"):
        pipeline.AnalyzeOptions(method="fast")
    with pytest.raises(ConfigError, match=r"^overlays: .*'few'"):
        pipeline.AnalyzeOptions(overlays="few")
    with pytest.raises(ConfigError, match=r"^jobs: "):
        pipeline.AnalyzeOptions(jobs=0)
    for method in pipeline.METHODS:
        assert pipeline.AnalyzeOptions(method=method).method == method


def test_cache_key_follows_content_settings_and_version(tmp_path, monkeypatch):
    bead = _bead(tmp_path / "B1")
    experiment = load_experiment(bead)
    rec6000, rec9000 = find_recordings(bead, experiment)
    key = pipeline.recording_cache_key(rec6000, experiment)
    assert key == pipeline.recording_cache_key(rec6000, experiment)
    assert len(key) == pipeline.CACHE_KEY_HEX
    assert key != pipeline.recording_cache_key(rec9000, experiment)  # other content and rpm
    # same content, other rpm
    assert key != pipeline.recording_cache_key(dataclasses.replace(rec6000, rpm=6001.0), experiment)
    # other analysis settings
    optics = dataclasses.replace(experiment.optics, refractive_index=1.33)
    other = dataclasses.replace(experiment, optics=optics)
    assert key != pipeline.recording_cache_key(rec6000, other)
    # where the settings came from does not matter
    moved = dataclasses.replace(experiment, sources=(tmp_path / "elsewhere.toml",))
    assert key == pipeline.recording_cache_key(rec6000, moved)
    # content: one byte changed
    data = bytearray(rec6000.path.read_bytes())
    data[-1] ^= 0xFF
    rec6000.path.write_bytes(bytes(data))
    assert key != pipeline.recording_cache_key(rec6000, experiment)
    # package version
    key_now = pipeline.recording_cache_key(rec6000, experiment)
    monkeypatch.setattr(cache, "__version__", "99.0")
    assert key_now != pipeline.recording_cache_key(rec6000, experiment)
    # the analysis code itself (a development checkout edits it without a version bump)
    key_now = pipeline.recording_cache_key(rec6000, experiment)
    monkeypatch.setattr(cache, "code_fingerprint", lambda modules: "edited")
    assert key_now != pipeline.recording_cache_key(rec6000, experiment)


def test_code_fingerprint_reads_the_named_modules(tmp_path, monkeypatch):
    frame_code = pipeline.code_fingerprint(pipeline.FRAME_CODE_MODULES)
    assert frame_code == pipeline.code_fingerprint(pipeline.FRAME_CODE_MODULES)
    assert frame_code != pipeline.code_fingerprint(pipeline.FIT_CODE_MODULES)
    module = tmp_path / "sdt_fingerprint_probe.py"
    module.write_text("x = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = pipeline.code_fingerprint(("sdt_fingerprint_probe",))
    module.write_text("x = 2\n")
    pipeline.code_fingerprint.cache_clear()
    assert before != pipeline.code_fingerprint(("sdt_fingerprint_probe",))


def test_code_fingerprint_reads_every_file_of_a_package(tmp_path, monkeypatch):
    package = tmp_path / "sdt_fingerprint_package"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "sub" / "deep.py").write_text("x = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    names = ("sdt_fingerprint_package",)
    before = pipeline.code_fingerprint(names)
    (package / "sub" / "deep.py").write_text("x = 2\n")
    pipeline.code_fingerprint.cache_clear()
    edited = pipeline.code_fingerprint(names)
    assert edited != before
    (package / "sub" / "deep.py").rename(package / "sub" / "moved.py")  # same code, moved
    pipeline.code_fingerprint.cache_clear()
    assert pipeline.code_fingerprint(names) != edited
    # a name that does not exist (yet, or any more) is allowed and counts as absent
    absent = pipeline.code_fingerprint(("sdt_pipeline.no_such_module",))
    assert absent == pipeline.code_fingerprint(("sdt_pipeline.no_such_module",))
    assert absent != pipeline.code_fingerprint(("sdt_pipeline.config",))


def test_the_code_modules_exist_and_reach_what_each_stage_runs():
    for listed in (pipeline.FRAME_CODE_MODULES, pipeline.FIT_CODE_MODULES):
        assert len(set(listed)) == len(listed)
        for name in listed:  # a moved module must be renamed there, not silently dropped
            assert importlib.util.find_spec(name) is not None, name
    frame = set(code_graph.reached_modules(pipeline.FRAME_CODE_MODULES))
    fit = set(code_graph.reached_modules(pipeline.FIT_CODE_MODULES))
    # the frame stage's own modules, whatever imports them: a bead's and a drop's measurement
    for package in ("sdt_pipeline.image", "sdt_pipeline.measure", "sdt_pipeline.recordings"):
        runs = {m for m in frame if m.startswith(package + ".")}
        assert runs, package
    # a drop's per-frame Young-Laplace fit is solver's: its code is in the frame key
    assert {"solver.drop", "solver.drop_family"} <= frame
    assert not {m for m in frame if m.startswith(("sdt_pipeline.fit", "sdt_pipeline.report"))}
    assert {"sdt_pipeline.report", "sdt_pipeline.drop.report", "solver.table", "solver.fem"} <= fit
    assert {m for m in fit if m.startswith("sdt_pipeline.fit.")}


def _source_copy(tmp_path):
    """The packages' source (their .py files) copied under ``tmp_path``."""
    for top in code_graph.PROJECT_PACKAGES:
        origin = code_graph.module_file(top).parent
        shutil.copytree(
            origin, tmp_path / top, ignore=shutil.ignore_patterns("__pycache__", "*.npz", "*.json")
        )
    return tmp_path


def test_an_edited_solver_file_changes_the_frame_and_fit_keys(tmp_path):
    root = _source_copy(tmp_path)
    stages = (pipeline.FRAME_CODE_MODULES, pipeline.FIT_CODE_MODULES)
    before = [pipeline.code_fingerprint(m, root) for m in stages]
    assert before == [pipeline.code_fingerprint(m) for m in stages]  # the copy: the same code
    for name in ("solver/drop.py", "solver/drop_family.py"):
        (root / name).write_text((root / name).read_text() + "\n# edited\n")
        pipeline.code_fingerprint.cache_clear()
        after = [pipeline.code_fingerprint(m, root) for m in stages]
        assert all(a != b for a, b in zip(after, before, strict=True)), name
        before = after
    # a module no stage imports changes neither key
    (root / "sdt_pipeline" / "cli" / "synth.py").write_text("# edited\n")
    pipeline.code_fingerprint.cache_clear()
    assert [pipeline.code_fingerprint(m, root) for m in stages] == before


def test_cache_key_of_a_frame_folder_sees_every_frame(tmp_path):
    bead = tmp_path / "B1"
    frames = bead / "6000rpm"
    frames.mkdir(parents=True)
    (bead / "experiment.toml").write_text(TOML)
    for i in range(3):
        tifffile.imwrite(frames / f"f{i}.tif", np.full((4, 4), i, np.uint8))
    experiment = load_experiment(bead)
    (recording,) = find_recordings(bead, experiment)
    key = pipeline.recording_cache_key(recording, experiment)
    tifffile.imwrite(frames / "f1.tif", np.full((4, 4), 7, np.uint8))
    assert key != pipeline.recording_cache_key(recording, experiment)


def test_no_recording_with_an_rpm_is_a_usage_error(tmp_path, capsys):
    bead = tmp_path / "B1"
    bead.mkdir()
    (bead / "experiment.toml").write_text(TOML)
    tifffile.imwrite(bead / "first_try.tif", np.zeros((2, 8, 8), np.uint8))
    assert analyze.main([str(bead), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "first_try.tif" in err and "no rpm" in err


@pytest.mark.parametrize("quiet", [False, True])
def test_unmeasurable_bead_fails_with_exit_1_and_says_why(tmp_path, capsys, quiet):
    video_dir = tmp_path / "vd"
    _bead(video_dir / "B1")  # frames of pure noise: no bead in them
    out = tmp_path / "out"
    argv = [str(video_dir), "--out", str(out), "--no-fem"] + (["--quiet"] if quiet else [])
    assert analyze.main(argv) == 1
    captured = capsys.readouterr()
    # each problem once: the skipped recordings as they happen, the bead's failure at the end
    assert captured.err.count("skipped B1_6000rpm") == 1
    assert captured.err.count("skipped B1_9000rpm") == 1
    assert captured.err.count("B1: failed: no recording could be analysed") == 1
    assert ("step" in captured.err) is not quiet  # the progress bar
    summary = pd.read_csv(out / "summary.csv")
    assert summary.loc[0, "bead"] == "B1" and summary.loc[0, "status"] == "failed"
    assert "B1_6000rpm" in summary.loc[0, "message"]
    page = (out / "B1" / "report.html").read_text()
    assert "failed" in page and "no recording could be analysed" in page
    assert not (out / "B1" / "fit.json").exists()
