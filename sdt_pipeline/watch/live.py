"""What a watch shows: one terminal line per sample, and a live page that refreshes itself.

:func:`sample_view` reads what the batch code wrote for a bead (``frames.csv``,
``measurements.csv``, ``fit.json``, its overlays) into a :class:`Sample`: its line, its Γ(t) (a
drop) or d_min(t) (a bead) and L/D(t) (a bead's d), its latest overlay and its verdicts.

:class:`LivePage` writes ``OUT/live.html`` once, and ``OUT/live.js`` (the samples, as HTML) at
every update. The page loads ``live.js`` with a ``<script>`` element and loads it again every
:data:`REFRESH_S` seconds (no server: a page opened from a file may load scripts beside it,
where it may not fetch JSON), until the watch writes its final state. Values carry ``data-``
names (``data-gamma``...) so that a browser test reads them from the page's DOM.
"""

from __future__ import annotations

import html
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from sdt_pipeline import flags
from sdt_pipeline.io import atomic_write_text

__all__ = [
    "LIVE_PAGE_NAME",
    "REFRESH_S",
    "REPORT_REFRESH_S",
    "LivePage",
    "Sample",
    "make_report_refresh",
    "sample_line",
    "sample_view",
]

LIVE_PAGE_NAME = "live.html"
_DATA_NAME = "live.js"
#: Seconds between two reloads of the page's data.
REFRESH_S = 2.0
#: Seconds between two reloads of a sample's ``report.html`` while the watch rewrites it.
REPORT_REFRESH_S = 5
_SVG_W, _SVG_H, _PAD, _LEGEND_W = 640, 210, 34, 110
_HEAD = re.compile(r"<head[^>]*>", re.IGNORECASE)
_BODY = re.compile(r"<body[^>]*>", re.IGNORECASE)
_REFRESH = 'http-equiv="refresh"'


@dataclass(frozen=True)
class Series:
    """One speed's points of a plot: its label, x and y, and which points are steady."""

    label: str
    x: tuple[float, ...]
    y: tuple[float, ...]
    steady: tuple[bool, ...]


@dataclass(frozen=True)
class Sample:
    """What the watch shows of one bead or drop."""

    name: str
    kind: str
    status: str
    line: str
    headline: str = ""
    value_name: str = ""
    value: float = math.nan
    x_label: str = "frame"
    main: tuple[Series, ...] = ()
    main_label: str = ""
    ratio: tuple[Series, ...] = ()
    overlay: str = ""
    verdicts: tuple[tuple[str, str, str], ...] = ()
    speeds: tuple[tuple[str, ...], ...] = field(default=())


def _finite(x) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)


def _num(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}" if _finite(x) else "–"


def _pm(value: float, err: float) -> str:
    """``value ± err``, the value to the digits of the error's two significant ones."""
    if not (_finite(value) and _finite(err) and err > 0):
        return f"{_num(value)} ± {_num(err, 2)}"
    decimals = max(0, 1 - math.floor(math.log10(err)))
    return f"{value:.{decimals}f} ± {err:.2g}"


def sample_line(name: str, frames: pd.DataFrame | None, measurements: pd.DataFrame | None,
                kind: str, current: str | None) -> str:  # fmt: skip
    """The live terminal line of one sample: its frames, the current speed's latest Γ (a drop)
    or d (a bead), and its plateau: since when, its value, whether the speed may change."""
    if frames is None or frames.empty:
        return f"{name}: waiting for frames"
    n_speeds = frames["recording"].nunique()
    rec = current if current in set(frames["recording"]) else str(frames["recording"].iloc[-1])
    mine = frames[frames["recording"] == rec]
    head = f"{name}: {len(frames)} frames, {n_speeds} speed{'s' if n_speeds > 1 else ''}"
    rpm = f"{mine['rpm'].iloc[0]:g} rpm"
    drop = kind == "drop"
    column = "Gamma_mN_m" if drop else "d_min_um"
    values = mine[column].to_numpy(float) if column in mine.columns else np.array([])
    values = values[np.isfinite(values)]
    if not values.size:
        return f"{head}; {rpm}: no value yet"
    now = f"Γ = {_num(values[-1], 5)} mN/m" if drop else f"d_min = {_num(values[-1], 5)} µm"
    row = None
    if measurements is not None and not measurements.empty:
        match = measurements[measurements["recording"] == rec]
        row = match.iloc[0] if len(match) else None
    if row is None:
        return f"{head}; {rpm}: {now}; not enough frames for a plateau yet"
    words = set(flags.split(str(row.get("flags", "") or "")))
    if drop:
        value = f"Γ = {_pm(row['Gamma_mN_m'], row['Gamma_err_mN_m'])} mN/m"
    else:
        # a bead's d is its aspect ratio d_max/d_min (as everywhere else), d_min its width
        value = f"d = {_pm(row['aspect_ratio'], row['aspect_ratio_err'])}"
        value += f", d_min = {_num(row.get('d_min_um', math.nan), 4)} µm"
    if "not_equilibrated" in words:
        return f"{head}; {rpm}: {now}; no plateau yet ({value} so far): wait"
    if "few_frames" in words:
        return f"{head}; {rpm}: {now}; too few frames to tell a plateau ({value}): wait"
    start = row.get("plateau_start_s", math.nan) if drop else math.nan
    since = f"t = {_num(start, 3)} s" if _finite(start) else _first_steady(mine)
    return f"{head}; {rpm}: {now}; plateau since {since}: {value}, you can change speed"


