"""G0(t) at one fixed speed (issue 27 item 5): a gel whose modulus changes, rendered with known
truth per frame (sdt-synth --G0-final-Pa), fitted per time window by sdt-analyze --method
contour; the trend's slope and error. Larger renders (64 frames, linear, exponential, steady)
are measured in docs/contour.md."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from sdt_pipeline.fit.contour_windows import TREND_NSIGMA, trend_text, window_trend
from sdt_pipeline.synth.gel import GelSetting, truth_G0_of_window
from sdt_pipeline.synth.geometry import SynthInputError


def _table(t_s, G0, err, stat=None):
    n = len(t_s)
    return pd.DataFrame(
        {
            "window": range(n),
            "first_frame": np.arange(n) * 8,
            "last_frame": np.arange(n) * 8 + 7,
            "t_s": t_s,
            "n_frames": 8,
            "G0_Pa": G0,
            "G0_err_Pa": err,
            "G0_stat_err_Pa": err if stat is None else stat,
            "message": "",
        }
    )


def test_the_trend_finds_a_slope_and_no_false_one_on_a_steady_gel():
    rng = np.random.default_rng(1)
    t = np.arange(8) * 40.0  # s
    rising = _table(t, 8.0 + 0.5 * t / 60 + rng.normal(0, 0.05, 8), 0.05)
    trend = window_trend(rising)
    assert abs(trend["slope"] - 0.5) < 3 * trend["slope_err"] and trend["unit"] == "min"
    assert trend_text(trend).startswith("G0 rises by")
    # a steady gel: false trends at about the rate the threshold allows (3 σ: ~0.3 %)
    false = 0
    for _ in range(300):
        trend = window_trend(_table(t, 9.0 + rng.normal(0, 0.05, 8), 0.05))
        false += trend["sigma"] > TREND_NSIGMA
    assert false <= 4
    assert "no trend" in trend_text(window_trend(_table(t, np.full(8, 9.0) + 0.01, 0.05)))
    # statistical errors 10x too large: with 6 dof the windows' scatter sets the error
    big = window_trend(_table(t, 8.0 + 0.5 * t / 60 + rng.normal(0, 0.05, 8), 0.05, stat=0.5))
    assert big["from_scatter"] and big["slope_err"] < 0.05
    assert window_trend(_table(t[:2], [1.0, 2.0], 0.1)) == {}


def test_gel_setting_curves_and_bad_input():
    lin = GelSetting(8.0, 10.0)
    assert np.allclose(lin.G0_at([0, 50, 100], 100.0), [8, 9, 10])
    exp = GelSetting(6.0, 11.0, "exponential", tau_s=100.0)
    assert np.isclose(exp.G0_at([100.0], 300.0)[0], 11 - 5 / np.e)
    with pytest.raises(SynthInputError, match="tau_s"):
        GelSetting(6.0, 11.0, "exponential")
    with pytest.raises(SynthInputError, match="ramp"):
        GelSetting(6.0, 11.0, "cubic")


def test_a_setting_gel_through_sdt_analyze(tmp_path):
    from sdt_pipeline.api import Analysis
    from sdt_pipeline.cli.analyze import main as analyze
    from sdt_pipeline.cli.synth import main as synth

    video, out = tmp_path / "video", tmp_path / "out"
    args = "--G0-Pa 8 --G0-final-Pa 10 --Gamma-mN-m 30 --R0-um 800 --rpm 12000 --fps 0.2"
    args += " --frames 24 --binning 4 --format tiff --seed 3 --name G1"
    assert synth([str(video), *args.split()]) == 0
    truth = json.loads((video / "G1" / "truth.json").read_text())
    opts = "--no-fem --overlays none --figures png --quiet"  # one speed: contour by itself
    analyze([str(video), "--out", str(out), *opts.split()])
    res = json.loads((out / "G1" / "fit.json").read_text())
    # the one speed never settles (not_steady) and is fitted all the same, saying so
    assert res["status"] == "fitted_with_warnings"
    assert any("G0(t)" in w["text"] for w in res["sample_warnings"])
    table = pd.read_csv(out / "G1" / "contour_windows.csv")
    assert len(table) == 3 and table["message"].isna().all()
    for row in table.itertuples():
        G0 = truth_G0_of_window(truth, row.first_frame, row.last_frame)
        assert abs(row.G0_Pa - G0) < 3 * row.G0_err_Pa and row.G0_err_Pa / G0 < 0.06
        assert abs(row.Gamma_mN_m - 30.0) < 3 * row.Gamma_err_mN_m
    rate = truth["gel"]["mean_rate_Pa_min"]  # 2 Pa over 115 s
    trend = window_trend(table)
    assert trend["slope"] > 0 and trend["sigma"] > TREND_NSIGMA
    assert abs(trend["slope"] - rate) < 3 * trend["slope_err"]
    gamma = window_trend(table, "Gamma_mN_m")
    assert gamma["sigma"] < TREND_NSIGMA
    page = (out / "G1" / "report.html").read_text()
    assert "G0 and Γ against time" in page and "G0 rises by" in page
    assert (out / "G1" / "figures" / "G0_time.png").is_file()
    sample = Analysis.load(out)["G1"]
    assert len(sample.windows) == 3 and sample.plot_G0_time() is not None


@pytest.mark.slow  # ~40 s; the windows' fit itself is the test above's
def test_a_setting_gel_in_a_run_windows_on_the_logs_clock(tmp_path):
    from sdt_pipeline.cli.analyze import main as analyze
    from sdt_pipeline.cli.synth import main as synth

    video, out = tmp_path / "video", tmp_path / "out"
    args = "--G0-Pa 8 --G0-final-Pa 10 --Gamma-mN-m 30 --R0-um 800 --rpm 12000 --fps 0.2"
    args += " --frames 24 --binning 4 --format tiff --seed 21 --name GR --gel-log"
    assert synth([str(video), *args.split(), "--run-start-s", "30"]) == 0
    truth = json.loads((video / "GR" / "truth.json").read_text())
    analyze([str(video), "--out", str(out), "--method", "contour", "--no-fem", "--quiet"])
    # the run's one segment never settles (a setting gel): fitted all the same, saying so
    res = json.loads((out / "GR" / "fit.json").read_text())
    assert res["status"] == "fitted_with_warnings"
    assert any("G0(t)" in w["text"] for w in res["sample_warnings"])
    table = pd.read_csv(out / "GR" / "contour_windows.csv")
    assert np.allclose(table["t_s"], [47.5, 87.5, 127.5])  # 30 s + mean frame / fps
    for row in table.itertuples():
        G0 = truth_G0_of_window(truth, row.first_frame, row.last_frame)
        assert abs(row.G0_Pa - G0) < 3 * row.G0_total_err_Pa
    trend = window_trend(table)
    assert trend["sigma"] > TREND_NSIGMA
    assert abs(trend["slope"] - truth["gel"]["mean_rate_Pa_min"]) < 3 * trend["slope_err"]


def test_a_fast_setting_gel_neither_frees_an_absurd_edge_offset_nor_passes_it_on(tmp_path):
    """An exponential gel (6 -> 11 Pa, tau 60 s): the whole recording's changing shape once
    freed a 29 px "edge offset" (AIC gain 14) that every window inherited: Γ 13-24 for 25 and
    the bead's Γ 7 ± 3 mN/m. Then the offsets were refused; now the edge profiles'
    calibration (0 px on sdt-synth's edge, ± 0.1) holds the free fit's common offset there, it
    gains nothing and the offsets are held; the windows right, the bead's values widened by
    the windows' spread."""
    from sdt_pipeline.cli.analyze import main as analyze
    from sdt_pipeline.cli.synth import main as synth

    video, out = tmp_path / "video", tmp_path / "out"
    args = "--G0-Pa 6 --G0-final-Pa 11 --G0-ramp exponential --G0-tau-s 60 --Gamma-mN-m 25"
    args += " --R0-um 850 --rpm 11000 --fps 0.25 --frames 24 --binning 4 --format tiff"
    assert synth([str(video), *args.split(), "--seed", "42", "--name", "G5"]) == 0
    truth = json.loads((video / "G5" / "truth.json").read_text())
    analyze([str(video), "--out", str(out), "--no-fem", "--overlays", "none", "--quiet"])
    res = json.loads((out / "G5" / "fit.json").read_text())
    offsets = res["contour"]["edge_offsets"]
    assert not offsets["fitted"] and abs(offsets["calibrated_px"]) < 0.1
    assert offsets["refused"] or abs(offsets["common_px"]) < 0.5  # no absurd offset
    assert abs(res["Gamma_mN_m"] - 25.0) < 2 * res["Gamma_err_mN_m"]
    mean_G0 = truth_G0_of_window(truth, 0, 23)
    assert abs(res["G0_Pa"] - mean_G0) < 2 * res["G0_err_Pa"]
    assert any("shape changes over the recording" in w for w in res["warnings"])
    table = pd.read_csv(out / "G5" / "contour_windows.csv")
    assert len(table) == 3 and table["message"].isna().all()
    for row in table.itertuples():
        G0 = truth_G0_of_window(truth, row.first_frame, row.last_frame)
        assert abs(row.G0_Pa - G0) < 2 * row.G0_err_Pa
        assert abs(row.Gamma_mN_m - 25.0) < 2 * row.Gamma_err_mN_m


def test_a_fast_setting_gel_in_a_run_converges_and_says_what_it_wrote(tmp_path):
    """The same kind of gel with the instrument's log: the whole recording's fit with free
    edge offsets ran away (52 px) and failed the bead ("did not converge"), its message
    still naming the windows' file it never wrote."""
    from sdt_pipeline.cli.analyze import main as analyze
    from sdt_pipeline.cli.synth import main as synth

    video, out = tmp_path / "video", tmp_path / "out"
    args = "--G0-Pa 6 --G0-final-Pa 11 --G0-ramp exponential --G0-tau-s 60 --Gamma-mN-m 25"
    args += " --R0-um 850 --rpm 11000 --fps 0.25 --frames 24 --binning 4 --format tiff"
    args += " --gel-log --run-start-s 30 --seed 41 --name G2"
    assert synth([str(video), *args.split()]) == 0
    truth = json.loads((video / "G2" / "truth.json").read_text())
    analyze([str(video), "--out", str(out), "--no-fem", "--overlays", "none", "--quiet"])
    res = json.loads((out / "G2" / "fit.json").read_text())
    assert res["status"] == "fitted_with_warnings"
    table = pd.read_csv(out / "G2" / "contour_windows.csv")
    # the windows' file is named where it is written, not before the fit (which may fail)
    assert any("contour_windows.csv" in f["message"] for f in res["findings"])
    steady = [w["text"] for w in res["sample_warnings"] if "not steady" in w["text"]]
    assert steady and not any("contour_windows.csv" in w for w in steady)
    for row in table.itertuples():
        G0 = truth_G0_of_window(truth, row.first_frame, row.last_frame)
        assert abs(row.G0_Pa - G0) < 2 * row.G0_err_Pa
        assert abs(row.Gamma_mN_m - 25.0) < 2 * row.Gamma_err_mN_m
