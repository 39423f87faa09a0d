"""Consistency checks of the settings against the images (sdt_pipeline.checks): the mistakes
labs make, on copies of sample_frames (B1: G0 6 Pa, Γ 28 mN/m, R0 800 µm), each caught with the
keys named and the two values; and no false alarm on correct data (the shipped sample, a noisy
render)."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pandas as pd
import pytest
from sample_copies import ALL_RPMS, SAMPLE, analyse, copy_bead, setting

from sdt_pipeline.checks import (
    CHECKS,
    Finding,
    check_bead,
    check_long_axis,
    check_rising,
    check_walls,
    frame_losses,
)
from sdt_pipeline.config import load_experiment
from sdt_pipeline.synth import RenderSettings, synthesize_bead

CONFIG = load_experiment(SAMPLE / "B1")


def findings_of(tmp_path, *edits, bead="B1", rpms=None):
    """check_bead on a copy of a sample bead with its settings edited."""

    def edit(text):
        for e in edits:
            text = e(text)
        return text

    kw = {} if rpms is None else {"rpms": rpms}
    frames, rpm, exp, r0 = analyse(copy_bead(tmp_path / bead, edit=edit, bead=bead, **kw))
    return check_bead(frames, rpm, exp, r0)


def only(findings, check, severity):
    assert [(f.kind, f.severity) for f in findings] == [(check, severity)], findings
    return findings[0]


@pytest.mark.parametrize("bead", ["B1", "B2"])
def test_no_false_alarm_on_the_shipped_sample(tmp_path, bead):
    assert findings_of(tmp_path, bead=bead, rpms=ALL_RPMS) == []


def test_no_false_alarm_on_a_noisy_correct_render(tmp_path):
    settings = dataclasses.replace(
        RenderSettings(),
        pixel_size_um=4.6,
        frame_shape=(975, 1300),
        full_well_e=2000.0,
        read_noise_e=15.0,
    )
    bead = synthesize_bead(
        tmp_path,
        rpm=[6000, 10000, 15000],
        G0_Pa=8,
        Gamma_N_m=0.030,
        R0_um=750,
        source="table",
        n_frames=7,
        n_transient=2,
        seed=5,
        tilt_deg=0.7,
        jitter_px=0.6,
        settings=settings,
    )
    frames, rpm, exp, r0 = analyse(bead.bead_dir)
    assert check_bead(frames, rpm, exp, r0) == []


def small_frame_bead(tmp_path, rows, wall_fraction=None):
    """A single-speed bead (R0 400 µm) in a ``rows`` × 700 frame of a sensor quiet to about a
    grey level, in a 1.3 mm capillary (walls 367.1 px apart): (frames, rpm, experiment, r0)."""
    if wall_fraction is None:
        wall_fraction = RenderSettings().wall_fraction
    settings = dataclasses.replace(
        RenderSettings(),
        pixel_size_um=4.6,
        frame_shape=(rows, 700),
        capillary_diameter_um=1300.0,
        wall_fraction=wall_fraction,
    )
    bead = synthesize_bead(
        tmp_path,
        rpm=[12000],
        G0_Pa=10,
        Gamma_N_m=0.030,
        R0_um=400,
        source="table",
        n_frames=5,
        n_transient=0,
        seed=3,
        settings=settings,
    )
    return analyse(bead.bead_dir)


@pytest.mark.parametrize("wall_fraction", [0.0, RenderSettings().wall_fraction])
def test_no_wall_alarm_when_the_walls_are_out_of_the_frame(tmp_path, wall_fraction):
    # 300 rows, the walls outside them (drawn or not): the strip means were rounded to whole
    # grey levels, and those steps passed for wall lines 248 px apart in every frame (a false
    # "one of them is wrong")
    frames, rpm, exp, r0 = small_frame_bead(tmp_path, 300, wall_fraction)
    assert frames["no_axis"].all() and frames["wall_lines_separation_px"].isna().all()
    assert check_walls(frames, exp) == []
    assert [f for f in check_bead(frames, rpm, exp, r0) if f.kind == "walls"] == []


def test_walls_in_a_small_frame_are_seen_and_check_the_pixel_size(tmp_path):
    frames, _, exp, _ = small_frame_bead(tmp_path, 500)
    expected = exp.optics.refractive_index * 1300.0 / 4.6
    assert np.abs(frames["wall_separation_px"] / expected - 1).max() < 1e-3
    assert check_walls(frames, exp) == []
    wrong = dataclasses.replace(exp, optics=dataclasses.replace(exp.optics, pixel_size_um=5.06))
    (f,) = check_walls(frames, wrong)
    assert f.severity == "failure" and "pixel_size_um = 4.6" in f.message


def test_radius_typed_as_the_diameter_fails(tmp_path):
    f = only(findings_of(tmp_path, setting(r"^R0_um = .*$", "R0_um = 1600.0")), "R0", "failure")
    assert "[sample] R0_um = 1600 µm but the bead's volume gives R0 = 800.0 µm" in f.message
    assert "diameter" in f.message and "\n" not in f.message
    assert f.keys == ("sample.R0_um", "optics.pixel_size_um", "optics.refractive_index")


def test_R0_off_by_a_few_percent_warns_and_ten_times_fails(tmp_path):
    f = only(
        findings_of(tmp_path / "a", setting(r"^R0_um = .*$", "R0_um = 840.0")), "R0", "warning"
    )
    assert "R0_um = 840 µm" in f.message and "1.05×" in f.message
    only(findings_of(tmp_path / "b", setting(r"^R0_um = .*$", "R0_um = 8000.0")), "R0", "failure")
    # within its stated error: nothing to say
    edits = (
        setting(r"^R0_um = .*$", "R0_um = 840.0"),
        setting(r"^R0_err_um = .*$", "R0_err_um = 20"),
    )
    assert findings_of(tmp_path / "c", *edits) == []


def test_pixel_size_ten_times_too_large_fails_on_the_walls(tmp_path):
    f = only(
        findings_of(tmp_path, setting(r"^pixel_size_um = .*$", "pixel_size_um = 46.0")),
        "walls",
        "failure",
    )
    assert "walls are 917.8 px apart" in f.message and "= 91.8 px (10×)" in f.message
    assert "pixel_size_um = 4.6" in f.message  # the value that fits the walls
    assert "optics.pixel_size_um" in f.keys


def test_pixel_size_ten_times_too_large_without_walls_to_compare(tmp_path):
    findings = findings_of(
        tmp_path,
        setting(r"^pixel_size_um = .*$", "pixel_size_um = 46.0"),
        setting(r"^capillary_diameter_mm = .*$", ""),
        bead="B2",
    )
    assert [(f.kind, f.severity) for f in findings] == [
        ("bead_size", "failure"),
        ("walls", "warning"),
    ]
    assert "radius from the images is 1e+04 µm" in findings[0].message
    assert "inner diameter of 32.5 mm" in findings[1].message


def test_refractive_index_of_air_is_caught_by_the_walls(tmp_path):
    f = only(
        findings_of(tmp_path, setting(r"^refractive_index = .*$", "refractive_index = 1.0")),
        "walls",
        "failure",
    )
    assert "= 706.5 px (1.299×)" in f.message and "refractive_index = 1.299" in f.message


def test_refractive_index_of_air_without_walls_is_caught_by_R0(tmp_path):
    f = only(
        findings_of(
            tmp_path,
            setting(r"^refractive_index = .*$", "refractive_index = 1.0"),
            setting(r"^capillary_diameter_mm = .*$", ""),
        ),
        "R0",
        "failure",
    )
    assert "R0 = 952.4 µm" in f.message and "refractive_index = 1" in f.message


def test_refractive_index_of_air_without_walls_nor_R0_cannot_be_told(tmp_path):
    # The documented limit: d stays > 1 at 6000 rpm (1.84 / 1.299 = 1.41), the walls give a
    # plausible bore (4.2 mm), and nothing else measures n.
    findings = findings_of(
        tmp_path,
        setting(r"^refractive_index = .*$", "refractive_index = 1.0"),
        setting(r"^capillary_diameter_mm = .*$", ""),
        bead="B2",
    )
    assert findings == []


def test_axis_across_the_bead_fails_naming_the_axis(tmp_path):
    f = only(
        findings_of(tmp_path, setting(r"^axis = .*$", 'axis = "vertical"')), "long_axis", "failure"
    )
    assert f.keys == ("optics.axis",)
    assert "[optics] axis = 'vertical' runs across the sample" in f.message
    assert "set it to 'horizontal'" in f.message


def test_two_recordings_claiming_one_rpm(tmp_path):
    # a [videos] typo: 10000 rpm's recording said to be at 6000
    bead = copy_bead(tmp_path / "typo" / "B1")
    (bead / "B1_10000rpm").rename(bead / "B1_c")
    text = (bead / "experiment.toml").read_text()
    (bead / "experiment.toml").write_text(text.replace('"B1_10000rpm" = 10000', '"B1_c" = 6000'))
    findings = check_bead(*analyse(bead))
    f = only(findings, "duplicate_rpm", "failure")
    assert "2 recordings claim 6000 rpm: B1_6000rpm (from [videos]" in f.message
    assert 'B1_c (from [videos] "B1_c" in' in f.message and "one rpm is wrong" in f.message
    # a repeated measurement: the shapes agree
    bead = copy_bead(tmp_path / "repeat" / "B1")
    shutil.copytree(bead / "B1_6000rpm", bead / "B1_6000rpm_b")
    f = only(check_bead(*analyse(bead)), "duplicate_rpm", "warning")
    assert "B1_6000rpm_b (from its name)" in f.message and "repeated measurements" in f.message


def test_a_speed_breaking_the_rise_of_d_warns_naming_both(tmp_path):
    bead = copy_bead(tmp_path / "B1")
    (bead / "B1_10000rpm").rename(bead / "B1_c")
    text = (bead / "experiment.toml").read_text()
    (bead / "experiment.toml").write_text(text.replace('"B1_10000rpm" = 10000', '"B1_c" = 16000'))
    f = only(check_bead(*analyse(bead)), "rising", "warning")
    assert f.message.startswith("B1_c (16000 rpm) is less elongated than B1_15000rpm (15000 rpm)")
    assert '[videos] "B1_c"' in f.message


# Table-level cases --------------------------------------------------------------------------


def rpm_table(d, rpm=(6000, 9000, 12000), err=1e-3):
    rows = [
        {
            "recording": f"R{r}",
            "rpm": float(r),
            "omega_rad_s": 2 * np.pi * r / 60,
            "aspect_ratio": v,
            "aspect_ratio_err": err,
            "R0_um": 800.0,
            "R0_err_um": 0.01,
            "d_min_um": 1000.0,
            "flags": "",
        }
        for r, v in zip(rpm, d, strict=True)
    ]
    return pd.DataFrame(rows)


def test_aspect_ratio_below_one_while_rising_points_at_the_refractive_index():
    (f,) = check_long_axis(rpm_table([0.93, 1.2, 1.6]), CONFIG)
    assert f.severity == "failure" and f.keys == ("optics.refractive_index", "optics.axis")
    assert "aspect ratio 0.93 < 1 at R6000 (6000 rpm)" in f.message
    assert "at least 1.4" in f.message  # 1.299 / 0.93
    (f,) = check_long_axis(rpm_table([0.996, 1.2, 1.6], err=1e-4), CONFIG)
    assert f.severity == "warning"
    assert check_long_axis(rpm_table([0.9995, 1.2, 1.6], err=1e-4), CONFIG) == []


def test_rising_ignores_excluded_speeds_and_errors():
    table = rpm_table([1.5, 1.49, 2.0], err=0.01)
    assert check_rising(table, CONFIG) == []  # within the errors
    table = rpm_table([1.5, 1.3, 2.0], err=0.001)
    assert [f.kind for f in check_rising(table, CONFIG)] == ["rising"]
    table.loc[1, "flags"] = "not_steady"
    assert check_rising(table, CONFIG) == []


def wall_frames(separation_px):
    return pd.DataFrame(
        {
            "frame": np.arange(6),
            "wall_lines_separation_px": [separation_px] * 5 + [np.nan],
            "wall_separation_px": [separation_px] * 6,
            "unreadable": False,
            "missing": False,
        }
    )


def test_walls_warn_a_few_percent_off_and_say_nothing_when_unseen():
    expected = 1.299 * 3250 / 4.6
    assert check_walls(wall_frames(expected * 1.01), CONFIG) == []
    (f,) = check_walls(wall_frames(expected * 1.04), CONFIG)
    assert f.severity == "warning" and "(1.04×)" in f.message
    assert "not used" not in f.message
    assert check_walls(wall_frames(np.nan), CONFIG) == []


def test_frames_lost_name_the_file():
    frames = pd.DataFrame(
        {
            "recording": ["A"] * 3 + ["B"] * 3,
            "unreadable": [False, True, False, False, False, False],
            "missing": [False, False, False, False, True, True],
            "read_error": ["", "x/frame_2.png: cannot be read", "", "", "B.avi: truncated", ""],
        }
    )
    a, b = frame_losses(frames)
    assert a == "A: 1 frame(s) dropped (x/frame_2.png: cannot be read); the other frames are used"
    assert b.startswith("B: truncated: 2 of the 3 frames its header announces are missing")


def test_every_check_is_documented():
    import sdt_pipeline.checks as checks

    for name in CHECKS:
        assert f"``{name}``" in checks.__doc__
    assert Finding("x", "warning", "m").keys == ()
