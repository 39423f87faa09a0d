"""Sphinx extension: the pages' tables written from the code at build time.

``docs/_generated/flags.md`` (every flag word: :func:`sdt_pipeline.pipeline.status.
flags_markdown`, the README's table) and ``docs/_generated/statuses.md``
(:data:`sdt_pipeline.pipeline.STATUSES`), so that the site never disagrees with the code.
"""

from __future__ import annotations

from pathlib import Path


def write_tables(app) -> None:
    """Write the generated tables into the source folder's ``_generated/``."""
    from sdt_pipeline.pipeline.status import STATUSES, flags_markdown

    folder = Path(app.srcdir) / "_generated"
    folder.mkdir(exist_ok=True)
    statuses = ["| status | meaning |", "| --- | --- |"]
    statuses += [f"| `{status}` | {meaning} |" for status, meaning in STATUSES.items()]
    _write(folder / "statuses.md", "\n".join(statuses) + "\n")
    _write(folder / "flags.md", flags_markdown())


def _write(path: Path, text: str) -> None:
    """Write only when changed (an unchanged file keeps Sphinx's cache of the page)."""
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def setup(app) -> dict:
    app.connect("builder-inited", write_tables)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
