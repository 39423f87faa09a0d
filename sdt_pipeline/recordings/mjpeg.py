"""Decode the frames of a video file: by FFmpeg, or (MJPG) its JPEG packets' luma by libjpeg.

Why JPEG packets: the frame stage is limited by decoding, and most camera videos are MJPG AVI
files, each packet one whole JPEG image. ``cv2.VideoCapture.read()`` decodes them with
FFmpeg's MJPEG decoder and converts its YCbCr to BGR with swscale: about 16 ms of CPU per
2600x1950 frame, with the fluorescence channel taken out. In OpenCV's raw mode
(``CAP_PROP_FORMAT = -1``) a read gives the packet itself (a ``1 x N`` ``uint8`` array, about
0.04 ms), and ``cv2.imdecode`` decodes it with libjpeg-turbo: about 12.5 ms for the same
frame. Pixel values differ from FFmpeg's by up to a few levels (another YCbCr-to-BGR
rounding, IDCT and chroma upsampling).

Which codecs: those of :data:`PACKET_FOURCCS` (compared upper case), ``MJPG``, whose AVI
packets are whole JPEG images. Such a file is decoded from its packets when their luma
carries the signal (:mod:`~sdt_pipeline.recordings.channels`: a green dye, white or backlit
light, grey frames): libjpeg-turbo decodes the luma alone (:func:`jpeg_luma`, about 4.5 ms
for a 2600x1950 frame against FFmpeg's ~10 ms colour decode and ~2 ms to take the channel
out), the frames being the full-resolution signal the camera's JPEG stores (the green of a
colour decode is rebuilt in part from half-resolution chroma). Checked against the truth of
sdt-synth renders, colour MJPG at JPEG qualities 60-95: the measured d moves by less than
0.05 % of the truth (``benchmarks/bench_decode.py``). Otherwise (a red or blue dye) FFmpeg
decodes the file in colour and its channel is taken out, as before. Every other codec (FFV1,
uncompressed, H.264 ...) is always decoded by FFmpeg. :attr:`VideoFrames.decoder` says which
of :data:`DECODERS` reads a file (the colour packet decode, ``"libjpeg"``, is used only when
asked for).

The fallback: a file is read from its packets only if OpenCV's backend can give them (raw mode
can be set) and its first packet is a whole JPEG (:func:`jpeg_frame`) that decodes to the
frame size the capture reports; otherwise (another backend, interlaced two-field MJPEG, data
after the JPEG's end, a JPEG flavour libjpeg cannot read ...) FFmpeg decodes the whole file.
The decision is made on the file alone, so the full read and every range of its frames
(:mod:`sdt_pipeline.recordings.ranges`, which passes the decision on) decode it the same way,
bit for bit.

Damaged files read from their packets: a packet libjpeg cannot decode is one lost frame (a
reason naming the file and frame, with what libjpeg said) and the decoding goes on with the
next packet. A packet cut short (no end-of-image marker ``FF D9`` at its end, trailing zero
padding aside) is lost too: libjpeg may fill its missing part with grey. When such a packet is
the last of the file, the file was truncated inside that frame: the stream ends there, and the
reader counts that frame and the later ones its header announces as missing. (FFmpeg skips or
conceals what it cannot decode.) What FFmpeg and libjpeg print goes through a
:class:`~sdt_pipeline.recordings.quiet.NativeStderr` (the log file, not the terminal): every
native call here runs inside it.

OpenCV's raw-mode seek to frame 1 lands on frame 2 (it seeks without the margin it keeps for
decoded frames), and in a file without an index (a truncated one) it cannot seek at all;
:meth:`VideoFrames.seek` then reaches the frame by reading the packets from the start (about
0.04 ms each).
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType

import cv2
import imagecodecs
import numpy as np

from sdt_pipeline.errors import RecordingError
from sdt_pipeline.recordings.channels import luma_carries
from sdt_pipeline.recordings.quiet import NativeStderr, native_said, quiet_ffmpeg

__all__ = [
    "CUT_SHORT",
    "DECODERS",
    "PACKET_FOURCCS",
    "VideoFrames",
    "decoder_versions",
    "fourcc",
    "jpeg_frame",
    "jpeg_luma",
]

#: Video codecs (FourCC, upper case) whose packets are each one whole JPEG image, decoded from
#: them when their luma carries the signal (the module docstring).
PACKET_FOURCCS: frozenset[str] = frozenset({"MJPG"})
#: How a video's frames are decoded: FFmpeg (as stored: colour or grey), libjpeg from the JPEG
#: packets in colour, libjpeg from the JPEG packets, their luma only.
DECODERS = ("ffmpeg", "libjpeg", "libjpeg-luma")
#: Why a packet without the JPEG end-of-image marker is a lost frame.
CUT_SHORT = "the JPEG packet is cut short (no end-of-image marker)"
_JPEG_EOI = b"\xff\xd9"
# The end-of-image marker is looked for in this many last bytes of a packet, past zero padding
# (a packet that ends in more zeros than this is searched as a whole).
_EOI_TAIL_BYTES = 4096
# OpenCV's raw-mode seek is exact from this frame on (a seek to frame 1 lands on frame 2): the
# frames before it are reached by reading the packets from the start.
_RAW_SEEK_EXACT_FROM = 2
# libjpeg's luma decode, in the stored orientation (as the colour decode: EXIF ignored).
_LUMA = cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION
# CAP_PROP_FORMAT value of OpenCV's raw mode (packets, not decoded frames).
_RAW_FORMAT = -1
# FFmpeg decodes in the reading thread alone: by default it also keeps a thread of its own
# busy, for ~15 % more CPU and no less wall time per frame (2600x1950 colour MJPG: 13.4 vs
# 14.2 ms wall, 13.4 vs 15.8 ms CPU), while the frame stage keeps the cores busy itself
# (decoding ahead of the measurement, worker processes). The frames are the same, bit for bit.
_ONE_THREAD = [cv2.CAP_PROP_N_THREADS, 1]


def fourcc(cap: cv2.VideoCapture) -> str:
    """The FourCC of an opened video's codec (as stored: case kept)."""
    code = int(cap.get(cv2.CAP_PROP_FOURCC))
    return "".join(chr((code >> (8 * i)) & 0xFF) for i in range(4))


