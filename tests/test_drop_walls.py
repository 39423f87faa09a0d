"""A liquid drop's settings checked against its capillary walls like a bead's
(sdt_pipeline.checks.check_drop, sdt_pipeline.wall_check): copies of the shipped drop D1
(Γ 1.5 mN/m, walls in view, n 1.333, 4.6 µm/px) with a wrong pixel size or refractive index,
analysed end to end."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from sample_copies import SAMPLE, copy_bead, setting

from sdt_pipeline.cli import analyze

pytestmark = pytest.mark.skipif(not (SAMPLE / "D1").is_dir(), reason="no sample_frames/D1")
RPMS = ("5000", "9000")


def run(tmp_path, edit):
    """sdt-analyze on two speeds of D1 with its settings edited: (summary row, fit.json)."""
    copy_bead(tmp_path / "v" / "D1", RPMS, edit=edit, bead="D1")
    out = tmp_path / "out"
    assert analyze.main([str(tmp_path / "v"), "--out", str(out), "--quiet", "--no-fem"]) in (0, 1)
    row = pd.read_csv(out / "summary.csv").set_index("bead").loc["D1"]
    fit = out / "D1" / "fit.json"
    return row, (json.loads(fit.read_text()) if fit.is_file() else None)


def test_pixel_size_ten_percent_large_fails_on_the_walls(tmp_path):
    row, _ = run(tmp_path, setting(r"^pixel_size_um = .*$", "pixel_size_um = 5.06"))
    assert row["status"] == "failed"
    assert "capillary walls are 941" in row["message"] and "pixel_size_um = 4.6" in row["message"]


def test_refractive_index_of_air_fails_naming_the_index_that_fits(tmp_path):
    row, _ = run(tmp_path, setting(r"^refractive_index = .*$", "refractive_index = 1.0"))
    assert row["status"] == "failed"
    assert "refractive_index = 1.333" in row["message"]


def test_pixel_size_three_percent_off_warns_and_the_walls_weigh_on_n(tmp_path):
    row, fit = run(tmp_path, setting(r"^pixel_size_um = .*$", "pixel_size_um = 4.74"))
    assert row["status"] == "fitted_with_warnings"
    walls = [w for w in fit["sample_warnings"] if w["kind"] == "check:walls"]
    assert walls and walls[0]["severity"] == "warning" and "pixel_size_um = 4.6" in walls[0]["text"]
    index = {c["name"]: c for c in fit["checks"]}["refractive_index"]
    assert index["status"] == "warning" and "walls disagree" in index["text"]


def test_correct_settings_walls_confirm_the_index(tmp_path):
    row, fit = run(tmp_path, None)
    assert row["status"] == "fitted", row["message"]
    assert not [w for w in fit["sample_warnings"] if "pixel size not checked" in w["text"]]
    checks = {c["name"]: c for c in fit["checks"]}
    assert checks["refractive_index"]["status"] == "ok"
    assert "Confirmed by the walls" in checks["refractive_index"]["text"]
    assert (
        checks["pixel_size"]["status"] == "ok" and "walls confirm" in checks["pixel_size"]["text"]
    )


def test_without_the_diameter_the_unchecked_pixel_size_is_said(tmp_path):
    # pixel_size_um 10 % large and no capillary_diameter_mm: Γ comes out 1.33× too large with
    # nothing in the images to tell; the result says that the pixel size went unchecked
    def edit(text):
        text = setting(r"^capillary_diameter_mm = .*$", "")(text)
        return setting(r"^pixel_size_um = .*$", "pixel_size_um = 5.06")(text)

    row, fit = run(tmp_path, edit)
    assert row["status"] == "fitted", row["message"]
    (note,) = [w for w in fit["sample_warnings"] if "pixel size not checked" in w["text"]]
    assert note["severity"] == "info" and "give [sample] capillary_diameter_mm" in note["text"]
