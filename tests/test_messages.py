"""The small messages of issue 21, each with the key (or the option) to change: imaging
mismatch, a relaxing drop, a drop's short texts, summary.csv's kind for settings that fail,
the paper method's threshold, an unmatched [videos] entry; and densities in g/cm³ end to end."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from sample_copies import copy_bead

from sdt_pipeline.cli.analyze import bead_line
from sdt_pipeline.cli.analyze import main as analyze
from sdt_pipeline.config import load_experiment
from sdt_pipeline.drop.fit import fit_drop
from sdt_pipeline.drop.recording import drop_frame_rows, finish_drop_recording
from sdt_pipeline.errors import FitError, RecordingError
from sdt_pipeline.fit import fit_series, omega_from_rpm
from sdt_pipeline.pipeline.sample import SampleOutcome
from sdt_pipeline.pipeline.status import plan_issues
from sdt_pipeline.recordings import iter_frames_ahead, scan_recordings
from sdt_pipeline.recordings.describe import describe_run


def analyze_drop_recording(recording, experiment):
    """A drop recording read and measured in one pass, as the runner does."""
    frames = iter_frames_ahead(recording.path, native=True)
    try:
        rows = list(
            drop_frame_rows(frames, experiment=experiment, rpm=recording.rpm, name=recording.name)
        )
    finally:
        frames.close()
    return finish_drop_recording(rows, recording, experiment)


def test_imaging_mismatch_names_the_key_and_the_value_to_write(tmp_path):
    edit = lambda t: t.replace('imaging = "brightfield"', 'imaging = "fluorescence"')  # noqa: E731
    folder = copy_bead(tmp_path / "D1", ("5000",), bead="D1", edit=edit)
    exp = load_experiment(folder)
    (recording,) = scan_recordings(folder, exp).recordings
    with pytest.raises(RecordingError) as info:
        analyze_drop_recording(recording, exp)
    assert 'not [optics] imaging = "fluorescence"; set [optics] imaging = "brightfield"' in str(
        info.value
    )


def test_a_relaxing_drop_says_why_without_a_path():
    table = pd.DataFrame(
        {
            "recording": ["a", "b", "c"],
            "rpm": [5000.0, 7000.0, 9000.0],
            "omega_rad_s": omega_from_rpm([5000.0, 7000.0, 9000.0]),
            "aspect_ratio": [2.0, 3.0, 4.0],
            "Gamma_mN_m": [1.6, 1.55, 1.52],
            "Gamma_err_mN_m": [0.01, 0.01, 0.01],
            "flags": ["not_equilibrated"] * 3,
        }
    )
    with pytest.raises(FitError) as info:
        fit_drop(table, delta_rho_kg_m3=268.0, refractive_index=1.333, pixel_size_um=4.6,
                 source="/some/where/measurements.csv")  # fmt: skip
    text = str(info.value)
    assert text.startswith("no speed with a Γ at equilibrium to combine (5000 rpm (a): not used")
    assert "/some/where" not in text and "record each speed until Γ is steady" in text


def test_paper_method_says_what_the_user_can_change():
    omega = omega_from_rpm(np.array([6000.0, 9000, 12000, 15000]))
    with pytest.raises(FitError) as info:
        fit_series(omega, [1.1, 1.3, 1.6, 2.0], R0_m=8e-4, delta_rho_kg_m3=903.0,
                   method="paper")  # fmt: skip
    text = str(info.value)
    assert "sdt-fit --min-d" in text and "sdt-analyze keeps the paper's range" in text
    assert "use its --method forward" in text


def test_an_unmatched_videos_entry_is_said_as_such(tmp_path):
    edit = lambda t: t + '"B1_9999rpm" = 9999\n'  # noqa: E731
    folder = copy_bead(tmp_path / "B1", ("6000",), edit=edit)
    scan = scan_recordings(folder, load_experiment(folder))
    assert not scan.left_out
    (entry,) = scan.unmatched
    assert entry.short == "[videos] 'B1_9999rpm' matches no recording"
    issues = plan_issues((), ((entry.message, entry.short),))
    row = {"G0_Pa": 6.0, "G0_err_Pa": 0.2, "Gamma_mN_m": 28.0, "Gamma_err_mN_m": 1.0}
    outcome = SampleOutcome("B1", "fitted", "", row, issues=tuple(issues))
    assert outcome.recordings_skipped == 0
    line = bead_line(outcome, tmp_path)
    assert "[videos] 'B1_9999rpm' matches no recording" in line and "skipped" not in line
    listing = "\n".join(describe_run(folder).lines())  # sdt-analyze --list
    assert "settings entry: " in listing and "left out" not in listing


def test_densities_in_g_cm3_fail_the_bead_and_the_drop_naming_the_key(tmp_path, capsys):
    """Bar trust2, densities: not fitted, the key and the value to write named; summary.csv's
    kind filled for a drop whose settings fail."""
    copy_bead(tmp_path / "in" / "B1", ("6000",),
              edit=lambda t: t.replace("= 997.0", "= 0.997"))  # fmt: skip
    copy_bead(tmp_path / "in" / "D1", ("5000",), bead="D1",
              edit=lambda t: t.replace("= 730.0", "= 0.73"))  # fmt: skip
    copy_bead(tmp_path / "in" / "D2", ("5000",), bead="D1")  # a good one: the run goes on
    code = analyze([str(tmp_path / "in"), "--out", str(tmp_path / "out"), "--no-fem"])
    assert code == 1
    summary = pd.read_csv(tmp_path / "out" / "summary.csv").set_index("bead")
    assert list(summary["status"])[:2] == ["failed", "failed"]
    assert summary.loc["B1", "kind"] == "bead" and summary.loc["D1", "kind"] == "drop"
    assert "rho_bead_kg_m3 = 0.997: g/cm³? 0.997 g/cm³ = 997 kg/m³" in summary.loc["B1", "message"]
    assert "rho_drop_kg_m3 = 0.73: g/cm³? 0.73 g/cm³ = 730 kg/m³" in summary.loc["D1", "message"]
    err = capsys.readouterr().err
    assert "write rho_bead_kg_m3 = 997" in err and "write rho_drop_kg_m3 = 730" in err


def test_listing_names_a_settings_file_that_does_not_load(tmp_path):
    """``--list`` names the settings file whose TOML is broken, not "settings: none"."""
    folder = copy_bead(tmp_path / "B1", ("6000",), edit=lambda t: t + "this is = = not toml\n")
    lines = describe_run(folder).lines()
    assert lines[0].endswith(f"(settings: {folder / 'experiment.toml'})")
    assert "not valid TOML" in lines[1]
