"""One recording with speed steps and the instrument's log (a run): the log read however it is
exported, the run cut into segments, each segment analysed as a speed of its own, the
relaxation after each step, the temperature; judged against renders with known truth."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tifffile

from sdt_pipeline.cli.analyze import main as analyze_main
from sdt_pipeline.config import load_experiment
from sdt_pipeline.config.run import LogFormat
from sdt_pipeline.errors import ConfigError
from sdt_pipeline.measure.relaxation import fit_relaxation
from sdt_pipeline.recordings import scan_recordings
from sdt_pipeline.recordings.instrument_log import InstrumentLog, find_segments, read_log
from sdt_pipeline.synth import synthesize_bead
from sdt_pipeline.synth.drop_spec import DropSample
from sdt_pipeline.synth.run import synthesize_drop_run
from sdt_pipeline.synth.settings import RenderSettings, binned_settings
from sdt_pipeline.synth.spec import SynthCamera

# --- the log -----------------------------------------------------------------------------


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_log_plain_csv(tmp_path):
    log = read_log(
        _write(tmp_path / "a.csv", "time_s,rpm,temperature_C\n0,3000,25.0\n1,3001,25.1\n")
    )
    assert log.time_s == (0.0, 1.0) and log.rpm == (3000.0, 3001.0)
    assert log.temperature_C == (25.0, 25.1)


def test_log_german_export_with_preamble_and_decimal_comma(tmp_path):
    text = "Messprotokoll;;\nGeraet: SVT;;\n\nZeit [s];Drehzahl [rpm];Temp [°C]\n"
    text += "0,0;3000,5;24,90\n0,5;3001,5;24,95\n1,0;2999,0;25,00\n"
    log = read_log(_write(tmp_path / "b.csv", text))
    assert log.time_s == (0.0, 0.5, 1.0)
    assert log.rpm == (3000.5, 3001.5, 2999.0)
    assert log.temperature_C == (24.9, 24.95, 25.0)


def test_log_clock_times_tabs_and_named_columns(tmp_path):
    text = "clock\tmotor\tT\n12:00:00\t5000\t20\n12:00:01\t5002\t20\n12:00:03\t4999\t20\n"
    fmt = LogFormat(time_column="clock", rpm_column="motor", temperature_column="T")
    log = read_log(_write(tmp_path / "c.txt", text), fmt)
    assert log.time_s == (0.0, 1.0, 3.0) and log.rpm[0] == 5000.0


def test_log_errors_name_the_file_and_the_key(tmp_path):
    path = _write(tmp_path / "d.csv", "time_s,speed_hz\n0,50\n1,50\n")
    with pytest.raises(ConfigError, match=r"d\.csv: no rpm column .*\[log\] rpm_column"):
        read_log(path)
    path = _write(tmp_path / "e.csv", "time_s,rpm\n0,3000\n2,3000\n1,3000\n")
    with pytest.raises(ConfigError, match=r"e\.csv: column 'time_s': times not increasing"):
        read_log(path)


def test_segments_steps_ramps_and_wander():
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 60.0)
    rpm = np.where(t < 20, 3000.0, 4000.0)
    rpm[(t >= 40)] = 5000.0
    rpm[20:23] = [3300, 3600, 3900]  # a ramp of three samples into 4000
    rpm[40:] *= 1 + 0.02 * (t[40:] - 40) / 20  # 5000 rpm wandering by 2 %
    rpm = rpm * (1 + 1e-3 * rng.normal(size=t.size))
    segs = find_segments(InstrumentLog("log", tuple(t), tuple(rpm)))
    assert [round(s.rpm, -2) for s in segs] == [3000, 4000, 5000, 5100] or len(segs) >= 3
    assert abs(segs[0].rpm / 3000 - 1) < 2e-3 and segs[0].previous_rpm is None
    assert segs[1].start_s >= 23 and abs(segs[1].rpm / 4000 - 1) < 2e-3
    assert segs[0].rpm_spread_rel < 5e-3 and segs[1].rpm_spread_rel < 5e-3
    assert any(s.rpm_spread_rel > 5e-3 for s in segs[2:])


def test_relaxation_fit_recovers_tau_and_says_when_none():
    rng = np.random.default_rng(2)
    t = np.arange(0, 20, 0.5)
    y = 2.0 - 0.3 * np.exp(-t / 2.0) + 1e-3 * rng.normal(size=t.size)
    relax = fit_relaxation(t, y, frame_interval_s=0.5)
    assert abs(relax.tau_s / 2.0 - 1) < 0.05 and relax.tau_err_s < 0.1 and relax.note == ""
    assert 4.0 * 2.0 < relax.settle_s < 5.0 * 2.0
    flat = fit_relaxation(t, 2.0 + 1e-3 * rng.normal(size=t.size), frame_interval_s=0.5)
    assert math.isnan(flat.tau_s) and flat.note == "no relaxation seen"
    line = fit_relaxation(t, 2.0 + 0.01 * t + 1e-4 * rng.normal(size=t.size), frame_interval_s=0.5)
    assert line.note  # a straight drift is no settled exponential approach


def test_relaxation_tail_of_a_step_before_the_frames_and_its_remaining_change():
    """The frames begin 2.5 τ after the step: the tail is still fitted, settles, and its
    remaining change at the frames' times is that of the truth within its error."""
    rng = np.random.default_rng(4)
    t = np.arange(5.0, 20.0, 0.5)
    true_off = -0.5 * np.exp(-t / 2.0)
    relax = fit_relaxation(t, 2.0 + true_off + 1e-3 * rng.normal(size=t.size), frame_interval_s=0.5)
    assert relax.good and abs(relax.fit_tau_s / 2.0 - 1) < 0.1
    off, err = relax.remaining(t)
    assert np.all(np.abs(off - true_off) <= 3 * err + 1e-4)
    assert 5.0 < relax.settle_s < 12.0


