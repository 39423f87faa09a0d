"""The strain-energy law registry (solver.laws.LAWS) and the solver package's import boundary."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import pytest

import solver
from sdt_pipeline.cli.model import build_parser
from solver.laws import DEFAULT_PARAMS, LAWS, check_law

SOLVER_DIR = Path(solver.__file__).parent


def test_registry_lists_each_law_with_its_parameters():
    assert list(LAWS) == ["neo-hookean", "mooney-rivlin", "gent"]
    assert solver.LAWS is LAWS
    for name, law in LAWS.items():
        assert law.name == name
        assert DEFAULT_PARAMS[name] == {p.name: p.default for p in law.parameters}
        for p in law.parameters:
            assert p.admits(p.default)
    c2 = LAWS["mooney-rivlin"].parameters[0]
    assert (c2.name, c2.lower, c2.upper) == ("c2", 0.0, 0.5) and c2.admits(0.0) and c2.admits(0.5)
    jm = LAWS["gent"].parameters[0]
    assert jm.name == "Jm" and not jm.admits(0.0) and jm.admits(1e-9) and jm.upper == math.inf


def test_energies_reduce_to_neo_hookean_in_numbers():
    ln = math.log
    I1, I2 = 3.7, 3.9
    nh = LAWS["neo-hookean"].energy(I1, I2, {}, ln)
    assert nh == 0.5 * (I1 - 3.0)
    assert LAWS["mooney-rivlin"].energy(I1, I2, {"c2": 0.0}, ln) == nh
    assert LAWS["gent"].energy(I1, I2, {"Jm": 1e4}, ln) == pytest.approx(nh, rel=1e-4)


@pytest.mark.parametrize(
    ("law", "params", "match"),
    [
        ("hooke", None, "unknown strain-energy law"),
        ("gent", {"c2": 0.1}, "has no parameter 'c2'"),
        ("mooney-rivlin", {"c2": 0.7}, r"c2 must be in \[0, 0.5\], got 0.7"),
        ("gent", {"Jm": 0.0}, "Jm must be > 0, got 0.0"),
        ("gent", {"Jm": float("nan")}, "finite"),
    ],
)
def test_check_law_rejects(law, params, match):
    with pytest.raises(ValueError, match=match):
        check_law(law, params)


def test_check_law_fills_defaults():
    assert check_law("gent", None) == ("gent", {"Jm": 50.0})
    assert check_law("mooney-rivlin", {"c2": 0.25}) == ("mooney-rivlin", {"c2": 0.25})
    assert check_law("neo-hookean", {}) == ("neo-hookean", {})


def test_cli_law_choices_are_the_registry():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    law = next(a for a in sub.choices["sweep"]._actions if a.dest == "law")
    assert tuple(law.choices) == tuple(LAWS)
    param = next(a for a in sub.choices["sweep"]._actions if a.dest == "law_param")
    assert "mooney-rivlin: c2; gent: Jm" in param.help


def test_solver_imports_nothing_of_sdt_pipeline():
    for path in sorted(SOLVER_DIR.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            assert not any(n.split(".")[0] == "sdt_pipeline" for n in names), path.name


def test_build_table_checks_the_law_before_solving(tmp_path):
    from solver.build import build_table

    def writer(path, write):
        raise AssertionError("nothing may be written")

    with pytest.raises(ValueError, match="unknown strain-energy law"):
        build_table(tmp_path / "t.npz", writer=writer, version="0", law="hooke")
    with pytest.raises(ValueError, match="Jm must be > 0"):
        build_table(
            tmp_path / "t.npz", writer=writer, version="0", law="gent", law_params={"Jm": -1}
        )
