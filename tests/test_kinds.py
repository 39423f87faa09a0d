"""The sample kinds' registry (sdt_pipeline.kinds): every step resolves, the runner asks the
registry and never the kind, the cache keys follow the steps' modules."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from types import SimpleNamespace

from sdt_pipeline import kinds
from sdt_pipeline.config import SAMPLE_KINDS
from sdt_pipeline.measure import spans
from sdt_pipeline.pipeline import cache
from sdt_pipeline.pipeline.code_graph import reached_modules

ROOT = Path(__file__).resolve().parents[1] / "sdt_pipeline"
# The runner: the frame stage and each sample's finish.
RUNNER = (
    "measure/spans.py",
    "pipeline/frame_tasks.py",
    "pipeline/sample.py",
    "pipeline/execute.py",
)
# A branch on the sample's kind: a kind named, or the old tests and flags of one.
KIND_BRANCH = re.compile(r"""["'](bead|drop)["']|is_drop|\bdrop=""")


def test_every_kind_is_a_setting_and_every_step_a_function():
    assert tuple(kinds.KINDS) == SAMPLE_KINDS == ("bead", "drop")
    for name, kind in kinds.KINDS.items():
        assert kind.name == name
        assert len(kind.steps()) == len(dataclasses.fields(kind)) - 1
        for step in kind.steps():
            assert callable(step.resolve()), step


def test_the_runner_does_not_ask_which_kind_a_sample_is():
    for rel in RUNNER:
        source = (ROOT / rel).read_text()
        assert not KIND_BRANCH.search(source), (rel, KIND_BRANCH.search(source))
        assert "sdt_pipeline.drop" not in source, rel


def test_the_cache_keys_reach_every_steps_module():
    frame = set(reached_modules(cache.FRAME_CODE_MODULES))
    fit = set(reached_modules(cache.FIT_CODE_MODULES))
    for kind in kinds.KINDS.values():
        for field in ("frame_rows", "lost_frame_row", "finish_recording"):
            assert getattr(kind, field).module in frame
        for step in kind.steps():
            assert step.module in frame | fit
    assert {"sdt_pipeline.drop.recording", "solver.drop", "solver.drop_family"} <= frame


def test_a_registered_kind_is_measured_with_its_own_steps(tmp_path, monkeypatch):
    """A kind added to the registry is what the frame stage calls (here a third kind whose
    rows and lost-frame rows are a module written for the purpose)."""
    (tmp_path / "capsule_steps.py").write_text(
        "def rows(frames, recording, experiment, walls):\n"
        "    return iter([{'frame': i, 'capsule': True} for i, _ in enumerate(frames)])\n"
        "def lost(ident, frame, reason):\n"
        "    return {**ident, 'frame': frame, 'lost': reason}\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    capsule = dataclasses.replace(
        kinds.KINDS["bead"],
        name="capsule",
        frame_rows=kinds.Step("capsule_steps", "rows"),
        lost_frame_row=kinds.Step("capsule_steps", "lost"),
    )
    monkeypatch.setitem(kinds.KINDS, "capsule", capsule)
    experiment = SimpleNamespace(kind="capsule")
    rows = list(spans.recording_rows([0, 1], None, experiment, None))
    assert rows == [{"frame": 0, "capsule": True}, {"frame": 1, "capsule": True}]
    ranges = SimpleNamespace(n_slots=3, path=tmp_path / "x.avi")
    head = spans.SpanRows(({"recording": "r", "rpm": 1.0, "omega_rad_s": 0.1},), 1, None, ranges)
    merged = spans.merge_spans(head, [], experiment)
    assert [r.get("lost") is not None for r in merged] == [False, True, True]
