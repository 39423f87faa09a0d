"""Per-recording analysis, steady frames, per-rpm aggregation, quality flags and bad input."""

from __future__ import annotations

import json
import pickle
import shutil

import numpy as np
import pandas as pd
import pytest
import tifffile
from sample_copies import analyse, copy_bead

from sdt_pipeline import measure
from sdt_pipeline.checks import frame_outliers
from sdt_pipeline.config import Experiment, Optics, Sample, load_experiment
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.measure import (
    FRAME_COLUMNS,
    RPM_COLUMNS,
    aggregate_recordings,
    analyze_recording,
    bead_R0,
    buoyancy_omega_rad_s,
    delta0_um,
    frame_edges,
    frame_wall_options,
    mark_steady,
    measure_frame,
)
from sdt_pipeline.measure.recording import mark_outliers
from sdt_pipeline.recordings import Recording, find_beads, read_frames, scan_recordings
from sdt_pipeline.synth import (
    RenderSettings,
    binned_settings,
    render_frame,
    spheroid_contour_rz,
    synthesize_bead,
)

SAMPLE = Sample(rho_bead_kg_m3=997.0, rho_fluid_kg_m3=1900.0)
# a 4x4-binned camera (650 x 487 px of 9.2 µm): fast renders, same optics
SMALL = binned_settings(RenderSettings(), 4)
OPTICS = Optics(SMALL.pixel_size_um, SMALL.refractive_index, "horizontal")
EXPERIMENT = Experiment(optics=OPTICS, sample=SAMPLE)


def spheroid(d, r0=730.0):
    b = r0 / d ** (1 / 3)
    return spheroid_contour_rz(b, d * b)


@pytest.fixture(scope="module")
def bead(tmp_path_factory):
    """A synthetic bead: 3 rpm x 7 frames (2 transient), 4x4-binned TIFF stacks."""
    out = tmp_path_factory.mktemp("video")
    return synthesize_bead(
        out,
        rpm=[6000, 10000, 14000],
        G0_Pa=8.0,
        Gamma_N_m=0.03,
        R0_um=730.0,
        source="table",
        binning=4,
        n_frames=7,
        n_transient=2,
        fmt="tiff",
        seed=3,
        write_R0=False,
    )


@pytest.fixture(scope="module")
def analysed(bead):
    (bead_dir,) = find_beads(bead.bead_dir.parent)
    exp = load_experiment(bead_dir, bead.bead_dir.parent)
    scan = scan_recordings(bead_dir, exp)
    assert not scan.problems
    frames = pd.concat([analyze_recording(r, exp) for r in scan.recordings], ignore_index=True)
    return exp, frames, aggregate_recordings(frames, experiment=exp)


def test_frames_table(analysed, bead):
    _, frames, _ = analysed
    assert list(frames.columns) == FRAME_COLUMNS
    assert len(frames) == 21
    truth = bead.frames
    merged = frames.merge(truth, on=["recording", "frame"], suffixes=("", "_true"))
    # transients are dropped, steady frames kept
    assert (merged["steady"] == ~merged["transient"]).all()
    steady = merged[~merged["transient"]]
    err = steady["aspect_ratio"] / steady["aspect_ratio_true"] - 1
    assert np.abs(err).max() < 3e-3
    assert np.abs(steady["offset_um"] - steady["offset_um_true"]).max() < OPTICS.pixel_size_um / (
        OPTICS.refractive_index
    )


