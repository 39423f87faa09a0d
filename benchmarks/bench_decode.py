"""d against the truth, by decoder: colour MJPG decoded as its JPEG luma, and as FFmpeg's colour.

``sdt-synth`` renders a bead (3 speeds, 8 frames, the model table's shapes) and a backlit liquid
drop (3 speeds, 6 frames), full size (2600 x 1950), as lossless grey PNG frames (cached as
``pipeline_input`` caches its renders). Each is then encoded as colour MJPG AVIs by OpenCV's
MJPG writer at JPEG qualities 95, 80 and 60: the bead as a green dye (fluorescein: weaker
copies in red and blue) and as a red one, the drop in warm white light; the bead also as a JPEG
frame folder (quality 90). ``sdt-analyze --no-fem --overlays none`` measures every set twice:

- ``luma``: as shipped (the JPEG luma where it carries the signal: green and white; the red
  dye's channel by FFmpeg);
- ``colour``: with the luma rule switched off (``channels.LUMA_MIN_SPREAD`` infinite): FFmpeg's
  colour decode and its fluorescence channel (a JPEG folder: libjpeg's colour decode);

and the lossless frames once. Printed per set and decoder: d / truth - 1 per speed (%), the
fit (G0, Gamma, or a drop's Gamma, with their errors) and its status; then the largest |d /
truth - 1| of each decoder (target: 0.05 %).

Usage: ``python benchmarks/bench_decode.py [SET ...]`` (the sets named, all by default; about
20 minutes for all on two loaded cores, and the renders once on first use).
"""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from pipeline_input import cache_root, rendered_bead  # noqa: E402  (the benchmark's helper)

BEAD_ARGS = (
    "--name", "B1", "--G0-Pa", "12", "--Gamma-mN-m", "30", "--R0-um", "800", "--R0-err-um",
    "10", "--source", "table", "--format", "png", "--frames", "8", "--transient", "2",
    "--seed", "1", "--tilt-deg", "0.2",
)  # fmt: skip
BEAD_RPM = (6000, 9000, 12000)
DROP_ARGS = (
    "--kind", "drop", "--name", "D1", "--Gamma-mN-m", "0.7", "--radius-um", "500",
    "--rho-drop", "800", "--rho-fluid", "1000", "--imaging", "brightfield", "--frames", "6",
    "--seed", "1", "--format", "png",
)  # fmt: skip
DROP_RPM = (5000, 6000, 7000)
QUALITIES = (95, 80, 60)
TARGET_PCT = 0.05
# (set name, "bead" or "drop", how the grey frame is coloured, JPEG quality, JPEG folder)
SETS = [
    *[(f"green-q{q}", "bead", "green", q, False) for q in QUALITIES],
    ("green-q90-jpg", "bead", "green", 90, True),
    ("red-q90", "bead", "red", 90, False),
    *[(f"white-q{q}", "drop", "white", q, False) for q in QUALITIES],
]
ANALYZE = (
    "import sys, sdt_pipeline.recordings.channels as c; {switch}"
    "import sdt_pipeline.cli.analyze as m; sys.exit(m.main(sys.argv[1:]))"
)
ARMS = {"luma": "", "colour": "c.LUMA_MIN_SPREAD = float('inf'); "}


def colour(grey: np.ndarray, kind: str) -> np.ndarray:
    """BGR of a grey frame: a green dye, a red one, or warm white light."""
    g = grey.astype(np.float32)
    bgr = {
        "green": [g / 4 + 3, g, g / 8 + 6],
        "red": [g / 8 + 3, g / 6 + 4, g],
        "white": [0.85 * g, g, 0.95 * g],
    }[kind]
    return np.dstack(bgr).clip(0, 255).round().astype(np.uint8)


