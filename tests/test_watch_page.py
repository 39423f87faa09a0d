"""The live page of ``sdt-analyze --watch`` (OUT/live.html), loaded in a real headless Chromium:
the values it shows are the run's.

Needs Debian's ``chromium`` (``apt-get install chromium``): skipped, saying so, without it.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from sdt_pipeline.pipeline import AnalyzeOptions
from sdt_pipeline.watch import LIVE_PAGE_NAME, WatchOptions, watch_folder

CHROMIUM = Path("/usr/bin/chromium")
D1 = Path(__file__).resolve().parents[1] / "sample_frames" / "D1"

pytestmark = pytest.mark.skipif(
    not CHROMIUM.is_file(), reason="no /usr/bin/chromium (Debian: apt-get install chromium)"
)


def _dom(page: Path, profile: Path) -> str:
    """The page's DOM after its scripts ran, as Chromium dumps it."""
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        "--virtual-time-budget=3000",
        "--dump-dom",
    ]
    done = subprocess.run(
        [str(CHROMIUM), *flags, page.as_uri()], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def _one_speed(dst: Path) -> Path:
    """D1's 9000 rpm recording alone, its 5 frames twice (10 frames)."""
    dst.mkdir(parents=True)
    toml = [line for line in (D1 / "experiment.toml").read_text().splitlines()]
    keep = [line for line in toml if "rpm" not in line or "D1_9000rpm" in line]
    (dst / "experiment.toml").write_text("\n".join(keep) + "\n")
    (dst / "D1_9000rpm").mkdir()
    for i, f in enumerate(sorted((D1 / "D1_9000rpm").glob("*.png")) * 2, 1):
        shutil.copyfile(f, dst / "D1_9000rpm" / f"frame_{i:04d}.png")
    return dst


def test_the_live_page_shows_the_runs_values_in_chromium(tmp_path):
    video, out = _one_speed(tmp_path / "D1"), tmp_path / "out"
    watch = WatchOptions(until_idle_s=0.0, settle_s=0.2, update_s=0.5)
    result = watch_folder(video, out_dir=out, options=AnalyzeOptions(use_fem=False), watch=watch)
    (bead,) = result.samples
    dom = _dom(out / LIVE_PAGE_NAME, tmp_path / "profile")
    fit = json.loads((out / "D1" / "fit.json").read_text())
    shown = re.search(r'data-gamma-mn-m="([^"]+)"', dom)
    assert shown is not None, dom[:2000]
    assert float(shown.group(1)) == pytest.approx(fit["Gamma_mN_m"], rel=0, abs=1e-12)
    assert 'data-sample="D1"' in dom and f'<small data-status="">{bead.status}' in dom
    assert 'data-final="true"' in dom  # the watch ended: the page stopped reloading
    assert "plateau since" in dom and "you can change speed" in dom
    assert dom.count("<svg") == 2  # Γ(t) and L/D(t)
    assert 'src="D1/overlays/D1_9000rpm.png' in dom
    for check in fit["checks"]:  # the verdicts
        assert f'data-check="{check["name"]}"' in dom


def test_a_page_while_watching_says_so_and_reloads(tmp_path):
    from sdt_pipeline.watch.live import LivePage, Sample

    page = LivePage(tmp_path)
    sample = Sample(name="D9", kind="drop", status="fitted", line="D9: 3 frames", value=1.25,
                    value_name="Gamma_mN_m")  # fmt: skip
    page.write([sample], final=False)
    dom = _dom(tmp_path / LIVE_PAGE_NAME, tmp_path / "profile")
    assert 'data-final="false"' in dom and "watching, updated" in dom
    assert 'data-gamma-mn-m="1.25"' in dom and "D9: 3 frames" in dom
    # the data script is the one inserted again by the reload timer (its src has ?t=)
    assert re.search(r'<script id="sdt-data" src="live\.js\?t=\d+"', dom), dom[-1500:]
