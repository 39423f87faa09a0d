"""The HTML pieces the reports of beads and drops share: the page, its style, tables, images,
the status line, warnings apart from notes with a legend of the flags.

Every text is escaped here; numbers are shown by :mod:`sdt_pipeline.display`'s one rule.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Callable, Iterable, Mapping, Sequence

import pandas as pd

from sdt_pipeline import flags
from sdt_pipeline.display import human_name, significant, value_with_decimals

__all__ = [
    "CSS",
    "CellFormat",
    "error_cell",
    "fixed",
    "flag_legend",
    "flag_meaning",
    "img",
    "issues_section",
    "measurements_table",
    "opening_sections",
    "page",
    "rows",
    "status_line",
    "table",
    "with_error",
]

CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 1.5em auto; color: #222;
       padding: 0 1em; }
h1 { margin-bottom: 0.2em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
.status-fitted { color: #1a7f37; } .status-failed { color: #b42318; }
.status-fitted_with_warnings { color: #9a6700; } .status-skipped { color: #555; }
table.headline td { font-size: 1.5em; padding: 0.2em 1em 0.2em 0.3em; }
table.headline th { text-align: left; font-size: 1.2em; padding-right: 0.5em; }
table.details th { text-align: left; padding-right: 1em; font-weight: normal; color: #555;
                   vertical-align: top; white-space: nowrap; }
table.details td { overflow-wrap: anywhere; }
.scroll { overflow-x: auto; max-width: 100%; }
table.data { border-collapse: collapse; font-size: 0.85em; }
table.data td, table.data th { border: 1px solid #ddd; padding: 0.2em 0.5em; text-align: right; }
table.data th { font-weight: 600; background: #f6f6f6; }
table.data td.text { text-align: left; max-width: 16em; overflow-wrap: break-word; }
table.data td.name { text-align: left; white-space: nowrap; }
table.checks td { padding: 0.2em 0.6em; vertical-align: top; }
.check-ok { color: #1a7f37; } .check-warning { color: #9a6700; } .check-na { color: #777; }
ul.warnings li { color: #9a6700; } ul.notes li { color: #444; }
dl.legend { display: grid; grid-template-columns: max-content 1fr; gap: 0.1em 1em;
            font-size: 0.9em; color: #444; }
dl.legend dt { font-family: monospace; } dl.legend dd { margin: 0; }
img { max-width: 100%; height: auto; }
.figs { display: flex; flex-wrap: wrap; gap: 1em; align-items: flex-start; }
.overlays { display: grid; grid-template-columns: repeat(auto-fill, minmax(480px, 1fr));
            gap: 1em; }
.overlay h3 { margin: 0.3em 0; font-size: 1em; }
footer { margin-top: 2em; font-size: 0.8em; color: #666; }
"""

# Column headers of the per-rpm and plateau tables beyond human_name's.
_HEADERS = {
    "rpm": "rpm",
    "omega_rad_s": "ω (rad/s)",
    "aspect_ratio": "d",
    "aspect_ratio_err": "d error",
    "d_max_um": "d_max (µm)",
    "d_min_um": "d_min (µm)",
    "Gamma_mN_m": "Γ (mN/m)",
    "Gamma_err_mN_m": "Γ error (mN/m)",
    "Gamma_edge_err_mN_m": "Γ edge error (mN/m)",
    "edge_err_fraction": "edge share of Γ's error",
    "Gamma_vonnegut_mN_m": "Γ Vonnegut (mN/m)",
    "delta0_um": "δ0 (µm)",
    "n_frames": "frames",
}
# Columns shown as text (left-aligned; flags wrapped, names kept on one line).
_TEXT_COLUMNS = ("flags", "recording")
_TEXT_CLASS = {"flags": "text", "recording": "name"}


def page(title: str, body: Iterable[str]) -> str:
    """A complete, self-contained HTML document."""
    head = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>"
    )
    return "\n".join([head, f"<h1>{html.escape(title)}</h1>", *body, "</body></html>"]) + "\n"


def img(png: bytes, alt: str) -> str:
    """An ``<img>`` with the PNG embedded (base64)."""
    data = base64.b64encode(png).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def rows(pairs: Sequence[tuple[str, str]]) -> str:
    """Table rows of (name, value) pairs, escaped."""
    return "\n".join(
        f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>" for k, v in pairs
    )


def status_line(status: str, notes: Sequence[str]) -> str:
    """The status in words, and the warnings that set it."""
    words = html.escape(status.replace("_", " "))
    text = "; ".join(html.escape(n) for n in notes)
    tail = f": {text}" if text else ""
    return f'<p class="status-{html.escape(status)}"><b>{words}</b>{tail}</p>'


def opening_sections(
    status: str,
    status_notes: Sequence[str],
    headline: Sequence[tuple[str, str]],
    warnings: Sequence[str],
    notes: Sequence[str],
    measurements,
) -> list[str]:
    """A sample page's opening: its status line, its headline table, its warnings and notes
    (with the legend of the flags in ``measurements``' flags column, if any)."""
    parts = [status_line(status, status_notes)]
    if headline:
        parts.append(f'<table class="headline">{rows(headline)}</table>')
    m = measurements
    cells = m["flags"] if m is not None and "flags" in m.columns else ()
    return parts + issues_section(warnings, notes, cells)


