"""The frame stage's workers started before the run needs them (:mod:`sdt_pipeline.measure.
workers`), and when ``sdt-analyze`` starts them."""

from __future__ import annotations

import os

import pytest

from sdt_pipeline.cli import analyze
from sdt_pipeline.measure import workers as W


@pytest.fixture(autouse=True)
def _none_left():
    yield
    W.discard_early()


def test_workers_started_early_are_up_when_taken():
    W.start_early(2)
    pool = W.take_early(2)
    assert pool is not None
    try:
        assert len(pool._processes) == 1  # started by start_early, not by the first task
        assert pool.submit(os.getpid).result(timeout=120) != os.getpid()
    finally:
        pool.shutdown()
    assert W.take_early(2) is None  # taken once


def test_workers_of_another_number_are_discarded():
    W.start_early(3)
    assert W.take_early(2) is None
    assert not W._early
    W.start_early(1)  # one process: no worker
    assert not W._early


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["DIR"], "default"),
        (["DIR", "--jobs", "3"], 3),
        (["DIR", "--jobs=1", "--no-fem"], 1),
        (["DIR", "--list"], None),
        (["DIR", "--watch"], None),
        (["--help"], None),
        (["DIR", "--jobs", "many"], None),  # the parser says why, later
    ],
)
def test_sdt_analyze_starts_workers_for_a_batch_run(monkeypatch, argv, expected):
    started = []
    monkeypatch.setattr(W, "start_early", started.append)
    monkeypatch.setattr(W, "default_jobs", lambda: 2)
    analyze._start_workers_early(argv)
    assert started == ([] if expected is None else [2 if expected == "default" else expected])
