"""Import (and load) what the run needs after the frame stage while the frames are measured.

The frame tables' pandas, the fit's scipy and the report's matplotlib are imported where they
are used, not with the modules that use them (``import sdt_pipeline.pipeline`` imports none of
them): the frame stage starts without paying for them. The frame stage then leaves this
process's thread (waiting for workers, or in OpenCV and numpy, which release the GIL) or a core
(decoding ahead) idle now and then, and a recording's frame table, a bead's cache key, fit and
report need these modules and the shipped model table right after it: importing and loading
them in a background thread meanwhile takes them off the run's critical path.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Iterable

from sdt_pipeline.forked import no_fork_meanwhile
from sdt_pipeline.kinds import kind_of

__all__ = [
    "FIT_MODULES",
    "PRELOADED_MODULES",
    "REPORT_MODULES",
    "TABLE_MODULES",
    "kind_modules",
    "preload_report_modules",
]

#: What a recording's frame table is made with once its frames are measured (pandas: ~0.25 s
#: to import, which the run then need not spend before its frame stage starts).
TABLE_MODULES = ("pandas",)
#: What the bead's fit needs once the frames are measured (scipy: its least squares, splines,
#: distributions (scipy.special's: scipy.stats, ~0.4 s of CPU to import, is used nowhere); the
#: paper method's coefficients), in the order it needs them.
FIT_MODULES = ("scipy.special", "scipy.optimize", "scipy.interpolate", "solver.ab")
#: What this process draws the reports with, after the fit, and writes the default figure
#: formats with (PNG, SVG: ~0.05 s, which each of a report's processes paid otherwise).
REPORT_MODULES = (
    "matplotlib.figure",
    "matplotlib.backends.backend_agg",
    "matplotlib.style",
    "matplotlib.backends.backend_svg",
)
#: Everything :func:`preload_report_modules` imports, in order.
PRELOADED_MODULES = TABLE_MODULES + FIT_MODULES + REPORT_MODULES


def _load_tables(kinds: Iterable[str]) -> None:
    """The shipped model table and a(beta), b(beta), as the bead's cache key, its fit and its
    report ask for them, and with beads each law's table (the default fit weighs the laws with
    them); ``solver`` keeps them: called alike, they are not read again."""
    import solver
    from solver.law_grids import LAW_GRIDS

    solver.load_table()
    solver.ab_coefficients("fe")
    for law in sorted(LAW_GRIDS) if "bead" in kinds else ():
        solver.load_law_table(law)


def _fit_code_fingerprint() -> None:
    """The fingerprint of the finish's code in every sample's cache key
    (:func:`~sdt_pipeline.pipeline.cache.sample_key`; ~0.04 s of reading and hashing its
    sources, which the first sample paid after its frames; kept for the process)."""
    from sdt_pipeline.pipeline.cache import FIT_CODE_MODULES, code_fingerprint

    code_fingerprint(FIT_CODE_MODULES)


def _build_mathtext_parser() -> None:
    """matplotlib's mathtext grammar, which the first figure with a formula in a label would
    build (~0.06 s; matplotlib keeps one for the process: the report's threads and forked
    children use this one)."""
    from matplotlib.mathtext import MathTextParser

    MathTextParser("path").parse(r"$\omega$")


def kind_modules(kinds: Iterable[str]) -> tuple[str, ...]:
    """The modules of the finish steps of the sample kinds ``kinds`` (their checks, fit,
    overlays and report: :data:`sdt_pipeline.kinds.KINDS`), each once."""
    steps = ("aggregate", "checks", "fit", "overlays", "report")
    return tuple(dict.fromkeys(getattr(kind_of(k), s).module for k in kinds for s in steps))


def preload_report_modules(kinds: Iterable[str] = ()) -> None:
    """Import pandas, the fit's modules, the finish steps' of the sample kinds ``kinds``
    (:func:`kind_modules`), load the model tables, import the report's modules (see
    :data:`PRELOADED_MODULES`), hash the finish's code for the samples' cache keys and build
    matplotlib's mathtext grammar, in a background thread (returns at once).

    A module the run asks for while the thread is importing it waits for that import (Python's
    import lock) rather than importing it twice; a table asked for meanwhile is read twice
    (alike). What fails here is left for the run to meet, and to report, where it needs it.
    """

    kinds = tuple(kinds)

    def load() -> None:
        # no fork (a fit's, a report's) while this imports: the child would find its locks taken
        with no_fork_meanwhile():
            try:
                for name in (*TABLE_MODULES, *FIT_MODULES, *kind_modules(kinds)):
                    importlib.import_module(name)
                _load_tables(kinds)
                _fit_code_fingerprint()
                for name in REPORT_MODULES:
                    importlib.import_module(name)
                _build_mathtext_parser()
            except Exception:  # only a head start: the run itself meets it again
                return

    threading.Thread(target=load, name="sdt-preload", daemon=True).start()
