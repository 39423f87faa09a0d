"""Shared test set-up: tests marked ``fem`` are skipped where DOLFINx cannot be imported;
fixtures used by several modules."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

import solver
from solver import fem_available

SHIPPED_SAMPLE = Path(__file__).resolve().parents[1] / "sample_frames"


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


@pytest.fixture(scope="session")
def sample(tmp_path_factory) -> Path:
    """A private copy of sample_frames/ (the tests never write next to the shipped files)."""
    if not any(SHIPPED_SAMPLE.glob("*/truth.json")):
        pytest.skip("sample_frames/ not shipped yet")
    copy = tmp_path_factory.mktemp("sample") / "sample_frames"
    # only the shipped files: not the results `make demo` leaves in sample_frames/sdt_results
    shutil.copytree(SHIPPED_SAMPLE, copy, ignore=shutil.ignore_patterns("sdt_results"))
    return copy


@pytest.fixture(scope="session")
def full_run(sample, tmp_path_factory) -> tuple[int, Path]:
    """``sdt-analyze`` on the sample beads (DOLFINx check where available): exit code and the
    output folder. Tests copy the folder before writing into it."""
    from sdt_pipeline.cli import analyze  # the package's import cost only where it is used

    out = tmp_path_factory.mktemp("full") / "results"
    code = analyze.main([str(sample), "--out", str(out), "--quiet"])
    return code, out


@pytest.fixture(scope="session")
def frame_tables(full_run) -> Callable[..., Path]:
    """A function seeding an output folder with ``full_run``'s per-recording frame tables
    (``<sample>/.cache/<recording>.<key>.csv``; of the samples named, else of all) and nothing
    else: a run into it measures no frame again that those tables hold (their keys hash the
    recordings, rpm and settings, not their folder) but fits, draws and writes every sample
    itself. The sample's frames are so measured once a session."""

    from sdt_pipeline.pipeline import CACHE_DIR_NAME

    def seed(out: Path, *names: str) -> Path:
        for table in full_run[1].glob(f"*/{CACHE_DIR_NAME}/*.csv"):
            if names and table.parts[-3] not in names:
                continue
            target = out / table.relative_to(full_run[1])
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(table, target)
        return out

    return seed
