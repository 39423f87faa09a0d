"""The one rule for digits (error to two significant digits, value to its decimal place) and
the human names of internal keys."""

from __future__ import annotations

import math

import pytest

from sdt_pipeline.display import human_name, significant, value_error


@pytest.mark.parametrize(
    ("value", "error", "unit", "shown"),
    [
        (5.997, 0.2, "Pa", "6.00 ± 0.20 Pa"),  # the three ways, made one
        (1.4999, 0.03, "", "1.500 ± 0.030"),
        (27.98, 1.2, "mN/m", "28.0 ± 1.2 mN/m"),
        (0.5, 0.0996, "", "0.50 ± 0.10"),  # the error rounds up to a new digit first
        (12345.0, 123.0, "", "12340 ± 120"),  # an error in the hundreds: tens kept
        (-3.14159, 0.0021, "", "-3.1416 ± 0.0021"),
        (1.33, 0.0, "", "1.33 (error not given)"),
        (1.33, math.nan, "", "1.33 (error not given)"),
        (1.33, None, "µm/px", "1.33 µm/px (error not given)"),
        (math.nan, 0.1, "Pa", "nan Pa"),
    ],
)
def test_value_error(value, error, unit, shown):
    assert value_error(value, error, unit) == shown


def test_value_error_never_shows_plus_minus_zero():
    for error in (0.0, -1.0, math.nan, math.inf, None):
        assert "± 0" not in value_error(2.0, error)


def test_significant():
    assert [significant(v) for v in (0.0996, 0.0234, 2.0, 123.4, 1.5e-4, 0.0)] == [
        "0.10",
        "0.023",
        "2.0",
        "120",
        "0.00015",
        "0",
    ]


def test_human_names():
    assert human_name("refractive_index") == "refractive index"
    assert human_name("delta_rho") == "density difference"
    assert human_name("G0_err_Pa") == "G0 error (Pa)"
    assert human_name("omega_rad_s") == "angular velocity (rad/s)"
    assert human_name("R0_err_um") == "radius R0 error (µm)"
