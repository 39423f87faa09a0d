"""Import what the run needs after the frame stage while the frames are measured.

The fit's scipy and the report's matplotlib are imported where they are used, not with the
modules that use them (``import sdt_pipeline.pipeline`` imports neither): the frame stage
starts without paying for them. The frame stage then leaves this process's thread (waiting
for workers, or in OpenCV and numpy, which release the GIL) or a core (decoding ahead) idle now
and then, and the fit and the report need their modules right after it: importing them in a
background thread meanwhile takes their import off the run's critical path.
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


def preload_report_modules() -> None:
    """Import :data:`PRELOADED_MODULES` (the fit's, then the report's) in a background thread
    (returns at once).

    A module the run asks for while the thread is importing it waits for that import (Python's
    import lock) rather than importing it twice.
    """

    def load() -> None:
        for name in PRELOADED_MODULES:
            importlib.import_module(name)

    threading.Thread(target=load, name="sdt-preload", daemon=True).start()
