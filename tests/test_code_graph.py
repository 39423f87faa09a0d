"""The import graph read from the source (sdt_pipeline.pipeline.code_graph): what it follows,
and that the project's modules import each other without circles."""

from __future__ import annotations

import ast

from sdt_pipeline.pipeline import code_graph


def test_no_import_circles_in_sdt_pipeline_and_solver():
    # every import counts: a lazy one inside a function, one under TYPE_CHECKING too
    assert code_graph.import_cycles(("sdt_pipeline", "solver")) == []


def test_solver_imports_nothing_of_sdt_pipeline():
    reached = code_graph.reached_modules(("solver",), packages=("solver", "sdt_pipeline"))
    assert reached and not [m for m in reached if m.startswith("sdt_pipeline")]


def test_the_import_graph_follows_lazy_relative_and_type_checking_imports(tmp_path):
    package = tmp_path / "probe_pkg"
    package.mkdir()
    (package / "__init__.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from probe_pkg.listed import x\n"
    )
    (package / "listed.py").write_text("x = 1\n")
    (package / "a.py").write_text("def f():\n    from . import b\n    return b\n")
    (package / "b.py").write_text("from .c import y\n")
    (package / "c.py").write_text("y = 2\n")
    (package / "unused.py").write_text("z = 3\n")
    reached = code_graph.reached_modules(("probe_pkg.a",), tmp_path)
    assert tuple(reached) == (
        "probe_pkg",
        "probe_pkg.a",
        "probe_pkg.b",
        "probe_pkg.c",
        "probe_pkg.listed",
    )
    assert code_graph.import_cycles(("probe_pkg",), tmp_path) == []
    (package / "c.py").write_text("import probe_pkg.a\n")
    assert code_graph.import_cycles(("probe_pkg",), tmp_path) == [
        ["probe_pkg.a", "probe_pkg.b", "probe_pkg.c"]
    ]


def test_the_import_scan_finds_what_parsing_the_whole_module_finds():
    # the cache keys read only the lines that start an import (faster); the project's modules
    # must give the same statements as a full parse (a string line that reads as an import of
    # the project would add an edge: this test then says where)
    for top in code_graph.PROJECT_PACKAGES:
        folder = code_graph.module_file(top).parent
        for path in sorted(folder.rglob("*.py")):
            source = path.read_text(encoding="utf-8")
            scanned = sorted(ast.dump(n) for n in code_graph.import_statements(source))
            parsed = sorted(ast.dump(n) for n in code_graph.parsed_import_statements(source))
            assert scanned == parsed, path


def test_the_import_scan_reads_continued_and_indented_statements():
    source = (
        '"""Doc: from the frames import nothing."""\n'
        "import os, sys\n"
        "from a.b import (\n    c,  # a comment with )\n    d,\n)\n"
        "def f():\n    from . import e\n    import g.h as k\n"
        "if X:\n    from a import \\\n        m\n"
        'text = """\nfrom not_code import x, or so\n"""\n'
    )
    names = [
        (n.module, n.level, [a.name for a in n.names])
        if isinstance(n, ast.ImportFrom)
        else (None, 0, [a.name for a in n.names])
        for n in code_graph.import_statements(source)
    ]
    assert names == [
        (None, 0, ["os", "sys"]),
        ("a.b", 0, ["c", "d"]),
        (None, 1, ["e"]),
        (None, 0, ["g.h"]),
        ("a", 0, ["m"]),
    ]
