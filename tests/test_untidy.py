"""Folders as they come off lab machines, and faults in the files: copies of sample_frames/B1
with AppleDouble and stray files, nested layouts, excluded recordings, skipped frames, a region
of interest, one corrupt or odd-sized frame, empty files, truncated videos; and the listing of
what a run would analyse. Everything through the library, on a few recordings."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
from sample_copies import RPMS, SAMPLE, copy_bead, optics_line
from sample_copies import analyse as analyse_bead

from sdt_pipeline.config import load_experiment
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.measure import aggregate_recordings, analyze_recording
from sdt_pipeline.recordings import (
    Recording,
    describe_run,
    find_beads,
    iter_frames,
    read_frames,
    scan_recordings,
)


def analyse(bead_dir: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    frames, rpm, _, _ = analyse_bead(bead_dir)
    return frames, rpm


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The tidy copy's frame and per-rpm tables."""
    return analyse(copy_bead(tmp_path_factory.mktemp("tidy") / "B1"))


def write_avi(path: Path, frames: list[np.ndarray]) -> None:
    """A lossless (FFV1) 8-bit grey AVI."""
    h, w = frames[0].shape
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 10, (w, h), False)
    for f in frames:
        writer.write(f)
    writer.release()


def steady_frames_9000() -> list[np.ndarray]:
    """The five steady frames of B1 at 9000 rpm, cut to an even height (FFV1 needs it)."""
    files = sorted((SAMPLE / "B1" / "B1_9000rpm").glob("frame_*.png"))[1:]
    return [cv2.imread(str(f), cv2.IMREAD_UNCHANGED)[:974] for f in files]


def test_apple_double_and_hidden_files_are_ignored_everywhere(tmp_path, reference):
    bead = copy_bead(tmp_path / "B1")
    junk = b"\x00\x05\x16\x07" + b"\x00" * 60  # what macOS writes: not an image
    for folder in bead.iterdir():
        if folder.is_dir():
            (folder / "._frame_0002.png").write_bytes(junk)
            (folder / ".DS_Store").write_bytes(b"x")
    (bead / "._B1_6000rpm").write_bytes(junk)
    (bead / "._experiment.toml").write_bytes(junk)
    scan = scan_recordings(bead, load_experiment(bead))
    assert [r.name for r in scan.recordings] == ["B1_6000rpm", "B1_10000rpm", "B1_15000rpm"]
    assert not scan.problems
    reasons = {p.name: why for p, why in scan.ignored}
    assert "AppleDouble" in reasons["._frame_0002.png"] and "AppleDouble" in reasons["._B1_6000rpm"]
    assert reasons[".DS_Store"] == "hidden file"
    frames, rpm = analyse(bead)
    assert len(frames) == 18 and not frames["unreadable"].any()
    pd.testing.assert_frame_equal(rpm, reference[1])


def test_stray_files_in_a_frame_folder_are_listed_not_read(tmp_path, reference):
    bead = copy_bead(tmp_path / "B1")
    folder = bead / "B1_10000rpm"
    (folder / "preview.avi").write_bytes(b"RIFF" + b"\x00" * 100)
    cv2.imwrite(str(folder / "snapshot_9000rpm.png"), np.zeros((40, 50), np.uint8))
    (folder / "notes.txt").write_text("bead B1, second try")
    scan = scan_recordings(bead, load_experiment(bead))
    assert [r.name for r in scan.recordings] == ["B1_6000rpm", "B1_10000rpm", "B1_15000rpm"]
    assert not scan.problems  # no "[videos] 'B1_10000rpm' matches no recording"
    reasons = {p.name: why for p, why in scan.ignored}
    assert reasons["snapshot_9000rpm.png"] == "does not follow the frames' naming 'frame_#.png'"
    assert "not an image" in reasons["preview.avi"] and "not an image" in reasons["notes.txt"]
    _, rpm = analyse(bead)
    pd.testing.assert_frame_equal(rpm, reference[1])


