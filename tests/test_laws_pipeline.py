"""The law in a run: ``[model]`` of experiment.toml, ``sdt-analyze --law``/``--law-param`` and
which wins, the cache key, fit.json and the report of ``--law auto``."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from sdt_pipeline.cli import analyze
from sdt_pipeline.config import load_experiment
from sdt_pipeline.errors import ConfigError
from sdt_pipeline.pipeline.plan import AnalyzeOptions, SamplePlan, bead_law_options

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = """[optics]
pixel_size_um = 2.3
refractive_index = 1.299
[sample]
rho_bead_kg_m3 = 997
rho_fluid_kg_m3 = 1900
"""


def bead_with(tmp_path: Path, model: str) -> Path:
    bead = tmp_path / "B1"
    bead.mkdir(parents=True)
    (bead / "experiment.toml").write_text(SETTINGS + model)
    return bead


def test_model_table_of_experiment_toml(tmp_path):
    exp = load_experiment(bead_with(tmp_path, '[model]\nlaw = "gent"\nJm = 12\n'))
    assert exp.model.law == "gent" and exp.model.law_params == {"Jm": 12.0}
    assert load_experiment(bead_with(tmp_path / "b", "")).model.law is None


@pytest.mark.parametrize(
    ("model", "match"),
    [
        ('[model]\nlaw = "hooke"\n', "law must be one of"),
        ('[model]\nlaw = "mooney-rivlin"\nJm = 12\n', "Jm is a parameter of gent"),
        ("[model]\nc2 = 0.2\n", "c2 is a parameter of mooney-rivlin"),
        ('[model]\nlaw = "gent"\nJm = "x"\n', "Jm must be a number"),
        ("[model]\nshape = 1\n", "unknown key"),
    ],
)
def test_model_table_errors_name_the_file_and_key(tmp_path, model, match):
    with pytest.raises(ConfigError, match=match):
        load_experiment(bead_with(tmp_path, model))


def test_command_line_law_wins_over_the_settings(tmp_path):
    bead_dir = bead_with(tmp_path, '[model]\nlaw = "gent"\nJm = 12\n')
    plan = SamplePlan(
        name="B1", bead_dir=bead_dir, out_dir=tmp_path, experiment=load_experiment(bead_dir)
    )
    assert bead_law_options(plan, AnalyzeOptions()) == {"law": "gent", "law_params": {"Jm": 12.0}}
    cli = AnalyzeOptions(law="mooney-rivlin", law_params={"c2": 0.2})
    assert bead_law_options(plan, cli) == {"law": "mooney-rivlin", "law_params": {"c2": 0.2}}
    with pytest.raises(ConfigError, match="law: expected one of"):
        AnalyzeOptions(law="hooke")
    with pytest.raises(ConfigError, match="law_params: needs law"):
        AnalyzeOptions(law_params={"Jm": 3.0})


@pytest.mark.slow
def test_sdt_analyze_law_auto_writes_the_comparison(tmp_path):
    videos = tmp_path / "videos"
    shutil.copytree(ROOT / "sample_frames" / "B1", videos / "B1")
    out = tmp_path / "out"
    args = [str(videos), "--out", str(out), "--quiet", "--no-fem", "--overlays", "none"]
    assert analyze.main([*args, "--law", "auto"]) == 0
    fit = json.loads((out / "B1" / "fit.json").read_text())
    assert fit["law"] in ("neo-hookean", "mooney-rivlin", "gent")
    assert [e["law"] for e in fit["law_comparison"]] == ["neo-hookean", "mooney-rivlin", "gent"]
    assert "Elastic laws compared" in (out / "B1" / "report.html").read_text()
    assert fit["solver"]["law_table_provenance"]["gent"]["law"] == "gent"