def test_per_rpm_table(analysed, bead):
    exp, _, per_rpm = analysed
    assert list(per_rpm.columns) == RPM_COLUMNS
    assert list(per_rpm["rpm"]) == [6000, 10000, 14000]
    truth = bead.frames[~bead.frames["transient"]].groupby("rpm")["aspect_ratio"].median()
    np.testing.assert_allclose(per_rpm["aspect_ratio"], truth.to_numpy(), rtol=3e-3)
    assert (per_rpm["n_frames"] == 5).all() and (per_rpm["n_transient"] == 2).all()
    assert (per_rpm["aspect_ratio_err"] > 0).all()
    assert (per_rpm["aspect_ratio_err"] < 2e-3 * per_rpm["aspect_ratio"]).all()
    np.testing.assert_allclose(per_rpm["omega_rad_s"], 2 * np.pi * per_rpm["rpm"] / 60)
    np.testing.assert_allclose(per_rpm["delta0_um"], delta0_um(SAMPLE, per_rpm["omega_rad_s"]))
    for flags in per_rpm["flags"]:
        words = set(flags.split(";")) - {""}
        assert words <= {"transient", "few_frames", "buoyancy"}, flags
    r0 = bead_R0(per_rpm, experiment=exp)
    assert r0.source == "volume" and r0.n_rpm == 3
    assert r0.R0_um == pytest.approx(bead.truth["R0_from_volume_um"], rel=5e-3)
    assert 0 < r0.R0_err_um < 5 and r0.spread_rel < 0.01
    assert pickle.loads(pickle.dumps(per_rpm)).equals(per_rpm)


def test_frame_edges_are_the_points_the_measurement_used(analysed, monkeypatch):
    exp, frames, _ = analysed
    recording = scan_recordings(exp.sources[-1].parent, exp).recordings[0]
    rows = frames[frames["recording"] == recording.name].reset_index(drop=True)
    images = list(read_frames(recording.path, native=True))
    fit_edges = measure.frame.fit_edges
    fitted = []

    def keep_fit(*args, **kwargs):  # the real edge fit, its points kept
        edges = fit_edges(*args, **kwargs)
        fitted.append(edges.boundary_px_rc)
        return edges

    monkeypatch.setattr(measure.frame, "fit_edges", keep_fit)  # where measure_frame finds it
    settings = {"optics": exp.optics, "capillary_diameter_mm": exp.sample.capillary_diameter_mm}
    # a frame that searched the walls itself and one that got the recording's axis
    for index in (1, measure.WALL_SEARCH_FRAMES + 1):
        options = frame_wall_options(rows.iloc[index])
        assert options["find_axis"] == (index < measure.WALL_SEARCH_FRAMES)
        row = measure_frame(images[index], **settings, **options)
        # the options are the analysis's: the same measurement as in the frame table
        assert row["d_max_um"] == rows.loc[index, "d_max_um"]
        assert row["aspect_ratio"] == rows.loc[index, "aspect_ratio"]
        edges = frame_edges(images[index], **settings, **options)
        assert edges.shape == (row["n_edge_points"], 2) and edges.shape[0] > 0
        np.testing.assert_array_equal(edges, fitted[-2])  # the points measure_frame fitted


def test_frame_edges_of_a_frame_without_bead():
    edges = frame_edges(np.zeros((64, 96)), optics=OPTICS)
    assert edges.shape == (0, 2)


def test_buoyancy_threshold_matches_the_paper():
    # paper: offset below 7 µm for ω > 800 rad/s (water in Fomblin Y, R0 ≈ 730 µm)
    assert delta0_um(SAMPLE, 800.0) == pytest.approx(7.3, abs=0.1)
    assert buoyancy_omega_rad_s(SAMPLE, 730.0) == pytest.approx(800, rel=0.01)


def frame_rows(rpm, ars, *, r0=730.0, offset=1.0, name=None, d_min=1000.0, **flags):
    rows = []
    for i, ar in enumerate(ars):
        row = dict.fromkeys(FRAME_COLUMNS, np.nan)
        row.update(dict.fromkeys(["no_bead", "clipped", "saturated", "multiple"], False))
        row.update(low_contrast=False, no_edge=False, no_axis=False, usable=True, flags="")
        row.update(recording=name or f"r{rpm}", rpm=rpm, omega_rad_s=2 * np.pi * rpm / 60)
        row.update(frame=i, aspect_ratio=ar, R0_um=r0, offset_um=offset, d_min_um=d_min)
        row.update(d_max_um=ar * d_min, **flags)
        rows.append(row)
    df = pd.DataFrame(rows, columns=FRAME_COLUMNS)
    df["steady"] = mark_steady(df)
    return df


