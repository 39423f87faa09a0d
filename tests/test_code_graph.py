"""The import graph read from the source (sdt_pipeline.pipeline.code_graph): what it follows,
and that the project's modules import each other without circles."""

from __future__ import annotations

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
