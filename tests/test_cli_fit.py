"""`sdt-fit`: reading the table, one-line errors, JSON and text output."""

from __future__ import annotations

import pytest

from sdt_pipeline.cli.fit import main

BASE = ["--R0-um", "800", "--rho-bead", "997", "--rho-fluid", "1900"]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_missing_file_is_one_line_error(tmp_path, capsys):
    code, out, err = run(capsys, str(tmp_path / "nope.csv"), *BASE)
    assert code == 2 and out == ""
    assert err.startswith("sdt-fit: error: ") and "nope.csv: no such file" in err
    assert err.count("\n") == 1


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("rpm,d\n6000,1.5\n7000,2\n8000,2.5\n", "needs a column 'aspect_ratio'"),
        ("rpm,aspect_ratio\n6000,1.5\n7000,2\n", "2 row(s)"),
        ("rpm,aspect_ratio\n6000,1.5\n-7000,2\n8000,2.5\n", "row 2"),
        ("rpm,aspect_ratio\n6000,1.5\n7000,\n8000,2.5\n", "row 2 is empty/NaN"),
        ("", "not a readable CSV table"),
    ],
)
def test_bad_tables_are_one_line_errors_naming_the_file(tmp_path, capsys, text, message):
    path = tmp_path / "table.csv"
    path.write_text(text)
    code, out, err = run(capsys, str(path), *BASE)
    assert code == 2 and out == ""
    assert f"{path}:" in err and message in err
    assert err.count("\n") == 1


def test_fluid_must_be_denser(tmp_path, capsys):
    path = tmp_path / "t.csv"
    path.write_text("rpm,aspect_ratio\n6000,1.5\n7000,2\n8000,2.5\n")
    code, _, err = run(
        capsys, str(path), "--R0-um", "800", "--rho-bead", "1900", "--rho-fluid", "997"
    )
    assert code == 2 and "must exceed" in err
