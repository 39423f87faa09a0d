"""The project's import graph, read from the source with :mod:`ast` (nothing is imported).

A stage's cached results depend on the code it runs: the modules it imports, theirs in turn,
and so on (:func:`reached_modules`, the cache keys' :func:`~sdt_pipeline.pipeline.cache.
code_fingerprint`). Every ``import`` statement counts, wherever it is: at the top of a module,
inside a function (a lazy import) or under ``if TYPE_CHECKING:`` (where a package whose names
are imported on first use, :mod:`sdt_pipeline._lazy`, lists the modules that define them).
Only modules of the searched packages are followed (``sdt_pipeline`` and ``solver`` by
default, besides the entries' own): third-party code is the installed version's.

:func:`import_cycles` finds the circles among the project's modules (a test fails on any).
"""

from __future__ import annotations

import ast
import bisect
import functools
import importlib.util
import itertools
import re
import textwrap
from collections.abc import Iterable, Sequence
from pathlib import Path

__all__ = [
    "PROJECT_PACKAGES",
    "import_cycles",
    "import_edges",
    "import_statements",
    "module_file",
    "parsed_import_statements",
    "reached_modules",
]

#: The top-level packages whose imports are followed.
PROJECT_PACKAGES = ("sdt_pipeline", "solver")


def _package_root(top: str, root: Path | None) -> Path | None:
    """The folder that holds top-level package or module ``top`` (``root`` if given)."""
    if root is not None:
        return root
    spec = importlib.util.find_spec(top)
    if spec is None or spec.origin is None:
        return None
    origin = Path(spec.origin)
    return origin.parent.parent if origin.name == "__init__.py" else origin.parent


def module_file(name: str, root: Path | None = None) -> Path | None:
    """The source file of module ``name`` (a package's ``__init__.py``), or None.

    Parameters
    ----------
    name : str
        Dotted module name.
    root : Path, optional
        The folder holding the top-level package; by default where Python finds it.
    """
    base = _package_root(name.split(".")[0], root)
    if base is None:
        return None
    path = base.joinpath(*name.split("."))
    for candidate in (path / "__init__.py", path.with_suffix(".py")):
        if candidate.is_file():
            return candidate
    return None


# A line that starts an import statement (at any indentation: a lazy import in a function,
# one under ``if TYPE_CHECKING:``).
_IMPORT_LINE = re.compile(r"^[ \t]*(?:import[ \t]+[\w.]|from[ \t]+[\w.]+[ \t]+import\b)", re.M)
# The longest import statement looked for (lines, a parenthesised list of names included).
_MAX_IMPORT_LINES = 60


def import_statements(source: str) -> list[ast.Import | ast.ImportFrom]:
    """The import statements of a module's source, wherever they are, in order.

    Only the lines that start one are parsed (each with the lines that complete it), not the
    whole module: several times faster, which every run's cache keys pay. A line inside a string
    that reads as an import counts as one (``tests/test_code_graph.py`` checks that the
    project's modules give what parsing them whole gives).
    """
    lines = source.splitlines()
    spans = list(_statement_spans(source, lines))
    try:  # all at once: one parse
        tree = ast.parse("\n".join(textwrap.dedent("\n".join(lines[i:j])) for i, j in spans))
    except SyntaxError:  # a span is not one whole statement: each on its own, grown as needed
        return [n for i, _ in spans for n in _statement_at(lines, i)]
    return [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]


def _statement_spans(source: str, lines: list[str]) -> Iterable[tuple[int, int]]:
    """The lines ``[i, j)`` of each import statement, as far as their brackets tell."""
    starts = list(itertools.accumulate((len(line) + 1 for line in lines), initial=0))
    done = 0  # lines before this one belong to a statement already found
    for match in _IMPORT_LINE.finditer(source):
        i = bisect.bisect_right(starts, match.start()) - 1
        if i < done:
            continue
        j = i + 1
        if "(" in lines[i] and ")" not in lines[i]:  # a parenthesised list: to its ")"
            j = next((k + 1 for k in range(i + 1, len(lines)) if ")" in lines[k]), j)
        while lines[j - 1].rstrip().endswith("\\") and j < len(lines):
            j += 1
        done = j
        yield i, j


