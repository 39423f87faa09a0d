"""A speed that disagrees with its neighbours is named with its likely cause (its rpm): frames
really at 11000 rpm named 12000, on a copy of the sample bead B1 (sdt_pipeline.speed_check)."""

from __future__ import annotations

import json
import shutil

import pytest
from sample_copies import copy_bead

from sdt_pipeline.cli import analyze

RPMS = ("6000", "7500", "9000", "10000", "11000", "13500")


def _analyse(tmp_path, frame_tables, *, rename: bool):
    bead = copy_bead(tmp_path / "v" / "B1", RPMS)
    if rename:  # the frames at 11000 rpm, named 12000
        shutil.move(bead / "B1_11000rpm", bead / "B1_12000rpm")
        text = (bead / "experiment.toml").read_text()
        text = text.replace('"B1_11000rpm" = 11000', '"B1_12000rpm" = 12000')
        (bead / "experiment.toml").write_text(text)
    out = frame_tables(tmp_path / "out", "B1")  # the sample's B1 frames, measured once
    assert analyze.main([str(tmp_path / "v"), "--out", str(out), "--quiet", "--no-fem"]) == 0
    return json.loads((out / "B1" / "fit.json").read_text())


def test_a_speed_named_with_the_wrong_rpm_is_named_with_the_rpm_that_fits(tmp_path, frame_tables):
    fit = _analyse(tmp_path, frame_tables, rename=True)  # B1_12000rpm's frames measured here
    assert fit["status"] == "fitted_with_warnings"
    (found,) = [w for w in fit["sample_warnings"] if w["kind"] == "check:speed_outlier"]
    assert found["severity"] == "warning"
    assert found["text"].startswith("B1_12000rpm (12000 rpm) disagrees with its neighbours")
    rpm = float(found["text"].split("gives this d at ≈ ")[1].split(" rpm")[0])
    assert rpm == pytest.approx(11000, rel=0.02)
    assert "[videos]" in found["text"]
    # one bad point is not a wrong law: no --law auto, no model-misfit systematic
    assert not any(
        w["kind"] in ("fit:law_inadequate", "fit:law_misfit") for w in fit["sample_warnings"]
    )


def test_no_speed_is_named_on_the_correct_sample(tmp_path, frame_tables):
    fit = _analyse(tmp_path, frame_tables, rename=False)
    assert fit["status"] == "fitted"
    assert not [w for w in fit["sample_warnings"] if w["kind"] == "check:speed_outlier"]
