"""experiment.toml -> Experiment: merging of the shared and bead files, validation messages."""

from __future__ import annotations

import pickle

import pytest

from sdt_pipeline.config import Experiment, load_experiment
from sdt_pipeline.errors import ConfigError

FULL = """
[optics]
pixel_size_um = 2.3
refractive_index = 1.299
axis = "horizontal"
[sample]
rho_bead_kg_m3 = 997
rho_fluid_kg_m3 = 1900
[videos]
"a.avi" = 6000
"""


def write(path, text):
    path.mkdir(parents=True, exist_ok=True)
    (path / "experiment.toml").write_text(text)


def test_bead_file_alone(tmp_path):
    write(tmp_path, FULL)
    exp = load_experiment(tmp_path)
    assert exp.optics.pixel_size_um == 2.3
    assert exp.optics.refractive_index == 1.299
    assert exp.optics.axis == "horizontal"
    assert exp.sample.delta_rho_kg_m3 == pytest.approx(903)
    assert exp.sample.R0_um is None
    assert exp.videos == {"a.avi": 6000.0}
    assert exp.sources == (tmp_path / "experiment.toml",)
    assert isinstance(pickle.loads(pickle.dumps(exp)), Experiment)


def test_bead_keys_override_shared_ones_key_by_key(tmp_path):
    write(tmp_path, FULL)
    write(tmp_path / "B1", "[sample]\nR0_um = 730\nrho_bead_kg_m3 = 1000\n[optics]\naxis='auto'\n")
    exp = load_experiment(tmp_path / "B1", tmp_path)
    assert exp.sample.R0_um == 730
    assert exp.sample.rho_bead_kg_m3 == 1000
    assert exp.sample.rho_fluid_kg_m3 == 1900  # from the shared file
    assert exp.optics.axis == "auto"
    assert exp.optics.pixel_size_um == 2.3
    assert exp.sources == (tmp_path / "experiment.toml", tmp_path / "B1" / "experiment.toml")


def test_shared_file_alone_is_enough(tmp_path):
    write(tmp_path, FULL)
    (tmp_path / "B2").mkdir()
    exp = load_experiment(tmp_path / "B2", tmp_path)
    assert exp.sample.rho_fluid_kg_m3 == 1900


def test_shared_file_of_any_name_replaces_the_top_dir_one(tmp_path):
    shared = tmp_path / "lab settings.toml"
    shared.write_text(FULL)
    write(tmp_path / "B1", "[sample]\nR0_um = 730\n")
    exp = load_experiment(tmp_path / "B1", shared_file=shared)
    assert exp.sample.R0_um == 730 and exp.sample.rho_fluid_kg_m3 == 1900
    assert exp.sources == (shared, tmp_path / "B1" / "experiment.toml")
    shared.write_text(FULL.replace("[videos]", "[video]"))
    with pytest.raises(ConfigError, match=r"lab settings\.toml: unknown table or key 'video'"):
        load_experiment(tmp_path / "B1", shared_file=shared)
    with pytest.raises(ConfigError, match=r"missing\.toml: shared settings file not found"):
        load_experiment(tmp_path / "B1", shared_file=tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="not both"):
        load_experiment(tmp_path / "B1", tmp_path, shared_file=shared)


def test_shared_file_that_is_the_beads_own_is_read_once(tmp_path):
    write(tmp_path, FULL)
    exp = load_experiment(tmp_path, shared_file=tmp_path / "experiment.toml")
    assert exp.sources == (tmp_path / "experiment.toml",)


def test_no_file_at_all(tmp_path):
    with pytest.raises(ConfigError, match=r"experiment\.toml: not found"):
        load_experiment(tmp_path)


@pytest.mark.parametrize(
    ("edit", "pattern"),
    [
        (("pixel_size_um = 2.3\n", ""), r"missing required key \[optics\] pixel_size_um"),
        (("rho_fluid_kg_m3 = 1900\n", ""), r"missing required key \[sample\] rho_fluid_kg_m3"),
        (("= 2.3", "= 'big'"), r"\[optics\] pixel_size_um must be a number"),
        (("= 2.3", "= -1"), r"\[optics\] pixel_size_um must be a positive number"),
        (
            ("= 1.299", "= 0.9"),
            r"refractive_index = 0.9 is not a plausible refractive index \(plausible: 1 to 2.5\)",
        ),
        (('"horizontal"', '"diagonal"'), r"\[optics\] axis must be one of"),
        (("= 1900", "= 900"), r"rho_fluid_kg_m3 .* must exceed"),
        (("= 6000", "= 'fast'"), r'\[videos\] "a.avi" must be a number'),
        (("axis =", "axes ="), r"unknown key \[optics\] axes \(did you mean axis\? "),
        (("rho_fluid_kg_m3", "rho_fluid_kgm3"), r"rho_fluid_kgm3 \(did you mean rho_fluid_kg_m3\?"),
        (("[videos]", "[video]"), r"unknown table or key 'video' \(did you mean \[videos\]\? "),
        (("[optics]", "[optic]"), r"unknown table or key 'optic' \(did you mean \[optics\]\? "),
        (("[optics]", "[zzz]"), r"unknown table or key 'zzz' \(expected \("),
        (("= 2.3", "= "), r"not valid TOML"),
        (("axis =", "roi_px = [0, 0, 10]\naxis ="), r"\[optics\] roi_px must be four"),
        (("axis =", "roi_px = [5, 0, 5, 10]\naxis ="), r"roi_px \[5, 0, 5, 10\] is empty"),
        (("[videos]", "[recordings]\nexclude = 3\n[videos]"), r"exclude must be a list"),
        (("[videos]", "[recordings]\nskip_frames = -1\n[videos]"), r"skip_frames must be a"),
        (("[videos]", "[recordings]\nskip = 1\n[videos]"), r"unknown key \[recordings\] skip"),
    ],
)
def test_errors_name_file_and_key(tmp_path, edit, pattern):
    write(tmp_path, FULL.replace(*edit))
    with pytest.raises(ConfigError, match=pattern) as info:
        load_experiment(tmp_path)
    assert str(tmp_path / "experiment.toml") in str(info.value)


def test_error_names_the_file_that_holds_the_bad_key(tmp_path):
    write(tmp_path, FULL)
    write(tmp_path / "B1", "[sample]\nR0_um = 'x'\n")
    with pytest.raises(ConfigError, match=r"B1/experiment.toml: \[sample\] R0_um"):
        load_experiment(tmp_path / "B1", tmp_path)


def test_recordings_table_and_region_of_interest(tmp_path):
    write(tmp_path, FULL)
    write(
        tmp_path / "B1",
        "[optics]\nroi_px = [10, 20, 900, 1200]\n"
        '[recordings]\nexclude = ["B1_6000rpm", "*_old"]\nskip_frames = [3, 0, 3]\n',
    )
    exp = load_experiment(tmp_path / "B1", tmp_path)
    assert exp.optics.roi_px == (10, 20, 900, 1200)
    assert exp.exclude == ("B1_6000rpm", "*_old")
    assert exp.skip_frames.frames == (0, 3) and 3 in exp.skip_frames and 1 not in exp.skip_frames
    write(tmp_path / "B2", "[recordings]\nskip_frames = 4\n")
    skip = load_experiment(tmp_path / "B2", tmp_path).skip_frames
    assert skip.first == 4 and 3 in skip and 4 not in skip and bool(skip)
    plain = load_experiment(tmp_path)
    assert plain.optics.roi_px is None and plain.exclude == () and not plain.skip_frames