def encode(src: Path, dst: Path, kind: str, quality: int, folder: bool) -> None:
    """The sample ``src`` (grey PNG frame folders) as colour MJPG AVIs or JPEG frame folders."""
    dst.mkdir(parents=True)
    for name in ("truth.json", "experiment.toml"):
        shutil.copy(src / name, dst)
    for rec in sorted(p for p in src.iterdir() if p.is_dir()):
        frames = [cv2.imread(str(f), cv2.IMREAD_UNCHANGED) for f in sorted(rec.glob("*.png"))]
        if folder:
            (dst / rec.name).mkdir()
            for i, g in enumerate(frames):
                out = dst / rec.name / f"frame_{i + 1:04d}.jpg"
                cv2.imwrite(str(out), colour(g, kind), [cv2.IMWRITE_JPEG_QUALITY, quality])
            continue
        writer = cv2.VideoWriter(
            str(dst / f"{rec.name}.avi"), cv2.CAP_OPENCV_MJPEG,
            cv2.VideoWriter_fourcc(*"MJPG"), 10, frames[0].shape[::-1], True,
        )  # fmt: skip
        writer.set(cv2.VIDEOWRITER_PROP_QUALITY, quality)
        for g in frames:
            writer.write(colour(g, kind))
        writer.release()


def analyse(video_dir: Path, out: Path, switch: str) -> Path:
    """``sdt-analyze`` of ``video_dir`` (one process, ``--jobs 1``: the switch holds)."""
    code = ANALYZE.format(switch=switch)
    argv = [str(video_dir), "--out", str(out), "--no-fem", "--overlays", "none", "--quiet"]
    subprocess.run([sys.executable, "-c", code, *argv, "--jobs", "1"], check=True)
    return next(p for p in out.iterdir() if p.is_dir())


def against_truth(result: Path, truth: dict) -> tuple[list[float], str]:
    """d / truth - 1 per speed (%), and the fit as a line."""
    by_rpm = dict(zip(truth["rpm"], truth["aspect_ratio"], strict=True))
    rows = list(csv.DictReader((result / "measurements.csv").open()))
    devs = [(float(r["aspect_ratio"]) / by_rpm[float(r["rpm"])] - 1) * 100 for r in rows]
    fit = json.loads((result / "fit.json").read_text())
    line = f"Gamma {fit['Gamma_mN_m']:.4f}±{fit['Gamma_err_mN_m']:.4f} mN/m"
    if truth.get("kind") != "drop":
        line = f"G0 {fit['G0_Pa']:.3f}±{fit['G0_err_Pa']:.3f} Pa, " + line
    return devs, f"{line} ({fit['status']})"


def main(names: list[str]) -> int:
    sets = [s for s in SETS if not names or s[0] in names]
    grey = {"bead": rendered_bead(BEAD_ARGS, BEAD_RPM), "drop": rendered_bead(DROP_ARGS, DROP_RPM)}
    truths = {k: json.loads((v / "truth.json").read_text()) for k, v in grey.items()}
    for kind, t in truths.items():
        fit = f"G0 {t['G0_Pa']} Pa, " if kind == "bead" else ""
        print(f"{kind}: truth d {np.round(t['aspect_ratio'], 4)}, {fit}Gamma {t['Gamma_mN_m']}")
    worst: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for kind, src in grey.items():
            if not any(s[1] == kind for s in sets):
                continue
            lossless = root / f"lossless-{kind}"
            lossless.mkdir()
            shutil.copytree(src, lossless / src.name)
            devs, fit = against_truth(analyse(lossless, root / f"out-{kind}", ""), truths[kind])
            print(f"{'lossless ' + kind:<15}{'PNG':<8}{_pct(devs)}  {fit}")
        for name, kind, tint, quality, folder in sets:
            video_dir = root / name
            encode(grey[kind], video_dir / grey[kind].name, tint, quality, folder)
            for arm, switch in ARMS.items():
                result = analyse(video_dir, root / f"out-{name}-{arm}", switch)
                devs, fit = against_truth(result, truths[kind])
                worst[arm] = max(worst.get(arm, 0.0), *map(abs, devs))
                print(f"{name:<15}{arm:<8}{_pct(devs)}  {fit}")
    summary = ", ".join(f"{arm} {v:.4f} %" for arm, v in worst.items())
    print(f"largest |d / truth - 1| over the colour sets: {summary} (target {TARGET_PCT} %)")
    print(f"(renders cached in {cache_root()})")
    return 0


def _pct(devs: list[float]) -> str:
    return "d/truth-1 % " + " ".join(f"{d:+.4f}" for d in devs)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
