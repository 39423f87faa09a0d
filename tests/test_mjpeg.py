"""MJPG videos decoded from their JPEG packets' luma: the luma of FFmpeg's decode (nearly),
the fallback to FFmpeg (also for a dye luma does not carry), damaged packets as lost frames,
and ranges read as the full read."""

from __future__ import annotations

import logging
import time

import cv2
import numpy as np
import pytest

from sdt_pipeline.recordings import iter_frames, iter_frames_ahead, mjpeg
from sdt_pipeline.recordings.mjpeg import CUT_SHORT, VideoFrames, jpeg_frame
from sdt_pipeline.recordings.ranges import frame_ranges, iter_range

N_FRAMES = 12
SHAPE = (96, 128)
DAMAGED = 5  # the frame whose packet the tests damage


@pytest.fixture
def packets(monkeypatch):
    """MJPG decoded from its packets (whatever the shipped default)."""
    monkeypatch.setattr(mjpeg, "PACKET_FOURCCS", frozenset({"MJPG"}))


def _grey(i):
    rows, cols = np.mgrid[: SHAPE[0], : SHAPE[1]]
    img = 200 * np.exp(-(((cols - 60 - i) / 24.0) ** 2 + ((rows - 48) / 16.0) ** 2))
    img += 10 + np.random.default_rng(i).normal(0, 2, SHAPE)
    return img.clip(0, 255).astype(np.uint8)


def _bgr(g, dye="green"):
    """A grey frame as BGR: the fluorescence in green (or red), weaker copies in the others."""
    weak = [g // 8 + 6, g // 4 + 3]
    return np.dstack([weak[0], g, weak[1]] if dye == "green" else [*weak, g])


def _write(path, *, colour=True, fourcc="MJPG", dye="green"):
    """A video of N_FRAMES frames (colour: :func:`_bgr`)."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 10, SHAPE[::-1], colour)
    for i in range(N_FRAMES):
        g = _grey(i)
        writer.write(_bgr(g, dye) if colour else g)
    writer.release()
    return path


def _packet_spans(path):
    """(offset, length) of each frame's JPEG packet in the file."""
    cap = cv2.VideoCapture(str(path))
    assert cap.set(cv2.CAP_PROP_FORMAT, -1)
    data, spans, at = path.read_bytes(), [], 0
    while True:
        ok, packet = cap.read()
        if not ok:
            break
        at = data.index(packet.tobytes(), at)
        spans.append((at, packet.size))
        at += packet.size
    cap.release()
    assert len(spans) == N_FRAMES
    return spans


def _damaged(src, dst, edit, frame=DAMAGED):
    """``src`` with the packet of ``frame`` edited in place (same length)."""
    data = bytearray(src.read_bytes())
    at, size = _packet_spans(src)[frame]
    packet = bytearray(data[at : at + size])
    edit(packet)
    data[at : at + size] = packet
    dst.write_bytes(bytes(data))
    return dst


def _break_header(packet):
    at = packet.index(b"\xff\xc0")  # the frame header: its size fields zeroed
    packet[at + 5 : at + 9] = b"\0\0\0\0"


def _ffmpeg_frames(path, signal=lambda bgr: bgr[:, :, 1]):
    """FFmpeg's frames reduced by ``signal`` (the green channel)."""
    with VideoFrames(path, decoder="ffmpeg") as video:
        frames = []
        while (frame := video.read()) is not None:
            frames.append(signal(frame))
    return frames


def _luma(bgr):
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)