def test_single_image_recordings_are_not_a_frame_folder(tmp_path):
    bead = tmp_path / "B1"
    bead.mkdir()
    (bead / "experiment.toml").write_text((SAMPLE / "B1" / "experiment.toml").read_text())
    src = SAMPLE / "B1"
    for rpm in RPMS:  # one image per speed, the rpm in each name
        shutil.copy(src / f"B1_{rpm}rpm" / "frame_0003.png", bead / f"shot_{rpm}rpm.png")
    exp = load_experiment(bead)
    exp = type(exp)(exp.optics, exp.sample, {}, exp.sources)
    assert find_beads(tmp_path) == [bead]
    scan = scan_recordings(bead, exp)
    assert [(r.name, r.rpm) for r in scan.recordings] == [
        ("shot_6000rpm", 6000),
        ("shot_10000rpm", 10000),
        ("shot_15000rpm", 15000),
    ]


def test_nested_layout_names_where_recordings_are(tmp_path):
    copy_bead(tmp_path / "2026-12-01" / "B1", rpms=("6000",))
    copy_bead(tmp_path / "2026-12-01" / "B2", rpms=("6000",), bead="B2")
    with pytest.raises(RecordingError) as err:
        find_beads(tmp_path)
    message = str(err.value)
    assert "one level down" in message and "2026-12-01/B1, 2026-12-01/B2" in message
    assert f"e.g. {tmp_path / '2026-12-01'}" in message
    assert find_beads(tmp_path / "2026-12-01") == [
        tmp_path / "2026-12-01" / n for n in ("B1", "B2")
    ]
    with pytest.raises(RecordingError, match="itself a folder of frames"):
        find_beads(tmp_path / "2026-12-01" / "B1" / "B1_6000rpm")


def test_exclude_a_recording_without_moving_files(tmp_path):
    bead = copy_bead(
        tmp_path / "B1",
        edit=lambda t: t + '[recordings]\nexclude = ["B1_10000rpm", "B1_2*"]\n',
    )
    scan = scan_recordings(bead, load_experiment(bead))
    assert [r.name for r in scan.recordings] == ["B1_6000rpm", "B1_15000rpm"]
    assert (bead / "B1_10000rpm", "excluded by [recordings] exclude 'B1_10000rpm'") in scan.ignored
    assert len(scan.problems) == 1
    assert "[recordings] exclude 'B1_2*' matches no recording" in str(scan.problems[0])


def test_skip_frames_and_region_of_interest(tmp_path, reference):
    ref_frames, ref_rpm = reference
    # frame 0 is the transient: skipping it leaves every steady value as it was
    bead = copy_bead(tmp_path / "skip" / "B1", edit=lambda t: t + "[recordings]\nskip_frames = 1\n")
    frames, rpm = analyse(bead)
    assert frames.loc[frames["frame"] == 0, "skipped"].all()
    assert not frames.loc[frames["frame"] == 0, "usable"].any()
    assert not frames["no_axis"].any()  # the skipped frames still served the wall search
    pd.testing.assert_series_equal(rpm["aspect_ratio"], ref_rpm["aspect_ratio"])
    assert (rpm["n_transient"] == 0).all()
    bead = copy_bead(
        tmp_path / "list" / "B1", edit=lambda t: t + "[recordings]\nskip_frames = [0, 3]\n"
    )
    frames, rpm = analyse(bead)
    assert frames.loc[frames["skipped"], "frame"].unique().tolist() == [0, 3]
    assert (rpm["n_frames"] == 4).all()
    # a region of interest: the same bead, positions still in frame pixels
    edit = optics_line("roi_px = [10, 20, 970, 1290]")
    frames, rpm = analyse(copy_bead(tmp_path / "roi" / "B1", edit=edit))
    np.testing.assert_allclose(rpm["aspect_ratio"], ref_rpm["aspect_ratio"], rtol=2e-4)
    np.testing.assert_allclose(frames["centroid_row_px"], ref_frames["centroid_row_px"], atol=0.05)
    # the same axis (a point of it further along, where the region's strips are)
    np.testing.assert_allclose(frames["offset_um"], ref_frames["offset_um"], atol=0.3)
    sep, ref_sep = frames["wall_separation_px"], ref_frames["wall_separation_px"]
    np.testing.assert_allclose(sep, ref_sep, atol=0.2)
    edit = optics_line("roi_px = [0, 0, 2000, 900]")
    bead = copy_bead(tmp_path / "big" / "B1", rpms=("6000",), edit=edit)
    exp = load_experiment(bead)
    with pytest.raises(RecordingError, match=r"B1_6000rpm: \[optics\] roi_px .* beyond the 975 x"):
        analyze_recording(scan_recordings(bead, exp).recordings[0], exp)


