"""Typed configuration from TOML, with flags overriding the file and unknown keys rejected."""

from __future__ import annotations

import pytest

from refine.config import RunConfig, load_config
from refine.errors import InputError


def test_toml_then_flags(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text('mass = 81.5\nstages = ["contacts"]\n[load]\nmax_gap_s = 0.1\n[contacts]\nmethod = "heuristic"\n'
                    "[thresholds]\npenetration_m = 0.03\n")
    config = load_config(path, sex="female", load={"fps": 50.0, "up": None}, contacts={"method": None})
    assert config.mass == 81.5 and config.sex == "female" and config.stages == ("contacts",)
    assert config.load.max_gap_s == 0.1 and config.load.fps == 50.0
    assert config.contacts.method == "heuristic"
    assert config.thresholds.penetration_m == 0.03
    assert load_config(path, mass=60.0).mass == 60.0
    assert load_config(None) == RunConfig()


BAD = [("masss = 70\n", "unknown key 'masss'"), ("stages = ['physics']\n", "unknown stage"), ("mass = 5\n", "20..250"),
       ("[load]\nfoo = 1\n", "unknown key 'foo'"), ("mass = = 3\n", "invalid TOML"),
       ("[dynamics]\ncom_sigma_m = 0.0\n", "com_sigma_m = 0.0 must be above 0"),
       ("[dynamics]\ntoe_pad = -0.1\n", "toe_pad = -0.1 must be 0 or more"),
       ("[kinematics]\nsigma_data_m = 0\n", "sigma_data_m = 0 must be above 0"),
       ("[kinematics]\nhuber_m = nan\n", "huber_m = nan must be above 0"),
       ("[thresholds]\nskate_speed_mps = -0.1\n", "skate_speed_mps = -0.1 must be above 0"),
       ("[load]\nmax_gap_s = -1.0\n", "max_gap_s = -1.0 must be 0 or more"),
       ("[dynamics]\nmu = \"0.7\"\n", "mu = '0.7' must be a number"),
       # each value has its field's type: a quoted mass or fps crashed the run (TypeError), a skeleton number too,
       # and bearings = "no" (a truthy string) silently switched the term on
       ('stages = "contacts"\n', "stages = 'contacts' must be a list of strings"),
       ('[load]\nfps = "30"\n', "fps = '30' must be a number"),
       ("[load]\nskeleton = 5\n", "skeleton = 5 must be a string"),
       ('[kinematics]\nbearings = "no"\n', "bearings = 'no' must be true or false"),
       ("[kinematics]\nmax_iterations = true\n", "max_iterations = True must be a whole number"),
       ('mass = "heavy"\n', "mass = 'heavy' must be a number"),
       ('[load]\nintrinsics = ["f"]\n', r"intrinsics = \['f'\] must be a list of numbers")]


@pytest.mark.parametrize("text,needle", BAD)
def test_bad_config_is_an_input_error(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=needle):
        load_config(path)


def test_a_weight_may_turn_its_term_off(tmp_path):
    path = tmp_path / "off.toml"
    path.write_text("[kinematics]\nabsolute_weight = 0.0\n[dynamics]\ntoe_pad = 0.0\ntiming_rounds = 0\n")
    config = load_config(path)
    assert config.kinematics.absolute_weight == 0.0 and config.dynamics.toe_pad == 0.0


def test_values_of_the_right_type_pass_as_written(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text('mass = 70\n[load]\nunits = 0.001\nintrinsics = [1000, 1000.0, 640, 360]\n[kinematics]\n'
                    'bearings = false\nmax_iterations = 40\n')
    config = load_config(path)
    assert config.mass == 70 and config.load.units == 0.001 and config.load.intrinsics == (1000, 1000.0, 640, 360)
    assert config.kinematics.bearings is False and config.kinematics.max_iterations == 40
    with pytest.raises(InputError, match="sequence of stage names"):
        RunConfig(stages="contacts")
