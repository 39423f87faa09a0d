"""`sdt-synth`: writes a readable bead folder, explicit shapes, one-line errors."""

from __future__ import annotations

import json

import numpy as np

from sdt_pipeline.cli.synth import main
from sdt_pipeline.config import load_experiment
from sdt_pipeline.recordings import find_recordings
from sdt_pipeline.synth import spheroid_contour_rz

SMALL = ["--pixel-size-um", "10", "--frame-shape", "120", "400", "--capillary-diameter-um", "1200"]


def test_synth_writes_recordings_toml_and_truth(tmp_path, capsys):
    argv = [
        str(tmp_path), "--name", "Q", "--G0-Pa", "10", "--Gamma-mN-m", "30", "--R0-um", "150",
        "--rpm", "6000", "12000", "--frames", "3", "--transient", "1", "--source", "biaxial",
        "--format", "tiff", "--seed", "4", "--no-R0", *SMALL,
    ]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "Q_6000rpm.tif" in out and "biaxial" in out
    bead = tmp_path / "Q"
    truth = json.loads((bead / "truth.json").read_text())
    assert truth["Gamma_N_m"] == 0.03 and truth["seed"] == 4 and truth["R0_written"] is False
    exp = load_experiment(bead)
    assert exp.sample.R0_um is None
    assert [r.rpm for r in find_recordings(bead, exp)] == [6000.0, 12000.0]


def test_synth_from_explicit_shapes(tmp_path):
    shapes = tmp_path / "shapes.npz"
    contours = np.stack([spheroid_contour_rz(120.0, 200.0), spheroid_contour_rz(100.0, 288.0)])
    np.savez(shapes, rpm=np.array([5000.0, 8000.0]), contours_rz_um=contours)
    argv = [str(tmp_path / "v"), "--shapes", str(shapes), "--frames", "1", "--transient", "0"]
    assert main([*argv, *SMALL]) == 0
    truth = json.loads((tmp_path / "v" / "B1" / "truth.json").read_text())
    assert truth["shape_source"] == "explicit"
    assert [round(r["aspect_ratio"], 6) for r in truth["recordings"]] == [
        round(200 / 120, 6),
        2.88,
    ]


def test_synth_errors_are_one_line(tmp_path, capsys):
    assert main([str(tmp_path), "--G0-Pa", "10", *SMALL]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--Gamma-mN-m" in err[0] and "--rpm" in err[0]
    argv = [str(tmp_path), "--G0-Pa", "10", "--Gamma-mN-m", "30", "--R0-um", "3000", "--rpm",
            "6000", "--source", "biaxial", *SMALL]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not fit" in err[0]
    assert main([str(tmp_path), "--shapes", str(tmp_path / "none.npz"), *SMALL]) == 2
    assert "none.npz" in capsys.readouterr().err


def test_synth_refuses_a_used_bead_folder_unless_overwrite(tmp_path, capsys):
    argv = [str(tmp_path), "--G0-Pa", "10", "--Gamma-mN-m", "30", "--R0-um", "150", "--rpm",
            "6000", "--frames", "1", "--transient", "0", "--source", "biaxial", *SMALL]  # fmt: skip
    assert main(argv) == 0
    assert main(argv) == 2
    assert "not empty (sdt-synth --overwrite" in capsys.readouterr().err
    assert main([*argv, "--overwrite"]) == 0
