"""Figures of the reports: a new figure, the style they are drawn in, PNG bytes, files.

Every figure is drawn with matplotlib's object-oriented API on the Agg backend (no global
state) inside :func:`default_style`. :func:`save_figures` writes each figure of a report to
``<sample>/figures/<name>.<format>`` in the formats of :data:`FIGURE_FORMATS` asked for
(``sdt-analyze --figures png,svg``); the names are stable (see the report modules).
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Mapping
from contextlib import AbstractContextManager
from pathlib import Path
from typing import TYPE_CHECKING

from sdt_pipeline.errors import ConfigError
from sdt_pipeline.io import atomic_write_bytes
from sdt_pipeline.physics import omega_from_rpm, rpm_from_omega

if TYPE_CHECKING:  # matplotlib (slow to import) is imported where a figure is drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "DEFAULT_FIGURE_FORMATS",
    "FIGURES_DIR_NAME",
    "FIGURE_DPI",
    "FIGURE_FORMATS",
    "PNG_COMPRESS_LEVEL",
    "add_rpm_axis",
    "default_style",
    "figure_bytes",
    "figure_formats",
    "figure_png",
    "new_figure",
    "parse_figure_formats",
    "save_figures",
]

FIGURE_DPI = 110
#: zlib level of the PNGs: the fastest (a quarter of a figure's PNG time at the default 6, for
#: files ~5 % larger; the pixels are the same).
PNG_COMPRESS_LEVEL = 1
#: The formats a figure can be written in.
FIGURE_FORMATS = ("png", "svg", "pdf")
#: What ``--figures`` writes by default: a picture and a vector drawing.
DEFAULT_FIGURE_FORMATS = ("png", "svg")
#: A sample's folder of figure files.
FIGURES_DIR_NAME = "figures"


def new_figure(width_in: float, height_in: float) -> Figure:
    """An empty figure (Agg, constrained layout: long labels stay inside the picture)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), dpi=FIGURE_DPI, layout="constrained")


def default_style() -> AbstractContextManager:
    """Context manager: matplotlib's default style, so a user's matplotlibrc (fonts, usetex...)
    neither changes nor breaks the report's figures; figures must be drawn inside it."""
    import matplotlib.style

    return matplotlib.style.context("default")


def add_rpm_axis(ax: Axes) -> Axes:
    """A secondary x axis in rpm above an axis whose x is ω in rad/s (a lab thinks in rpm)."""
    top = ax.secondary_xaxis(
        "top", functions=(lambda w: rpm_from_omega(w), lambda r: omega_from_rpm(r))
    )
    top.set_xlabel("rotation speed (rpm)")
    return top


def figure_bytes(fig: Figure, fmt: str) -> bytes:
    """The content of a figure in ``fmt`` (png, svg, pdf) without a date or software stamp,
    so that reruns write the same bytes."""
    import matplotlib

    buffer = io.BytesIO()
    metadata = {"png": {"Software": None}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}
    # the SVG's element ids are salted by a random number unless a salt is given
    extra = {"pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}} if fmt == "png" else {}
    with matplotlib.rc_context({"svg.hashsalt": "sdt-pipeline"}):
        fig.savefig(buffer, format=fmt, metadata=metadata[fmt], **extra)
    return buffer.getvalue()


def figure_png(fig: Figure) -> bytes:
    """PNG content of a matplotlib figure (no timestamp metadata, so reruns are identical)."""
    return figure_bytes(fig, "png")


def figure_formats(fig: Figure, formats: Iterable[str]) -> dict[str, bytes]:
    """The content of a figure in each of ``formats`` (as :func:`figure_bytes`), PNG first,
    laid out once: the constrained layout of the first drawing is kept for the others (the
    same positions, without the layout's passes over every text again: a fifth of a
    drawing's cost). The figure is left without its layout engine."""
    order = sorted(dict.fromkeys(formats), key=lambda fmt: fmt != "png")
    out = {}
    for fmt in order:
        out[fmt] = figure_bytes(fig, fmt)
        fig.set_layout_engine("none")  # the positions stay where the layout put them
    return out


def parse_figure_formats(value: str | Iterable[str] | None) -> tuple[str, ...]:
    """The figure formats of ``--figures``: ``"png,svg"``, ``["png", "pdf"]``, ``"none"``
    (or an empty list, or None: no files).

    Raises
    ------
    ConfigError
        A format not in :data:`FIGURE_FORMATS`, or ``none`` with another format.
    """
    if value is None:
        return ()
    words = value.split(",") if isinstance(value, str) else list(value)
    words = [str(w).strip().lower() for w in words if str(w).strip()]
    if words == ["none"]:
        return ()
    bad = [w for w in words if w not in FIGURE_FORMATS]
    if bad:
        raise ConfigError(
            f"figures: expected 'none' or formats among {', '.join(FIGURE_FORMATS)} joined by "
            f"commas (e.g. png,svg), got {', '.join(map(repr, bad))}"
        )
    return tuple(dict.fromkeys(words))


def save_figures(
    figures: Mapping[str, Figure | Mapping[str, bytes]], folder: Path, formats: Iterable[str]
) -> list[Path]:
    """Write each figure as ``folder/<name>.<format>``; remove the figure files of earlier runs
    that this one did not write (so that the folder matches the report). Written atomically.
    A figure is a matplotlib figure, or its content already rendered by format (from
    :func:`figure_formats`).

    Returns
    -------
    list of Path
        The files written, in the order of ``figures`` then ``formats``.
    """
    formats = tuple(formats)

    def content(fig, fmt: str) -> bytes:
        return fig[fmt] if isinstance(fig, Mapping) else figure_bytes(fig, fmt)

    written = [
        atomic_write_bytes(folder / f"{name}.{fmt}", content(fig, fmt))
        for name, fig in figures.items()
        for fmt in formats
    ]
    if folder.is_dir():
        keep = {p.name for p in written}
        for old in folder.iterdir():
            if old.suffix.lstrip(".") in FIGURE_FORMATS and old.name not in keep:
                old.unlink()
    return written