def test_one_corrupt_and_one_odd_sized_frame_are_dropped_and_counted(tmp_path, capfd):
    bead = copy_bead(tmp_path / "B1")
    corrupt = bead / "B1_10000rpm" / "frame_0003.png"
    # cut in half: libpng fails in the middle of the image data
    corrupt.write_bytes(corrupt.read_bytes()[: corrupt.stat().st_size // 2])
    odd = bead / "B1_15000rpm" / "frame_0004.png"
    cv2.imwrite(str(odd), np.zeros((100, 120), np.uint8))
    (bead / "B1_6000rpm" / "frame_0005.png").write_bytes(b"")
    capfd.readouterr()
    frames, rpm = analyse(bead)
    err = capfd.readouterr().err
    assert "libpng" not in err and err == ""  # the decoder's words stay off the terminal
    lost = frames[frames["unreadable"]]
    assert len(lost) == 3 and not lost["usable"].any()
    by_name = dict(zip(lost["recording"], lost["read_error"], strict=True))
    assert str(corrupt) in by_name["B1_10000rpm"] and "cannot be read" in by_name["B1_10000rpm"]
    assert "libpng" in by_name["B1_10000rpm"]  # what the library said, in the frame's reason
    assert "size (100, 120) differs" in by_name["B1_15000rpm"]
    assert "empty file (0 bytes)" in by_name["B1_6000rpm"]
    assert (rpm["n_frames_dropped"] == 1).all() and (rpm["n_frames"] == 4).all()
    assert all("frames_dropped" in f and "few_frames" in f for f in rpm["flags"])
    # four steady frames: the error bar is at least the pooled one, finite
    assert np.isfinite(rpm["aspect_ratio_err"]).all()
    with pytest.raises(RecordingError, match=r"frame_0003\.png: cannot be read as an image"):
        list(read_frames(bead / "B1_10000rpm"))


def test_empty_file_is_called_empty(tmp_path):
    (tmp_path / "B1_7000rpm.avi").write_bytes(b"")
    with pytest.raises(RecordingError, match=r"B1_7000rpm\.avi: empty file \(0 bytes\)"):
        list(iter_frames(tmp_path / "B1_7000rpm.avi"))


def test_truncated_video_keeps_its_decodable_frames(tmp_path, capfd):
    steady = steady_frames_9000()
    write_avi(tmp_path / "whole.avi", [steady[i % 5] for i in range(40)])
    data = (tmp_path / "whole.avi").read_bytes()
    (tmp_path / "B1_9000rpm.avi").write_bytes(data[: int(len(data) * 0.95)])  # ~2 frames lost
    exp = load_experiment(SAMPLE / "B1")
    capfd.readouterr()
    whole = analyze_recording(Recording(tmp_path / "whole.avi", 9000.0, "whole"), exp)
    cut = analyze_recording(Recording(tmp_path / "B1_9000rpm.avi", 9000.0, "B1_9000rpm"), exp)
    assert capfd.readouterr().err == ""  # no "[ffv1 @ 0x...]" lines
    assert not whole["missing"].any() and len(whole) == 40
    missing = cut[cut["missing"]]
    assert len(cut) == 40 and 1 <= len(missing) <= 4  # below the old 10 % that passed silently
    assert missing["frame"].tolist() == list(range(40 - len(missing), 40))
    assert "truncated or damaged video (decoding stopped after" in missing["read_error"].iloc[0]
    per_rpm = aggregate_recordings(pd.concat([whole, cut]), experiment=exp)
    row = per_rpm.set_index("recording").loc["B1_9000rpm"]
    assert "truncated" in row["flags"] and row["n_frames_dropped"] == len(missing)
    assert row["n_frames"] == 40 - len(missing)
    np.testing.assert_allclose(row["aspect_ratio"], 2.4817, rtol=2e-4)
    assert "truncated" not in per_rpm.set_index("recording").loc["whole", "flags"]


@pytest.mark.slow
def test_ten_frames_lost_of_a_200_frame_video_are_reported(tmp_path):
    steady = steady_frames_9000()
    write_avi(tmp_path / "whole.avi", [steady[i % 5] for i in range(200)])
    data = (tmp_path / "whole.avi").read_bytes()
    (tmp_path / "cut.avi").write_bytes(data[: int(len(data) * 0.95)])
    reads = list(iter_frames(tmp_path / "cut.avi", native=True))
    lost = [r for r in reads if r.image is None]
    assert len(reads) == 200 and 8 <= len(lost) <= 12
    assert all(r.loss == "missing" for r in lost)


def test_describe_run_lists_what_would_be_analysed(tmp_path):
    video_dir = tmp_path / "run"
    bead = copy_bead(
        video_dir / "B1",
        rpms=("6000", "10000", "15000"),
        edit=lambda t: (
            t.replace('"B1_15000rpm" = 15000', '"B1_15000rpm" = 16000')
            + '[recordings]\nexclude = ["B1_10000rpm"]\n'
        ),
    )
    shutil.copytree(bead / "B1_6000rpm", bead / "B1_6000rpm_repeat")
    (bead / "B1_6000rpm" / "._frame_0001.png").write_bytes(b"\x00")
    (bead / "notes.txt").write_text("x")
    listing = describe_run(video_dir)
    assert [b.name for b in listing.beads] == ["B1"]
    b1 = listing.beads[0]
    assert b1.error is None and b1.settings_files == (bead / "experiment.toml",)
    got = [(r.name, r.rpm, r.rpm_source, r.n_frames) for r in b1.recordings]
    src = f'[videos] "B1_6000rpm" in {bead / "experiment.toml"}'
    assert got == [("B1_6000rpm", 6000, src, 6), ("B1_6000rpm_repeat", 6000, "its name", 6)]
    assert b1.duplicates == (
        f"6000 rpm claimed by B1_6000rpm (from {src}), B1_6000rpm_repeat (from its name)",
    )
    (conflict,) = b1.problems  # the name says 15000, [videos] 16000: left out, both named
    assert 'its name says 15000 rpm but [videos] "B1_15000rpm"' in conflict
    assert "says 16000 rpm" in conflict and str(bead / "experiment.toml") in conflict
    ignored = {p.name: why for p, why in b1.ignored}
    assert ignored["B1_10000rpm"] == "excluded by [recordings] exclude 'B1_10000rpm'"
    assert "AppleDouble" in ignored["._frame_0001.png"]
    assert ignored["notes.txt"] == "not a recording (suffix '.txt')"
    data = listing.to_dict()
    assert data["beads"][0]["recordings"][0]["frames_counted_from"] == "files"
    text = "\n".join(listing.lines())
    assert "B1_6000rpm: 6000 rpm (from [videos]" in text and "ignored:" in text


def test_a_run_says_when_two_recordings_claim_one_rpm(tmp_path, caplog):
    from sdt_pipeline.pipeline import plan_run

    bead = copy_bead(tmp_path / "run" / "B1", rpms=("6000", "10000"))
    shutil.copytree(bead / "B1_6000rpm", bead / "B1_6000rpm_repeat")
    caplog.set_level("WARNING", logger="sdt_pipeline")
    plan_run(tmp_path / "run", out_dir=tmp_path / "out")
    (said,) = [r.getMessage() for r in caplog.records if "claimed by" in r.getMessage()]
    assert "6000 rpm claimed by B1_6000rpm" in said and "B1_6000rpm_repeat" in said


def test_rpm_refinement_within_one_percent_is_taken_from_videos(tmp_path):
    bead = copy_bead(
        tmp_path / "B1",
        rpms=("6000",),
        edit=lambda t: t.replace('"B1_6000rpm" = 6000', '"B1_6000rpm" = 6031.5'),
    )
    scan = scan_recordings(bead, load_experiment(bead))
    assert not scan.problems and scan.recordings[0].rpm == 6031.5