def _first_steady(mine: pd.DataFrame) -> str:
    """When the recording's plateau starts: ``t = … s`` (its first steady frame's time, else
    its first frame's), or ``frame …`` when the frames have no times."""
    steady = mine["steady"].astype(bool) if "steady" in mine.columns else None
    first = mine[steady].iloc[0] if steady is not None and steady.any() else mine.iloc[0]
    t = float(first.get("time_s", math.nan))
    return f"t = {_num(t, 3)} s" if _finite(t) else f"frame {int(first['frame'])}"


def _series(frames: pd.DataFrame, column: str, use_time: bool) -> tuple[Series, ...]:
    out, offset = [], 0
    for _rec, grp in frames.groupby("recording", sort=False):
        x = grp["time_s"].to_numpy(float) if use_time else offset + np.arange(len(grp), dtype=float)
        offset += len(grp)
        y = grp[column].to_numpy(float) if column in grp.columns else np.full(len(grp), np.nan)
        steady = grp["steady"].astype(bool).to_numpy() if "steady" in grp.columns else y == y
        keep = np.isfinite(x) & np.isfinite(y)
        label = f"{grp['rpm'].iloc[0]:g} rpm"
        out.append(Series(label, tuple(x[keep]), tuple(y[keep]), tuple(steady[keep])))
    return tuple(out)


def _read(path: Path) -> pd.DataFrame | None:
    from sdt_pipeline.pipeline.outputs import read_table

    try:
        return read_table(path)
    except (OSError, ValueError):
        return None