# --- settings and bad input --------------------------------------------------------------

_OPTICS = "[optics]\npixel_size_um = 4.6\nrefractive_index = 1.333\nfps = 2.0\n"
_SAMPLE = '[sample]\nkind = "drop"\nrho_drop_kg_m3 = 730.0\nrho_fluid_kg_m3 = 998.0\n'


def _run_folder(tmp_path: Path, videos: str, *, frames: int = 40, log: str | None = None) -> Path:
    folder = tmp_path / "R"
    folder.mkdir()
    tifffile.imwrite(folder / "run.tif", np.zeros((frames, 8, 8), np.uint16))
    if log is not None:
        _write(folder / "run_log.csv", log)
    _write(folder / "experiment.toml", _OPTICS + _SAMPLE + "[videos]\n" + videos + "\n")
    return folder


def _log(t_end: float, steps=((0, 3000), (10, 4000))) -> str:
    rows = ["time_s,rpm,temperature_C"]
    for t in np.arange(0, t_end + 0.5, 1.0):
        rpm = [r for s, r in steps if t >= s][-1]
        rows.append(f"{t:g},{rpm},25")
    return "\n".join(rows) + "\n"


def test_a_run_is_one_recording_per_segment(tmp_path):
    folder = _run_folder(
        tmp_path, '"run.tif" = {rpm_log = "run_log.csv", start_s = 2.0}', log=_log(25)
    )
    scan = scan_recordings(folder, load_experiment(folder))
    assert scan.problems == ()
    names = [r.name for r in scan.recordings]
    assert names == ["run_seg01", "run_seg02"]
    first, second = scan.recordings
    assert (first.run.first_frame, first.run.stop_frame) == (0, 15)  # 2.0 .. 9.0 s
    assert (second.run.first_frame, second.run.stop_frame) == (15, 40)  # 9.5 .. 21.5 s
    assert not first.run.step_seen and second.run.step_seen


