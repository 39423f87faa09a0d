"""The luma of JPEG frames as the measured signal: the rule that decides it, JPEG frame folders
read so (and their ranges as the full read), and d against the truth of a render encoded as
colour MJPG, decoded as luma and as FFmpeg's green channel."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from sdt_pipeline.config import Optics, load_experiment
from sdt_pipeline.measure import measure_recording
from sdt_pipeline.pipeline.cache import FRAME_CODE_MODULES
from sdt_pipeline.pipeline.code_graph import reached_modules
from sdt_pipeline.recordings import iter_frames
from sdt_pipeline.recordings.channels import luma_carries
from sdt_pipeline.recordings.mjpeg import VideoFrames
from sdt_pipeline.recordings.ranges import frame_ranges, iter_range
from sdt_pipeline.synth import RenderSettings, bead_shapes, render_frame

SHAPE = (96, 128)


def _blob(i=0):
    rows, cols = np.mgrid[: SHAPE[0], : SHAPE[1]]
    img = 200 * np.exp(-(((cols - 60 - i) / 24.0) ** 2 + ((rows - 48) / 16.0) ** 2))
    return (img + 10 + np.random.default_rng(i).normal(0, 2, SHAPE)).clip(0, 255)


def _bgr(g, dye):
    """BGR of a grey frame: the dye's channel carries it (weak copies, or a flat level)."""
    flat = np.full_like(g, 20.0)
    return {
        "green": [g / 4 + 3, g, g / 8 + 6],  # fluorescein as the benchmark colours it
        "green-only": [flat, g, flat],
        "white": [0.85 * g, g, 0.95 * g],  # backlit, warm white light
        "red": [g / 8 + 3, g / 6 + 4, g],
        "red-only": [flat, flat, g],
        "blue": [g, flat, flat],
    }[dye]


def _colour(g, dye):
    return np.dstack(_bgr(g, dye)).clip(0, 255).round().astype(np.uint8)


@pytest.mark.parametrize(
    ("dye", "luma"),
    [
        ("green", True),
        ("green-only", True),  # 0.587 of the spread
        ("white", True),
        ("red", False),  # 0.299 + weak copies: 0.40
        ("red-only", False),
        ("blue", False),
    ],
)
def test_the_luma_carries_green_and_white_not_red_or_blue(dye, luma):
    bgr = _colour(_blob(), dye)
    assert luma_carries(bgr, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)) is luma
    assert luma_carries(_blob().astype(np.uint8), _blob().astype(np.uint8))  # grey: itself


def _jpeg_folder(folder, dye, n=6):
    folder.mkdir()
    for i in range(n):
        cv2.imwrite(str(folder / f"frame_{i + 1:03d}.jpg"), _colour(_blob(i), dye))
    return folder


@pytest.mark.parametrize("dye", ["green", "red"])
def test_a_jpeg_folder_is_read_as_its_luma_where_it_carries_the_signal(tmp_path, dye):
    folder = _jpeg_folder(tmp_path / "B1_6000rpm", dye)
    files = sorted(folder.iterdir())
    (folder / "frame_001.jpg").write_bytes(b"\xff\xd8 damaged \xff\xd9")  # the next decides
    reads = list(iter_frames(folder, native=True))
    assert reads[0].loss == "unreadable" and "frame_001.jpg" in reads[0].reason
    for read, f in zip(reads[1:], files[1:], strict=True):
        if dye == "green":  # libjpeg's luma plane, as stored
            want = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        else:  # the red channel of the colour decode (frames in RGB order)
            want = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)[:, :, 2]
        np.testing.assert_array_equal(read.image, want)
    ranges = frame_ranges(folder, reads[:4])
    assert ranges is not None
    assert (ranges.decoder, ranges.channel) == (("luma", None) if dye == "green" else ("", 0))
    for a, b in zip(iter_range(ranges, 2, 5, native=True), reads[2:5], strict=True):
        np.testing.assert_array_equal(a.image, b.image)
    (one,) = iter_frames(files[1], native=True)  # one JPEG image: a one-frame recording
    np.testing.assert_array_equal(one.image, reads[1].image)