def _verdicts(bead_out: Path, outcome) -> tuple[tuple[str, str, str], ...]:
    """The fit's checks (name, status, text), then the warnings worth a look."""
    found = []
    try:
        document = json.loads((bead_out / "fit.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        document = {}
    for check in document.get("checks") or ():
        if isinstance(check, dict):
            found.append((str(check.get("name")), str(check.get("status")), str(check.get("text"))))
    for issue in getattr(outcome, "worth_changing", ()):
        found.append(("warning", "warning", issue.text))
    return tuple(found)


def _speeds(measurements: pd.DataFrame | None, drop: bool) -> tuple[tuple[str, ...], ...]:
    if measurements is None or measurements.empty:
        return ()
    rows = []
    for _, m in measurements.iterrows():
        value = (
            f"{_pm(m['Gamma_mN_m'], m['Gamma_err_mN_m'])} mN/m"
            if drop
            else f"{_pm(m['aspect_ratio'], m['aspect_ratio_err'])}"
        )
        words = str(m.get("flags", "") or "")
        verdict = "no plateau yet" if "not_equilibrated" in flags.split(words) else "plateau"
        rows.append((f"{m['rpm']:g}", str(int(m["n_frames"])), value, verdict, words))
    return tuple(rows)


def sample_view(bead, outcome, frames: pd.DataFrame | None, out_dir: Path,
                current: str | None = None) -> Sample:  # fmt: skip
    """What to show of one bead from the files its batch code wrote (``bead`` a
    :class:`~sdt_pipeline.pipeline.SamplePlan`, ``outcome`` its
    :class:`~sdt_pipeline.pipeline.SampleOutcome`)."""
    bead_out = Path(out_dir) / bead.name
    kind = bead.experiment.kind if bead.experiment is not None else ""
    drop = kind == "drop"
    measurements = _read(bead_out / "measurements.csv")
    line = sample_line(bead.name, frames, measurements, kind, current)
    if outcome.status in ("failed", "skipped"):
        line = f"{line} [{outcome.status}: {outcome.message}]"
    row = outcome.row or {}
    value_name = "Gamma_mN_m"
    headline = f"Γ = {_pm(row.get('Gamma_mN_m'), row.get('Gamma_err_mN_m'))} mN/m"
    if not drop and _finite(row.get("G0_Pa")):
        headline = f"G0 = {_pm(row['G0_Pa'], row.get('G0_err_Pa'))} Pa, {headline}"
    main, ratio, use_time = (), (), False
    if frames is not None and not frames.empty:
        times = frames["time_s"].to_numpy(float) if "time_s" in frames.columns else [math.nan]
        use_time = bool(np.isfinite(times).all())
        main = _series(frames, "Gamma_mN_m" if drop else "d_min_um", use_time)
        ratio = _series(frames, "aspect_ratio", use_time)
    overlays = sorted((bead_out / "overlays").glob("*.png"), key=lambda p: p.stat().st_mtime)
    overlay = overlays[-1].relative_to(out_dir).as_posix() if overlays else ""
    return Sample(
        name=bead.name,
        kind=kind,
        status=outcome.status,
        line=line,
        headline=headline,
        value_name=value_name,
        value=float(row.get("Gamma_mN_m", math.nan) or math.nan),
        x_label="t (s)" if use_time else "frame",
        main=main,
        main_label="Γ (mN/m)" if drop else "d_min (µm)",
        ratio=ratio,
        overlay=overlay,
        verdicts=_verdicts(bead_out, outcome),
        speeds=_speeds(measurements, drop),
    )


# --------------------------------------------------------------------------------------------
# the page

_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf")


def _svg(series: tuple[Series, ...], x_label: str, y_label: str) -> str:
    """A small line plot of ``series``: axes with their names and three ticks each, a
    legend (one entry per speed, and what a filled point means) right of the plot."""
    xs = [x for s in series for x in s.x]
    ys = [y for s in series for y in s.y]
    if not xs:
        return "<p>no points yet</p>"
    x0, x1 = min(xs), max(xs)
    y0, y1 = min(ys), max(ys)
    x1, y1 = (x1 if x1 > x0 else x0 + 1), (y1 if y1 > y0 else y0 + abs(y0) * 1e-3 + 1e-9)
    left, right, top, bottom = _PAD + 18, _SVG_W - _LEGEND_W, 10, _SVG_H - _PAD

    def px(x: float, y: float) -> tuple[float, float]:
        return left + (x - x0) / (x1 - x0) * (right - left), bottom - (y - y0) / (y1 - y0) * (
            bottom - top
        )

    e = html.escape
    parts = [f'<svg width="{_SVG_W}" height="{_SVG_H}" role="img" aria-label="{e(y_label)}">']
    parts.append(
        f'<path d="M{left},{top} V{bottom} H{right}" fill="none" stroke="#444"/>'
        f'<text data-axis="y" font-size="11" text-anchor="middle" '
        f'transform="translate(12,{(top + bottom) / 2:.0f}) rotate(-90)">{e(y_label)}</text>'
        f'<text data-axis="x" font-size="11" text-anchor="middle" x="{(left + right) / 2:.0f}" '
        f'y="{_SVG_H - 4}">{e(x_label)}</text>'
    )
    for k in range(3):  # ticks: the ends and the middle
        xv, yv = x0 + k * (x1 - x0) / 2, y0 + k * (y1 - y0) / 2
        u, v = px(xv, yv)
        parts.append(
            f'<line x1="{left - 4}" y1="{v:.1f}" x2="{left}" y2="{v:.1f}" stroke="#444"/>'
            f'<text font-size="10" text-anchor="end" x="{left - 6}" y="{v + 3:.1f}">'
            f"{_num(yv)}</text>"
            f'<line x1="{u:.1f}" y1="{bottom}" x2="{u:.1f}" y2="{bottom + 4}" stroke="#444"/>'
            f'<text font-size="10" text-anchor="middle" x="{u:.1f}" y="{bottom + 15}">'
            f"{_num(xv)}</text>"
        )
    for k, s in enumerate(series):
        colour = _COLOURS[k % len(_COLOURS)]
        points = [px(x, y) for x, y in zip(s.x, s.y, strict=True)]
        line = " ".join(f"{u:.1f},{v:.1f}" for u, v in points)
        parts.append(f'<polyline fill="none" stroke="{colour}" points="{line}"/>')
        for (u, v), steady in zip(points, s.steady, strict=True):
            fill = colour if steady else "white"
            parts.append(
                f'<circle cx="{u:.1f}" cy="{v:.1f}" r="2.5" stroke="{colour}" fill="{fill}"/>'
            )
        ly = top + 6 + 13 * k
        parts.append(
            f'<g data-legend="{e(s.label)}"><line x1="{right + 10}" y1="{ly}" x2="{right + 26}" '
            f'y2="{ly}" stroke="{colour}"/><circle cx="{right + 18}" cy="{ly}" r="2.5" '
            f'stroke="{colour}" fill="{colour}"/><text x="{right + 30}" y="{ly + 4}" '
            f'font-size="11" fill="{colour}">{e(s.label)}</text></g>'
        )
    ly = top + 6 + 13 * len(series) + 6
    parts.append(
        f'<text x="{right + 10}" y="{ly + 4}" font-size="10" fill="#555">filled: plateau</text>'
    )
    parts.append("</svg>")
    return "".join(parts)


def _sample_html(sample: Sample) -> str:
    e = html.escape
    value = "" if not _finite(sample.value) else repr(sample.value)
    rows = "".join(
        "<tr>" + "".join(f"<td>{e(c)}</td>" for c in speed) + "</tr>" for speed in sample.speeds
    )
    verdicts = "".join(
        f'<li data-check="{e(n)}" data-status="{e(s)}"><b>{e(n)}</b> ({e(s)}): {e(t)}</li>'
        for n, s, t in sample.verdicts
    )
    overlay = f'<img class="overlay" alt="latest overlay" src="{e(sample.overlay)}?v=__V__">'
    return (
        f'<section class="sample" data-sample="{e(sample.name)}" data-kind="{e(sample.kind)}">'
        f"<h2>{e(sample.name)} <small data-status>{e(sample.status)}</small></h2>"
        f'<p class="line" data-line>{e(sample.line)}</p>'
        f'<p class="headline">{e(sample.headline)} '
        f'<span hidden data-{e(sample.value_name.replace("_", "-").lower())}="{value}"></span></p>'
        f"<div>{_svg(sample.main, sample.x_label, sample.main_label)}</div>"
        f"<div>{_svg(sample.ratio, sample.x_label, 'L/D')}</div>"
        f"{overlay if sample.overlay else ''}"
        "<table><tr><th>rpm</th><th>frames</th><th>value</th><th>verdict</th><th>flags</th></tr>"
        f'{rows}</table><ul class="verdicts">{verdicts}</ul></section>'
    )


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>sdt-analyze --watch</title>
<style>body{font-family:sans-serif;margin:1em}.sample{border-top:1px solid #ccc}
.overlay{max-width:560px;display:block}.line{font-family:monospace}td,th{padding:0 .6em}
#state{color:#555}</style></head><body>
<h1>sdt-analyze --watch <small id="state">loading…</small></h1>
<div id="samples"></div>
<script>
var sdtLiveVersion = 0;
function sdtLive(data) {
  sdtLiveVersion += 1;
  document.getElementById("samples").innerHTML =
    data.html.split("__V__").join(String(data.version));
  var state = document.getElementById("state");
  state.textContent = data.state;
  state.setAttribute("data-final", data.final ? "true" : "false");
  window.sdtLiveFinal = data.final;
}
function sdtReload() {
  if (window.sdtLiveFinal) return;
  var old = document.getElementById("sdt-data");
  var s = document.createElement("script");
  s.id = "sdt-data";
  s.src = "__DATA__?t=" + Date.now();
  if (old) old.remove();
  document.body.appendChild(s);
}
setInterval(sdtReload, __MS__);
</script>
<script id="sdt-data" src="__DATA__"></script>
</body></html>
"""


class LivePage:
    """``OUT/live.html`` and its data ``OUT/live.js`` (see the module docstring)."""

    def __init__(self, out_dir: Path):
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / LIVE_PAGE_NAME
        self.version = 0
        page = _PAGE.replace("__DATA__", _DATA_NAME).replace("__MS__", str(int(1000 * REFRESH_S)))
        atomic_write_text(self.path, page)

    def write(self, samples: list[Sample], *, final: bool, note: str = "") -> None:
        """Write the current samples (``final``: the watch ended; the page stops reloading)."""
        import datetime

        self.version += 1
        now = datetime.datetime.now().strftime("%H:%M:%S")
        state = f"finished {now}" if final else f"watching, updated {now}"
        if note:
            state += f" ({note})"
        body = "".join(_sample_html(s) for s in samples) or "<p>waiting for recordings…</p>"
        data = {"html": body, "state": state, "final": final, "version": self.version}
        atomic_write_text(self.out_dir / _DATA_NAME, f"sdtLive({json.dumps(data)});\n")


def make_report_refresh(report: Path) -> None:
    """Make a sample's ``report.html`` (as the batch code wrote it) reload itself every
    :data:`REPORT_REFRESH_S` seconds and say it is live, while the watch runs (the batch run at
    its end writes the report again, without)."""
    try:
        text = report.read_text(encoding="utf-8")
    except OSError:
        return
    head, body = _HEAD.search(text), _BODY.search(text)
    if head is None or body is None or _REFRESH in text[: body.start()]:
        return
    meta = f'<meta {_REFRESH} content="{REPORT_REFRESH_S}">'
    note = (
        '<p class="live-note" style="background:#fff3cd;padding:.3em .6em">live: sdt-analyze '
        "--watch rewrites this report as frames arrive (the "
        f'<a href="../{LIVE_PAGE_NAME}">live page</a> follows every sample)</p>'
    )
    text = text[: head.end()] + meta + text[head.end() : body.end()] + note + text[body.end() :]
    atomic_write_text(report, text)