def test_a_segments_cache_key_follows_its_log_not_the_folder(tmp_path):
    from sdt_pipeline.pipeline import recording_cache_key

    def keys(folder: Path) -> list[str]:
        experiment = load_experiment(folder)
        scan = scan_recordings(folder, experiment)
        return [recording_cache_key(r, experiment) for r in scan.recordings]

    folder = _run_folder(tmp_path, '"run.tif" = {rpm_log = "run_log.csv"}', log=_log(25))
    before = keys(folder)
    moved = folder.rename(tmp_path / "moved")
    assert keys(moved) == before and len(set(before)) == 2  # a moved folder keeps its tables
    _write(moved / "run_log.csv", _log(25).replace(",25\n", ",26\n"))  # another temperature
    assert not set(keys(moved)) & set(before)


def test_a_runs_file_is_read_once_for_all_its_segments(tmp_path, monkeypatch):
    from sdt_pipeline.pipeline import cache, recording_cache_key

    folder = _run_folder(tmp_path, '"run.tif" = {rpm_log = "run_log.csv"}', log=_log(25))
    experiment = load_experiment(folder)
    segments = scan_recordings(folder, experiment).recordings
    assert len(segments) == 2 and len({r.path for r in segments}) == 1
    alone = [recording_cache_key(r, experiment) for r in segments]  # each reads the file
    read, digest = [], cache.content_digest
    monkeypatch.setattr(cache, "content_digest", lambda p: read.append(p) or digest(p))
    contents = cache.content_digests([r.path for r in segments] + [folder / "run_log.csv"])
    assert sorted(read) == sorted([Path(segments[0].path), folder / "run_log.csv"])  # once each
    keys = [recording_cache_key(r, experiment, content=contents[Path(r.path)]) for r in segments]
    assert keys == alone and len(set(keys)) == 2


def test_schedule_without_log(tmp_path):
    entry = '"run.tif" = {schedule = [[-5, 2000], [0, 3000], [10, 4000]]}'
    folder = _run_folder(tmp_path, entry)
    scan = scan_recordings(folder, load_experiment(folder))
    assert [(r.rpm, r.run.first_frame, r.run.stop_frame) for r in scan.recordings] == [
        (3000.0, 0, 20),
        (4000.0, 20, 40),
    ]
    assert scan.problems == ()  # 2000 rpm ended as the video began: not in it


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        (
            '"run.tif" = {rpm_log = "run_log.csv", schedule = [[0, 3000]]}',
            r'experiment\.toml: \[videos\] "run\.tif" gives both rpm_log and schedule',
        ),
        (
            '"run.tif" = {rpm = 3000, rpm_log = "run_log.csv"}',
            r'\[videos\] "run\.tif" gives both rpm and rpm_log',
        ),
        (
            '"run.tif" = {schedule = [[10, 3000], [5, 4000]]}',
            r'\[videos\] "run\.tif" schedule: times not increasing',
        ),
    ],
)
def test_bad_run_settings(tmp_path, entry, message):
    folder = _run_folder(tmp_path, entry, log=_log(25))
    with pytest.raises(ConfigError, match=message):
        load_experiment(folder)


def test_log_not_covering_the_video_names_both_spans(tmp_path):
    folder = _run_folder(
        tmp_path, '"run.tif" = {rpm_log = "run_log.csv", start_s = 12.0}', log=_log(25)
    )
    scan = scan_recordings(folder, load_experiment(folder))
    assert scan.recordings == ()
    (problem,) = scan.problems
    text = str(problem)
    assert 'experiment.toml: [videos] "run.tif"' in text
    assert "covers 0 to 25 s but the video spans 12 to 31.5 s" in text


