"""Analyse while the instrument records: ``sdt-analyze DIR --watch``.

- :mod:`~sdt_pipeline.watch.follow`: the loop (:func:`watch_folder`), ending as a batch run;
- :mod:`~sdt_pipeline.watch.session`: its state: planning, rewriting the results;
- :mod:`~sdt_pipeline.watch.measuring`: what settled given to the workers, their rows taken;
- :mod:`~sdt_pipeline.watch.workers`: the processes that measure frames meanwhile;
- :mod:`~sdt_pipeline.watch.frames`: a growing frame folder measured a frame at a time;
- :mod:`~sdt_pipeline.watch.settle`: which files are complete (never read half-way);
- :mod:`~sdt_pipeline.watch.live`: the terminal lines and the self-refreshing page.
"""

from sdt_pipeline.watch.follow import watch_folder
from sdt_pipeline.watch.live import LIVE_PAGE_NAME, LivePage, Sample
from sdt_pipeline.watch.session import WatchOptions, hidden_from_terminal
from sdt_pipeline.watch.settle import SETTLE_S

__all__ = [
    "LIVE_PAGE_NAME",
    "SETTLE_S",
    "LivePage",
    "Sample",
    "WatchOptions",
    "hidden_from_terminal",
    "watch_folder",
]
