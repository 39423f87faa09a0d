"""Copies of the shipped sample beads with edited settings, analysed through the library
(``from sample_copies import ...``: pytest puts ``tests/`` on the import path)."""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from sdt_pipeline.config import load_experiment
from sdt_pipeline.measure import aggregate_recordings, analyze_recording, bead_R0
from sdt_pipeline.recordings import scan_recordings

SAMPLE = Path(__file__).resolve().parents[1] / "sample_frames"
#: A few speeds of each sample bead: enough for every check, quick to analyse.
RPMS = ("6000", "10000", "15000")
ALL_RPMS = ("6000", "7500", "9000", "10000", "11000", "12000", "13500", "15000")

Edit = Callable[[str], str]


def copy_bead(
    dst: Path, rpms: tuple[str, ...] = RPMS, *, edit: Edit | None = None, bead: str = "B1"
) -> Path:
    """A copy of ``sample_frames/<bead>`` with the recordings at ``rpms`` and their
    ``[videos]`` entries, its ``experiment.toml`` passed through ``edit``."""
    dst.mkdir(parents=True, exist_ok=True)
    for rpm in rpms:
        shutil.copytree(SAMPLE / bead / f"{bead}_{rpm}rpm", dst / f"{bead}_{rpm}rpm")
    lines = (SAMPLE / bead / "experiment.toml").read_text().splitlines()
    keep = [
        line
        for line in lines
        if not re.match(rf'"{bead}_\d+rpm"', line) or any(f'_{r}rpm"' in line for r in rpms)
    ]
    text = "\n".join(keep) + "\n"
    (dst / "experiment.toml").write_text(edit(text) if edit else text)
    return dst


def optics_line(line: str) -> Edit:
    """An ``edit`` adding ``line`` to the ``[optics]`` table."""
    return lambda text: text.replace('axis = "horizontal"', f'axis = "horizontal"\n{line}')


def setting(pattern: str, replacement: str) -> Edit:
    """An ``edit`` replacing the line matching ``pattern`` (a regex) by ``replacement``."""
    return lambda text: re.sub(pattern, replacement, text, count=1, flags=re.MULTILINE)


def analyse(bead_dir: Path):
    """``(frames, per-rpm table, experiment, BeadR0)`` of a bead folder, through the library."""
    exp = load_experiment(bead_dir)
    scan = scan_recordings(bead_dir, exp)
    frames = pd.concat([analyze_recording(r, exp) for r in scan.recordings], ignore_index=True)
    rpm = aggregate_recordings(frames, experiment=exp)
    return frames, rpm, exp, bead_R0(rpm, experiment=exp)
