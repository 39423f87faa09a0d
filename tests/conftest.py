"""Shared test set-up: tests marked ``fem`` are skipped where DOLFINx cannot be imported;
fixtures used by several modules."""

from __future__ import annotations

import pytest

import solver
from solver import fem_available


def pytest_collection_modifyitems(config, items):
    if fem_available():
        return
    skip = pytest.mark.skip(reason="DOLFINx (the 'fem' extra) is not installed")
    for item in items:
        if "fem" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def table():
    """The shipped model table (``solver.load_table()``)."""
    return solver.load_table()
