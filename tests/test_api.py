"""The Python API: ``sdt_pipeline.analyze`` on a copy of sample_frames gives what sdt-analyze
gives (the session fixture ``full_run``), as DataFrames, dicts and figures; its options are
checked before any work; ``import sdt_pipeline`` stays light."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import sdt_pipeline
from sdt_pipeline.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def analysis(sample, tmp_path_factory, frame_tables):
    """One analysis of the sample through the API, in its own output folder: only the frame
    tables sdt-analyze measured are reused (``frame_tables``); every fit, figure and file is
    the API's own."""
    out = frame_tables(tmp_path_factory.mktemp("api") / "results")
    steps = []
    result = sdt_pipeline.analyze(sample, out=out, figures="png,svg", progress=steps.append)
    assert len(steps) == 28  # 24 recordings (R1's four segments among them) and 4 samples
    assert sum(step.endswith("(cached)") for step in steps) == 24  # the frames: measured once
    return result


def test_import_is_light():
    code = (
        "import sys, sdt_pipeline; heavy = [m for m in ('pandas', 'scipy', 'matplotlib') "
        "if m in sys.modules]; assert not heavy, heavy; "
        "assert callable(sdt_pipeline.analyze) and callable(sdt_pipeline.fit_series); "
        "assert sdt_pipeline.DropModel.__name__ == 'DropModel'"
    )
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=ROOT)