def _statement_at(lines: list[str], i: int) -> list[ast.Import | ast.ImportFrom]:
    """The import statement that starts on line ``i``: the shortest run of lines from there
    that parses ([] if none does: a line of a string that looks like one)."""
    for j in range(i + 1, min(i + _MAX_IMPORT_LINES, len(lines)) + 1):
        try:
            tree = ast.parse(textwrap.dedent("\n".join(lines[i:j])))
        except SyntaxError:
            continue
        return [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    return []


def parsed_import_statements(source: str) -> list[ast.Import | ast.ImportFrom]:
    """:func:`import_statements` by parsing the whole module (slower; the reference)."""
    return [n for n in ast.walk(ast.parse(source)) if isinstance(n, (ast.Import, ast.ImportFrom))]


def _imported_names(
    statements: Iterable[ast.Import | ast.ImportFrom], me: str, is_package: bool
) -> Iterable[tuple[str, ...]]:
    """For each name an import statement brings, the module names it may be, first choice
    first: ``import a.b`` is ``a.b``; ``from a import b`` is ``a.b`` if that is a module, else
    ``a`` (relative imports made absolute)."""
    for node in statements:
        if isinstance(node, ast.Import):
            yield from ((alias.name,) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = me.split(".") if is_package else me.split(".")[:-1]
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            yield from ((f"{base}.{alias.name}", base) for alias in node.names)


@functools.lru_cache(maxsize=4096)
def _file_imports(path: str, name: str, mtime_ns: int, size: int) -> tuple[tuple[str, ...], ...]:
    """:func:`_imported_names` of one file, read once per version of it (its time and size
    are part of the key)."""
    file = Path(path)
    statements = import_statements(file.read_text(encoding="utf-8"))
    return tuple(_imported_names(statements, name, file.name == "__init__.py"))


def _module_index(tops: Iterable[str], root: Path | None) -> dict[str, Path]:
    """Every module of the top-level packages (or modules) ``tops``: name -> source file."""
    index = {}
    for top in tops:
        file = module_file(top, root)
        if file is None:
            continue
        index[top] = file
        if file.name != "__init__.py":
            continue
        for path in file.parent.rglob("*.py"):
            parts = path.relative_to(file.parent).with_suffix("").parts
            if "__pycache__" in parts:
                continue
            name = ".".join((top, *(parts[:-1] if parts[-1] == "__init__" else parts)))
            index[name] = path
    return index


def _edges(name: str, index: dict[str, Path]) -> set[str]:
    """The modules of ``index`` that module ``name`` imports."""
    file = index[name]
    stat = file.stat()
    found = set()
    for choices in _file_imports(str(file), name, stat.st_mtime_ns, stat.st_size):
        module = next((c for c in choices if c in index), None)
        if module is not None and module != name:
            found.add(module)
    return found


def import_edges(
    name: str, root: Path | None = None, packages: Sequence[str] = PROJECT_PACKAGES
) -> tuple[str, ...]:
    """The modules of ``packages`` that module ``name`` imports (each named module once,
    sorted): ``from a.b import c`` is ``a.b.c`` when that is a module, else ``a.b``.

    Parameters
    ----------
    name : str
        Dotted module name.
    root : Path, optional
        The folder holding the top-level packages; by default where Python finds them.
    packages : sequence of str
        The top-level packages followed.
    """
    index = _module_index({*packages, name.split(".")[0]}, root)
    return tuple(sorted(_edges(name, index))) if name in index else ()


def _parents(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def reached_modules(
    entries: Sequence[str], root: Path | None = None, packages: Sequence[str] = PROJECT_PACKAGES
) -> dict[str, Path]:
    """Every module the code of ``entries`` runs: the entries (a package: all its modules),
    what they import, transitively, and the packages that hold each (their ``__init__`` runs
    first), within ``packages`` and the entries' own top-level packages.

    Parameters
    ----------
    entries : sequence of str
        Dotted names of modules or packages.
    root : Path, optional
        The folder holding the top-level packages (a copy of the source tree, say); by
        default where Python finds them.
    packages : sequence of str
        Top-level packages followed besides the entries'.

    Returns
    -------
    dict
        Module name -> its source file, sorted by name; a name that cannot be found is left
        out.
    """
    index = _module_index({*packages, *(e.split(".")[0] for e in entries)}, root)
    todo = [m for e in entries for m in index if m == e or m.startswith(e + ".")]
    seen: set[str] = set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        todo += [p for p in _parents(name) if p in index]
        todo += _edges(name, index)
    return {name: index[name] for name in sorted(seen)}


def import_cycles(
    packages: Sequence[str] = PROJECT_PACKAGES, root: Path | None = None
) -> list[list[str]]:
    """The import circles among the modules of ``packages``: each strongly connected group
    of more than one module, as sorted names.

    Every import statement counts, a lazy one inside a function too; an import under ``if
    TYPE_CHECKING:`` too (a package listing there the modules its names come from is a circle
    when one of them imports a name back from the package).
    """
    index = _module_index(packages, root)
    graph = {name: tuple(sorted(_edges(name, index))) for name in index}
    return sorted(sorted(group) for group in _strong_components(graph) if len(group) > 1)


def _strong_components(graph: dict[str, tuple[str, ...]]) -> list[list[str]]:
    """Tarjan's strongly connected components (iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    groups: list[list[str]] = []
    counter = 0
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(graph.get(start, ())))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, edges = work[-1]
            advanced = False
            for nxt in edges:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(graph.get(nxt, ()))))
                    advanced = True
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                group = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    group.append(member)
                    if member == node:
                        break
                groups.append(group)
    return groups