def test_steady_state_detection():
    rng = np.random.default_rng(0)
    settle = [1.5, 1.7, 1.85, 1.95, 1.99]
    ars = settle + list(2.0 + 1e-4 * rng.standard_normal(15))
    df = frame_rows(9000, ars)
    assert not df["steady"][:4].any() and df["steady"][5:].all()
    flat = frame_rows(9000, 2.0 + 1e-4 * rng.standard_normal(12))
    assert flat["steady"].all()
    assert frame_rows(9000, [1.5])["steady"].all()  # one frame: nothing to tell


@pytest.mark.parametrize(
    ("d", "steady"),
    [
        ([2.0, 2.0001, 1.9999], [True] * 3),  # 3 frames agreeing to 1e-4: steady
        ([2.0, 2.0001, 1.9999, 2.0], [True] * 4),
        ([1.5, 2.0, 2.0], [False, True, True]),  # a transient still told from 3 frames
        ([1.43, 1.64, 1.857, 1.8569], [False, False, True, True]),  # sdt-synth's 4 frames
        ([1.43, 1.64, 1.857], [False] * 3),  # one settled frame: not steady
    ],
)
def test_three_or_four_frames_that_agree_are_steady(d, steady):
    assert list(frame_rows(9000, d)["steady"]) == steady


def test_offset_flags_mean_an_offset_the_buoyancy_does_not_explain():
    # 3000 rpm: the buoyancy sets the bead delta0 ≈ 45 µm off the axis, > 2 % of d_min
    delta0 = float(delta0_um(SAMPLE, 2 * np.pi * 3000 / 60))
    assert delta0 > 0.02 * 1000.0
    frames = pd.concat(
        [
            frame_rows(3000, [1.1] * 6, offset=delta0 + 1.0, name="at"),  # where it sits
            frame_rows(3000, [1.1] * 6, offset=-delta0, name="below"),
            frame_rows(3000, [1.1] * 6, offset=delta0 + 60.0, name="off"),  # the axis is off
        ],
        ignore_index=True,
    )
    out = aggregate_recordings(frames, experiment=Experiment(optics=OPTICS, sample=SAMPLE))
    flags = dict(zip(out["recording"], out["flags"], strict=True))
    assert flags["at"] == flags["below"] == "buoyancy"
    assert "offset_large" in flags["off"] and "offset_inconsistent" in flags["off"]


def test_aggregate_flags_and_bead_R0():
    frames = pd.concat(
        [
            frame_rows(3000, [1.1] * 6),  # slow: buoyancy not negligible
            frame_rows(9000, [2.0] * 6, offset=60.0),  # far off the axis
            frame_rows(10000, [2.2] * 6, offset=30.0, d_min=2000.0),  # > delta0 + 3 px (25 µm)
            frame_rows(12000, [2.5] * 6, r0=745.0),  # volume drift
            frame_rows(13000, [2.6] * 3),  # few frames
            frame_rows(14000, [2.7] * 6, saturated=True),
        ],
        ignore_index=True,
    )
    out = aggregate_recordings(frames, experiment=Experiment(optics=OPTICS, sample=SAMPLE))
    flags = dict(zip(out["rpm"], out["flags"], strict=True))
    assert "buoyancy" in flags[3000] and "buoyancy" not in flags[9000]
    assert "offset_large" in flags[9000] and "offset_inconsistent" in flags[9000]
    assert flags[10000] == "offset_inconsistent"
    assert flags[12000] == "volume_drift"
    assert flags[13000] == "few_frames"
    assert flags[14000] == "saturated"
    assert out.loc[out["rpm"] == 13000, "aspect_ratio_err"].notna().all()
    r0 = bead_R0(out, experiment=Experiment(optics=OPTICS, sample=SAMPLE))
    assert r0.source == "volume" and r0.n_rpm == 4  # few_frames and saturated left out
    assert r0.R0_um == 730.0
    given = Sample(rho_bead_kg_m3=997, rho_fluid_kg_m3=1900, R0_um=700.0, R0_err_um=5.0)
    r0 = bead_R0(out, experiment=Experiment(optics=OPTICS, sample=given))
    assert (r0.R0_um, r0.R0_err_um, r0.source) == (700.0, 5.0, "config")


