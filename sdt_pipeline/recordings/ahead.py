"""Decode a recording's next frames while the current one is analysed.

Decoding (OpenCV, libjpeg, tifffile's codecs) runs in native code that releases the GIL, so a
thread that reads frames ahead keeps a second core busy while Python analyses the current
frame: the frame stage then costs about the larger of the two instead of their sum.
:func:`read_ahead` does that for any iterator of frames, holding at most ``depth`` frames in
memory (the memory stays flat in the number of frames).
"""

from __future__ import annotations

import contextlib
import queue
import threading
from collections.abc import Iterable, Iterator

__all__ = ["READ_AHEAD_FRAMES", "read_ahead"]

#: Frames decoded ahead of the one being analysed: one is enough to overlap the two; a second
#: absorbs the frame-to-frame spread of both costs.
READ_AHEAD_FRAMES = 2

_DONE = object()
# How often (s) a reader blocked on a full queue looks whether its consumer has gone.
_POLL_S = 0.1


class _Failure:
    """An exception raised by the source, carried to the consumer's thread."""

    def __init__(self, exc: BaseException):
        self.exc = exc


def _produce[T](items: Iterable[T], out: queue.Queue, stop: threading.Event) -> None:
    iterator = iter(items)
    try:
        for item in iterator:
            while not stop.is_set():
                try:
                    out.put(item, timeout=_POLL_S)
                    break
                except queue.Full:
                    continue
            if stop.is_set():
                return
        out.put(_DONE)
    except BaseException as exc:  # handed to the consumer, raised there
        out.put(_Failure(exc))
    finally:
        close = getattr(iterator, "close", None)
        if close is not None:
            close()  # the source's files, in the thread that used them


def read_ahead[T](items: Iterable[T], *, depth: int = READ_AHEAD_FRAMES) -> Iterator[T]:
    """The items of ``items``, produced by a background thread up to ``depth`` ahead.

    Parameters
    ----------
    items : iterable
        E.g. :func:`~sdt_pipeline.recordings.iter_frames` of a recording; iterated entirely in
        the background thread (not thread-safe sources are fine: only that thread uses it).
    depth : int, keyword-only
        Items held ready at most (besides the one being produced).

    Yields
    ------
    The items, in order. An exception raised by the source is raised here, at the point of the
    sequence where it occurred. Closing this generator early stops the thread and closes the
    source.
    """
    out: queue.Queue = queue.Queue(maxsize=max(1, depth))
    stop = threading.Event()
    thread = threading.Thread(target=_produce, args=(items, out, stop), daemon=True)
    thread.start()
    try:
        while True:
            item = out.get()
            if item is _DONE:
                return
            if isinstance(item, _Failure):
                raise item.exc
            yield item
    finally:
        stop.set()
        while thread.is_alive():  # let a blocked put finish, then the thread ends
            with contextlib.suppress(queue.Empty):
                out.get(timeout=_POLL_S)
        thread.join()
