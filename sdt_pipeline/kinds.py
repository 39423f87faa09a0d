"""The sample kinds, one registry: what the runner calls for a bead, for a liquid drop.

The runner (the frame stage, :mod:`sdt_pipeline.measure.spans` and
:mod:`sdt_pipeline.pipeline.frame_tasks`; each sample's finish,
:mod:`sdt_pipeline.pipeline.sample`) never asks which kind a sample is: it looks the kind up in
:data:`KINDS` and calls the :class:`SampleKind`'s steps. A step is a :class:`Step`, a function
named by its module: it is imported when first called, so that this module imports nothing
(it sits below every stage, the frame-stage workers import only their kind's frame modules)
and a step's module is a cache key's entry (:func:`frame_modules`, :func:`finish_modules`:
``pipeline.cache.FRAME_CODE_MODULES`` and ``FIT_CODE_MODULES`` are derived from them).

The steps and what they take (the protocol a kind implements; ``sample`` is a
:class:`~sdt_pipeline.pipeline.plan.SamplePlan`, ``issues`` lists of
:class:`~sdt_pipeline.pipeline.status.Issue`):

============================ =====================================================================
``frame_rows``               ``(frames, recording, experiment, walls) -> Iterator[dict]``: the
                             rows of a recording's frames, lazily, in order
``lost_frame_row``           ``(ident, frame, reason) -> dict``: the row of a frame a truncated
                             video lost
``finish_recording``         ``(rows, recording, experiment, error) -> DataFrame``: a
                             recording's frame table (``error``: why reading stopped, or None;
                             raises ``SDTError`` when the recording is to be skipped)
``aggregate``                ``(frames, experiment) -> DataFrame``: one row per speed
``checks``                   ``(sample, frames, measurements, options) -> Checked``: the issues
                             found before the fit, why the fit cannot run (or ""), and what the
                             fit takes from the checks
``fit``                      ``(sample, frames, measurements, checked, options) -> (result,
                             issues)``
``overlays``                 ``(sample, frames, measurements, result, options) -> (table,
                             overlays, warnings)``: the per-speed table as reported, the overlay
                             images ``(name, png)``, what could not be drawn
``report``                   ``(sample, Concluded) -> dict``: writes ``fit.json`` and the
                             report; the sample's summary row
``failure_report``           ``(sample, message, issues, measurements, frames, status) -> None``:
                             the report of a sample that failed or was skipped
``headline``                 ``(result) -> str``: the result in a few words, for the log
``result_text``              ``(row) -> str``: a fitted summary row's results in words
                             (``summary.csv``'s ``result``)
``terminal_text``            ``(row) -> str``: the same on the sample's terminal line
============================ =====================================================================

A new kind (say an elastic capsule) is one folder of modules implementing these steps and one
:data:`KINDS` entry (docs/design.md, "Where to add").
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, fields

__all__ = [
    "KINDS",
    "SampleKind",
    "Step",
    "finish_modules",
    "frame_modules",
    "kind_of",
]


@dataclass(frozen=True)
class Step:
    """A function named by its module and name, imported when first called (picklable)."""

    module: str
    name: str

    def resolve(self) -> Callable:
        """The function itself (its module imported)."""
        return getattr(importlib.import_module(self.module), self.name)

    def __call__(self, *args, **kwargs):
        return self.resolve()(*args, **kwargs)


@dataclass(frozen=True)
class SampleKind:
    """What the runner does with one kind of sample: ``name`` is the ``[sample] kind`` of its
    settings, every other field a :class:`Step` of the module docstring's table."""

    name: str
    frame_rows: Step
    lost_frame_row: Step
    finish_recording: Step
    aggregate: Step
    checks: Step
    fit: Step
    overlays: Step
    report: Step
    failure_report: Step
    headline: Step
    result_text: Step
    terminal_text: Step

    def steps(self) -> tuple[Step, ...]:
        """Every step of the kind, in field order."""
        return tuple(getattr(self, f.name) for f in fields(self) if f.name != "name")


# The frame stage's steps (run in the worker processes); the others are the finish's.
_FRAME_STEPS = ("frame_rows", "lost_frame_row", "finish_recording")


def _kind(name: str, **steps: str) -> SampleKind:
    """A kind from its steps as ``"module:function"``."""
    return SampleKind(name, **{k: Step(*v.split(":")) for k, v in steps.items()})


_BEAD = "sdt_pipeline.pipeline.bead"
_DROP = "sdt_pipeline.drop.finish"

#: The sample kinds by ``[sample] kind`` (``config.SAMPLE_KINDS`` is their names).
KINDS: dict[str, SampleKind] = {
    "bead": _kind(
        "bead",
        frame_rows="sdt_pipeline.measure.spans:bead_frame_rows",
        lost_frame_row="sdt_pipeline.measure.spans:lost_bead_frame_row",
        finish_recording="sdt_pipeline.measure.recording:finish_recording",
        aggregate="sdt_pipeline.measure.aggregate:aggregate_recordings",
        checks=f"{_BEAD}:check_bead",
        fit=f"{_BEAD}:fit_bead",
        overlays=f"{_BEAD}:bead_overlays",
        report=f"{_BEAD}:report_bead",
        failure_report=f"{_BEAD}:write_bead_failure_report",
        headline=f"{_BEAD}:bead_headline",
        result_text="sdt_pipeline.pipeline.outputs:bead_result_text",
        terminal_text="sdt_pipeline.pipeline.outputs:bead_result_text",
    ),
    "drop": _kind(
        "drop",
        frame_rows="sdt_pipeline.drop.recording:drop_recording_rows",
        lost_frame_row="sdt_pipeline.drop.recording:lost_drop_frame_row",
        finish_recording="sdt_pipeline.drop.recording:finish_drop_recording",
        aggregate="sdt_pipeline.drop.aggregate:aggregate_drop_recordings",
        checks=f"{_DROP}:check_drop_sample",
        fit=f"{_DROP}:fit_drop_sample",
        overlays=f"{_DROP}:drop_overlays",
        report=f"{_DROP}:report_drop",
        failure_report=f"{_DROP}:write_drop_failure_report",
        headline=f"{_DROP}:drop_headline",
        result_text=f"{_DROP}:drop_result_text",
        terminal_text=f"{_DROP}:drop_terminal_text",
    ),
}


def kind_of(name: str) -> SampleKind:
    """The kind called ``name``; a bead's when ``name`` is empty (settings that did not load
    and declare no kind: the sample fails as a bead would)."""
    return KINDS[name or "bead"]


def frame_modules() -> tuple[str, ...]:
    """The modules of every kind's frame-stage steps (the frame cache key's entries)."""
    return tuple(dict.fromkeys(getattr(k, s).module for k in KINDS.values() for s in _FRAME_STEPS))


def finish_modules() -> tuple[str, ...]:
    """The modules of every kind's finish steps (the fit cache key's entries)."""
    return tuple(
        dict.fromkeys(
            getattr(k, f.name).module
            for k in KINDS.values()
            for f in fields(SampleKind)
            if f.name not in ("name", *_FRAME_STEPS)
        )
    )