def _whole_jpeg(data: np.ndarray) -> bool:
    """Whether a packet's bytes end with the JPEG end-of-image marker (zero padding aside)."""
    tail = data[-_EOI_TAIL_BYTES:].tobytes().rstrip(b"\0")
    if not tail and data.size > _EOI_TAIL_BYTES:
        tail = data.tobytes().rstrip(b"\0")
    return tail.endswith(_JPEG_EOI)


def jpeg_luma(data: np.ndarray) -> np.ndarray | None:
    """A JPEG image's luma (8-bit, stored orientation), or None when it cannot be decoded.

    Decoded by imagecodecs' libjpeg-turbo, which stops at any warning (damaged data) and
    takes 5-10 % less CPU than OpenCV's (2600x1950 colour MJPG: 4.3-4.6 against 4.7-4.8 ms per
    frame; the same library and the same integer IDCT: the same pixels, bit for bit,
    ``tests/test_mjpeg.py``); an image it refuses (damaged data, 12-bit, CMYK ...) is decoded
    by OpenCV's libjpeg as before (``cv2.IMREAD_GRAYSCALE``: it decodes damaged data as far as
    it can, its warnings to the caller's :class:`~sdt_pipeline.recordings.quiet.NativeStderr`).
    OpenCV may raise ``cv2.error``.
    """
    try:
        luma = imagecodecs.jpeg_decode(data, outcolorspace="GRAY")
    except Exception:  # imagecodecs.JpegError, or no JPEG codec in this build
        luma = None
    if isinstance(luma, np.ndarray) and luma.dtype == np.uint8 and luma.ndim == 2:
        return luma
    return cv2.imdecode(data, _LUMA)


def decoder_versions() -> str:
    """The JPEG and video decoders' library versions (part of the frame tables' cache key)."""
    return f"opencv {cv2.__version__}, imagecodecs {imagecodecs.__version__}"


