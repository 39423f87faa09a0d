"""Work in a forked child (:mod:`sdt_pipeline.forked`), and the default fit's other laws fitted
in one (:mod:`sdt_pipeline.fit.law_ahead`): the same numbers as in this process alone, and this
process's own work when the child fails.

The forks run in a fresh interpreter: this one may have loaded MPI (no fork then)."""

from __future__ import annotations

import sys

from helpers import run_forking

_SETUP = """
import os, sys, time
from sdt_pipeline import forked
from sdt_pipeline.forked import can_fork, fork_call
if not can_fork():
    sys.exit(77)  # no fork on this machine (helpers.NO_FORK_EXIT)
parent = os.getpid()
"""


def _run(code: str) -> None:
    run_forking(_SETUP + code)


def test_a_child_hands_its_value_back_or_says_it_failed():
    _run(
        "child = fork_call(lambda: {'pid': os.getpid(), 'x': [1.5, 2]})\n"
        "ok, got = child.result()\n"
        "assert ok and got['x'] == [1.5, 2] and got['pid'] != parent, got\n"
        "def fails():\n"
        "    raise RuntimeError('in the child')\n"
        "assert fork_call(fails).result() == (False, None)\n"
        "assert fork_call(lambda: os._exit(3)).result() == (False, None)\n"
        "assert fork_call(lambda: lambda: 1).result() == (False, None)  # does not pickle\n"
        "t0 = time.monotonic()\n"
        "assert fork_call(lambda: time.sleep(60)).result(timeout_s=0.5) == (False, None)\n"
        "assert time.monotonic() - t0 < 10  # killed, not waited for\n"
        "fork_call(lambda: time.sleep(60)).stop()\n"
    )


_FIT_DATA = """
import numpy as np
import solver
from sdt_pipeline.fit import fit_series, omega_from_rpm
from sdt_pipeline.fit import law_ahead

R0, DRHO, G0, GAMMA = 0.8e-3, 903.0, 8.0, 0.02
omega = omega_from_rpm(np.linspace(5000.0, 15000.0, 12))
alpha, beta = DRHO * R0**2 * omega**2 / G0, GAMMA / (G0 * R0)
d = solver.load_law_table("mooney-rivlin").at({"c2": 0.3}).aspect_ratio(alpha, beta)
d = d + np.random.default_rng(7).normal(0.0, 0.005, d.size)
KW = dict(R0_m=R0, delta_rho_kg_m3=DRHO, fe_check=False, rpm_rel_err=0.0, law_systematic=True)

def numbers(r):
    fields = ("G0_Pa", "G0_err_Pa", "G0_sys_err_Pa", "Gamma_N_m", "Gamma_err_N_m", "beta")
    return [getattr(r, f) for f in fields] + [f.message for f in r.findings]

forks = []
fork_call = law_ahead.fork_call
law_ahead.fork_call = lambda fn: forks.append(fn) or fork_call(fn)
"""

# BLAS on one thread (as the programs set it before numpy is imported), or as the library's
# default (the variables unset; this process's tests may have set them)
_BLAS = "import os\nfrom sdt_pipeline.measure.workers import BLAS_THREAD_VARS\n"
_ONE_BLAS = _BLAS + "os.environ.update(dict.fromkeys(BLAS_THREAD_VARS, '1'))\n"
_MANY_BLAS = _BLAS + "for name in BLAS_THREAD_VARS:\n    os.environ.pop(name, None)\n"
_FIT = (
    _ONE_BLAS
    + _FIT_DATA
    + """
forked_fit = fit_series(omega, d, np.full(d.size, 0.005), **KW)
assert len(forks) == 1, forks
can = law_ahead.can_fork
law_ahead.can_fork = lambda: False
alone = fit_series(omega, d, np.full(d.size, 0.005), **KW)
law_ahead.can_fork = can
assert len(forks) == 1
assert numbers(forked_fit) == numbers(alone), (numbers(forked_fit), numbers(alone))
assert any(f.kind in ("law_misfit", "laws_indistinguishable") for f in alone.findings)
assert np.array_equal(forked_fit.predict_aspect_ratio(omega), alone.predict_aspect_ratio(omega))
"""
)


def test_the_other_laws_fitted_in_a_child_give_the_same_numbers():
    _run(_FIT)


def test_no_law_child_where_blas_runs_several_threads():
    # both processes' BLAS threads would share the two cores: slower than one process alone
    fit = "fit_series(omega, d, np.full(d.size, 0.005), **KW)\nassert not forks\n"
    _run(_MANY_BLAS + _FIT_DATA + fit)


def test_a_failing_law_child_leaves_its_laws_to_this_process():
    _run(
        _FIT + "def fails(options, law):\n"
        "    if os.getpid() != parent:\n"
        "        raise RuntimeError('the child fails')\n"
        "law_ahead.candidate_options = fails\n"
        "again = fit_series(omega, d, np.full(d.size, 0.005), **KW)\n"
        "assert len(forks) == 2 and numbers(again) == numbers(alone)\n"
    )


def test_no_fork_while_a_thread_may_be_importing(monkeypatch):
    # the preload thread imports inside no_fork_meanwhile(): a child would find its locks taken
    import threading

    from sdt_pipeline import forked

    monkeypatch.delitem(sys.modules, "mpi4py", raising=False)  # the threads alone decide
    before = forked.can_fork()
    inside, leave = threading.Event(), threading.Event()

    def importing():
        with forked.no_fork_meanwhile():
            inside.set()
            leave.wait()

    thread = threading.Thread(target=importing, daemon=True)
    thread.start()
    try:
        assert inside.wait(10)
        assert not forked.can_fork()
    finally:
        leave.set()
        thread.join()
    assert forked.can_fork() == before
