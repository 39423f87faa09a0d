"""The code's layout bar (issue "arch2"), measured on the source with :mod:`ast`: module and
function sizes, imports of other modules' private names, where the drop's modules are, shims.

``python tests/test_layout.py`` prints the figures.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sdt_pipeline", "solver")

#: The bar: lines of the largest module, of the longest function (signature and body, its
#: docstring left out), imports of another module's private names, folders holding a module
#: named *drop*, shim modules.
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 100
MAX_PRIVATE_IMPORTS = 5
MAX_DROP_FOLDERS = 3


@functools.cache
def _modules() -> dict[str, Path]:
    """Every module of the packages, by dotted name."""
    found = {}
    for top in PACKAGES:
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            found[name] = path
    return found


@functools.cache
def _trees() -> dict[str, tuple[Path, ast.Module]]:
    return {n: (p, ast.parse(p.read_text(), str(p))) for n, p in _modules().items()}


def _docstring_lines(node: ast.AST) -> int:
    body = getattr(node, "body", [])
    first = body[0] if body else None
    is_doc = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
    if is_doc and isinstance(first.value.value, str):
        return first.end_lineno - first.lineno + 1
    return 0


def function_lengths() -> dict[str, int]:
    """Lines of every function and method (``module:qualified name``), from its ``def`` line
    to its last, its docstring left out (decorators are not counted)."""
    lengths = {}
    for name, (_, tree) in _trees().items():
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1 - _docstring_lines(node)
                lengths[f"{name}:{node.name}:{node.lineno}"] = lines
    return lengths


def module_lengths() -> dict[str, int]:
    """Lines of every module."""
    return {n: len(p.read_text().splitlines()) for n, p in _modules().items()}


def private_imports() -> list[str]:
    """Imports of another project module's private names (``from m import _name``; ``import
    a._b`` and ``from a import _b`` of a private module count too), as ``importer: name``."""
    found = []
    for name, (path, tree) in _trees().items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                if node.level:  # relative: resolve against the importer's package
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    module = ".".join([*base, *(node.module or "").split(".")]).strip(".")
                else:
                    module = node.module or ""
                if module.split(".")[0] not in PACKAGES:
                    continue
                for alias in node.names:
                    private = alias.name.startswith("_") and not alias.name.startswith("__")
                    hidden = [p for p in module.split(".") if p.startswith("_")]
                    if private or hidden:
                        found.append(f"{name}: {module}.{alias.name}")
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    parts = alias.name.split(".")
                    if parts[0] in PACKAGES and any(p.startswith("_") for p in parts):
                        found.append(f"{name}: {alias.name}")
    return [f for f in found if not _own(f)]


def _own(entry: str) -> bool:
    """A private module imported inside its own package (``solver.mesh`` of
    ``solver._dolfinx``): the package's own. A private name of a module is that module's only."""
    importer, imported = entry.split(": ")
    parts = imported.split(".")
    for i, part in enumerate(parts[:-1]):
        if part.startswith("_") and not part.startswith("__"):  # a private module
            owner = ".".join(parts[:i])
            private_name = parts[-1].startswith("_") and not parts[-1].startswith("__")
            inside = importer == owner or importer.startswith(owner + ".")
            return inside and not private_name
    return False


def drop_folders() -> set[str]:
    """The folders (packages) holding a module whose name says *drop*, or named so."""
    folders = set()
    for path in _modules().values():
        rel = path.relative_to(ROOT)
        if "drop" in path.stem or any("drop" in part for part in rel.parts[:-1]):
            folders.add(str(rel.parent))
    return folders


def shims() -> list[str]:
    """Modules (not packages) that only import and re-export: no function, class or
    assignment of their own but ``__all__``."""
    found = []
    for name, (path, tree) in _trees().items():
        if path.name == "__init__.py":
            continue
        own = [
            node
            for node in tree.body
            if not isinstance(node, (ast.Import, ast.ImportFrom))
            and not (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant))
            and not (
                isinstance(node, ast.Assign)
                and [getattr(t, "id", "") for t in node.targets] == ["__all__"]
            )
        ]
        if not own:
            found.append(name)
    return found


def test_no_module_is_over_the_bar():
    lengths = module_lengths()
    over = {n: k for n, k in lengths.items() if k > MAX_MODULE_LINES}
    assert not over, over


def test_no_function_is_over_the_bar():
    over = {n: k for n, k in function_lengths().items() if k > MAX_FUNCTION_LINES}
    assert not over, over


def test_few_imports_of_other_modules_private_names():
    found = private_imports()
    assert len(found) <= MAX_PRIVATE_IMPORTS, found


def test_the_drop_is_in_few_folders():
    folders = drop_folders()
    assert len(folders) <= MAX_DROP_FOLDERS, folders


def test_no_shims():
    assert shims() == []


def test_the_function_length_leaves_the_docstring_out():
    """A function of five lines with a two-line docstring counts three."""
    source = 'def f(x):\n    """Doc\n    string."""\n    y = x\n    return y\n'
    tree = ast.parse(source)
    (node,) = tree.body
    assert node.end_lineno - node.lineno + 1 - _docstring_lines(node) == 3


if __name__ == "__main__":
    modules = module_lengths()
    functions = function_lengths()
    top = max(modules, key=modules.get)
    longest = max(functions, key=functions.get)
    print(f"largest module: {top} {modules[top]} lines (bar {MAX_MODULE_LINES})")
    print(f"longest function: {longest} {functions[longest]} lines (bar {MAX_FUNCTION_LINES})")
    print(f"private imports: {len(private_imports())} {private_imports()}")
    print(f"folders with *drop* modules: {len(drop_folders())} {sorted(drop_folders())}")
    print(f"shims: {shims()}")
