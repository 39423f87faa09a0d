"""Finding beads and recordings, rpm from manifest or name, and the frame readers."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import tifffile
from helpers import BEAD_TOML as TOML
from hypothesis import given, settings
from hypothesis import strategies as st

from sdt_pipeline.config import load_experiment
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.pipeline import plan_run
from sdt_pipeline.recordings import (
    Recording,
    announced_frames,
    count_frames,
    describe_run,
    find_beads,
    find_recordings,
    iter_frames,
    read_frame,
    read_frames,
    rpm_from_name,
    scan_recordings,
    search_beads,
)
from sdt_pipeline.recordings.naming import frame_sequence


def blob(shape=(48, 64), peak=200, dtype=np.uint8, shift=0):
    rows, cols = np.mgrid[: shape[0], : shape[1]]
    img = peak * np.exp(-(((cols - 32 - shift) / 12.0) ** 2 + ((rows - 24) / 8.0) ** 2))
    return (img + 10).astype(dtype)


def colour_frame(f, colour_channel=1):
    bgr = np.zeros((*f.shape, 3), np.uint8)
    bgr[:, :, colour_channel] = f
    bgr[:, :, 2] = 30  # a flat red channel: bright but without the bead
    return bgr


def write_avi(path, frames, colour_channel=1):
    h, w = frames[0].shape
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (w, h))
    for f in frames:
        writer.write(colour_frame(f, colour_channel))
    writer.release()


@pytest.mark.parametrize(
    ("name", "rpm"),
    [
        ("B1_6000rpm", 6000),
        ("6000 RPM", 6000),
        ("bead-7500.5rpm-x", 7500.5),
        ("12000_Rpm", 12000),
        ("B1_fast", None),
        ("3000rpms_b", None),
    ],
)
def test_rpm_from_name(name, rpm):
    assert rpm_from_name(name) == rpm


def test_two_rpms_in_a_name():
    with pytest.raises(RecordingError, match="several rpm"):
        rpm_from_name("6000rpm_to_9000rpm")


def test_video_colour_picks_the_fluorescence_channel_and_counts_by_decoding(tmp_path):
    frames = [blob(shift=i) for i in range(7)]
    write_avi(tmp_path / "B1_6000rpm.avi", frames)
    out = list(read_frames(tmp_path / "B1_6000rpm.avi"))
    assert len(out) == 7 == count_frames(tmp_path / "B1_6000rpm.avi")
    assert out[0].dtype == np.float64 and out[0].shape == (48, 64)
    # green carries the blob, not the flat red channel; the luma (0.587 of the green) carries
    # it too, and is what an MJPG's packets give (lossy, so compare loosely)
    luma = cv2.cvtColor(colour_frame(frames[3]), cv2.COLOR_BGR2GRAY)
    assert np.abs(out[3] - luma).mean() < 4
    assert np.argmax(out[6].max(axis=0)) == np.argmax(frames[6].max(axis=0))


def test_truncated_and_unreadable_videos(tmp_path):
    rng = np.random.default_rng(1)
    write_avi(tmp_path / "a.avi", [rng.integers(0, 255, (48, 64), dtype=np.uint8)] * 20)
    data = (tmp_path / "a.avi").read_bytes()
    (tmp_path / "cut.avi").write_bytes(data[: len(data) // 2])
    cut_short = r"cut.avi: truncated or damaged video \(decoding stopped after \d+ of"
    with pytest.raises(RecordingError, match=cut_short):
        list(read_frames(tmp_path / "cut.avi"))
    (tmp_path / "junk.avi").write_bytes(b"not a video" * 50)
    with pytest.raises(RecordingError, match=r"junk\.avi: cannot be opened as a video"):
        list(read_frames(tmp_path / "junk.avi"))


def test_multipage_tiff_16bit_and_colour(tmp_path):
    stack = np.stack([blob(peak=40000, dtype=np.uint16, shift=i) for i in range(5)])
    tifffile.imwrite(tmp_path / "s.tif", stack)
    out = list(read_frames(tmp_path / "s.tif", native=True))
    assert len(out) == 5 and out[0].dtype == np.uint16
    np.testing.assert_array_equal(out[4], stack[4])
    rgb = np.zeros((3, 48, 64, 3), np.uint8)
    rgb[..., 1] = blob()
    rgb[..., 0] = 60
    tifffile.imwrite(tmp_path / "c.tif", rgb, photometric="rgb")
    out = list(read_frames(tmp_path / "c.tif"))
    assert len(out) == 3
    np.testing.assert_array_equal(out[0], blob().astype(float))
    (tmp_path / "bad.tif").write_bytes(b"II*\x00" + b"\x00" * 10)
    with pytest.raises(RecordingError, match=r"bad\.tif"):
        list(read_frames(tmp_path / "bad.tif"))


@pytest.mark.parametrize(("imagej", "keep"), [(False, 0.6), (True, 0.6), (False, 1.0)])
def test_a_truncated_tiff_stack_flags_the_frames_it_announces_missing(tmp_path, imagej, keep):
    stack = np.stack([blob(peak=40000, dtype=np.uint16, shift=i) for i in range(6)])
    path = tmp_path / "B1_6000rpm.tif"
    tifffile.imwrite(path, stack, compression="zlib", imagej=imagej)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])  # the pages' offsets are in each page
    assert announced_frames(path) == 6  # its ImageDescription's count, not its pages'
    reads = list(iter_frames(path))
    assert [r.index for r in reads] == list(range(6))  # no frame slot disappears
    lost = [r for r in reads if r.image is None]
    if keep == 1.0:
        assert not lost
        return
    missing = [r for r in reads if r.loss == "missing"]
    assert missing and missing[-1].index == 5 and len(lost) < 6
    assert "truncated TIFF stack (it ends after" in missing[0].reason
    assert "frames its ImageDescription announces" in missing[0].reason
    with pytest.raises(RecordingError, match=r"B1_6000rpm\.tif: "):
        list(read_frames(path))
    (tmp_path / "experiment.toml").write_text(TOML)
    (listed,) = describe_run(tmp_path).beads[0].recordings  # sdt-analyze --list
    assert listed.n_frames == 6 and listed.frames_counted_from.endswith("pages: truncated")


def test_compressed_tiff_stacks_and_frames_read_as_uncompressed(tmp_path):
    stack = np.stack([blob(peak=40000, dtype=np.uint16, shift=i) for i in range(3)])
    for compression in ("lzw", "zlib"):
        path = tmp_path / f"{compression}.tif"
        tifffile.imwrite(path, stack, compression=compression, photometric="minisblack")
        assert len(tifffile.TiffFile(path).pages) == len(stack)
        np.testing.assert_array_equal(np.stack(list(read_frames(path, native=True))), stack)
    folder = tmp_path / "9000rpm"
    folder.mkdir()
    for i, frame in enumerate(stack):
        cv2.imwrite(str(folder / f"frame_{i}.tif"), frame)  # OpenCV's TIFF: LZW by default
    assert tifffile.TiffFile(folder / "frame_0.tif").pages[0].compression == 5  # LZW
    np.testing.assert_array_equal(np.stack(list(read_frames(folder, native=True))), stack)


def test_image_folder_natural_order_and_size_check(tmp_path):
    folder = tmp_path / "9000rpm"
    folder.mkdir()
    for i in (1, 2, 10):
        cv2.imwrite(str(folder / f"frame_{i}.png"), blob(peak=1000 * i, dtype=np.uint16))
    out = list(read_frames(folder))
    assert [f.max() for f in out] == [1010, 2010, 10010]
    cv2.imwrite(str(folder / "frame_11.png"), np.zeros((10, 10), np.uint8))
    with pytest.raises(RecordingError, match=r"frame_11\.png: size"):
        list(read_frames(folder))


def test_layouts_find_beads_and_recordings(tmp_path):
    (tmp_path / "experiment.toml").write_text(TOML)
    b1, b2 = tmp_path / "B1", tmp_path / "B2"
    b1.mkdir()
    b2.mkdir()
    write_avi(b1 / "B1_6000rpm.avi", [blob()] * 2)
    tifffile.imwrite(b1 / "B1_9000rpm.tif", np.stack([blob()] * 2))
    (b1 / "12000rpm").mkdir()
    cv2.imwrite(str(b1 / "12000rpm" / "frame_0001.png"), blob())
    tifffile.imwrite(b2 / "first.tif", blob())
    tifffile.imwrite(b2 / "second.tif", blob())
    (b2 / "experiment.toml").write_text('[videos]\n"first.tif" = 7000\n"gone.avi" = 8000\n')
    (tmp_path / "sdt_results").mkdir()
    assert find_beads(tmp_path) == [b1, b2]
    assert find_beads(b1) == [b1]

    recs = find_recordings(b1, load_experiment(b1, tmp_path))
    assert [(r.name, r.rpm) for r in recs] == [
        ("B1_6000rpm", 6000),
        ("B1_9000rpm", 9000),
        ("12000rpm", 12000),
    ]
    assert recs[2].path.is_dir()
    assert recs[0].omega_rad_s == pytest.approx(628.3185, rel=1e-6)

    exp2 = load_experiment(b2, tmp_path)
    scan = scan_recordings(b2, exp2)
    assert scan.recordings == (Recording(b2 / "first.tif", 7000.0, "first"),)
    messages = sorted(str(p) for p in scan.problems)
    assert len(messages) == 2
    assert "gone.avi' matches no recording" in messages[0]
    assert str(b2 / "second.tif") in messages[1] and "no rpm" in messages[1]
    assert find_recordings(b2, exp2) == list(scan.recordings)
    with pytest.raises(RecordingError):
        find_recordings(b2, exp2, strict=True)


def test_a_stray_image_at_the_top_does_not_hide_the_bead_folders(tmp_path):
    b1 = tmp_path / "B1"
    b1.mkdir()
    write_avi(b1 / "B1_6000rpm.avi", [blob()] * 2)
    (b1 / "experiment.toml").write_text(TOML)
    cv2.imwrite(str(tmp_path / "snapshot.png"), blob())
    (tmp_path / "experiment.toml").write_text("[optics]\npixel_size_um = 9.2\n")  # shared, partial
    search = search_beads(tmp_path)
    assert search.beads == (b1,) and find_beads(tmp_path) == [b1] and not search.note
    ((path, why),) = search.ignored
    assert path == tmp_path / "snapshot.png" and "no rpm in its name" in why
    listing = describe_run(tmp_path)
    assert [(b.name, b.error) for b in listing.beads] == [("B1", None)]
    assert listing.lines()[0].startswith(f"ignored: {tmp_path / 'snapshot.png'}: beside the")
    plan = plan_run(tmp_path, out_dir=tmp_path / "out")
    assert [(s.name, len(s.recordings)) for s in plan.samples] == [("B1", 1)]
    # the top's recordings carry an rpm ([videos], or the name): the top is the one sample,
    # its bead folders are listed as not analysed, and the listing says so first
    for name, shared in (
        ("snapshot.png", '[videos]\n"snapshot.png" = 7000\n'),
        ("t_7000rpm.png", ""),
    ):
        (tmp_path / "snapshot.png").rename(tmp_path / name)
        (tmp_path / "experiment.toml").write_text(TOML + shared)
        search = search_beads(tmp_path)
        assert search.beads == (tmp_path,) and [p for p, _ in search.ignored] == [b1]
        assert "(B1): it is analysed as one sample" in search.note
        lines = describe_run(tmp_path).lines()
        assert lines[0] == f"note: {search.note}" and lines[1].startswith(f"ignored: {b1}: ")
        assert not any(line.startswith(f"  ignored: {b1}:") for line in lines)  # said once
        (tmp_path / name).rename(tmp_path / "snapshot.png")
    assert find_beads(b1) == [b1]  # a bead folder given itself


def test_no_recordings(tmp_path):
    with pytest.raises(RecordingError, match="no recordings found"):
        find_beads(tmp_path)
    with pytest.raises(RecordingError, match="not a folder"):
        find_beads(tmp_path / "missing")


@settings(max_examples=60, deadline=None)
@given(
    rpm=st.integers(min_value=1, max_value=99999),
    prefix=st.text(alphabet="ABCxyz_- ", max_size=6),
    sep=st.sampled_from(["", " ", "_", "-"]),
    unit=st.sampled_from(["rpm", "RPM", "Rpm"]),
    suffix=st.sampled_from(["", "_a", " take2", "-B"]),
)
def test_rpm_from_any_reasonable_name(rpm, prefix, sep, unit, suffix):
    assert rpm_from_name(f"{prefix}{rpm}{sep}{unit}{suffix}") == rpm


def test_planar_rgb_tiff_is_one_colour_frame(tmp_path):
    planar = np.zeros((3, 48, 64), np.uint8)
    planar[1] = blob()  # green plane
    planar[0] = 40
    tifffile.imwrite(tmp_path / "p.tif", planar, photometric="rgb", planarconfig="separate")
    out = list(read_frames(tmp_path / "p.tif", native=True))
    assert len(out) == 1
    np.testing.assert_array_equal(out[0], blob())


def test_iter_frames_goes_on_past_lost_frames(tmp_path):
    folder = tmp_path / "9000rpm"
    folder.mkdir()
    cv2.imwrite(str(folder / "frame_1.png"), np.zeros((10, 10), np.uint8))  # odd one first
    for i in (2, 3, 4):
        cv2.imwrite(str(folder / f"frame_{i}.png"), blob(shift=i))
    (folder / "frame_5.png").write_bytes(b"\x89PNG not really")
    reads = list(iter_frames(folder, native=True))
    assert [r.index for r in reads] == [0, 1, 2, 3, 4]
    assert [r.loss for r in reads] == ["unreadable", None, None, None, "unreadable"]
    assert "frame_1.png: size (10, 10) differs from the other frames (48, 64)" in reads[0].reason
    assert "frame_5.png: cannot be read as an image" in reads[4].reason
    assert count_frames(folder) == 3
    np.testing.assert_array_equal(read_frame(folder, 2), blob(shift=3).astype(float))
    with pytest.raises(RecordingError, match=r"frame_5\.png"):
        read_frame(folder, 4)
    rng = np.random.default_rng(1)
    write_avi(tmp_path / "a.avi", [rng.integers(0, 255, (48, 64), dtype=np.uint8)] * 20)
    data = (tmp_path / "a.avi").read_bytes()
    (tmp_path / "cut.avi").write_bytes(data[: len(data) // 2])
    reads = list(iter_frames(tmp_path / "cut.avi"))
    assert len(reads) == 20 == announced_frames(tmp_path / "cut.avi")
    lost = [r for r in reads if r.image is None]
    assert lost and all(r.loss == "missing" for r in lost)
    assert lost[0].index == 20 - len(lost)


def test_frame_folder_by_naming_pattern():
    seq = frame_sequence(["frame_0002.png", "frame_0010.png", "snap_9000rpm.png", "frame_0001.png"])
    assert seq.frames == ("frame_0001.png", "frame_0002.png", "frame_0010.png")
    assert seq.others == ("snap_9000rpm.png",) and seq.template == "frame_#.png"
    assert frame_sequence(["a.png", "b.png"]).frames == ("a.png", "b.png")  # no numbering


def _png_claiming(path, rows, cols):
    """A small PNG whose header claims ``rows × cols`` pixels (its data cut short)."""
    import struct
    import zlib

    def chunk(kind, data):
        crc = struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        return struct.pack(">I", len(data)) + kind + data + crc

    header = struct.pack(">IIBBBBB", cols, rows, 8, 0, 0, 0, 0)
    body = chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(b"\0" * 1000))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + body + chunk(b"IEND", b""))


def test_a_frame_the_decoder_refuses_costs_only_that_frame(tmp_path):
    """OpenCV raises (not returns None) on a PNG claiming 1.6 gigapixels: that frame is lost
    (``unreadable``, its reason naming the file), the folder's other frames are read."""
    folder = tmp_path / "9000rpm"
    folder.mkdir()
    for i in (1, 2, 4):
        cv2.imwrite(str(folder / f"frame_{i}.png"), blob(shift=i))
    _png_claiming(folder / "frame_3.png", 40000, 40000)
    reads = list(iter_frames(folder, native=True))
    assert [r.loss for r in reads] == [None, None, "unreadable", None]
    assert "frame_3.png: cannot be decoded as an image" in reads[2].reason
    assert count_frames(folder) == 3
    with pytest.raises(RecordingError, match=r"frame_3\.png"):
        read_frame(folder, 2)
