"""Sphinx configuration of the sdt-pipeline documentation (``make docs``).

Sphinx with numpydoc, because every public docstring of the package is written in numpydoc's
sections (Parameters, Returns, Raises, Attributes) and numpydoc renders them as they are;
myst-parser reads the Markdown pages (the physics notes in docs/*.md stay plain Markdown, read
on GitHub as well). Two local extensions (``docs/_ext``) write what is generated from the code
at build time: the tables of flags and statuses, and the tutorial run on a copy of
sample_frames/ with its figures.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
try:  # installed (make setup), or on PYTHONPATH
    import sdt_pipeline
except ImportError:  # the source tree beside this folder
    sys.path.insert(0, str(HERE.parent))
    import sdt_pipeline

project = "sdt-pipeline"
author = "sdt-pipeline developers"
release = sdt_pipeline.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sdt_generated",
    "sdt_tutorial",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "tutorial/*.py", "README.md"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3

# numpydoc: the sections as written; no table of every class member (the pages list them).
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
autodoc_typehints = "none"  # the docstrings say the types, in words
autodoc_member_order = "bysource"

html_theme = "alabaster"
html_title = f"sdt-pipeline {release}"
html_static_path: list[str] = []
html_copy_source = False
html_show_sourcelink = False