def write_stack(path, frames):
    tifffile.imwrite(path, np.stack(frames), photometric="minisblack")
    return Recording(path=path, rpm=9000.0, name=path.stem)


def render(contour=None, **kw):
    rng = np.random.default_rng(kw.pop("seed", 0))
    return render_frame(
        contour if contour is not None else spheroid(2.0), settings=SMALL, rng=rng, **kw
    )


def test_bad_recordings_name_the_file(tmp_path):
    junk = tmp_path / "junk.avi"
    junk.write_bytes(b"\x00" * 500)
    with pytest.raises(RecordingError, match=r"junk\.avi: cannot be opened"):
        analyze_recording(Recording(junk, 9000.0, "junk"), EXPERIMENT)

    no_bead = write_stack(tmp_path / "empty.tif", [render(spheroid(1.0, r0=4.0))] * 3)
    with pytest.raises(RecordingError, match=r"empty\.tif: no bead found .* in 3 of 3 frames"):
        analyze_recording(no_bead, EXPERIMENT)

    cut = write_stack(tmp_path / "cut.tif", [render(centre_px_rc=(243.0, 60.0))] * 3)
    with pytest.raises(RecordingError, match=r"cut\.tif: the bead is cut by the frame edge"):
        analyze_recording(cut, EXPERIMENT)

    hot = RenderSettings(**{**SMALL.to_dict(), "bead_peak_fraction": 8.0})
    glare = render_frame(spheroid(2.0), settings=hot, rng=np.random.default_rng(1))
    sat = write_stack(tmp_path / "sat.tif", [glare] * 3)
    with pytest.raises(RecordingError, match=r"sat\.tif: the bead is saturated"):
        analyze_recording(sat, EXPERIMENT)

    no_walls = RenderSettings(**{**SMALL.to_dict(), "wall_fraction": 0.0})
    small = spheroid(1.5, r0=300.0)
    a = render_frame(
        small, settings=no_walls, rng=np.random.default_rng(2), centre_px_rc=(243, 200)
    )
    b = render_frame(
        small, settings=no_walls, rng=np.random.default_rng(3), centre_px_rc=(243, 450)
    )
    twins = write_stack(tmp_path / "twins.tif", [np.maximum(a, b)] * 3)
    with pytest.raises(RecordingError, match=r"twins\.tif: two similar bright objects"):
        analyze_recording(twins, EXPERIMENT)


def test_twin_off_the_axis_is_told_apart_by_the_walls():
    small = spheroid(1.5, r0=250.0)
    on_axis = render(small, seed=4)
    off_axis = render(small, seed=5, centre_px_rc=(243.0, 100.0), offset_um=600.0)
    row = measure_frame(np.maximum(on_axis, off_axis), optics=OPTICS)
    assert row["multiple"] and row["usable"]
    assert row["centroid_col_px"] == pytest.approx((SMALL.frame_shape[1] - 1) / 2, abs=2)


def test_other_recordings_still_analysed(tmp_path, bead):
    bead_dir = tmp_path / "B"
    bead_dir.mkdir()
    (bead_dir / "experiment.toml").write_text(
        "[optics]\npixel_size_um = 9.2\nrefractive_index = 1.299\n"
        "[sample]\nrho_bead_kg_m3 = 997\nrho_fluid_kg_m3 = 1900\n"
    )
    write_stack(bead_dir / "good_9000rpm.tif", [render(seed=s) for s in range(3)])
    write_stack(bead_dir / "nameless.tif", [render()] * 2)
    (bead_dir / "broken_6000rpm.tif").write_bytes(b"II*\x00" + b"\xff" * 64)
    exp = load_experiment(bead_dir)
    scan = scan_recordings(bead_dir, exp)
    assert [str(p).split(": ")[0] for p in scan.problems] == [str(bead_dir / "nameless.tif")]
    results, errors = [], []
    for rec in scan.recordings:
        try:
            results.append(analyze_recording(rec, exp))
        except RecordingError as exc:
            errors.append(str(exc))
    assert len(results) == 1 and results[0]["usable"].all()
    assert len(errors) == 1 and errors[0].startswith(str(bead_dir / "broken_6000rpm.tif"))
    json.dumps(results[0].to_dict(orient="list"), default=str)  # plain, serialisable data