def test_segment_too_short_to_settle_is_left_out(tmp_path):
    log = _log(25, steps=((0, 3000), (10, 4000), (13, 5000)))
    folder = _run_folder(tmp_path, '"run.tif" = {rpm_log = "run_log.csv"}', log=log, frames=40)
    scan = scan_recordings(folder, load_experiment(folder))
    assert [r.rpm for r in scan.recordings] == [3000.0, 5000.0]
    (problem,) = scan.problems
    assert "segment 2 (10 to 12 s at 4000 rpm" in str(problem)
    assert "too few to settle" in str(problem)


def test_capillary_at_rest_is_no_speed(tmp_path):
    log = _log(25, steps=((0, 0), (5, 3000), (15, 4000)))
    folder = _run_folder(tmp_path, '"run.tif" = {rpm_log = "run_log.csv"}', log=log)
    scan = scan_recordings(folder, load_experiment(folder))
    assert [r.rpm for r in scan.recordings] == [3000.0, 4000.0] and scan.problems == ()
    assert scan.recordings[0].run.first_frame == 9  # after the last sample at rest (4 s)


def test_thermal_densities(tmp_path):
    folder = _run_folder(tmp_path, '"run.tif" = {schedule = [[0, 3000]]}')
    toml = (
        (folder / "experiment.toml")
        .read_text()
        .replace(
            "[videos]",
            "density_reference_C = 20.0\ndrho_drop_dT_kg_m3_K = -0.9\n"
            "drho_fluid_dT_kg_m3_K = -0.2\n[videos]",
        )
    )
    (folder / "experiment.toml").write_text(toml)
    exp = load_experiment(folder)
    assert exp.thermal.delta_rho_kg_m3(268.0, 30.0) == pytest.approx(268.0 + 0.7 * 10.0)
    (folder / "experiment.toml").write_text(toml.replace("density_reference_C = 20.0\n", ""))
    with pytest.raises(ConfigError, match="need density_reference_C"):
        load_experiment(folder)


def test_missing_log_column_is_a_problem_naming_the_log(tmp_path):
    folder = _run_folder(
        tmp_path, '"run.tif" = {rpm_log = "run_log.csv"}', log="time_s,motor\n0,1\n1,1\n"
    )
    (problem,) = scan_recordings(folder, load_experiment(folder)).problems
    assert "run_log.csv: no rpm column" in str(problem) and "[log] rpm_column" in str(problem)


