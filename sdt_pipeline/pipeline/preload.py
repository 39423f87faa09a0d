"""Import what the run needs after the frame stage while the frames are measured.

The frame stage leaves this process's thread (waiting for workers) or a core (decoding ahead)
idle now and then, and the report needs its modules right after it: importing them in a
background thread meanwhile takes their import off the run's critical path.
"""

from __future__ import annotations

import importlib
import threading

__all__ = ["REPORT_MODULES", "preload_report_modules"]

#: What this process draws the reports with once the frames are measured.
REPORT_MODULES = ("matplotlib.figure", "matplotlib.backends.backend_agg")


def preload_report_modules() -> None:
    """Import :data:`REPORT_MODULES` in a background thread (returns at once)."""

    def load() -> None:
        for name in REPORT_MODULES:
            importlib.import_module(name)

    threading.Thread(target=load, daemon=True).start()
