"""The bead's poles at coarse pixels: the tips' edge profiles found, and a frame whose edge
points miss a pole flagged (``poles_missing``) and its speed left out, saying why."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
from PIL import Image

from sdt_pipeline import flags
from sdt_pipeline.config import Optics
from sdt_pipeline.image.poles import POLE_GAP_DEG, pole_gaps_deg, poles_missing
from sdt_pipeline.measure.frame import frame_edges, measure_frame
from sdt_pipeline.pipeline import bead as bead_module
from sdt_pipeline.pipeline.status import speed_issues


def test_a_binning_8_bead_has_its_poles_and_its_d(tmp_path):
    """sdt-synth at binning 8 (18.4 um pixels, the bead ~90 px long at d = 3): the profiles
    along the axis took half the bead's length as the edge model's thickness scale; the model
    misfit the caps, their ~50 profiles were dropped as outliers in residual and d came out
    8 % short (2.78 for 3.02, -67 sigma). Now every profile is kept and d is within 0.2 %."""
    from sdt_pipeline.cli.synth import main as synth

    args = "--name C2 --G0-Pa 10 --Gamma-mN-m 30 --R0-um 800 --rpm 12000 --frames 2"
    extra = ["--transient", "0", "--source", "table", "--seed", "21", "--binning", "8"]
    assert synth([str(tmp_path), *args.split(), *extra]) == 0
    truth = json.loads((tmp_path / "C2" / "truth.json").read_text())
    image = np.asarray(Image.open(tmp_path / "C2" / "C2_12000rpm" / "frame_0002.png"))
    optics = Optics(pixel_size_um=18.4, refractive_index=1.299, axis="horizontal")
    row = measure_frame(image, optics=optics)
    assert row["n_edge_points"] >= 150
    assert not row["poles_missing"]
    assert abs(row["aspect_ratio"] / truth["aspect_ratio"][0] - 1) < 2e-3
    # the frame's points with one cap's taken away: flagged
    fit = frame_edges(image, optics=optics, fit=True)
    cos_z = fit.normal_rc @ np.array([0.0, 1.0])
    assert poles_missing(fit.normal_rc[cos_z < np.cos(np.radians(20))], 0.0)


def test_pole_gaps_on_an_outline_with_and_without_its_caps():
    angle = np.linspace(0, 2 * np.pi, 160, endpoint=False)  # normal directions
    normal = np.column_stack([np.sin(angle), np.cos(angle)])  # (row, col); axis along col
    assert max(pole_gaps_deg(normal, 0.0)) < 3.0
    assert not poles_missing(normal, 0.0)
    off_axis = np.degrees(np.abs(np.arctan2(normal[:, 0], np.abs(normal[:, 1])))) > 30
    gaps = pole_gaps_deg(normal[off_axis], 0.0)
    assert min(gaps) > 29.0 and poles_missing(normal[off_axis], 0.0)
    # one pole lost is enough; the other axis direction (a vertical bead) too
    one_cap = off_axis | (normal[:, 1] > 0)
    assert poles_missing(normal[one_cap], 0.0)
    assert poles_missing(normal, np.pi / 2) is False
    assert pole_gaps_deg(np.empty((0, 2)), 0.0) == (180.0, 180.0)
    assert POLE_GAP_DEG < 35.0  # well inside a cap (shape.CAP_HALF_ANGLE_DEG)


def test_a_speed_of_frames_without_poles_is_left_out_naming_the_cause():
    assert "poles_missing" in flags.EXCLUDED_FLAGS
    assert "poles_missing" in flags.CARRIED_FRAME_FLAGS
    assert "poles_missing" in flags.R0_EXCLUDED_FLAGS
    fitted, issue = speed_issues("12000 rpm", 12000.0, "poles_missing", measured=True)
    assert fitted is False and "bin less or magnify more" in issue.text
    measurements = pd.DataFrame(
        {
            "recording": ["a", "b", "c"],
            "rpm": [6000.0, 9000.0, 12000.0],
            "aspect_ratio": [1.5, 2.0, 2.5],
            "flags": ["poles_missing"] * 3,
        }
    )
    to_fit, issues = bead_module.speeds_to_fit(measurements)
    why = bead_module._too_few_speeds(to_fit, measurements, issues)
    assert why.startswith("0 of 3 speed(s) can be fitted")
    assert "12000 rpm left out (poles_missing): the bead's poles were not found" in why
    assert "bin less or magnify more" in why
