"""Liquid drops end to end: the shipped drop D1 beside the beads in one video_dir (the full
sample run), and a small rendered drop whose tension relaxes (its first recording never
equilibrates)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pandas as pd
import pytest

from sdt_pipeline.cli import analyze, synth
from sdt_pipeline.drop.aggregate import DROP_RPM_COLUMNS
from sdt_pipeline.measure.aggregate import RPM_COLUMNS

SHIPPED_DROP = Path(__file__).resolve().parents[1] / "sample_frames" / "D1"
# The liquid drop's accuracy targets: Γ within 1 %, L/D within 0.3 % on rendered drops.
GAMMA_REL_TOL = 0.01
ASPECT_RATIO_REL_TOL = 0.003
FIT_KEYS = {
    "kind",
    "Gamma_mN_m",
    "Gamma_err_mN_m",
    "Gamma_stat_err_mN_m",
    "Gamma_sys_err_mN_m",
    "method",
    "warnings",
    "status",
    "points",
    "checks",
    "systematic",
}


@pytest.mark.skipif(not (SHIPPED_DROP / "truth.json").is_file(), reason="no sample_frames/D1")
def test_shipped_drop_beside_the_beads(full_run):
    code, out = full_run
    assert code == 0
    truth = json.loads((SHIPPED_DROP / "truth.json").read_text())
    summary = pd.read_csv(out / "summary.csv").set_index("bead")
    assert summary.loc["D1", "kind"] == "drop" and set(summary.loc[["B1", "B2"], "kind"]) == {
        "bead"
    }
    drop = summary.loc["D1"]
    assert drop["status"] == "fitted", drop["message"]
    assert pd.isna(drop["G0_Pa"]) and pd.isna(drop["beta"])
    assert summary.loc["B1", "G0_Pa"] > 0
    fit = json.loads((out / "D1" / "fit.json").read_text())
    assert set(fit) >= FIT_KEYS and fit["kind"] == "drop"
    assert abs(fit["Gamma_mN_m"] / truth["Gamma_mN_m"] - 1) < GAMMA_REL_TOL
    assert drop["Gamma_mN_m"] == pytest.approx(fit["Gamma_mN_m"])
    assert fit["Gamma_err_mN_m"] >= fit["Gamma_sys_err_mN_m"] > 0
    assert {c["name"]: c["status"] for c in fit["checks"]}["omega_trend"] == "ok"
    measurements = pd.read_csv(out / "D1" / "measurements.csv")
    assert list(measurements.columns) == DROP_RPM_COLUMNS
    assert DROP_RPM_COLUMNS[: len(RPM_COLUMNS)] == RPM_COLUMNS
    assert list(measurements["rpm"]) == truth["rpm"]
    for measured, true in zip(measurements["aspect_ratio"], truth["aspect_ratio"], strict=True):
        assert abs(measured / true - 1) < ASPECT_RATIO_REL_TOL
    frames = pd.read_csv(out / "D1" / "frames.csv")
    assert frames["time_s"].notna().all() and frames["Gamma_mN_m"].notna().all()
    page = (out / "D1" / "report.html").read_text()
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert len(images) == 3 + len(truth["recordings"])  # Γ(ω), L/D(ω), Γ(t), overlays
    assert "Checks" in page and "liquid drop D1" in page


def test_a_recording_that_never_equilibrates_is_left_out(tmp_path, capsys):
    """Γ relaxes from 1.8 to 1.5 mN/m (τ = 1 s) over back-to-back recordings: the first one
    never reaches a plateau, is flagged and left out; the others give Γ∞ (fluorescence)."""
    argv = [
        str(tmp_path / "v"), "--kind", "drop", "--Gamma-mN-m", "1.8", "--Gamma-final-mN-m",
        "1.5", "--relaxation-s", "1.0", "--radius-um", "400", "--rho-drop", "730",
        "--rho-fluid", "998", "--refractive-index", "1.333", "--rpm", "6000", "8000", "10000",
        "--frames", "8", "--fps", "2", "--binning", "4", "--frame-shape", "1950", "1400",
        "--seed", "2",
    ]  # fmt: skip
    assert synth.main(argv) == 0
    out = tmp_path / "out"
    assert analyze.main([str(tmp_path / "v"), "--out", str(out), "--quiet", "--no-fem"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("D1:"))
    assert "6000 rpm left out (not_equilibrated)" in line and "liquid drop" in line
    measurements = pd.read_csv(out / "D1" / "measurements.csv", keep_default_na=False)
    assert "not_equilibrated" in measurements.loc[0, "flags"]
    assert not any("not_equilibrated" in f for f in measurements["flags"][1:])
    frames = pd.read_csv(out / "D1" / "frames.csv")
    first = frames[frames["recording"] == "D1_6000rpm"]
    assert not first["equilibrated"].any() and frames["time_s"].iloc[-1] == pytest.approx(11.5)
    fit = json.loads((out / "D1" / "fit.json").read_text())
    assert fit["n_used"] == 2 and fit["status"] == "fitted_with_warnings"
    assert abs(fit["Gamma_mN_m"] / 1.5 - 1) < GAMMA_REL_TOL
    page = (out / "D1" / "report.html").read_text()
    assert "not equilibrated (left out)" in page and "never reached a plateau" in page
