"""Plausible units (sdt_pipeline.config.ranges): a value off by a unit factor is an error
naming the file, the key, the value and the fix, in experiment.toml and on sdt-fit's command
line; sdt-fit names what it would pass over (unknown columns, repeated rows)."""

from __future__ import annotations

import pytest
from test_config import FULL, write

from sdt_pipeline.cli.fit import main as sdt_fit
from sdt_pipeline.config import load_experiment
from sdt_pipeline.config.ranges import RANGES, check_plausible
from sdt_pipeline.errors import ConfigError

DROP = """
[optics]
pixel_size_um = 4.6
refractive_index = 1.333
imaging = "brightfield"
[sample]
kind = "drop"
rho_drop_kg_m3 = 730
rho_fluid_kg_m3 = 998
"""


@pytest.mark.parametrize(
    ("text", "edit", "message"),
    [
        (FULL, ("rho_bead_kg_m3 = 997", "rho_bead_kg_m3 = 0.997"),
         "[sample] rho_bead_kg_m3 = 0.997: g/cm³? 0.997 g/cm³ = 997 kg/m³"),
        (FULL, ("rho_fluid_kg_m3 = 1900", "rho_fluid_kg_m3 = 1.9"), "1.9 g/cm³ = 1900 kg/m³"),
        (DROP, ("rho_drop_kg_m3 = 730", "rho_drop_kg_m3 = 0.73"), "0.73 g/cm³ = 730 kg/m³"),
        (DROP, ("rho_fluid_kg_m3 = 998", "rho_fluid_kg_m3 = 0.998"), "= 998 kg/m³"),
        (FULL, ("pixel_size_um = 2.3", "pixel_size_um = 2300"), "2300 nm = 2.3 µm"),
        (FULL, ("pixel_size_um = 2.3", "pixel_size_um = 0.0023"), "0.0023 mm = 2.3 µm"),
        (FULL, ("[sample]", "[sample]\nR0_um = 0.8"), "R0_um = 0.8: mm? 0.8 mm = 800 µm"),
        (FULL, ("[sample]", "[sample]\ncapillary_diameter_mm = 3250"), "3250 µm = 3.25 mm"),
        (FULL, ("[sample]", "[sample]\ntemperature_C = 298.15"), "K = 25 °C (write"),
        (FULL, ('"a.avi" = 6000', '"a.avi" = 6'), '6: rev/s? 6 rev/s = 360 rpm Or thousands of'),
        (FULL, ('"a.avi" = 6000', '"a.avi" = {rpm = 100000}'), "rpm = 100000 is not a plaus"),
        (FULL, ("[videos]", "[instrument]\nrpm_rel_err = 1\n[videos]"), "1 % = 0.01"),
        (FULL, ("refractive_index = 1.299", "refractive_index = 13.3"), "not a plausible refr"),
        (FULL, ("[sample]", "[sample]\nrho_err_kg_m3 = 600"), "rho_err_kg_m3 = 600 is not a 1-s"),
        (FULL, ("axis", "pixel_size_err_um = 2\naxis"), "a percentage? 2 % of 2.3 is 0.046"),
    ],
)  # fmt: skip
def test_implausible_values_name_file_key_value_and_fix(tmp_path, text, edit, message):
    write(tmp_path, text.replace(*edit))
    with pytest.raises(ConfigError) as info:
        load_experiment(tmp_path)
    text = str(info.value)
    assert text.startswith(str(tmp_path / "experiment.toml") + ": ")
    assert message in text and "\n" not in text