def test_jpeg_frame_decodes_whole_packets_only():
    ok, encoded = cv2.imencode(".jpg", np.dstack([_grey(0)] * 3))
    assert ok
    whole = encoded.reshape(1, -1)
    image = jpeg_frame(whole)
    np.testing.assert_array_equal(image, cv2.imdecode(encoded, cv2.IMREAD_UNCHANGED))
    for pad in (7, 3 * mjpeg._EOI_TAIL_BYTES):  # zero padding after the end-of-image marker
        padded = np.concatenate([encoded.ravel(), np.zeros(pad, np.uint8)])
        np.testing.assert_array_equal(jpeg_frame(padded), image)
    for cut in (encoded.size // 2, encoded.size - 2):
        assert jpeg_frame(encoded.ravel()[:cut]) == CUT_SHORT
    half_zeroed = encoded.ravel().copy()
    half_zeroed[encoded.size // 2 :] = 0  # a chunk the writer never filled
    assert jpeg_frame(half_zeroed) == CUT_SHORT
    junk = np.frombuffer(b"\xff\xd8 not a JPEG at all \xff\xd9", np.uint8)
    assert jpeg_frame(junk) == "the JPEG packet cannot be decoded"
    assert jpeg_frame(np.zeros(0, np.uint8)) == "the packet is empty"


@pytest.mark.parametrize("colour", [True, False])
def test_packets_give_the_luma_of_ffmpegs_frames_nearly(tmp_path, packets, colour):
    path = _write(tmp_path / "v.avi", colour=colour)
    with VideoFrames(path) as video:
        assert video.packets and video.decoder == "libjpeg-luma"
    reads = list(iter_frames(path, native=True))
    assert [r.index for r in reads] == list(range(N_FRAMES))
    reference = _ffmpeg_frames(path, _luma)
    for read, ffmpeg in zip(reads, reference, strict=True):
        diff = np.abs(read.image.astype(int) - ffmpeg)
        assert read.image.dtype == np.uint8 and read.image.shape == SHAPE
        assert diff.mean() < 1 and diff.max() <= 8  # another IDCT, colour rounding, upsampling
    for read, i in zip(reads, range(N_FRAMES), strict=True):
        written = _luma(_bgr(_grey(i))) if colour else _grey(i)
        assert np.abs(read.image.astype(int) - written).mean() < 3  # near what was written


def test_a_dye_the_luma_does_not_carry_is_ffmpegs_channel(tmp_path, packets):
    """A red dye keeps 0.299 of its spread in the luma: FFmpeg decodes, its red channel is
    the frame, bit for bit (also in ranges)."""
    path = _write(tmp_path / "red.avi", dye="red")
    with VideoFrames(path) as video:
        assert video.decoder == "ffmpeg"
    reads = list(iter_frames(path, native=True))
    for read, red in zip(reads, _ffmpeg_frames(path, lambda bgr: bgr[:, :, 2]), strict=True):
        np.testing.assert_array_equal(read.image, red)
    ranges = frame_ranges(path, reads[:3])
    assert ranges is not None and (ranges.decoder, ranges.channel) == ("ffmpeg", 2)


def test_falls_back_to_ffmpeg(tmp_path, packets, monkeypatch):
    path = _write(tmp_path / "v.avi")
    reference = _ffmpeg_frames(path)
    # the first packet does not decode: FFmpeg for the whole file
    broken = _damaged(path, tmp_path / "first.avi", _break_header, frame=0)
    with VideoFrames(broken) as video:
        assert not video.packets
    head = list(iter_frames(path, native=True))[:3]
    # another codec
    ffv1 = _write(tmp_path / "f.avi", fourcc="FFV1")
    with VideoFrames(ffv1) as video:
        assert video.opened and not video.packets
    # raw mode cannot be set: FFmpeg's frames, bit for bit, also in ranges
    monkeypatch.setattr(VideoFrames, "_raw", lambda self: False)
    with VideoFrames(path) as video:
        assert not video.packets
    reads = list(iter_frames(path, native=True))
    for read, ffmpeg in zip(reads, reference, strict=True):
        np.testing.assert_array_equal(read.image, ffmpeg)
    ranges = frame_ranges(path, reads[:3])
    assert ranges is not None and ranges.decoder == "ffmpeg"
    assert not np.array_equal(head[0].image, reads[0].image)  # the packets' decode was another


def test_an_undecodable_packet_is_one_unreadable_frame(tmp_path, packets, capfd):
    path = _write(tmp_path / "v.avi")
    intact = list(iter_frames(path, native=True))
    broken = _damaged(path, tmp_path / "broken.avi", _break_header)
    capfd.readouterr()
    reads = list(iter_frames(broken, native=True))
    assert capfd.readouterr().err == ""
    assert [r.index for r in reads] == list(range(N_FRAMES))
    lost = reads[DAMAGED]
    assert lost.image is None and lost.loss == "unreadable"
    assert f"{broken}: frame {DAMAGED}: the JPEG packet cannot be decoded" in lost.reason
    for read, good in zip(reads, intact, strict=True):
        if read.index != DAMAGED:
            np.testing.assert_array_equal(read.image, good.image)


def test_libjpeg_warnings_stay_off_the_terminal(tmp_path, packets, capfd, caplog):
    def garble(packet):
        middle = len(packet) // 2
        packet[middle : middle + 50] = b"\xff" * 50

    broken = _damaged(_write(tmp_path / "v.avi"), tmp_path / "garbled.avi", garble)
    capfd.readouterr()
    with caplog.at_level(logging.DEBUG, logger="sdt_pipeline.recordings.readers"):
        reads = list(iter_frames(broken, native=True))
    assert capfd.readouterr().err == ""
    assert "Corrupt JPEG data" in caplog.text  # what libjpeg said went to the log
    assert all(r.image is not None for r in reads)  # garbled, not lost (as FFmpeg conceals)


def test_a_packet_cut_short_is_lost_never_grey(tmp_path, packets):
    path = _write(tmp_path / "v.avi")
    intact = list(iter_frames(path, native=True))

    def zero_second_half(packet):
        packet[len(packet) // 2 :] = bytes(len(packet) - len(packet) // 2)

    broken = _damaged(path, tmp_path / "cut.avi", zero_second_half)
    reads = list(iter_frames(broken, native=True))
    assert [r.loss for r in reads] == [None] * DAMAGED + ["unreadable"] + [None] * (
        N_FRAMES - DAMAGED - 1
    )
    assert f"{broken}: frame {DAMAGED}: {CUT_SHORT}" in reads[DAMAGED].reason
    np.testing.assert_array_equal(reads[DAMAGED + 1].image, intact[DAMAGED + 1].image)
    # a file that ends inside its last packet: that frame is missing, as a truncated file's
    at, size = _packet_spans(path)[-1]
    short = tmp_path / "short.avi"
    short.write_bytes(path.read_bytes()[: at + size // 2])
    reads = list(iter_frames(short, native=True))
    assert [r.loss for r in reads] == [None] * (N_FRAMES - 1) + ["missing"]
    assert f"decoding stopped after {N_FRAMES - 1} of the {N_FRAMES} frames" in reads[-1].reason


@pytest.mark.parametrize("damage", ["none", "header", "truncated"])
def test_ranges_read_the_frames_the_full_read_gives(tmp_path, packets, damage):
    path = _write(tmp_path / "v.avi")
    if damage == "header":
        path = _damaged(path, tmp_path / "broken.avi", _break_header)
    elif damage == "truncated":
        at, _ = _packet_spans(path)[-3]
        short = tmp_path / "short.avi"
        short.write_bytes(path.read_bytes()[: at + 40])
        path = short
    full = list(iter_frames(path, native=True))
    ranges = frame_ranges(path, full[:3])
    assert ranges is not None and ranges.decoder == "libjpeg-luma"
    for start, stop in [(0, 3), (1, 4), (2, 7), (4, None), (DAMAGED, DAMAGED + 1), (11, None)]:
        got = list(iter_range(ranges, start, stop, native=True))
        want = [r for r in full[start:stop] if r.loss != "missing"]  # the caller's, past the end
        assert [(r.index, r.loss, r.reason) for r in got] == [
            (r.index, r.loss, r.reason) for r in want
        ]
        for a, b in zip(got, want, strict=True):
            assert (a.image is None and b.image is None) or np.array_equal(a.image, b.image)
    with VideoFrames(path, decoder="libjpeg-luma") as video:  # seeking back after reading
        for _ in range(4):
            video.read()
        assert video.seek(1)
        np.testing.assert_array_equal(video.read(), full[1].image)
        assert not video.seek(N_FRAMES + 3)


@pytest.mark.parametrize("colour", [True, False])
def test_frames_kept_are_not_overwritten_by_the_reused_decode(tmp_path, colour, monkeypatch):
    """FFmpeg decodes every frame into one array (into a ring of them when decoding ahead in a
    thread, the channel taken out in the caller's): the frames handed out are copies of
    theirs, every one the frame a fresh decode gives (colour: the green channel; grey: its
    own), also when the caller is slow and the decoder laps the ring."""
    monkeypatch.setattr(mjpeg, "PACKET_FOURCCS", frozenset())  # FFmpeg decodes
    path = _write(tmp_path / "a.avi", colour=colour)
    kept = [read.image for read in iter_frames(path, native=True)]
    ahead = []
    for read in iter_frames_ahead(path, native=True, depth=1):
        time.sleep(0.01)  # the decoder fills its queue and comes round to this array again
        ahead.append(read.image)
    for a, b in zip(kept, ahead, strict=True):
        np.testing.assert_array_equal(a, b)
    with VideoFrames(path, reuse=1) as video:
        assert video.reuses_frames == 1 and not video.packets
    fresh = []
    cap = cv2.VideoCapture(str(path))
    while (got := cap.read())[0]:
        fresh.append(got[1][:, :, 1])  # a grey video too comes as three equal channels
    cap.release()
    assert len(kept) == len(fresh) == N_FRAMES
    for a, b in zip(kept, fresh, strict=True):
        np.testing.assert_array_equal(a, b)
    assert len({a.tobytes() for a in kept}) == N_FRAMES  # the frames differ (the blob moves)


@pytest.mark.parametrize("quality", [60, 95])
@pytest.mark.parametrize("sampling", ["420", "444", "grey"])
def test_jpeg_luma_is_opencvs_luma_bit_for_bit(quality, sampling):
    """imagecodecs' libjpeg-turbo and OpenCV's decode the same luma; a damaged image it
    refuses is OpenCV's decode (garbled, as before), not lost."""
    g = _grey(3)
    image = g if sampling == "grey" else _bgr(g)
    params = [cv2.IMWRITE_JPEG_QUALITY, quality]
    if sampling == "444":
        params += [cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444]
    ok, encoded = cv2.imencode(".jpg", image, params)
    assert ok
    data = encoded.ravel()
    opencv = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    np.testing.assert_array_equal(mjpeg.jpeg_luma(data), opencv)
    garbled = data.copy()
    garbled[data.size // 2 : data.size // 2 + 50] = 0xFF
    np.testing.assert_array_equal(
        mjpeg.jpeg_luma(garbled), cv2.imdecode(garbled, cv2.IMREAD_GRAYSCALE)
    )