def jpeg_frame(packet: np.ndarray, *, luma: bool = False) -> np.ndarray | str:
    """Decode one JPEG packet (by libjpeg-turbo: its luma by :func:`jpeg_luma`, in colour by
    ``cv2.imdecode``).

    Parameters
    ----------
    packet : ndarray
        The packet's bytes (``uint8``; OpenCV's raw mode gives them as a ``1 x N`` array).
    luma : bool, keyword-only
        Decode its luma only (``(row, col)``; a grey JPEG's one plane).

    Returns
    -------
    ndarray or str
        The image as stored (``(row, col)`` grey or ``(row, col, 3)`` BGR) or its luma, or
        why there is none (:data:`CUT_SHORT`, or the packet cannot be decoded). Call it inside a
        :class:`~sdt_pipeline.recordings.quiet.NativeStderr`: libjpeg prints its warnings.
    """
    data = packet.reshape(-1)
    if data.size == 0:
        return "the packet is empty"
    if not _whole_jpeg(data):
        return CUT_SHORT
    try:
        image = jpeg_luma(data) if luma else cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:  # OpenCV mostly returns None, but may raise on odd headers
        return f"the JPEG packet cannot be decoded ({str(exc).strip()})"
    return "the JPEG packet cannot be decoded" if image is None else image


