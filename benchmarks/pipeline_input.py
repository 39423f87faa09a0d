"""The input of ``bench_pipeline.py``: a bead of full-size colour MJPG recordings, cached.

``sdt-synth`` renders the bead (2600 x 1950 px, lossless grey FFV1 AVI, one recording per
speed, ``N_FRAMES`` frames each); every recording is then re-encoded as a colour MJPG AVI (the
fluorescence in the green channel, weaker copies in red and blue), the format of the
recordings the tool is meant for. Rendering takes minutes, so the result is kept in
``$SDT_BENCH_CACHE`` (default ``~/.cache/sdt-pipeline/bench_pipeline``), keyed by the settings;
a rerun finds it there. Longer and shorter beads for the memory figures are cut from or cycled
over the rendered frames (re-encoding only).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

#: The bead: three speeds, ``N_FRAMES`` frames each, the model table's shapes.
RPM = (6000, 9000, 12000)
N_FRAMES = 100
SYNTH_ARGS = (
    "--name", "B1", "--G0-Pa", "12", "--Gamma-mN-m", "30", "--R0-um", "800",
    "--R0-err-um", "10", "--source", "table", "--format", "avi", "--frames", str(N_FRAMES),
    "--transient", "2", "--seed", "1", "--frame-shape", "1950", "2600", "--tilt-deg", "0.2",
)  # fmt: skip
MJPG_FPS = 25.0
_DONE = ".complete"
#: The liquid drop: two speeds, ``DROP_FRAMES`` frames each (fluorescent, full size).
DROP_RPM = (5000, 6000)
DROP_FRAMES = 40
DROP_ARGS = (
    "--kind", "drop", "--name", "D1", "--Gamma-mN-m", "0.7", "--radius-um", "500",
    "--rho-drop", "800", "--rho-fluid", "1000", "--imaging", "fluorescence", "--fps", "10",
    "--format", "avi", "--frames", str(DROP_FRAMES), "--seed", "1",
    "--frame-shape", "1950", "2600",
)  # fmt: skip


def cache_root() -> Path:
    """Where rendered inputs are kept between runs."""
    default = Path.home() / ".cache" / "sdt-pipeline" / "bench_pipeline"
    return Path(os.environ.get("SDT_BENCH_CACHE", default))


def _key(*parts: object) -> str:
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:12]


def _colour(frame: np.ndarray) -> np.ndarray:
    """A grey fluorescence frame as BGR: green carries it, red and blue weaker copies."""
    g = frame.astype(np.uint16)
    return np.dstack([(g // 8 + 6), g, (g // 4 + 3)]).clip(0, 255).astype(np.uint8)


def _grey_frames(path: Path):
    cap = cv2.VideoCapture(str(path))
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                return
            yield frame[:, :, 0] if frame.ndim == 3 else frame
    finally:
        cap.release()


def _write_mjpg(path: Path, frames) -> int:
    """Colour MJPG AVI of grey ``frames``; the number written."""
    writer = None
    n = 0
    tmp = path.with_name(path.stem + ".tmp.avi")
    for frame in frames:
        if writer is None:
            rows, cols = frame.shape
            fourcc = cv2.VideoWriter_fourcc(*"MJPG")
            writer = cv2.VideoWriter(str(tmp), fourcc, MJPG_FPS, (cols, rows), True)
        writer.write(_colour(frame))
        n += 1
    writer.release()
    tmp.replace(path)
    return n


def rendered_bead(args: tuple[str, ...] = SYNTH_ARGS, rpm: tuple[int, ...] = RPM) -> Path:
    """The grey FFV1 bead (or drop) rendered by ``sdt-synth`` (rendered on first use)."""
    name = args[args.index("--name") + 1]
    root = cache_root() / f"synth-{_key(args, rpm)}"
    if (root / _DONE).is_file():
        return root / name
    shutil.rmtree(root, ignore_errors=True)
    root.mkdir(parents=True)
    synth = Path(sys.executable).with_name("sdt-synth")
    speeds = [str(r) for r in rpm]
    print(f"rendering the benchmark's {name} into {root} (once; a few minutes)", flush=True)
    subprocess.run([str(synth), str(root), *args, "--rpm", *speeds], check=True)
    (root / _DONE).touch()
    return root / name


def mjpg_bead(
    n_frames: int = N_FRAMES, *, n_recordings: int = len(RPM), drop: bool = False
) -> Path:
    """A video_dir with one bead (or drop) folder of ``n_recordings`` colour MJPG recordings
    of ``n_frames`` frames (the rendered frames, cut or cycled); built once and cached."""
    args, rpm = (DROP_ARGS, DROP_RPM) if drop else (SYNTH_ARGS, RPM)
    grey = rendered_bead(args, rpm)
    root = cache_root() / f"mjpg-{_key(args, rpm, n_frames, n_recordings)}"
    if (root / _DONE).is_file():
        return root
    shutil.rmtree(root, ignore_errors=True)
    bead = root / grey.name
    bead.mkdir(parents=True)
    toml = (grey / "experiment.toml").read_text()
    shutil.copy(grey / "truth.json", bead / "truth.json")
    sources = sorted(grey.glob("*.avi"), key=lambda p: int(p.stem.split("_")[-1][:-3]))
    keep = sources[:n_recordings]
    first = int(args[args.index("--frames") + 1])
    for src in keep:
        frames = (f for i, f in _cycled(src, n_frames, first))
        _write_mjpg(bead / src.name, frames)
    kept = {p.name for p in keep}
    lines = [ln for ln in toml.splitlines() if not _other_video(ln, kept, grey.name)]
    (bead / "experiment.toml").write_text("\n".join(lines) + "\n")
    (root / _DONE).touch()
    return root


def _other_video(line: str, kept: set[str], bead: str) -> bool:
    """A ``[videos]`` line of a recording left out."""
    name = line.split("=")[0].strip().strip('"')
    return name.startswith(f"{bead}_") and name not in kept


def _cycled(src: Path, n_frames: int, rendered: int):
    """``n_frames`` frames of ``src`` (``rendered`` long): in order, then again from its first
    steady frame."""
    i = 0
    while i < n_frames:
        for j, frame in enumerate(_grey_frames(src)):
            if i >= n_frames:
                return
            if i >= rendered and j < 2:  # cycling: the transient only once
                continue
            yield i, frame
            i += 1


if __name__ == "__main__":
    print(mjpg_bead())
    print(mjpg_bead(DROP_FRAMES, n_recordings=len(DROP_RPM), drop=True))
