"""`sdt-fit`: reading the table, one-line errors, JSON and text output."""

from __future__ import annotations

import pytest
from helpers import FIT_RESULT_KEYS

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


def _table_csv(tmp_path, *, with_err=True):
    import numpy as np

    import solver
    from sdt_pipeline.fit import omega_from_rpm

    rpm = np.linspace(6000.0, 15000.0, 10)
    omega = omega_from_rpm(rpm)
    G0, Gamma, R0 = 5.0, 0.030, 1.0e-3
    d = solver.load_table().aspect_ratio(903.0 * R0**2 * omega**2 / G0, Gamma / (G0 * R0))
    d = d + 0.01 * np.cos(np.arange(d.size) * 2.0)  # a fixed, honest-sized scatter
    path = tmp_path / "B1_measurements.csv"
    lines = ["rpm,aspect_ratio" + (",aspect_ratio_err" if with_err else "")]
    lines += [f"{a},{b}" + (",0.01" if with_err else "") for a, b in zip(rpm, d, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_json_output_has_the_documented_keys(tmp_path, capsys):
    import json

    path = _table_csv(tmp_path)
    args = [str(path), "--R0-um", "1000", "--R0-err-um", "10", "--rho-bead", "997"]
    code, out, err = run(capsys, *args, "--rho-fluid", "1900", "--format", "json", "--no-fe-check")
    assert code == 0, err
    res = json.loads(out)
    for key in FIT_RESULT_KEYS:
        assert key in res, key
    assert res["method"] == "forward" and res["n_points"] == 10
    assert abs(res["G0_Pa"] - 5.0) < 3 * res["G0_err_Pa"]
    assert abs(res["Gamma_mN_m"] - 30.0) < 3 * res["Gamma_err_mN_m"]
    assert res["R0_err_um"] == 10 and res["fe_check"] is None


def test_paper_method_text_report_to_file(tmp_path, capsys):
    path = _table_csv(tmp_path, with_err=False)
    out_file = tmp_path / "out" / "fit.txt"
    code, out, err = run(
        capsys,
        str(path),
        *BASE,
        "--method",
        "paper",
        "--coefficients",
        "paper",
        "--out",
        str(out_file),
    )
    assert code == 0, err
    assert out == ""
    text = out_file.read_text()
    assert "method paper (paper)" in text and "line d = A omega + B" in text
    assert "equal weights" in text


def test_shape_accuracy_option_widens_the_systematic_errors(tmp_path, capsys):
    import json

    path = _table_csv(tmp_path)
    args = [str(path), *BASE, "--rpm-rel-err", "0", "--format", "json", "--no-fe-check"]
    code, out, err = run(capsys, *args)
    assert code == 0, err
    plain = json.loads(out)
    code, out, err = run(capsys, *args, "--d-rel-sys", "5e-4")
    assert code == 0, err
    res = json.loads(out)
    assert plain["G0_sys_err_Pa"] == 0.0 and res["G0_sys_err_Pa"] > 0
    assert res["aspect_ratio_rel_sys"] == 5e-4 and res["G0_Pa"] == plain["G0_Pa"]
    code, _, err = run(capsys, *args, "--d-rel-sys", "-1")
    assert code == 2 and "aspect_ratio_rel_sys" in err


def test_method_choices_are_the_registry():
    from sdt_pipeline.cli.fit import build_parser
    from sdt_pipeline.fit import METHODS

    action = next(a for a in build_parser()._actions if a.dest == "method")
    assert tuple(action.choices) == tuple(METHODS) and action.default == "forward"


def test_an_unwritable_out_is_one_line_error(tmp_path, capsys):
    path = _table_csv(tmp_path)
    (tmp_path / "a_file").write_text("")
    target = tmp_path / "a_file" / "fit.json"  # its folder is a file
    code, out, err = run(capsys, str(path), *BASE, "--no-fe-check", "--out", str(target))
    assert code == 2 and out == ""
    assert len(err.splitlines()) == 1 and "a_file" in err and err.startswith("sdt-fit: error:")
