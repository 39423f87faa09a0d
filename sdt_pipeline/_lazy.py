"""Lazy re-exports for packages: a name is imported from its module when first used; and a
module imported when one of its names is first used (:func:`lazy_module`).

A package's ``__init__`` that imported all its modules would make every user of one module
pay for all of them (scipy, pandas...): the frame stage's worker processes would start in a
second instead of a fraction of one. With :func:`lazy_exports` the package still offers every
name (``from sdt_pipeline.measure import measure_frame``), and its submodules as attributes,
but imports each module only when one of its names is asked for (PEP 562).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping

__all__ = ["lazy_exports", "lazy_module"]


def lazy_exports(
    package: str,
    exports: Mapping[str, str],
    namespace: dict,
    *,
    elsewhere: Mapping[str, str] | None = None,
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package whose names are imported on demand.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : mapping
        Exported name -> the submodule (relative name) that defines it.
    namespace : dict
        The package's ``globals()`` (a name, once imported, is kept there).
    elsewhere : mapping, optional
        Exported name -> the module (absolute name, outside the package) that defines it.

    Returns
    -------
    (__getattr__, __dir__)
    """
    submodules = set(exports.values())
    elsewhere = dict(elsewhere or {})

    def __getattr__(name: str) -> object:
        if name in exports:
            value = getattr(importlib.import_module(f"{package}.{exports[name]}"), name)
        elif name in elsewhere:
            value = getattr(importlib.import_module(elsewhere[name]), name)
        elif name in submodules:
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *exports, *elsewhere, *submodules})

    return __getattr__, __dir__


class _LazyModule:
    """A module imported when one of its names is first read (see :func:`lazy_module`)."""

    __slots__ = ("_module", "_name")

    def __init__(self, name: str) -> None:
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_module", None)

    def __getattr__(self, attr: str) -> object:
        module = self._module
        if module is None:  # the import lock makes a concurrent first use wait, not repeat
            module = importlib.import_module(self._name)
            object.__setattr__(self, "_module", module)
        return getattr(module, attr)

    def __repr__(self) -> str:
        return f"<lazy module {self._name!r}>"


def lazy_module(name: str) -> object:
    """``name`` (a module) imported when one of its names is first used: ``pd =
    lazy_module("pandas")`` at the top of a module whose annotations are strings (``from
    __future__ import annotations``) and whose functions use ``pd.DataFrame``.

    Why: pandas takes ~0.25 s to import, and ``sdt-analyze`` imports the modules that use it
    before its frame stage starts, where none of them calls it yet; the preload thread imports
    it meanwhile (:mod:`sdt_pipeline.pipeline.preload`).
    """
    return _LazyModule(name)
