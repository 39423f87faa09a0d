"""`sdt-model` sub-commands: JSON output, errors as one line with exit code 2."""

from __future__ import annotations

import json

import pytest

import solver
from sdt_pipeline.cli.model import main


def run_json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_biaxial_json(capsys):
    out = run_json(capsys, ["biaxial", "--beta", "1", "--alpha", "10,5", "--format", "json"])
    assert out["beta"] == 1.0 and out["law"] == "neo-hookean" and out["mesh"] == "biaxial"
    assert out["alpha"] == [10.0, 5.0]
    expected = solver.biaxial_aspect_ratio([10.0, 5.0], 1.0)
    assert out["aspect_ratio"] == pytest.approx(expected.tolist(), rel=1e-12)
    assert "contours_rz" not in out


def test_biaxial_contours(capsys):
    out = run_json(capsys, ["biaxial", "--beta", "0", "--alpha", "3", "--contours"])
    (contour,) = out["contours_rz"]
    assert contour[0][0] == 0.0 and contour[-1][1] == 0.0


@pytest.mark.fem
def test_sweep_json(capsys):
    argv = ["sweep", "--beta", "1", "--alpha", "20,5", "--mesh", "coarse", "--format", "json"]
    out = run_json(capsys, [*argv, "--contours"])
    assert out["mesh"] == "coarse" and out["law"] == "neo-hookean"
    assert out["alpha"] == [20.0, 5.0]
    states = solver.sweep(1.0, [20.0, 5.0], mesh="coarse")
    assert out["aspect_ratio"] == pytest.approx([s.aspect_ratio for s in states], rel=1e-9)
    assert len(out["contours_rz"]) == 2
    assert out["negative_modes"] == [0, 0]


@pytest.mark.fem
def test_sweep_law_params(capsys):
    argv = ["sweep", "--beta", "1", "--alpha", "5", "--mesh", "coarse", "--law", "gent"]
    out = run_json(capsys, [*argv, "--law-param", "Jm=20"])
    assert out["law"] == "gent" and out["law_params"] == {"Jm": 20.0}


@pytest.mark.parametrize(
    "argv",
    [
        ["biaxial", "--beta", "-1", "--alpha", "5"],
        ["sweep", "--beta", "1", "--alpha", "5", "--law", "gent", "--law-param", "c2=0.1"],
    ],
)
def test_bad_input_is_one_line_exit_2(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sdt-model: error:") and "\n" not in err


def test_ab_and_table_info(capsys, tmp_path):
    out = run_json(capsys, ["ab", "--format", "json", "--out", str(tmp_path / "ab.json")])
    assert len(out["a_fe"]) == len(out["beta"]) == len(out["b_fe"])
    assert json.loads((tmp_path / "ab.json").read_text())["b_fe"] == out["b_fe"]
    assert out["paper_K_a"][0] == 0.4422
    info = run_json(capsys, ["table", "--info"])
    assert info["law"] == "neo-hookean" and "git_revision" in info
