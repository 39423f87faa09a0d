"""Shared test set-up: tests marked ``fem`` are skipped where DOLFINx cannot be imported."""

from __future__ import annotations

import pytest

from solver import fem_available


def pytest_collection_modifyitems(config, items):
    if fem_available():
        return
    skip = pytest.mark.skip(reason="DOLFINx (the 'fem' extra) is not installed")
    for item in items:
        if "fem" in item.keywords:
            item.add_marker(skip)