def test_16_bit_colour_video_and_low_contrast(tmp_path):
    import cv2

    contour = spheroid(2.5)
    deep = RenderSettings(**{**SMALL.to_dict(), "bit_depth": 16})
    frame16 = render_frame(contour, settings=deep, rng=np.random.default_rng(8))
    row16 = measure_frame(frame16, optics=OPTICS)
    assert row16["flags"] == "" and row16["aspect_ratio"] == pytest.approx(2.5, rel=3e-3)

    # colour: the bead in green, a flat glare in red and nothing in blue (OpenCV's BGR order)
    frame8 = render_frame(contour, settings=SMALL, rng=np.random.default_rng(9))[:486, :650]
    bgr = np.stack([np.zeros_like(frame8), frame8, np.full_like(frame8, 90)], axis=-1)
    path = tmp_path / "green_9000rpm.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 10, (650, 486))
    for _ in range(3):
        writer.write(bgr)
    writer.release()
    df = analyze_recording(Recording(path, 9000.0, "green"), EXPERIMENT)
    assert len(df) == 3 and df["usable"].all()
    assert df["aspect_ratio"].median() == pytest.approx(2.5, rel=3e-3)

    dim = RenderSettings(**{**SMALL.to_dict(), "bead_peak_fraction": 0.03})
    row = measure_frame(
        render_frame(contour, settings=dim, rng=np.random.default_rng(10)), optics=OPTICS
    )
    assert row["low_contrast"] and "low_contrast" in row["flags"]


def model_d(rpm, *, G0_Pa=8.0, Gamma_N_m=0.03, R0_um=730.0):
    """The model's aspect ratio of a bead at ``rpm`` (water in Fomblin)."""
    import solver

    omega = 2 * np.pi * np.asarray(rpm, float) / 60
    alpha = 903.0 * (R0_um * 1e-6) ** 2 * omega**2 / G0_Pa
    return solver.load_table().aspect_ratio(alpha, Gamma_N_m / (G0_Pa * R0_um * 1e-6))


def test_one_frame_speed_gets_the_pooled_error_and_the_fit_stays_weighted():
    from sdt_pipeline.fit import fit_measurements

    rng = np.random.default_rng(4)
    rpms = [6000, 8000, 10000, 12000, 14000]
    ds = model_d(rpms)
    frames = pd.concat(
        [
            frame_rows(r, d * (1 + 1e-3 * rng.standard_normal(8 if r != 10000 else 1)))
            for r, d in zip(rpms, ds, strict=True)
        ],
        ignore_index=True,
    )
    out = aggregate_recordings(frames, experiment=EXPERIMENT)
    one = out.set_index("rpm").loc[10000.0]
    assert one["n_frames"] == 1 and "few_frames" in one["flags"]
    sigma = measure.pooled_scatter(frames)
    assert sigma == pytest.approx(1e-3, rel=0.5)
    assert one["aspect_ratio_err"] == pytest.approx(sigma * one["aspect_ratio"])
    assert np.isfinite(out["aspect_ratio_err"]).all()
    result = fit_measurements(
        out, R0_um=730.0, rho_bead_kg_m3=997.0, rho_fluid_kg_m3=1900.0, fe_check=False
    )
    assert not any("equal weights" in w for w in result.warnings)
    assert result.G0_Pa == pytest.approx(8.0, rel=0.05)


def test_no_error_anywhere_when_every_speed_has_one_frame():
    frames = pd.concat([frame_rows(r, [d]) for r, d in zip([6000, 9000], [1.5, 2.0], strict=True)])
    out = aggregate_recordings(frames, experiment=EXPERIMENT)
    assert out["aspect_ratio_err"].isna().all()  # the fit then weighs them equally, saying so