def flag_meaning(word: str) -> str | None:
    """What a flag word means (:mod:`sdt_pipeline.flags`), None for a word it does not know."""
    for table in (flags.FRAME_FLAGS, flags.DROP_FRAME_FLAGS, flags.RPM_FLAGS):
        if word in table:
            return table[word]
    return None


def flag_legend(cells: Iterable[object]) -> str:
    """A legend of every known flag word in ``cells`` (``flags`` cells or words), in order of
    first appearance; empty when there is none."""
    words = dict.fromkeys(w for cell in cells for w in flags.split(cell))
    items = [(w, m) for w in words if (m := flag_meaning(w)) is not None]
    if not items:
        return ""
    body = "".join(f"<dt>{html.escape(w)}</dt><dd>{html.escape(m)}</dd>" for w, m in items)
    return f'<p>What the flags mean:</p><dl class="legend">{body}</dl>'


def issues_section(
    warnings: Sequence[str], notes: Sequence[str], flag_cells: Iterable[object] = ()
) -> list[str]:
    """The warnings (they change what a number is worth), then the notes (information), then
    the legend of the flags named in them or in ``flag_cells``."""
    parts = []
    if warnings:
        items = "".join(f"<li>{html.escape(w)}</li>" for w in warnings)
        parts.append(f'<h2>Warnings</h2><ul class="warnings">{items}</ul>')
    if notes:
        items = "".join(f"<li>{html.escape(n)}</li>" for n in notes)
        parts.append(
            "<h2>Notes</h2><p>Information: the numbers stand as quoted.</p>"
            f'<ul class="notes">{items}</ul>'
        )
    mentioned = [w for text in (*warnings, *notes) for w in _words(text)]
    legend = flag_legend([*flag_cells, *mentioned])
    if legend:
        parts.append(legend)
    return parts


def _words(text: str) -> list[str]:
    """The flag words a warning names (after ``flagged`` or in parentheses)."""
    cleaned = text.replace(",", " ").replace("(", " ").replace(")", " ").replace(":", " ")
    return [w for w in cleaned.split() if flag_meaning(w) is not None]


CellFormat = Callable[[pd.Series, str], str]


def table(frame: pd.DataFrame, formats: Mapping[str, CellFormat]) -> str:
    """An HTML table of ``frame``'s columns of ``formats`` (in that order) and its text columns,
    headers in words (the column's key as their tooltip), numbers by ``formats``."""
    columns = [c for c in (*formats, *_TEXT_COLUMNS) if c in frame.columns]
    head = "".join(
        f'<th title="{html.escape(c)}">{html.escape(_HEADERS.get(c, human_name(c)))}</th>'
        for c in columns
    )
    body = []
    for _, row in frame.iterrows():
        cells = []
        for c in columns:
            value = row[c]
            if c in _TEXT_COLUMNS:
                text = "" if pd.isna(value) else "; ".join(flags.split(value))
                if c == "recording":
                    text = "" if pd.isna(value) else str(value)
                cells.append(f'<td class="{_TEXT_CLASS[c]}">{html.escape(text)}</td>')
                continue
            text = "" if pd.isna(value) else formats[c](row, c)
            cells.append(f"<td>{html.escape(text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f'<div class="scroll"><table class="data"><tr>{head}</tr>{"".join(body)}</table></div>'


def fixed(decimals: int) -> CellFormat:
    """A cell format: the value to ``decimals`` places."""
    return lambda row, c: f"{float(row[c]):.{decimals}f}"


def error_cell(row: pd.Series, column: str) -> str:
    """A cell format: an error to two significant digits."""
    return significant(float(row[column]))


def with_error(error_column: str, fallback: int = 4) -> CellFormat:
    """A cell format: the value to the decimal place of its error in ``error_column`` (two
    significant digits), ``fallback`` significant digits without one."""

    def cell(row: pd.Series, column: str) -> str:
        value, error = float(row[column]), float(row.get(error_column, math.nan))
        if math.isfinite(error) and error > 0:
            return value_with_decimals(value, error)
        return f"{value:.{fallback}g}"

    return cell


def measurements_table(frame: pd.DataFrame, extra: Mapping[str, CellFormat] | None = None) -> str:
    """The per-rpm table of a bead or a drop (its columns that are there), one rule for digits:
    errors to two significant digits, values to their decimal place."""
    formats = {
        "rpm": fixed(0),
        "omega_rad_s": fixed(1),
        "aspect_ratio": with_error("aspect_ratio_err"),
        "aspect_ratio_err": error_cell,
        "Gamma_mN_m": with_error("Gamma_err_mN_m"),
        "Gamma_err_mN_m": error_cell,
        "Gamma_edge_err_mN_m": error_cell,
        "edge_err_fraction": lambda row, column: f"{float(row[column]):.0%}",
        "Gamma_vonnegut_mN_m": with_error("Gamma_err_mN_m"),
        "d_max_um": fixed(1),
        "d_min_um": fixed(1),
        "R0_um": with_error("R0_err_um"),
        "R0_err_um": error_cell,
        "offset_um": fixed(2),
        "delta0_um": fixed(2),
        "yl_rms_px": error_cell,
        "n_frames": fixed(0),
        **(extra or {}),
    }
    return table(frame, formats)