def _mjpg(path, frames, quality):
    """A colour MJPG AVI of ``frames`` at a JPEG quality (OpenCV's own MJPG writer)."""
    writer = cv2.VideoWriter(
        str(path), cv2.CAP_OPENCV_MJPEG, cv2.VideoWriter_fourcc(*"MJPG"), 10,
        frames[0].shape[1::-1], True,
    )  # fmt: skip
    writer.set(cv2.VIDEOWRITER_PROP_QUALITY, quality)
    for frame in frames:
        writer.write(frame)
    writer.release()
    return path


def test_d_from_the_luma_of_colour_mjpg_is_within_0p05_percent_of_the_truth(tmp_path):
    """A render of the model table's shape at d ~ 2.16 (the paper's pixels, 1950 x 1400), as
    colour MJPG at quality 80: the luma's d is within 0.05 % of the truth, as close as
    FFmpeg's green channel is (both within 0.01 % of the lossless frames' d: JPEG's part of the
    error; 1e-5 measured)."""
    settings = RenderSettings(frame_shape=(1950, 1400))  # the paper's camera, the bead's width
    shapes = bead_shapes(
        [9000], G0_Pa=12.0, Gamma_N_m=0.03, R0_um=800.0,
        rho_bead_kg_m3=997, rho_fluid_kg_m3=1900, source="table",
    )  # fmt: skip
    truth = float(shapes.aspect_ratio[0])
    rng = np.random.default_rng(3)
    grey = [render_frame(shapes.contours_rz_um[0], settings=settings, rng=rng) for _ in range(2)]
    grey = [np.asarray(g).astype(np.uint8) for g in grey]
    colour = [_colour(g.astype(float), "green") for g in grey]
    path = _mjpg(tmp_path / "B1_9000rpm.avi", colour, 80)
    with VideoFrames(path, decoder="ffmpeg") as video:
        green = []
        while (frame := video.read()) is not None:
            green.append(frame[:, :, 1].copy())
    with VideoFrames(path) as video:
        assert video.decoder == "libjpeg-luma"
    luma = [read.image for read in iter_frames(path, native=True)]
    optics = Optics(settings.pixel_size_um, settings.refractive_index, "horizontal")

    def d(frames):
        table = measure_recording(frames, optics=optics, rpm=9000)
        assert table["usable"].all()
        return float(table["aspect_ratio"].median())

    lossless, d_luma, d_green = d(grey), d(luma), d(green)
    assert abs(d_luma / truth - 1) < 5e-4
    assert abs(d_green / truth - 1) < 5e-4
    assert abs(d_luma - lossless) / truth < 1e-4
    assert abs(d_green - lossless) / truth < 1e-4


def test_the_decoders_and_the_rule_are_in_the_frame_tables_cache_key():
    """Which decoder reads a file follows from its content and this code: both are in a frame
    table's key (its hash, and the frame stage's code as imported), so editing the rule or the
    decoders invalidates the tables they made."""
    reached = reached_modules(FRAME_CODE_MODULES)
    for module in ("channels", "mjpeg", "formats", "ranges"):
        assert f"sdt_pipeline.recordings.{module}" in reached


def test_the_decoder_libraries_are_in_the_frame_tables_cache_key(monkeypatch):
    """Another build of the decoders may decode other pixels: its versions change the key."""
    from sdt_pipeline.pipeline import cache

    experiment = load_experiment(Path(__file__).resolve().parents[1] / "sample_frames" / "B1")
    before = cache.frame_settings_key(experiment, 6000.0)
    monkeypatch.setattr(cache, "decoder_versions", lambda: "opencv 0.0, imagecodecs 0.0")
    assert cache.frame_settings_key(experiment, 6000.0) != before
