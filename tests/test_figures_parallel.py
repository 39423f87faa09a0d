"""A report's figures rendered half in a forked child: the same bytes as in this process alone,
and this process's own rendering when the child fails (:mod:`sdt_pipeline.figures_parallel`).

The forks run in a fresh interpreter: this one may have loaded MPI (no fork then)."""

from __future__ import annotations

import sys
import threading

from helpers import run_forking

from sdt_pipeline import figures_parallel
from sdt_pipeline.figures import default_style, figure_formats, new_figure
from sdt_pipeline.figures_parallel import render_figures
from sdt_pipeline.forked import can_fork

FORMATS = ("png", "svg")

# Three small figures, rendered in this process alone, then by render_figures (a fork).
_SETUP = """
import os, sys
import numpy as np
from sdt_pipeline import figures_parallel
from sdt_pipeline.figures import default_style, figure_formats, new_figure
from sdt_pipeline.figures_parallel import render_figures
from sdt_pipeline.forked import can_fork

FORMATS = ("png", "svg")

def figures():
    out = {}
    for k in range(3):  # fig0 of one axes, fig1 and fig2 of two each
        fig = new_figure(4.0, 3.0)
        for ax in fig.subplots(min(k + 1, 2), 1, squeeze=False)[:, 0]:
            x = np.linspace(0.0, 1.0, 20)
            ax.plot(x, x ** (k + 1), "o-", label=f"$x^{k + 1}$")
            ax.set_xlabel(r"angular velocity $\\omega$ (rad/s)")
            ax.legend()
        out[f"fig{k}"] = fig
    return out

with default_style():
    serial = {name: figure_formats(fig, FORMATS) for name, fig in figures().items()}
if not can_fork():
    sys.exit(77)  # no fork on this machine (helpers.NO_FORK_EXIT)
fork, forked = figures_parallel._fork, []
figures_parallel._fork = lambda *a: forked.append(a[1]) or fork(*a)
"""


def _run(code: str) -> None:
    run_forking(_SETUP + code)


def test_the_forked_child_renders_the_same_bytes():
    _run(
        "with default_style():\n"
        "    got = render_figures(figures(), FORMATS)\n"
        "assert forked == [['fig2']], forked  # fig1 + fig0 here, fig2 there\n"
        "assert list(got) == ['fig0', 'fig1', 'fig2'] and got == serial\n"
    )


def test_a_failing_child_leaves_its_figures_to_this_process():
    _run(
        "parent, here = os.getpid(), []\n"
        "def fails_in_the_child(fig, formats):\n"
        "    if os.getpid() != parent:\n"
        "        raise RuntimeError('the child fails')\n"
        "    here.append(fig)\n"
        "    return figure_formats(fig, formats)\n"
        "figures_parallel.figure_formats = fails_in_the_child\n"
        "with default_style():\n"
        "    got = render_figures(figures(), FORMATS)\n"
        "assert forked == [['fig2']], forked  # fig1 + fig0 here, fig2 there\n"
        "assert got == serial and len(here) == 3  # fig2 too, after the child failed\n"
    )


def test_no_fork_with_another_thread_running_or_when_told(monkeypatch):
    forks = []
    monkeypatch.setattr(figures_parallel, "_fork", lambda *a: forks.append(a))
    monkeypatch.delitem(sys.modules, "mpi4py", raising=False)  # the threads alone decide

    def figures() -> dict:
        out = {}
        for k in range(2):
            fig = new_figure(3.0, 2.0)
            fig.add_subplot().plot([0, 1], [0, k])
            out[f"fig{k}"] = fig
        return out

    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)  # not a daemon: it may hold any lock
    worker.start()
    try:
        assert not can_fork()
        with default_style():
            got = render_figures(figures(), FORMATS)
    finally:
        stop.set()
        worker.join()
    with default_style():
        assert render_figures(figures(), FORMATS, fork=False) == got
        assert got == {name: figure_formats(fig, FORMATS) for name, fig in figures().items()}
    assert not forks