def test_plausible_settings_and_new_keys_load(tmp_path):
    text = FULL.replace(
        "[sample]", "[sample]\nrho_err_kg_m3 = 0.5\nR0_um = 800\ntemperature_C = 22"
    )
    write(tmp_path, text + "[instrument]\nrpm_rel_err = 0.001\n")
    exp = load_experiment(tmp_path)
    assert exp.instrument.rpm_rel_err == 0.001
    assert exp.sample.rho_err_kg_m3 == 0.5
    assert exp.sample.delta_rho_err_kg_m3 == pytest.approx(0.5 * 2**0.5)
    write(tmp_path, FULL)
    assert load_experiment(tmp_path).instrument.rpm_rel_err == 0.01  # the default, as before
    write(tmp_path, FULL + "[instrument]\nrpm_accuracy = 0.01\n")
    with pytest.raises(ConfigError, match=r"unknown key \[instrument\] rpm_accuracy"):
        load_experiment(tmp_path)


def test_every_range_holds_the_sample_and_rejects_unit_slips():
    """The shipped sample's values are plausible; each slip leads out of its range and back."""
    for key, value in {"rho_bead_kg_m3": 997, "rho_fluid_kg_m3": 1900, "rho_drop_kg_m3": 730,
                       "pixel_size_um": 4.6, "R0_um": 800, "capillary_diameter_mm": 3.25,
                       "refractive_index": 1.299, "rpm": 6000, "fps": 4.0,
                       "rpm_rel_err": 0.01, "temperature_C": 22.0}.items():  # fmt: skip
        assert check_plausible(key, value) is None, key
    for key, entry in RANGES.items():
        for slip in entry.slips:
            typed = (800.0 if key == "R0_um" else entry.high * 0.5 - slip.offset) / slip.factor
            if entry.contains(slip.convert(typed)) and not entry.contains(typed):
                assert f"{slip.unit}?" in check_plausible(key, typed), (key, slip.unit)


def _table(tmp_path, text):
    path = tmp_path / "t.csv"
    path.write_text(text)
    return str(path)


def test_sdt_fit_options_in_the_wrong_unit(tmp_path, capsys):
    table = _table(tmp_path, "rpm,aspect_ratio\n6000,1.1\n9000,1.3\n12000,1.6\n")
    for argv, message in [
        (["--R0-um", "800", "--rho-bead", "0.997", "--rho-fluid", "1900"],
         "--rho-bead 0.997: g/cm³? 0.997 g/cm³ = 997 kg/m³ (write --rho-bead 997;"),
        (["--R0-um", "800", "--rho-bead", "997", "--rho-fluid", "1.9"], "--rho-fluid 1.9: g/cm³"),
        (["--R0-um", "0.8", "--rho-bead", "997", "--rho-fluid", "1900"], "--R0-um 0.8: mm?"),
    ]:  # fmt: skip
        assert sdt_fit([table, *argv]) == 2
        out, err = capsys.readouterr()
        assert out == "" and message in err and err.count("\n") == 1


def test_sdt_fit_names_unknown_columns_and_repeated_rows(tmp_path, capsys):
    table = _table(
        tmp_path,
        "rpm,aspect_ratio,aspect_ratio_error,recording\n6000,1.1,0.01,a\n9000,1.3,0.01,b\n"
        "9000,1.3,0.01,c\n12000,1.6,0.01,d\n15000,2.0,0.01,e\n",
    )
    argv = [table, "--R0-um", "800", "--rho-bead", "997", "--rho-fluid", "1900", "--no-fe-check"]
    assert sdt_fit(argv) == 0
    _, err = capsys.readouterr()
    assert "column 'aspect_ratio_error' is not read (did you mean 'aspect_ratio_err'?)" in err
    assert "rows 2 and 3 are the same point (rpm 9000, aspect_ratio 1.3)" in err
    assert "recording" not in err  # a column sdt-analyze writes is known


def test_sdt_fit_prints_numbers_as_numbers(tmp_path, capsys):
    table = _table(tmp_path, "rpm,aspect_ratio\n6000,1.1\n-9000.0,1.3\n12000,1.6\n")
    assert sdt_fit([table, "--R0-um", "800", "--rho-bead", "997", "--rho-fluid", "1900"]) == 2
    err = capsys.readouterr().err
    assert "row 2 is -9000;" in err and "np." not in err
