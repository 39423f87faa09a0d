"""Synthetic liquid drops: the settings, the backlit renderer's geometry, a drop's folder with
experiment.toml and truth.json, Γ(t), and sdt-synth --kind drop."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from sdt_pipeline.cli.synth import main as synth_main
from sdt_pipeline.config import load_experiment
from sdt_pipeline.drop.frame import measure_drop_frame
from sdt_pipeline.physics import omega_from_rpm
from sdt_pipeline.recordings import find_recordings, read_frames
from sdt_pipeline.synth import (
    BrightfieldLook,
    DropSample,
    RenderSettings,
    SynthCamera,
    SynthInputError,
    drop_contour_rz_um,
    render_brightfield_frame,
    render_drop_frame,
    synthesize_drop,
)
from solver.drop_model import DropModel

N = 1.299
SMALL = RenderSettings(
    frame_shape=(240, 400), capillary_diameter_um=450.0, n_dust=0, glow_fraction=0.02
)
SAMPLE = DropSample(Gamma_N_m=2.0e-5, radius_um=90.0, rho_drop_kg_m3=800.0, rho_fluid_kg_m3=1000.0)


def test_sample_checks_and_the_time_law():
    with pytest.raises(SynthInputError, match="lighter"):
        DropSample(Gamma_N_m=1e-3, radius_um=100, rho_drop_kg_m3=1000, rho_fluid_kg_m3=900)
    with pytest.raises(SynthInputError, match="both"):
        DropSample(Gamma_N_m=1e-3, radius_um=100, rho_drop_kg_m3=800, rho_fluid_kg_m3=1000,
                   relaxation_s=1.0)  # fmt: skip
    assert not SAMPLE.dynamic and SAMPLE.law() is None
    assert SAMPLE.gamma_N_m([0.0, 5.0]) == pytest.approx([2e-5, 2e-5])
    relaxing = DropSample(Gamma_N_m=3e-5, radius_um=90, rho_drop_kg_m3=800,
                          rho_fluid_kg_m3=1000, Gamma_final_N_m=2e-5, relaxation_s=2.0)  # fmt: skip
    assert relaxing.gamma_N_m([0.0, 2.0, 1e3]) == pytest.approx([3e-5, 2e-5 + 1e-5 / math.e, 2e-5])
    assert relaxing.equilibrium_N_m == 2e-5
    assert relaxing.law()["tau_s"] == 2.0


def test_contour_is_the_exact_profile():
    omega = float(omega_from_rpm(6000))
    contour, shape, apex = drop_contour_rz_um(
        Gamma_N_m=2e-5, delta_rho_kg_m3=200.0, radius_um=90.0, omega_rad_s=omega
    )
    model = DropModel(Gamma_N_m=2e-5, delta_rho_kg_m3=200.0, radius_m=90e-6)
    assert shape.aspect_ratio == pytest.approx(float(model.aspect_ratio(omega)), rel=1e-7)
    assert contour[0, 1] == pytest.approx(0.5e6 * float(model.predict(omega).length_m), rel=1e-7)
    assert contour[-1, 0] == pytest.approx(0.5 * shape.diameter * apex)


def test_backlit_silhouette_has_the_projected_area():
    contour, shape, apex = drop_contour_rz_um(
        Gamma_N_m=2e-5, delta_rho_kg_m3=200.0, radius_um=90.0, omega_rad_s=628.3
    )
    z, r = contour[:, 1], contour[:, 0]
    area_px = 2.0 * N * 2.0 * abs(np.trapezoid(r, z)) / SMALL.pixel_size_um**2  # apparent
    # one transmission inside: the pixel-averaged darkness adds up to the silhouette's area
    flat = BrightfieldLook(rim_fraction=1e-6, rim_transmission=0.2, core_transmission=0.2)
    exact = render_brightfield_frame(contour, settings=SMALL, exact=True, look=flat, tilt_deg=7)
    assert float((1.0 - exact).sum()) / 0.8 == pytest.approx(area_px, rel=2e-4)
    # the default look: a dark rim of ~rim_fraction of the radius around a bright core
    look = BrightfieldLook()
    exact = render_brightfield_frame(contour, settings=SMALL, exact=True, look=look)
    row = exact[:, (SMALL.frame_shape[1] - 1) // 2]
    rim = np.count_nonzero(row <= look.rim_transmission + 1e-9)
    r_app_px = N * shape.equatorial_radius * apex / SMALL.pixel_size_um
    assert rim == pytest.approx(2 * look.rim_fraction * r_app_px, abs=2.5)
    assert np.count_nonzero(np.isclose(row, look.core_transmission)) > r_app_px


def test_both_imaging_modes_render_the_drop_where_the_truth_says():
    contour, shape, apex = drop_contour_rz_um(
        Gamma_N_m=2e-5, delta_rho_kg_m3=200.0, radius_um=90.0, omega_rad_s=628.3
    )
    rng = np.random.default_rng(0)
    fl = render_drop_frame(contour, imaging="fluorescence", settings=SMALL, rng=rng)
    bf = render_drop_frame(contour, imaging="brightfield", settings=SMALL, rng=rng)
    assert fl.dtype == bf.dtype == np.uint8 and fl.shape == bf.shape == SMALL.frame_shape
    centre = (SMALL.frame_shape[0] - 1) / 2.0
    col = (SMALL.frame_shape[1] - 1) // 2
    assert fl[round(centre), col] > 4 * fl[5, col]  # a bright drop on a dark background
    assert bf[5, col] > 1.5 * bf[round(centre - N * shape.diameter * apex / 2 / 2.3) + 1, col]
    with pytest.raises(SynthInputError, match="imaging"):
        render_drop_frame(contour, imaging="phase", settings=SMALL)


def test_synthesize_drop_writes_a_folder_the_pipeline_reads(tmp_path):
    result = synthesize_drop(
        tmp_path, rpm=[6000, 5000], sample=SAMPLE, imaging="brightfield",
        camera=SynthCamera(settings=SMALL), n_frames=2, fps=4.0, fmt="tiff", seed=3,
    )  # fmt: skip
    drop_dir = result.drop_dir
    assert drop_dir == tmp_path / "D1"
    truth = json.loads((drop_dir / "truth.json").read_text())
    assert truth == json.loads(json.dumps(result.truth))
    assert truth["kind"] == "drop" and truth["imaging"] == "brightfield"
    assert truth["Gamma_mN_m"] == pytest.approx(0.02) and truth["Gamma_law"] is None
    assert truth["rpm"] == [5000.0, 6000.0]  # increasing, back to back in time
    model = DropModel(Gamma_N_m=2e-5, delta_rho_kg_m3=200.0, radius_m=90e-6)
    for rec, rpm in zip(truth["recordings"], (5000, 6000), strict=True):
        assert rec["aspect_ratio"] == pytest.approx(
            float(model.aspect_ratio(omega_from_rpm(rpm))), rel=1e-7
        )
    times = [f["time_s"] for rec in truth["recordings"] for f in rec["frames"]]
    assert times == pytest.approx([0.0, 0.25, 0.5, 0.75])
    experiment = load_experiment(drop_dir)
    assert experiment.kind == "drop"
    assert experiment.optics.imaging == "brightfield" and experiment.optics.fps == 4.0
    assert experiment.sample.delta_rho_kg_m3 == pytest.approx(200.0)
    assert experiment.start_times_s == {"D1_5000rpm.tif": 0.0, "D1_6000rpm.tif": 0.5}
    recordings = find_recordings(drop_dir, experiment)
    assert sorted(r.rpm for r in recordings) == [5000.0, 6000.0]
    assert len(list(read_frames(recordings[0].path))) == 2
    assert set(result.frames["recording"]) == {"D1_5000rpm", "D1_6000rpm"}


def test_relaxing_tension_is_measured_frame_by_frame(tmp_path):
    sample = DropSample(
        Gamma_N_m=3.0e-5, radius_um=90.0, rho_drop_kg_m3=800.0, rho_fluid_kg_m3=1000.0,
        Gamma_final_N_m=2.0e-5, relaxation_s=1.0,
    )  # fmt: skip
    result = synthesize_drop(
        tmp_path, rpm=[6000], sample=sample, camera=SynthCamera(settings=SMALL), n_frames=3,
        fps=1.0, seed=1,
    )  # fmt: skip
    truth = result.truth
    assert truth["Gamma_law"]["Gamma0_mN_m"] == pytest.approx(0.03)
    frames = truth["recordings"][0]["frames"]
    expected = [1e3 * (2e-5 + 1e-5 * math.exp(-t)) for t in (0.0, 1.0, 2.0)]
    assert [f["Gamma_mN_m"] for f in frames] == pytest.approx(expected)
    assert frames[0]["aspect_ratio"] < frames[-1]["aspect_ratio"]  # lower tension: longer
    optics = load_experiment(result.drop_dir).optics
    folder = result.drop_dir / truth["recordings"][0]["path"]
    for frame, png in zip(frames, sorted(folder.glob("*.png")), strict=True):
        row = measure_drop_frame(
            cv2.imread(str(png), cv2.IMREAD_UNCHANGED), optics=optics, imaging="fluorescence",
            omega_rad_s=float(omega_from_rpm(6000)), delta_rho_kg_m3=200.0,
        )  # fmt: skip
        assert row["Gamma_mN_m"] == pytest.approx(frame["Gamma_mN_m"], rel=0.01)


def test_synthesize_drop_refuses_what_it_cannot_render(tmp_path):
    with pytest.raises(SynthInputError, match="fps"):
        relaxing = DropSample(
            Gamma_N_m=3e-5, radius_um=90, rho_drop_kg_m3=800, rho_fluid_kg_m3=1000,
            Gamma_final_N_m=2e-5, relaxation_s=1.0,
        )  # fmt: skip
        synthesize_drop(tmp_path, rpm=[6000], sample=relaxing, camera=SynthCamera(settings=SMALL))
    tiny = RenderSettings(frame_shape=(240, 80), capillary_diameter_um=450.0, n_dust=0)
    with pytest.raises(SynthInputError, match="does not fit"):
        synthesize_drop(
            tmp_path / "a", rpm=[6000], sample=SAMPLE, camera=SynthCamera(settings=tiny)
        )
    clipped = synthesize_drop(
        tmp_path / "b", rpm=[6000], sample=SAMPLE, n_frames=1,
        camera=SynthCamera(settings=tiny, allow_clipping=True),
    )  # fmt: skip
    assert (clipped.drop_dir / "D1_6000rpm").is_dir()


def test_sdt_synth_kind_drop(tmp_path, capsys):
    argv = [str(tmp_path), "--kind", "drop", "--Gamma-mN-m", "0.02", "--radius-um", "90",
            "--rho-drop", "800", "--rho-fluid", "1000", "--rpm", "6000", "--frames", "1",
            "--imaging", "brightfield", "--frame-shape", "240", "400",
            "--capillary-diameter-um", "450", "--n-dust", "0"]  # fmt: skip
    assert synth_main(argv) == 0
    out = capsys.readouterr().out
    assert "D1" in out and "brightfield" in out
    truth = json.loads((tmp_path / "D1" / "truth.json").read_text())
    assert truth["kind"] == "drop" and truth["radius_um"] == 90.0
    assert 'kind = "drop"' in (tmp_path / "D1" / "experiment.toml").read_text()
    # bead-only options, and a missing drop setting, are one-line errors
    assert synth_main([*argv[:1], "--kind", "drop", "--G0-Pa", "10", *argv[3:]]) != 0
    assert "for beads" in capsys.readouterr().err
    assert synth_main([str(tmp_path / "x"), "--kind", "drop", "--Gamma-mN-m", "0.02"]) != 0
    assert "--radius-um" in capsys.readouterr().err
    assert not (tmp_path / "x" / "D1").exists()


def test_sdt_synth_binned_avi_of_an_odd_size(tmp_path):
    """``--binning 2 --format avi`` of a sensor whose binned frame is odd (121 x 201): the AVI
    holds 120 x 200, truth.json's settings say so, and the drop is measured where truth.json
    says it is, at its binned pixel size."""
    argv = [str(tmp_path), "--kind", "drop", "--Gamma-mN-m", "0.02", "--radius-um", "90",
            "--rho-drop", "800", "--rho-fluid", "1000", "--rpm", "6000", "--frames", "1",
            "--imaging", "brightfield", "--frame-shape", "242", "402", "--pixel-size-um", "1.15",
            "--binning", "2", "--format", "avi", "--capillary-diameter-um", "450",
            "--n-dust", "0", "--jitter-px", "0"]  # fmt: skip
    assert synth_main(argv) == 0
    drop = tmp_path / "D1"
    truth = json.loads((drop / "truth.json").read_text())
    assert truth["settings"]["frame_shape"] == [120, 200]
    assert truth["settings"]["pixel_size_um"] == 2.3
    experiment = load_experiment(drop)
    assert experiment.optics.pixel_size_um == 2.3
    (frame,) = read_frames(drop / "D1_6000rpm.avi")
    assert frame.shape == (120, 200)
    row = measure_drop_frame(frame, optics=experiment.optics, imaging="brightfield",
                             omega_rad_s=omega_from_rpm(6000), delta_rho_kg_m3=200.0)  # fmt: skip
    true = truth["recordings"][0]["frames"][0]
    assert row["centroid_col_px"] == pytest.approx(true["centre_col_px"], abs=0.1)
    assert row["d_max_um"] == pytest.approx(true["d_max_um"], rel=0.01)