def test_a_speed_still_elongating_is_not_steady_and_left_out():
    from sdt_pipeline import flags

    rng = np.random.default_rng(5)
    settling = np.array([1.34, 1.51, 1.596, 1.638, 1.660, 1.681])  # never settles
    settled = [
        frame_rows(r, d * (1 + 1e-4 * rng.standard_normal(8)))
        for r, d in [(6000, 1.6), (12000, 3.0), (15000, 4.5)]
    ]
    frames = pd.concat([*settled, frame_rows(9000, 1.4 * settling)], ignore_index=True)
    out = aggregate_recordings(frames, experiment=EXPERIMENT).set_index("rpm")
    assert "not_steady" in out.loc[9000.0, "flags"]
    assert flags.excluded(out.loc[9000.0, "flags"]) == ["not_steady"]
    assert not any("not_steady" in out.loc[r, "flags"] for r in (6000.0, 12000.0, 15000.0))
    # a whole bead recorded too early: every speed still elongating
    frames = pd.concat([frame_rows(r, k * settling) for r, k in [(6000, 1.0), (9000, 1.4)]])
    out = aggregate_recordings(frames, experiment=EXPERIMENT)
    assert all("not_steady" in f for f in out["flags"])


def test_no_steady_run_at_all_means_no_steady_frame():
    df = frame_rows(9000, [1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 5.0, 2.0, 9.0, 2.0])
    assert not df["steady"].any()
    out = aggregate_recordings(df, experiment=EXPERIMENT)
    assert "not_steady" in out["flags"].iloc[0] and np.isnan(out["aspect_ratio"].iloc[0])


def test_a_frame_far_from_the_rest_of_its_speed_is_an_outlier():
    """One steady frame at another speed's d among agreeing ones: flagged outlier, not used,
    the speed's median and error bar those of the others."""
    d = [2.0, 2.0002, 1.9998, 2.6, 2.0001, 1.9999]
    df = frame_rows(9000, d)
    assert list(mark_outliers(df)) == [False, False, False, True, False, False]
    assert not mark_outliers(frame_rows(9000, [2.0, 2.0004, 1.9996, 2.003, 2.0])).any()
    assert not mark_outliers(frame_rows(9000, [2.0, 2.6])).any()  # two cannot tell


def test_outlier_frames_are_flagged_left_out_and_named(tmp_path):
    bead = copy_bead(tmp_path / "B1", ("6000", "9000", "15000"))
    frame = bead / "B1_9000rpm" / "frame_0005.png"
    shutil.copy(bead / "B1_15000rpm" / "frame_0005.png", frame)
    frames, rpm, _, _ = analyse(bead)
    nine = frames[frames["recording"] == "B1_9000rpm"].set_index("frame")
    assert bool(nine.loc[4, "outlier"]) and "outlier" in nine.loc[4, "flags"]
    assert not nine.loc[4, "usable"] and nine["outlier"].sum() == 1
    row = rpm.set_index("recording").loc["B1_9000rpm"]
    assert (
        row["n_frames"] == nine["steady"].sum() - 1
        and row["aspect_ratio_err"] < 1e-3 * row["aspect_ratio"]
    )
    (line,) = frame_outliers(frames)
    assert line.startswith("B1_9000rpm: frame(s) 4 (d = ") and "outlier, not used" in line


def test_a_frame_the_decoder_refuses_costs_only_that_frame_of_the_recording(tmp_path):
    """A PNG claiming 1.6 gigapixels among B1's frames (OpenCV raises on it): that frame is
    ``unreadable``, named; the recording keeps its other frames and its speed."""
    from test_recordings import _png_claiming

    bead = copy_bead(tmp_path / "B1", ("6000", "9000", "15000"))
    _png_claiming(bead / "B1_9000rpm" / "frame_0007.png", 40000, 40000)
    frames, rpm, _, _ = analyse(bead)
    nine = frames[frames["recording"] == "B1_9000rpm"].set_index("frame")
    assert bool(nine.loc[6, "unreadable"]) and "frame_0007.png" in nine.loc[6, "read_error"]
    assert "frames_dropped" in rpm.set_index("recording").loc["B1_9000rpm", "flags"]
    assert len(rpm) == 3