class VideoFrames:
    """The frames of one video file, read in order (from its start, or from where sought).

    A context manager: leaving it releases the capture.

    Parameters
    ----------
    path : Path
        The video file.
    decoder : str or None, keyword-only
        One of :data:`DECODERS`; None: decide as the module docstring says. A range of a
        recording passes the decision its full read made (:attr:`decoder`).
    reuse : int, keyword-only
        Let FFmpeg decode the frames into a ring of this many arrays (0: a new array per read;
        :attr:`reuses_frames`): a frame :meth:`read` returns is then overwritten ``reuse``
        reads later, so the caller copies what it keeps (as taking the fluorescence channel
        out does). A new 15 MB frame per read costs its page faults and cache misses: ~2 ms of
        a 2600x1950 frame's ~14. More than one array lets a frame decoded in one thread be
        reduced to its channel in another (:func:`~sdt_pipeline.recordings.iter_frames_ahead`).

    Attributes
    ----------
    opened : bool
        Whether OpenCV could open the file as a video.
    codec : str
        Its FourCC (``""`` when not opened).
    announced : int
        The frame count its header announces (can be wrong: only decoding tells).
    decoder : str
        How its frames are decoded (one of :data:`DECODERS`).
    packets : bool
        Whether the frames are decoded from their JPEG packets.
    reuses_frames : int
        How many reads later a read overwrites the array it returned (0: never).
    stderr : NativeStderr
        What the native libraries printed (:attr:`~NativeStderr.text`).

    Raises
    ------
    RecordingError
        A packet decoder asked for, but OpenCV cannot give this file's packets.
    """

    def __init__(self, path: Path, *, decoder: str | None = None, reuse: int = 0):
        quiet_ffmpeg()
        self.path = path
        self.stderr = NativeStderr(path)
        self._decoded: np.ndarray | None = None  # the first frame, decoded while deciding
        self._ahead: np.ndarray | None = None  # a packet read past a cut-short one
        self._ring: list[np.ndarray | None] = []  # FFmpeg's frames, with reuse
        self._index = 0
        try:
            self._open()
            self.opened = bool(self._cap.isOpened())
            self.codec = fourcc(self._cap) if self.opened else ""
            self.announced = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT)) if self.opened else 0
            if decoder is None:
                decoder = self._first_packet_decoder()
            elif decoder not in DECODERS:
                raise ValueError(f"decoder {decoder!r} is none of {DECODERS}")
            elif decoder != "ffmpeg" and self.opened and not self._raw():
                raise RecordingError(f"{path}: OpenCV cannot give the video's JPEG packets")
            self.decoder = decoder
            self.packets = decoder != "ffmpeg"
            self._luma = decoder == "libjpeg-luma"
            self.reuses_frames = 0 if self.packets else max(0, int(reuse))
            self._ring = [None] * self.reuses_frames
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> VideoFrames:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Release the capture."""
        cap = getattr(self, "_cap", None)
        if cap is not None:
            cap.release()

    def _open(self) -> None:
        with self.stderr:
            self._cap = cv2.VideoCapture(str(self.path), cv2.CAP_ANY, _ONE_THREAD)
            if not self._cap.isOpened():  # a backend that takes no thread count: as before
                self._cap = cv2.VideoCapture(str(self.path))

    def _raw(self) -> bool:
        """Switch the capture to raw mode (before any read); whether it took."""
        with self.stderr:
            done = self._cap.set(cv2.CAP_PROP_FORMAT, _RAW_FORMAT)
        return bool(done) and int(self._cap.get(cv2.CAP_PROP_FORMAT)) == _RAW_FORMAT

    def _first_packet_decoder(self) -> str:
        """How this file is decoded: its packets' luma when its first packet is a whole JPEG
        of the frame size whose luma carries the signal (that frame's luma, decoded on the
        way, is kept for the first read); if not, the capture is opened again for FFmpeg."""
        if not self.opened or self.codec.upper() not in PACKET_FOURCCS or not self._raw():
            return "ffmpeg"
        with self.stderr:
            ok, packet = self._cap.read()
            frame = jpeg_frame(packet) if ok else None
            luma = jpeg_frame(packet, luma=True) if isinstance(frame, np.ndarray) else None
        rows = int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        size = (rows, int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)))
        if isinstance(luma, np.ndarray) and luma.shape == size and luma_carries(frame, luma):
            self._decoded = luma
            return "libjpeg-luma"
        self._cap.release()
        self._open()  # FFmpeg decodes the whole file, from its first frame
        return "ffmpeg"

    def _packet(self) -> np.ndarray | None:
        """The next packet (None at the end of the stream)."""
        if self._ahead is not None:
            packet, self._ahead = self._ahead, None
            return packet
        with self.stderr:
            ok, packet = self._cap.read()
        return packet if ok else None

    def read(self) -> np.ndarray | str | None:
        """The next frame, or why it has none, or None past the last frame.

        Returns
        -------
        ndarray, str or None
            The frame as decoded (grey or luma, or colour in BGR order); a reason naming the
            file and frame for a packet that cannot be decoded (the next read goes on with the
            next frame); None at the end of what the file holds.
        """
        index = self._index
        if self._decoded is not None:
            frame, self._decoded = self._decoded, None
        elif not self.packets:
            slot = index % self.reuses_frames if self.reuses_frames else None
            with self.stderr:
                ok, frame = self._cap.read(None if slot is None else self._ring[slot])
            if not ok:
                return None
            if slot is not None:
                self._ring[slot] = frame  # OpenCV decodes into it when its size fits
        else:
            said_from = len(self.stderr.text)
            packet = self._packet()
            if packet is None:
                return None
            with self.stderr:
                frame = jpeg_frame(packet, luma=self._luma)
            if isinstance(frame, str):
                if frame == CUT_SHORT:
                    self._ahead = self._packet()
                    if self._ahead is None:
                        return None  # the file ends inside this frame: a truncated file
                said = native_said(self.stderr.text[said_from:])
                frame = f"{self.path}: frame {index}: {frame}{said}"
        self._index = index + 1
        return frame

    def seek(self, index: int) -> bool:
        """Make frame ``index`` the next one read; False when it cannot be reached (past the
        end of what the file holds)."""
        self._decoded = self._ahead = None
        if not self.packets:
            ok = self._set_position(index)
        elif index >= _RAW_SEEK_EXACT_FROM and self._set_position(index):
            ok = True
        else:
            # raw mode lands on frame 2 for frame 1, and cannot seek in a file without an index
            # (a truncated one) while it reports frame 0: read the packets from a fresh start
            self._cap.release()
            self._open()
            ok = self._raw()
            with self.stderr:
                for _ in range(index):
                    ok = ok and self._cap.grab()
        if ok:
            self._index = index
        return ok

    def _set_position(self, index: int) -> bool:
        """Seek the capture to frame ``index``; whether it got there."""
        with self.stderr:
            sought = self._cap.set(cv2.CAP_PROP_POS_FRAMES, index)
        return bool(sought) and int(self._cap.get(cv2.CAP_PROP_POS_FRAMES)) == index