@pytest.mark.parametrize(
    ("log", "message"),
    [
        ("time_s,rpm\n0,3000\n2,3000\n1,3000\n", "times not increasing"),
        ("time_s,motor\n0,1\n1,1\n", "no rpm column"),
        (_log(5), "covers 0 to 5 s but the video spans"),
    ],
)
def test_bad_log_is_the_samples_one_error(tmp_path, capsys, log, message):
    """A run whose only recording has a bad log: the sample fails with the log's error (exit
    1, its row in summary.csv), not a usage error saying no recording has an rpm."""
    folder = _run_folder(tmp_path, '"run.tif" = {rpm_log = "run_log.csv"}', log=log)
    code = analyze_main([str(folder), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and "no recording with a known rpm" not in err and message in err
    (row,) = pd.read_csv(tmp_path / "out" / "summary.csv").to_dict("records")
    assert row["status"] == "failed" and "run_log.csv" in row["message"]
    assert message in row["message"] and err.count(message) == 1


# --- end to end --------------------------------------------------------------------------


def _render_and_analyse(root: Path, *, schedule, tau_s, n_frames, start_s, frame_shape,
                        capillary_um, sample, **options):  # fmt: skip
    """Render a fluorescent 16-bit drop run (2 fps, a 1 Hz log with rpm noise and
    temperature) and analyse it: ``(truth, frames, measurements, out folder)``."""
    camera = SynthCamera(
        settings=RenderSettings(
            pixel_size_um=4.6,
            frame_shape=frame_shape,
            refractive_index=1.333,
            capillary_diameter_um=capillary_um,
            bit_depth=16,
            full_well_e=40000.0,
            read_noise_e=20.0,
            n_dust=0,
        )
    )
    truth = synthesize_drop_run(
        root / "in", schedule=schedule, sample=sample, relaxation_s=tau_s, fps=2.0,
        n_frames=n_frames, start_s=start_s, camera=camera, name="R1", **options,
    )  # fmt: skip
    assert analyze_main([str(root / "in"), "--out", str(root / "out"), "--quiet"]) == 0
    out = root / "out" / "R1"
    return truth, pd.read_csv(out / "frames.csv"), pd.read_csv(out / "measurements.csv"), out


def _check_run(truth, frames, table, out, *, n_steps: int) -> None:
    """The analyze-run bar: every step found (rpm within 0.5 %), per-step L/D within 0.5 %
    where L/D >= 1.1, the drop's Γ within 1 %, >= 90 % of the frames in the first 2τ after
    each step not steady and >= 90 % of those after 5τ steady, τ within 20 % for the steps
    after the first; frames.csv has rpm, temperature_C and steady."""
    tau = truth["relaxation_s"]
    assert {"rpm", "rpm_log", "temperature_C", "steady", "segment", "time_s"} <= set(frames)
    assert len(table) == len(truth["recordings"]) == n_steps
    table = table.sort_values("start_s").reset_index(drop=True)
    for seg, (_, row) in zip(truth["recordings"], table.iterrows(), strict=True):
        assert abs(row["rpm"] / seg["rpm"] - 1) < 5e-3
        if seg["aspect_ratio"] >= 1.1:
            assert abs(row["aspect_ratio"] / seg["aspect_ratio"] - 1) < 5e-3
        # a segment whose step precedes the video is judged by its shape's tail too
        assert "not_equilibrated" not in str(row["flags"]), (seg["start_s"], row["flags"])
        if seg["step_in_video"]:
            assert abs(row["relaxation_time_s"] / tau - 1) < 0.2
            t = frames["time_s"] - seg["start_s"]
            early = frames[(t >= 0) & (t < 2 * tau)]
            late = frames[(t >= 5 * tau) & (frames["time_s"] < seg["end_s"])]
            assert (~early["steady"].astype(bool)).mean() >= 0.9
            assert late["steady"].astype(bool).mean() >= 0.9
        else:
            assert math.isnan(row["relaxation_time_s"])
            assert "not in the video" in row["relaxation_note"]
    assert not frames["no_axis"].any()  # the capillary's walls are in the frames
    fit = json.loads((out / "fit.json").read_text())
    assert abs(fit["Gamma_mN_m"] / truth["Gamma_mN_m"] - 1) < 0.01


def test_drop_run_against_truth(tmp_path):
    """A small run: 4 steps of 10 s at 2 fps, τ = 1 s, the video from log time 3 s."""
    schedule = [(0.0, 8000.0), (10.0, 10000.0), (20.0, 12500.0), (30.0, 15000.0)]
    result = _render_and_analyse(
        tmp_path, schedule=schedule, tau_s=1.0, n_frames=74, start_s=3.0,
        frame_shape=(200, 200), capillary_um=600.0, sample=DropSample(3e-4, 150.0, 730.0, 998.0),
        temperature_drift_C=0.8,
    )  # fmt: skip
    _check_run(*result, n_steps=4)
    _, _, table, out = result
    # the temperature drifts by 0.8 °C over the log: said as a warning
    fit = json.loads((out / "fit.json").read_text())
    assert any("temperature varies" in w["text"] for w in fit["sample_warnings"])
    assert table.sort_values("start_s")["temperature_C"].is_monotonic_increasing


def test_run_step_before_the_video_and_l_over_d_within_its_error(tmp_path):
    """The new-user render (brightfield, τ = 2 s, the video from 2.5 τ after the first step):
    the first segment is judged by its shape's tail (equilibrated, the drop plain fitted), and
    each segment's L/D, freed of the approach's remaining change, is within 2.5 of its error
    of the truth (it was 3 to 6 below)."""
    truth, _, table, out = _render_and_analyse(
        tmp_path, schedule=[(0.0, 11000.0), (15.0, 14000.0)], tau_s=2.0, n_frames=50,
        start_s=5.0, frame_shape=(200, 200), capillary_um=600.0,
        sample=DropSample(3e-4, 150.0, 730.0, 998.0), imaging="brightfield", seed=5,
    )  # fmt: skip
    table = table.sort_values("start_s").reset_index(drop=True)
    for seg, (_, row) in zip(truth["recordings"], table.iterrows(), strict=True):
        z = (row["aspect_ratio"] - seg["aspect_ratio"]) / row["aspect_ratio_err"]
        assert abs(z) < 2.5, (seg["start_s"], row["aspect_ratio"], seg["aspect_ratio"], z)
        assert "not_equilibrated" not in str(row["flags"])
        assert row["aspect_ratio_settle_corr"] != 0.0
    assert "not in the video" in table.loc[0, "relaxation_note"]
    (summary,) = pd.read_csv(out.parent / "summary.csv").to_dict("records")
    assert summary["status"] == "fitted", summary["message"]
    checks = json.loads((out / "fit.json").read_text())
    text = json.dumps(checks, ensure_ascii=False)
    assert "times unknown" not in text and "dynamic tension" not in text


@pytest.mark.slow
def test_analyze_run_bar(tmp_path):
    """The analyze-run bar's set-up: five steps of 20 s at 2 fps, a 16-bit fluorescent stack,
    the 1 Hz log with 0.2 % rpm noise and temperature, the video from log time 12 s, τ = 2 s
    (L/D 1.11 to 2.03)."""
    schedule = [(0.0, 4000.0), (20.0, 6000.0), (40.0, 8000.0), (60.0, 10000.0), (80.0, 12000.0)]
    result = _render_and_analyse(
        tmp_path, schedule=schedule, tau_s=2.0, n_frames=176, start_s=12.0,
        frame_shape=(260, 360), capillary_um=800.0, sample=DropSample(1.5e-3, 300.0, 730.0, 998.0),
        rpm_noise_rel=2e-3, seed=5,
    )  # fmt: skip
    _check_run(*result, n_steps=5)


# --- the same bead both ways ---------------------------------------------------------------


def test_same_bead_per_speed_files_and_one_run_agree(tmp_path):
    rpm = [6000, 8000, 10000, 12000, 14000]
    bead = synthesize_bead(
        tmp_path / "files", rpm=rpm, G0_Pa=8, Gamma_N_m=0.030, R0_um=750, source="table",
        settings=binned_settings(RenderSettings(), 4), n_frames=10, n_transient=2, fmt="tiff",
        seed=3, name="B1",
    )  # fmt: skip
    run_dir = tmp_path / "run" / "B1"
    run_dir.mkdir(parents=True)
    stacks = [tifffile.imread(bead.bead_dir / f"B1_{r}rpm.tif") for r in rpm]
    tifffile.imwrite(run_dir / "B1_run.tif", np.concatenate(stacks))
    toml = (bead.bead_dir / "experiment.toml").read_text()
    toml = toml.replace("[optics]\n", "[optics]\nfps = 2.0\n")
    schedule = ", ".join(f"[{5 * i}, {r}]" for i, r in enumerate(rpm))
    entry = f'"B1_run.tif" = {{schedule = [{schedule}]}}\n'
    toml = toml + "\n[videos]\n" + entry if "[videos]" not in toml else toml + entry
    _write(run_dir / "experiment.toml", toml)
    results = {}
    for name, folder in (("files", tmp_path / "files"), ("run", tmp_path / "run")):
        assert analyze_main([str(folder), "--out", str(tmp_path / f"out_{name}"), "--no-fem",
                             "--quiet"]) == 0  # fmt: skip
        results[name] = json.loads((tmp_path / f"out_{name}" / "B1" / "fit.json").read_text())
    a, b = results["files"], results["run"]
    for key in ("G0_Pa", "Gamma_mN_m"):
        err = math.hypot(a[f"{key.split('_')[0]}_err_{key.split('_', 1)[1]}"],
                         b[f"{key.split('_')[0]}_err_{key.split('_', 1)[1]}"])  # fmt: skip
        assert abs(a[key] - b[key]) <= err, (key, a[key], b[key], err)
    table = pd.read_csv(tmp_path / "out_run" / "B1" / "measurements.csv")
    assert sorted(table["rpm"]) == rpm and {"start_s", "end_s", "relaxation_time_s"} <= set(table)


# --- the shipped run (sample_frames/R1, analysed by `make demo`) ----------------------------


def test_shipped_run_against_its_truth(sample, full_run):
    code, out = full_run
    assert code == 0
    truth = json.loads((sample / "R1" / "truth.json").read_text())
    frames = pd.read_csv(out / "R1" / "frames.csv")
    table = pd.read_csv(out / "R1" / "measurements.csv")
    _check_run(truth, frames, table, out / "R1", n_steps=4)


def test_sdt_synth_renders_a_run_with_its_log(tmp_path, capsys):
    from sdt_pipeline.cli.synth import main as synth_main

    args = [str(tmp_path), "--kind", "drop", "--name", "R9", "--Gamma-mN-m", "0.3",
            "--radius-um", "150", "--rho-drop", "730", "--schedule", "0:8000", "5:10000",
            "--fps", "2", "--frames", "20", "--run-start-s", "0.5", "--pixel-size-um", "4.6",
            "--frame-shape", "120", "160", "--capillary-diameter-um", "600",
            "--log-style", "excel-de", "--n-dust", "0"]  # fmt: skip
    assert synth_main(args) == 0
    assert "R9_run.tif: a run of a drop" in capsys.readouterr().out
    folder = tmp_path / "R9"
    truth = json.loads((folder / "truth.json").read_text())
    assert [s["rpm"] for s in truth["recordings"]] == [8000.0, 10000.0]
    assert len(truth["frames"]) == 20 and truth["start_s"] == 0.5
    scan = scan_recordings(folder, load_experiment(folder))  # the German log is read as such
    assert [round(r.rpm, -2) for r in scan.recordings] == [8000, 10000], scan.problems
    bad = [*args[:-2], "--rpm", "8000", "--name", "R8"]
    assert synth_main(bad) == 2  # a run's speeds come from --schedule
    assert "--rpm: a run's speeds come from --schedule" in capsys.readouterr().err


def test_sdt_synth_run_honours_allow_clipping(tmp_path, capsys):
    """A run's drop that does not fit the frame is an error unless --allow-clipping (the run's
    camera was built without the option, and nothing checked the fit)."""
    from sdt_pipeline.cli.synth import main as synth_main

    args = [str(tmp_path), "--kind", "drop", "--name", "R7", "--Gamma-mN-m", "0.3",
            "--radius-um", "150", "--rho-drop", "730", "--schedule", "0:8000", "--fps", "2",
            "--frames", "2", "--pixel-size-um", "4.6", "--frame-shape", "60", "50",
            "--capillary-diameter-um", "600", "--n-dust", "0"]  # fmt: skip
    assert synth_main(args) == 2
    assert "does not fit in the 60 x 50 px frame" in capsys.readouterr().err
    assert not (tmp_path / "R7").exists()
    assert synth_main([*args, "--allow-clipping"]) == 0
    # what a run does not draw is refused, not ignored
    assert synth_main([*args, "--allow-clipping", "--name", "R6", "--wobble-deg", "1"]) == 2
    assert "--wobble-deg: not drawn in a run (--schedule)" in capsys.readouterr().err
    assert len(json.loads((tmp_path / "R7" / "truth.json").read_text())["frames"]) == 2
