"""Import (and load) what the run needs after the frame stage while the frames are measured.

The fit's scipy and the report's matplotlib are imported where they are used, not with the
modules that use them (``import sdt_pipeline.pipeline`` imports neither): the frame stage
starts without paying for them. The frame stage then leaves this process's thread (waiting
for workers, or in OpenCV and numpy, which release the GIL) or a core (decoding ahead) idle now
and then, and a bead's cache key, fit and report need these modules and the shipped model table
right after it: importing and loading them in a background thread meanwhile takes them off the
run's critical path.
"""

from __future__ import annotations

import importlib
import threading

__all__ = ["FIT_MODULES", "PRELOADED_MODULES", "REPORT_MODULES", "preload_report_modules"]

#: What the bead's fit needs once the frames are measured (scipy: its least squares, splines,
#: distributions; the paper method's coefficients), in the order it needs them.
FIT_MODULES = ("scipy.special", "scipy.optimize", "scipy.interpolate", "solver.ab")
#: What this process draws the reports with, after the fit.
REPORT_MODULES = ("matplotlib.figure", "matplotlib.backends.backend_agg", "matplotlib.style")
#: Everything :func:`preload_report_modules` imports, in order.
PRELOADED_MODULES = FIT_MODULES + REPORT_MODULES


def _load_tables() -> None:
    """The shipped model table and its a(beta), b(beta), as the bead's cache key, its fit and
    its report ask for them (``solver`` keeps them: called alike, they are not read again)."""
    import solver

    solver.load_table()
    solver.ab_coefficients("fe")


def preload_report_modules() -> None:
    """Import the fit's modules, load the model table, import the report's modules (see
    :data:`PRELOADED_MODULES`), in a background thread (returns at once).

    A module the run asks for while the thread is importing it waits for that import (Python's
    import lock) rather than importing it twice; a table asked for meanwhile is read twice
    (alike). What fails here is left for the run to meet, and to report, where it needs it.
    """

    def load() -> None:
        try:
            for name in FIT_MODULES:
                importlib.import_module(name)
            _load_tables()
            for name in REPORT_MODULES:
                importlib.import_module(name)
        except Exception:  # only a head start: the run itself meets it again
            return

    threading.Thread(target=load, name="sdt-preload", daemon=True).start()