def test_top_level_names():
    for name in ("analyze", "Analysis", "fit_series", "fit_measurements", "fit_drop", "DropModel"):
        assert name in sdt_pipeline.__all__ and name in dir(sdt_pipeline)
        assert getattr(sdt_pipeline, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        sdt_pipeline.nothing


@pytest.mark.parametrize(
    ("options", "error", "match"),
    [
        ({"jobz": 2}, TypeError, "unknown option 'jobz': did you mean 'jobs'"),
        ({"quiet": True}, TypeError, "progress"),
        ({"no_fem": True}, TypeError, "use_fem=False"),
        ({"figures": "png,gif"}, ConfigError, "figures: .* got 'gif'"),
        ({"method": "guess"}, ConfigError, "method: expected one of"),
        ({"jobs": 0}, ConfigError, "jobs: expected a positive integer"),
        ({"jobs": 1.5}, ConfigError, "jobs: expected a positive integer"),
        ({"force": "yes"}, ConfigError, "force: expected True or False"),
        ({"law_params": {"Jm": "x"}}, ConfigError, "law_params: expected a dict"),
        ({"law_params": {"Jm": 3.0}}, ConfigError, "law_params: needs law"),
    ],
)
def test_bad_options_are_refused_before_any_work(tmp_path, options, error, match):
    missing = tmp_path / "no such folder"  # would be the next error: options come first
    with pytest.raises(error, match=match):
        sdt_pipeline.analyze(missing, out=tmp_path / "out", **options)
    assert not (tmp_path / "out").exists()


def test_options_are_keyword_only(sample, tmp_path):
    with pytest.raises(TypeError):
        sdt_pipeline.analyze(sample, tmp_path / "out", "forward")


def test_analysis_gives_what_sdt_analyze_gives(analysis, full_run):
    code, out = full_run
    assert code == 0
    summary = analysis.summary
    assert list(summary["bead"]) == ["B1", "B2", "D1", "R1"] and len(analysis) == 4
    assert set(summary["status"]) == {"fitted"} and analysis.strictly_fitted
    for name in ("B1", "D1"):
        sample = analysis[name]
        cli = json.loads((out / name / "fit.json").read_text())
        assert sample.status == cli["status"] == "fitted"
        assert sample.fit["Gamma_mN_m"] == cli["Gamma_mN_m"]
        assert sample.fit["Gamma_err_mN_m"] == cli["Gamma_err_mN_m"]
        assert len(sample.frames) > len(sample.measurements) > 3
        assert {"rpm", "omega_rad_s", "aspect_ratio", "flags"} <= set(sample.measurements)
        assert sample.report_path == analysis.out_dir / name / "report.html"
        assert sample.report_path.is_file()
    assert analysis["B1"].fit["G0_Pa"] == json.loads((out / "B1" / "fit.json").read_text())["G0_Pa"]
    assert analysis["B1"].kind == "bead" and analysis["D1"].is_drop
    assert repr(analysis).endswith("B1: fitted, B2: fitted, D1: fitted, R1: fitted)")
    assert repr(analysis["D1"]) == "SampleResult('D1', drop, fitted)"
    assert {w["severity"] for w in analysis["B1"].warnings} == {"info"}  # plain fitted
    with pytest.raises(KeyError, match="samples: B1, B2, D1, R1"):
        analysis["B9"]


def test_figures_as_files(analysis):
    figures = analysis["B1"].folder / "figures"
    names = {p.name for p in figures.iterdir()}
    assert {"aspect_ratio.png", "collapse.png", "offset_R0.png"} <= names
    assert {"aspect_ratio.svg", "collapse.svg", "offset_R0.svg"} <= names
    for path in figures.glob("*.png"):
        assert path.read_bytes()[:4] == b"\x89PNG"
    assert (figures / "aspect_ratio.svg").read_text().lstrip().startswith("<?xml")
    drop = {p.name for p in (analysis["D1"].folder / "figures").iterdir()}
    assert {"gamma_omega.png", "aspect_ratio.png", "gamma_time.svg"} <= drop


def test_plot_helpers_return_figures(analysis):
    from matplotlib.figure import Figure

    bead, drop = analysis["B1"], analysis["D1"]
    for fig in (bead.plot_aspect_ratio(), bead.plot_collapse(), bead.plot_offset_R0()):
        assert isinstance(fig, Figure) and fig.axes
    for fig in (drop.plot_aspect_ratio(), drop.plot_gamma_omega(), drop.plot_gamma_time()):
        assert isinstance(fig, Figure) and fig.axes
    # the bead's model line passes through the fitted values at the measured speeds
    lines = bead.plot_aspect_ratio().axes[0].get_lines()
    line = next(line for line in lines if line.get_label().startswith("fit"))
    points = bead.fit["points"]
    assert sorted(line.get_ydata()) == pytest.approx(sorted(points["aspect_ratio_fit"]))
    with pytest.raises(ConfigError, match="the other kind"):
        bead.plot_gamma_time()


def test_load_reads_an_earlier_run(analysis, full_run):
    _, out = full_run
    loaded = sdt_pipeline.Analysis.load(out)
    assert loaded.run is None and list(loaded) == ["B1", "B2", "D1", "R1"]
    assert loaded["B2"].fit["G0_Pa"] == analysis["B2"].fit["G0_Pa"]
    with pytest.raises(ConfigError, match="no summary here"):
        sdt_pipeline.Analysis.load(out / "B1")


def test_load_finds_a_video_folders_results_and_says_when_a_run_did_not_finish(full_run, tmp_path):
    import shutil

    _, out = full_run
    shutil.copytree(out, tmp_path / "vd" / "sdt_results")
    loaded = sdt_pipeline.Analysis.load(tmp_path / "vd")  # the video folder: its sdt_results
    assert loaded.out_dir == tmp_path / "vd" / "sdt_results" and "B1" in list(loaded)
    (loaded.out_dir / "summary.csv").unlink()
    (loaded.out_dir / "INCOMPLETE").write_text("run x\n")
    with pytest.raises(ConfigError, match="did not finish"):
        sdt_pipeline.Analysis.load(loaded.out_dir)


def test_figures_none_writes_no_files(sample, full_run, tmp_path):
    import shutil

    _, out = full_run
    copy = tmp_path / "results"
    shutil.copytree(out, copy)
    result = sdt_pipeline.analyze(sample / "B2", out=copy, figures="none", use_fem=False)
    assert result["B2"].status == "fitted"
    assert not list((copy / "B2" / "figures").glob("*"))


def test_the_cli_and_the_api_make_the_same_options(tmp_path, capsys):
    from sdt_pipeline.cli import analyze as cli
    from sdt_pipeline.pipeline import options_from_keywords

    argv = [str(tmp_path), "--method", "contour", "--figures", "png,pdf", "--overlays", "best"]
    argv += ["--law", "gent", "--law-param", "Jm=15", "--no-fem", "--jobs", "3", "--force"]
    from_cli = cli.options_from_args(cli.build_parser().parse_args(argv))
    from_api = options_from_keywords(
        method="contour",
        figures=["png", "pdf"],
        overlays="best",
        law="gent",
        law_params={"Jm": 15},
        use_fem=False,
        jobs=3,
        force=True,
    )
    assert from_cli == from_api and from_api.figures == ("png", "pdf")
    # a bad format is the same one-line usage error on the command line, before any work
    assert cli.main([str(tmp_path), "--figures", "gif", "--out", str(tmp_path / "o")]) == 2
    assert "figures: expected 'none' or formats" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    # so is a law the method cannot fit (it failed every bead after measuring them all)
    assert cli.main([str(tmp_path), "--method", "paper", "--law", "gent", "--quiet"]) == 2
    assert "method 'paper' is neo-Hookean only" in capsys.readouterr().err
