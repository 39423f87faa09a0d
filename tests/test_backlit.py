"""Backlit drops drawn by the camera-like model (synth.backlit_camera), not the one the edge
detector was built on: across rim models and camera responses each frame's Γ lies within its
stated error (which holds the edge's systematic part), and a camera-like messy drop (gamma 0.6,
vignetting, a satellite, dust, a wobbling axis, Γ relaxing) gives Γ within 1 %."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from sdt_pipeline.cli import analyze, synth
from sdt_pipeline.config import Optics
from sdt_pipeline.drop.edge_error import (
    EDGE_COMMON_PX,
    EDGE_DIFFERENTIAL_PX,
    EDGE_RESOLVED_BLUR_PX,
    edge_rel_error,
)
from sdt_pipeline.drop.frame import measure_drop_frame
from sdt_pipeline.synth import BacklitCamera, SynthInputError
from sdt_pipeline.synth.drop import drop_contour_rz_um, render_drop_frame
from sdt_pipeline.synth.settings import RenderSettings
from sdt_pipeline.synth.shapes import omega_rad_s

PX, N, GAMMA, DRHO = 3.2, 1.333, 5e-3, 200.0
LOOKS = {
    "flat": BacklitCamera(rim="flat", rim_width_px=5),
    "thin": BacklitCamera(rim="thin"),
    "ramp": BacklitCamera(rim="ramp", rim_width_px=6),
    "exponential, lensing spot": BacklitCamera(rim="exponential", rim_width_px=2.5, lens_spot=0.6),
    "exponential, gamma 0.6, vignetting": BacklitCamera(
        rim="exponential", rim_width_px=2.5, gamma=0.6, vignetting=0.35
    ),
    "flat, gamma 0.45": BacklitCamera(rim="flat", rim_width_px=5, gamma=0.45),
}


def _frame(look: BacklitCamera, rpm: float, bits: int = 8) -> tuple[dict, float]:
    s = RenderSettings(pixel_size_um=PX, frame_shape=(300, 420), refractive_index=N,
                       bit_depth=bits, psf_sigma_um=1.4 * PX, capillary_diameter_um=1350.0,
                       full_well_e=20000.0, read_noise_e=5.0)  # fmt: skip
    omega = float(omega_rad_s(rpm))
    contour, shape, _ = drop_contour_rz_um(
        Gamma_N_m=GAMMA, delta_rho_kg_m3=DRHO, radius_um=250.0, omega_rad_s=omega
    )
    rng = np.random.default_rng(1)
    img = render_drop_frame(contour, imaging="brightfield", settings=s, look=look,
                            centre_px_rc=(149.7, 209.6), rng=rng)  # fmt: skip
    optics = Optics(pixel_size_um=PX, refractive_index=N, axis="horizontal", imaging="brightfield")
    row = measure_drop_frame(
        img, optics=optics, imaging="brightfield", omega_rad_s=omega, delta_rho_kg_m3=DRHO
    )
    return row, shape.aspect_ratio


@pytest.mark.parametrize("name", list(LOOKS))
def test_gamma_within_its_error_across_rim_models_and_cameras(name):
    for rpm, bits in ((8000.0, 8), (20000.0, 16)):  # L/D 1.06 and 1.35
        row, _ = _frame(LOOKS[name], rpm, bits)
        assert row["usable"], row["note"]
        err, edge = row["Gamma_err_mN_m"], row["Gamma_edge_err_mN_m"]
        assert edge > row["Gamma_stat_err_mN_m"]  # the edge dominates at small deformation
        assert err == pytest.approx(np.hypot(row["Gamma_stat_err_mN_m"], edge))
        assert abs(row["Gamma_mN_m"] - 1e3 * GAMMA) < 2.5 * err, (name, rpm)


def test_rim_models_differ_and_bad_looks_are_refused():
    rim = {r: BacklitCamera(rim=r).transmission(np.array([0.0, 1.0, 2.5, 4.0, 8.0])) for r in
           ("flat", "thin", "ramp", "exponential")}  # fmt: skip
    assert len({tuple(np.round(v, 6)) for v in rim.values()}) == 4
    assert all(v[0] == pytest.approx(0.05) for v in rim.values())  # dark at the edge
    with pytest.raises(SynthInputError, match="rim must be one of"):
        BacklitCamera(rim="fuzzy")
    with pytest.raises(SynthInputError, match="gamma"):
        BacklitCamera(gamma=3.0)


def test_edge_error_is_gamma_moved_by_the_edge_shift():
    """Γ = f(L/D) Δρ ω² D³ / 32 with the outline moved out by δc (common), and the caps out by
    δd/2 and the sides in by δd/2 (differential), the two in quadrature; a blur wider than
    EDGE_RESOLVED_BLUR_PX widens both."""
    from solver.drop import vonnegut_factor

    n, length, width = 1.333, 400.0, 200.0  # px; L/D = 2.67
    d, dd = EDGE_COMMON_PX["brightfield"], EDGE_DIFFERENTIAL_PX["brightfield"]

    def gamma(ll, ww):
        return vonnegut_factor(ll / (ww / n)) * (ww / n) ** 3

    common = gamma(length + 2 * d, width + 2 * d) / gamma(length, width) - 1
    diff = gamma(length + dd, width - dd) / gamma(length, width) - 1
    kw = {"imaging": "brightfield", "aspect_ratio": length / (width / n), "length_px": length,
          "width_apparent_px": width}  # fmt: skip
    rel = edge_rel_error(**kw)
    assert rel == pytest.approx(np.hypot(common, diff), rel=0.05)
    assert edge_rel_error(**kw, blur_px=EDGE_RESOLVED_BLUR_PX) == pytest.approx(rel)
    assert edge_rel_error(**kw, blur_px=EDGE_RESOLVED_BLUR_PX + 1) > 2 * rel
    fluo = edge_rel_error(imaging="fluorescence", aspect_ratio=1.05, length_px=200,
                          width_apparent_px=250)  # fmt: skip
    assert 0 < fluo < edge_rel_error(imaging="brightfield", aspect_ratio=1.05, length_px=200,
                                     width_apparent_px=250)  # fmt: skip


@pytest.mark.slow
def test_messy_camera_like_drop(tmp_path):
    """Like the analyze-messy bar: 8-bit PNG folders, gamma 0.6, 35 % vignetting, a satellite,
    dust, wobble ±0.6°, 3.2 µm/px, L/D 1.06-1.27, Γ relaxing 5 -> 4 mN/m (τ = 8 s)."""
    argv = [str(tmp_path / "v"), "--kind", "drop", "--name", "M1", "--Gamma-mN-m", "5",
            "--Gamma-final-mN-m", "4", "--relaxation-s", "8", "--radius-um", "300",
            "--rho-drop", "800", "--rho-fluid", "1000", "--rpm", "5500", "8500", "12000",
            "--imaging", "brightfield", "--frames", "8", "--fps", "0.4", "--pixel-size-um",
            "3.2", "--frame-shape", "400", "600", "--refractive-index", "1.333",
            "--capillary-diameter-um", "1500", "--psf-sigma-um", "4.48", "--rim", "exponential",
            "--rim-width-px", "2.5", "--gamma", "0.6", "--vignetting", "0.35",
            "--satellite-radius-um", "40", "--n-dust", "4", "--wobble-deg", "0.6",
            "--seed", "3"]  # fmt: skip
    assert synth.main(argv) == 0
    out = tmp_path / "out"
    assert analyze.main([str(tmp_path / "v"), "--out", str(out), "--quiet", "--no-fem"]) == 0
    truth = json.loads((tmp_path / "v" / "M1" / "truth.json").read_text())
    fit = json.loads((out / "M1" / "fit.json").read_text())
    assert fit["Gamma_mN_m"] == pytest.approx(4.0, rel=0.01)
    assert "edge" in [s["source"] for s in fit["systematic"]]
    m = pd.read_csv(out / "M1" / "measurements.csv")
    assert "not_equilibrated" in m["flags"].iloc[0]  # the first recording, still relaxing
    for _, r in m.iloc[1:].iterrows():
        assert r["Gamma_mN_m"] == pytest.approx(4.0, rel=0.015)
        assert abs(r["Gamma_mN_m"] - 4.0) < 2.5 * r["Gamma_err_mN_m"]
    frames = pd.read_csv(out / "M1" / "frames.csv")
    first = truth["recordings"][0]
    true = pd.DataFrame(first["frames"]).set_index("frame")["Gamma_mN_m"]
    got = frames[frames["recording"] == first["name"]].set_index("frame")["Gamma_mN_m"]
    assert np.all(np.abs(got / true.loc[got.index] - 1) < 0.03)


def test_the_edge_is_weighed_before_a_refractive_index_is_suggested():
    from sdt_pipeline.drop.fit import fit_drop
    from sdt_pipeline.drop.index_error import index_sensitivity

    aspect, omega = np.linspace(1.8, 5.0, 6), np.linspace(600.0, 1600.0, 6)
    gamma = 30.0 * (1 + 0.03 * index_sensitivity(aspect))
    gamma += np.random.default_rng(5).normal(0, 0.02, 6)
    table = pd.DataFrame({"recording": [f"D_{i}" for i in range(6)], "rpm": omega * 60 / 6.2832,
                          "omega_rad_s": omega, "aspect_ratio": aspect, "Gamma_mN_m": gamma,
                          "Gamma_err_mN_m": 0.02, "flags": "", "R0_um": 500.0})  # fmt: skip
    options = {"delta_rho_kg_m3": 900.0, "refractive_index": 1.3, "pixel_size_um": 2.3}

    def index_check(t):
        result = fit_drop(t, **options)
        return next(c for c in result.checks if c.name == "refractive_index")

    assert index_check(table).status == "warning"  # no edge part: n is named
    edge = 0.01 * gamma  # the edge's part, 1 %: the pattern (2.4 %) is within 2.5 of it
    weighed = table.assign(Gamma_stat_err_mN_m=0.02, Gamma_edge_err_mN_m=edge,
                           Gamma_err_mN_m=np.hypot(0.02, edge))  # fmt: skip
    check = index_check(weighed)  # the edge explains the pattern: no other n suggested
    assert check.status == "ok" and "instead of" not in check.text, check.text


def test_a_satellite_touching_the_drop_never_moves_its_edge():
    # 10 µm (3 px) from the drop's pole, 40 % of its radius: merged at coarse resolution
    near = BacklitCamera(rim="exponential", rim_width_px=2.5, satellite_radius_um=100.0,
                         satellite_gap_um=10.0)  # fmt: skip
    row, _ = _frame(near, 12000.0)
    clean, _ = _frame(BacklitCamera(rim="exponential", rim_width_px=2.5), 12000.0)
    assert row["touches_object"] and row["usable"]
    assert not clean["touches_object"]
    assert row["d_max_um"] == pytest.approx(clean["d_max_um"], abs=0.5 * PX)
    assert row["Gamma_mN_m"] == pytest.approx(1e3 * GAMMA, rel=0.01)


def test_camera_gamma_is_read_and_checked(tmp_path):
    from sdt_pipeline.config import load_experiment
    from sdt_pipeline.errors import ConfigError

    drop = tmp_path / "D1"
    drop.mkdir()
    body = (
        '[sample]\nkind = "drop"\nrho_drop_kg_m3 = 800\nrho_fluid_kg_m3 = 1000\n[optics]\n'
        'pixel_size_um = 3.2\nrefractive_index = 1.33\nimaging = "brightfield"\n'
    )
    (drop / "experiment.toml").write_text(body + "camera_gamma = 0.6\n")
    assert load_experiment(drop).optics.camera_gamma == 0.6
    (drop / "experiment.toml").write_text(body + "camera_gamma = 2.2\n")
    with pytest.raises(
        ConfigError, match=r"camera_gamma = 2.2 is not a plausible .*plausible: 0.2 to 1.5"
    ):
        load_experiment(drop)
