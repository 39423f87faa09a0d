"""sdt-synth renders beads of any strain-energy law: shapes from the law's table or its FE
solve, truth.json naming the law and its parameters."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sdt_pipeline.cli import synth as synth_cli
from sdt_pipeline.synth import SynthInputError, bead_shapes

BEAD = {
    "G0_Pa": 8.0,
    "Gamma_N_m": 0.02,
    "R0_um": 800.0,
    "rho_bead_kg_m3": 997.0,
    "rho_fluid_kg_m3": 1900.0,
}
RPM = [6000.0, 12000.0]


def test_table_shapes_of_a_stiffening_bead_are_less_deformed():
    nh = bead_shapes(RPM, source="table", **BEAD)
    gent = bead_shapes(RPM, source="table", law="gent", law_params={"Jm": 8.0}, **BEAD)
    assert gent.detail["law"] == "gent" and gent.detail["law_params"] == {"Jm": 8.0}
    assert np.all(gent.aspect_ratio < nh.aspect_ratio)
    assert nh.detail["law"] == "neo-hookean"


def test_shapes_of_a_law_outside_its_table_or_model_are_errors():
    with pytest.raises(SynthInputError, match="outside the gent model table"):
        bead_shapes(RPM, source="table", law="gent", law_params={"Jm": 2.0}, **BEAD)
    with pytest.raises(SynthInputError, match="neo-Hookean only"):
        bead_shapes(RPM, source="biaxial", law="mooney-rivlin", **BEAD)
    with pytest.raises(SynthInputError, match="unknown strain-energy law"):
        bead_shapes(RPM, source="table", law="hooke", **BEAD)


@pytest.mark.fem
def test_fe_shapes_follow_the_law():
    table = bead_shapes(RPM, source="table", law="mooney-rivlin", law_params={"c2": 0.2}, **BEAD)
    fe = bead_shapes(
        RPM, source="fe", law="mooney-rivlin", law_params={"c2": 0.2}, mesh="default", **BEAD
    )
    assert fe.detail["law"] == "mooney-rivlin" and fe.detail["mesh"] == "default"
    np.testing.assert_allclose(fe.aspect_ratio, table.aspect_ratio, atol=1e-3)


def test_sdt_synth_writes_the_law_into_truth_json(tmp_path, capsys):
    args = [str(tmp_path), "--G0-Pa", "8", "--Gamma-mN-m", "20", "--R0-um", "800"]
    args += ["--rpm", "6000", "9000", "--source", "table", "--binning", "4", "--frames", "2"]
    args += ["--transient", "0", "--law", "gent", "--law-param", "Jm=12"]
    assert synth_cli.main(args) == 0
    truth = json.loads((tmp_path / "B1" / "truth.json").read_text())
    assert truth["law"] == "gent" and truth["law_params"] == {"Jm": 12.0}
    assert truth["shape_detail"]["law"] == "gent"
