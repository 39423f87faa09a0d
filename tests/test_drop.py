"""Liquid drops per rpm and per drop: the settings, the plateau rule, the per-rpm table, the
weighted mean with its Birge scaling and systematic errors, and the checks that say why Γ
depends on ω (fast: no images)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sdt_pipeline.config import Experiment, Optics, load_experiment
from sdt_pipeline.drop.aggregate import (
    DROP_RPM_COLUMNS,
    aggregate_drop_recordings,
    drop_volume_radius_um,
)
from sdt_pipeline.drop.checks import trend_test
from sdt_pipeline.drop.fit import fit_drop, weighted_mean
from sdt_pipeline.drop.index_error import index_sensitivity
from sdt_pipeline.drop.recording import find_plateau
from sdt_pipeline.errors import ConfigError, FitError
from sdt_pipeline.measure.aggregate import RPM_COLUMNS, delta0_um
from solver.drop_model import DropModel

GAMMA = 30.0  # mN/m
N_RPM = 6
OMEGA = np.linspace(600.0, 1600.0, N_RPM)
ASPECT = np.linspace(1.8, 5.0, N_RPM)


def _table(gamma, err, **extra) -> pd.DataFrame:
    data = {
        "recording": [f"D_{i}" for i in range(N_RPM)],
        "rpm": OMEGA * 60 / (2 * np.pi),
        "omega_rad_s": OMEGA,
        "aspect_ratio": ASPECT,
        "Gamma_mN_m": gamma,
        "Gamma_err_mN_m": err,
        "flags": "",
        "R0_um": 500.0,
    }
    data.update(extra)
    return pd.DataFrame(data)


def _fit(table, **kw):
    options = dict(delta_rho_kg_m3=900.0, refractive_index=1.3, pixel_size_um=2.3)
    return fit_drop(table, **{**options, **kw})


def _check(result, name):
    return next(c for c in result.checks if c.name == name)


# --- the weighted mean ------------------------------------------------------------------------


def test_weighted_mean_of_consistent_points_is_not_scaled():
    m = weighted_mean([10.0, 10.1, 9.9], [0.1, 0.1, 0.2])
    w = np.array([100.0, 100.0, 25.0])
    assert m.mean == pytest.approx(np.sum(w * [10.0, 10.1, 9.9]) / w.sum())
    assert m.err == pytest.approx(1 / math.sqrt(w.sum()))
    assert m.scale == 1.0 and m.weighted


def test_birge_ratio_scales_points_scattered_beyond_their_bars():
    m = weighted_mean([1.0, 2.0, 3.0], [0.1, 0.1, 0.1])
    assert m.chi2 == pytest.approx(200.0)
    assert m.scale == pytest.approx(10.0)
    assert m.err == pytest.approx(10.0 * 0.1 / math.sqrt(3))
    result = _fit(_table(GAMMA + np.array([0, 1, -1, 1, -1, 0.0]), 0.05))
    assert result.mean.scale > 5
    assert any("Birge" in w for w in result.warnings)


def test_weighted_mean_without_errors_uses_the_scatter():
    m = weighted_mean([1.0, 2.0, 3.0], [np.nan, 0.1, 0.1])
    assert not m.weighted
    assert m.err == pytest.approx(1.0 / math.sqrt(3))


# --- Γ independent of ω, and why not ---------------------------------------------------------


def test_constant_gamma_passes_the_checks_and_errors_add_up():
    rng = np.random.default_rng(3)
    result = _fit(
        _table(GAMMA + rng.normal(0, 0.03, N_RPM), 0.03),
        pixel_size_err_um=0.023,
        delta_rho_err_kg_m3=9.0,
    )
    assert abs(result.Gamma_mN_m - GAMMA) < 0.05
    assert _check(result, "omega_trend").status == "ok"
    sys = {s.source: s.rel_err for s in result.systematic}
    assert sys["pixel_size"] == pytest.approx(0.03) and sys["delta_rho"] == pytest.approx(0.01)
    assert sys["rpm"] == pytest.approx(0.02)
    total = math.hypot(result.Gamma_stat_err_N_m, result.Gamma_sys_err_N_m)
    assert result.Gamma_err_N_m == pytest.approx(total)
    assert result.Gamma_sys_err_N_m == pytest.approx(
        result.Gamma_N_m * math.sqrt(0.03**2 + 0.01**2 + 0.02**2)
    )


def test_a_trend_with_omega_is_detected():
    gamma = GAMMA * (1 + 0.03 * (OMEGA - OMEGA[0]) / np.ptp(OMEGA))
    trend = trend_test(OMEGA, gamma, np.full(N_RPM, 0.02))
    assert trend.significant and trend.rel_change == pytest.approx(0.03, rel=0.05)
    result = _fit(_table(gamma, 0.02))
    assert _check(result, "omega_trend").status == "warning"
    assert any(w.startswith("omega_trend") for w in result.warnings)


def test_a_pixel_size_error_scales_gamma_without_a_trend():
    """Γ ∝ length³ at fixed L/D: a 1 % pixel error is +3 % at every speed, no trend."""
    rng = np.random.default_rng(4)
    result = _fit(_table(GAMMA * 1.01**3 + rng.normal(0, 0.02, N_RPM), 0.02))
    assert result.Gamma_mN_m == pytest.approx(GAMMA * 1.01**3, rel=2e-3)
    assert _check(result, "omega_trend").status == "ok"


def test_a_wrong_refractive_index_is_named_as_the_cause():
    eps = 0.02  # the index used is 2 % too high
    rng = np.random.default_rng(5)
    gamma = GAMMA * (1 + eps * index_sensitivity(ASPECT)) + rng.normal(0, 0.02, N_RPM)
    result = _fit(_table(gamma, 0.02))
    assert _check(result, "omega_trend").status == "warning"
    index = _check(result, "refractive_index")
    assert index.status == "warning" and "1.27" in index.text
    assert result.index.rel_error == pytest.approx(eps, abs=0.003)


def test_long_drops_cannot_show_an_index_error():
    s = index_sensitivity([6.0, 8.0, 10.0])
    assert np.ptp(s) < 2e-3 and s[0] == pytest.approx(-3.0, abs=2e-3)


def test_gamma_following_time_points_at_no_equilibrium():
    order = np.array([3, 0, 5, 1, 4, 2])  # speeds recorded in a shuffled order
    time = order * 120.0
    gamma = GAMMA + 2.0 * np.exp(-time / 300.0)
    result = _fit(_table(gamma, 0.02, time_s=time))
    eq = _check(result, "equilibrium")
    assert eq.status == "warning" and "time" in eq.text
    assert result.time_trend is not None and result.time_trend.significant


def test_elastic_skin_shows_as_contour_and_vonnegut_disagreeing():
    gamma = np.full(N_RPM, GAMMA)
    corrected = gamma / (1 + 0.02 * (ASPECT - 1))
    result = _fit(_table(gamma, 0.02, Gamma_vonnegut_corrected_mN_m=corrected))
    assert _check(result, "shape").status == "warning"


def test_flagged_speeds_are_left_out():
    table = _table(np.full(N_RPM, GAMMA), 0.02)
    table.loc[0, "Gamma_mN_m"] = 40.0
    table.loc[0, "flags"] = "transient;not_equilibrated"
    result = _fit(table)
    assert result.n_used == N_RPM - 1 and result.Gamma_mN_m == pytest.approx(GAMMA)
    assert _check(result, "equilibrium").status == "warning"
    assert any("not used (not_equilibrated)" in w for w in result.warnings)


# --- the plateau rule -------------------------------------------------------------------------


def _relaxing(tau_s: float, n: int = 40, noise: float = 0.01, seed: int = 0):
    t = np.arange(n) * 1.0
    rng = np.random.default_rng(seed)
    return t, GAMMA + 3.0 * np.exp(-t / tau_s) + rng.normal(0, noise, n)


def test_a_relaxation_that_settles_reaches_its_plateau():
    t, g = _relaxing(tau_s=2.0)
    p = find_plateau(g, np.ones(t.size, bool), time_s=t)
    assert p.equilibrated
    assert 5 <= p.start_frame <= 20 and p.steady[p.start_frame :].all()


def test_a_recording_that_never_equilibrates_is_told():
    t, g = _relaxing(tau_s=200.0)
    p = find_plateau(g, np.ones(t.size, bool), time_s=t)
    assert not p.equilibrated and "drifting" in p.reason


def test_noise_alone_is_a_plateau_and_few_frames_are_kept():
    rng = np.random.default_rng(1)
    g = GAMMA + rng.normal(0, 0.05, 30)
    p = find_plateau(g, np.ones(30, bool))
    assert p.equilibrated and p.steady.sum() >= 28
    few = find_plateau(g[:4], np.ones(4, bool))
    assert few.equilibrated and few.steady.all()


# --- the per-rpm table ------------------------------------------------------------------------


def test_volume_radius_of_a_rotating_drop():
    model = DropModel(Gamma_N_m=0.03, delta_rho_kg_m3=900.0, radius_m=500e-6)
    pred = model.predict(np.array([800.0, 1500.0]))
    radius = drop_volume_radius_um(1e6 * pred.length_m, 1e6 * pred.diameter_m)
    np.testing.assert_allclose(radius, 500.0, rtol=1e-7)


def _drop_experiment() -> Experiment:
    from sdt_pipeline.config import DropSample

    return Experiment(
        optics=Optics(2.3, 1.3, "horizontal"),
        sample=DropSample(rho_drop_kg_m3=1000.0, rho_fluid_kg_m3=1900.0),
    )


def test_per_rpm_rows_keep_the_bead_columns_and_add_gamma():
    model = DropModel(Gamma_N_m=0.03, delta_rho_kg_m3=900.0, radius_m=500e-6)
    rows = []
    for k, rpm in enumerate((6000.0, 9000.0)):
        omega = 2 * np.pi * rpm / 60
        pred = model.predict(np.array([omega]))
        for i in range(8):
            rows.append(
                {
                    "recording": f"D_{rpm:.0f}",
                    "rpm": rpm,
                    "omega_rad_s": omega,
                    "frame": i,
                    "time_s": i * 0.5,
                    "start_s": np.nan,
                    "d_max_um": 1e6 * pred.length_m[0],
                    "d_min_um": 1e6 * pred.diameter_m[0],
                    "aspect_ratio": pred.aspect_ratio[0],
                    "Gamma_mN_m": 30.0 + 0.01 * (i % 3 - 1) + (5.0 if i == 0 else 0.0),
                    "Gamma_err_mN_m": 0.02,
                    "usable": True,
                    "flags": "",
                    "steady": i > 0,
                    "equilibrated": k == 0,
                }
            )
    out = aggregate_drop_recordings(pd.DataFrame(rows), experiment=_drop_experiment())
    assert list(out.columns) == DROP_RPM_COLUMNS and DROP_RPM_COLUMNS[: len(RPM_COLUMNS)] == (
        RPM_COLUMNS
    )
    assert out["Gamma_mN_m"].tolist() == pytest.approx([30.0, 30.0])
    assert (out["n_frames"] == 7).all() and (out["n_transient"] == 1).all()
    assert out["R0_um"].tolist() == pytest.approx([500.0, 500.0], rel=1e-6)
    assert out["Gamma_err_mN_m"].iloc[0] >= 0.02 * math.sqrt(math.pi / 2 / 7) - 1e-12
    assert "not_equilibrated" in out.loc[1, "flags"] and "transient" in out.loc[0, "flags"]
    assert out["time_s"].isna().all()  # no start time: no common clock


def test_a_drop_at_its_buoyancy_offset_is_not_flagged_but_one_off_the_axis_is():
    experiment = _drop_experiment()
    omega = 2 * np.pi * 3000 / 60
    delta0 = float(delta0_um(experiment.sample, omega))
    d_min = 20 * delta0  # the sag is 5 % of the width
    rows = [
        {
            "recording": name,
            "rpm": 3000.0,
            "omega_rad_s": omega,
            "frame": i,
            "d_max_um": 1.2 * d_min,
            "d_min_um": d_min,
            "aspect_ratio": 1.2,
            "offset_um": offset,
            "Gamma_mN_m": 30.0 + 0.01 * (i % 3 - 1),
            "Gamma_err_mN_m": 0.02,
            "usable": True,
            "flags": "",
            "steady": True,
            "equilibrated": True,
        }
        for name, offset in (("at", delta0), ("off", delta0 + 0.1 * d_min))
        for i in range(6)
    ]
    out = aggregate_drop_recordings(pd.DataFrame(rows), experiment=experiment)
    words = dict(zip(out["recording"], out["flags"], strict=True))
    assert "offset" not in words["at"]
    assert "offset_large" in words["off"] and "offset_inconsistent" in words["off"]


# --- the settings -----------------------------------------------------------------------------

OPTICS = "[optics]\npixel_size_um = 2.3\nrefractive_index = 1.3\n"


def _write(folder: Path, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "experiment.toml").write_text(text)
    return folder


def test_a_drop_heavier_than_the_fluid_is_a_clear_error(tmp_path):
    drop = _write(
        tmp_path / "D1",
        OPTICS + '[sample]\nkind = "drop"\nrho_drop_kg_m3 = 1950\nrho_fluid_kg_m3 = 1900\n',
    )
    with pytest.raises(ConfigError) as err:
        load_experiment(drop)
    text = str(err.value)
    assert str(drop / "experiment.toml") in text
    assert "rho_drop_kg_m3 (1950)" in text and "rho_fluid_kg_m3 (1900)" in text


def test_drop_settings_and_a_shared_bead_file(tmp_path):
    _write(tmp_path, OPTICS + "[sample]\nrho_bead_kg_m3 = 997\nrho_fluid_kg_m3 = 1900\n")
    drop = _write(
        tmp_path / "D1",
        '[optics]\nimaging = "brightfield"\nfps = 25\n[sample]\nkind = "drop"\n'
        'rho_drop_kg_m3 = 870\nrho_err_kg_m3 = 1\n[videos]\n"a.tif" = {rpm = 6000, start_s = 30}\n',
    )
    exp = load_experiment(drop, tmp_path)
    assert exp.kind == "drop" and exp.sample.delta_rho_kg_m3 == 1030.0
    assert exp.sample.delta_rho_err_kg_m3 == pytest.approx(math.sqrt(2))
    assert exp.optics.imaging == "brightfield" and exp.optics.fps == 25.0
    assert exp.videos == {"a.tif": 6000.0} and exp.start_times_s == {"a.tif": 30.0}
    bead = load_experiment(_write(tmp_path / "B1", "[videos]\n"), tmp_path)
    assert bead.kind == "bead" and bead.optics.imaging == "fluorescence"


def test_keys_of_the_other_kind_in_a_folder_file_are_errors(tmp_path):
    drop = _write(
        tmp_path / "D1",
        OPTICS + '[sample]\nkind = "drop"\nrho_drop_kg_m3 = 870\nrho_fluid_kg_m3 = 1900\n'
        "R0_um = 500\n",
    )
    with pytest.raises(ConfigError, match="R0_um is not a key of a drop"):
        load_experiment(drop)
    bead = _write(
        tmp_path / "B1",
        OPTICS.replace("2.3", "2.3\nimaging = 'brightfield'")
        + "[sample]\nrho_bead_kg_m3 = 997\nrho_fluid_kg_m3 = 1900\n",
    )
    with pytest.raises(ConfigError, match="a bead is measured in fluorescence"):
        load_experiment(bead)


def test_no_speed_at_equilibrium_is_a_clear_failure():
    table = _table(np.full(N_RPM, GAMMA), 0.02)
    table["flags"] = "not_equilibrated"
    with pytest.raises(FitError, match="no speed with a Γ at equilibrium"):
        _fit(table)


def test_a_recording_keeps_its_lost_frames_and_their_times(monkeypatch):
    from sdt_pipeline.drop import recording as drop_recording
    from sdt_pipeline.drop.frame import DROP_FLAG_COLUMNS, DROP_FRAME_COLUMNS
    from sdt_pipeline.recordings import FrameRead

    def fake_frame(image, **_):
        row = dict.fromkeys(DROP_FRAME_COLUMNS, np.nan)
        row.update(dict.fromkeys(DROP_FLAG_COLUMNS, False), usable=True, flags="", method="x")
        row.update(Gamma_mN_m=float(image[0, 0]), Gamma_err_mN_m=0.01, no_axis=True)
        return row

    monkeypatch.setattr(drop_recording, "measure_drop_frame", fake_frame)
    reads = [FrameRead(i, np.full((2, 2), GAMMA)) for i in range(6)]
    reads[3] = FrameRead(3, None, "unreadable", "frame 3: broken")
    timing = drop_recording.RecordingTiming(fps=4.0, start_s=10.0, source="[optics] fps")
    df = drop_recording.measure_drop_recording(
        reads, experiment=_drop_experiment(), rpm=6000.0, name="D_6000", timing=timing
    )
    assert df["time_s"].tolist() == pytest.approx([10.0, 10.25, 10.5, 10.75, 11.0, 11.25])
    assert (
        df.loc[3, "unreadable"] and not df.loc[3, "usable"] and df.loc[3, "flags"] == "unreadable"
    )
    assert df["read_error"].tolist()[3] == "frame 3: broken" and df["equilibrated"].all()
    assert df["steady"].tolist() == [True, True, True, False, True, True]
    row = aggregate_drop_recordings(df, experiment=_drop_experiment()).iloc[0]
    assert row["n_frames_dropped"] == 1 and "frames_dropped" in row["flags"]
    assert row["time_s"] == pytest.approx(10.5)  # median of the plateau frames' times
