"""Parameter validation at its boundaries: every relation on every axis and direction, every range
rule one step either side, and the exact one-line messages (docs/model.md: errors name the key)."""

import copy
import math

import pytest
import yaml

from ipcs_model.params import RigParamsError, default_params_path, load_rig_params, rig_params_from_mapping

PAPER = yaml.safe_load(default_params_path().read_text())


def changed(dotted, value):
    data = copy.deepcopy(PAPER)
    node = data
    *path, last = dotted.split(".")
    for key in path:
        node = node.setdefault(key, {})
    node[last] = value
    return data


def refused(data):
    with pytest.raises(RigParamsError) as info:
        rig_params_from_mapping(data)
    return str(info.value)


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("direction", ["positive", "negative"])
def test_stiction_below_coulomb_is_refused_on_every_axis_and_direction(axis, direction):
    key = f"cart.{axis}.friction.{direction}"
    coulomb = PAPER["cart"][axis]["friction"][direction]["coulomb_n"]
    equal = rig_params_from_mapping(changed(f"{key}.stiction_n", coulomb))
    assert getattr(equal.cart[axis].friction, direction).stiction_n == coulomb
    message = refused(changed(f"{key}.stiction_n", coulomb - 1e-6))
    assert message == f"key '{key}.stiction_n': must be >= coulomb_n ({coulomb}), got {coulomb - 1e-6}"


def test_input_delay_is_allowed_up_to_a_tenth_of_a_second():
    assert rig_params_from_mapping(changed("imperfections.input_delay_s", 0.1)).imperfections.input_delay_s == 0.1
    assert refused(changed("imperfections.input_delay_s", 0.1001)) == \
        "key 'imperfections.input_delay_s': must be <= 0.1 s, got 0.1001"
    assert refused(changed("imperfections.input_delay_s", 0.5)).startswith("key 'imperfections.input_delay_s'")


@pytest.mark.parametrize("dotted, good, bad", [
    ("gravity_m_s2", 1e-12, 0.0),                                # POSITIVE
    ("pendulum.rod_mass_kg", 0.0, -1e-12),                        # NON_NEGATIVE
    ("pendulum.stop_angle_deg", 89.999, 90.0),                     # STOP_ANGLE (0, 90)
    ("pendulum.stop_angle_deg", 1e-9, 0.0),
    ("hardware.dac_bits", 2, 1),                                   # DAC_BITS [2, 32]
    ("hardware.dac_bits", 32, 33),
    ("hardware.cart_counts_per_rev", 1, 0),                        # COUNTS > 0
    ("imperfections.x.servo_gain_ratio", 0.1, 0.0999),            # GAIN_RATIO [0.1, 10]
    ("imperfections.y.servo_gain_ratio", 10.0, 10.001),
    ("imperfections.x.dac_offset_v", -3.0, math.inf),             # ANY_REAL, but finite
    ("imperfections.encoder_offset_rad.phi", -0.01, math.nan),
])
def test_range_rules_accept_the_bound_and_refuse_one_step_past(dotted, good, bad):
    rig_params_from_mapping(changed(dotted, good))
    assert refused(changed(dotted, bad)).startswith(f"key '{dotted}': ")


@pytest.mark.parametrize("dotted, value, message", [
    ("gravity_m_s2", 0.0, "key 'gravity_m_s2': must be > 0, got 0.0"),
    ("pendulum.rod_mass_kg", -1.0, "key 'pendulum.rod_mass_kg': must be >= 0, got -1.0"),
    ("gravity_m_s2", "9.81", "key 'gravity_m_s2': expected a number, got str '9.81'"),
    ("gravity_m_s2", True, "key 'gravity_m_s2': expected a number, got bool True"),
    ("gravity_m_s2", math.inf, "key 'gravity_m_s2': must be finite, got inf"),
    ("hardware.dac_bits", 16.0, "key 'hardware.dac_bits': expected an integer, got float 16.0"),
    ("hardware.dac_bits", False, "key 'hardware.dac_bits': expected an integer, got bool False"),
    ("hardware.dac_bits", 40, "key 'hardware.dac_bits': must be in [2, 32], got 40"),
    ("cart.x", [1, 2], "key 'cart.x': expected a mapping, got list [1, 2]"),
    ("cart.x.colour", 1, "key 'cart.x.colour': unknown key (expected one of mass_kg, servo_gain_n_per_v, friction)"),
])
def test_messages_are_one_line_and_exact(dotted, value, message):
    assert refused(changed(dotted, value)) == message


def test_an_integer_is_a_number_and_comes_back_as_float():
    params = rig_params_from_mapping(changed("gravity_m_s2", 10))
    assert params.gravity_m_s2 == 10.0 and isinstance(params.gravity_m_s2, float)


def test_a_missing_required_key_is_named_with_its_path():
    data = copy.deepcopy(PAPER)
    del data["cart"]["y"]["friction"]["negative"]["viscous_n_s_per_m"]
    assert refused(data) == "key 'cart.y.friction.negative.viscous_n_s_per_m': missing"
    data = copy.deepcopy(PAPER)
    del data["hardware"]
    assert refused(data) == "key 'hardware': missing"


def test_a_top_level_that_is_not_a_mapping_is_refused():
    assert refused([1, 2]) == "key '<top level>': expected a mapping, got list [1, 2]"
    assert refused(None) == "key '<top level>': expected a mapping, got NoneType None"


def test_optional_sections_take_neutral_defaults_and_their_keys_are_optional():
    data = copy.deepcopy(PAPER)
    data.pop("imperfections", None)
    params = rig_params_from_mapping(data)
    assert params.imperfections.input_delay_s == 0.0
    assert params.imperfections.encoder_offset_rad == {"theta": 0.0, "phi": 0.0}
    partial = rig_params_from_mapping(changed("imperfections", {"x": {"backlash_m": 1e-4},
                                                                "encoder_offset_rad": {"theta": 0.002}}))
    assert partial.imperfections.x.backlash_m == 1e-4 and partial.imperfections.y.backlash_m == 0.0
    assert partial.imperfections.encoder_offset_rad == {"theta": 0.002, "phi": 0.0}
    assert rig_params_from_mapping(changed("imperfections", None)).imperfections.input_delay_s == 0.0


def test_every_value_lands_in_its_own_field():
    data = copy.deepcopy(PAPER)
    data["cart"]["y"]["friction"]["negative"]["stiction_n"] = 3.25
    data["cart"]["x"]["mass_kg"] = 3.75
    data["cart"]["y"]["servo_gain_n_per_v"] = 11.5
    params = rig_params_from_mapping(data)
    assert params.cart["y"].friction.negative.stiction_n == 3.25
    assert params.cart["y"].friction.positive.stiction_n == PAPER["cart"]["y"]["friction"]["positive"]["stiction_n"]
    assert params.cart["x"].mass_kg == 3.75 and params.cart["y"].mass_kg == PAPER["cart"]["y"]["mass_kg"]
    assert params.cart["y"].servo_gain_n_per_v == 11.5 and params.cart["x"].servo_gain_n_per_v == 2.3


def test_file_errors_name_the_file_and_the_line(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(RigParamsError, match=r"nope.yaml: cannot read: "):
        load_rig_params(missing)
    bad = tmp_path / "bad.yaml"
    bad.write_text("gravity_m_s2: 9.81\ncart: [\n")
    with pytest.raises(RigParamsError, match=r"^.*bad.yaml: not valid YAML at line \d+$"):
        load_rig_params(bad)
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text(yaml.safe_dump(changed("gravity_m_s2", -1.0)))
    with pytest.raises(RigParamsError, match=r"wrong.yaml: key 'gravity_m_s2': must be > 0, got -1.0$"):
        load_rig_params(wrong)
    assert load_rig_params(str(default_params_path())).gravity_m_s2 == 9.81


def test_yaml_errors_give_the_line_when_yaml_knows_it(tmp_path):
    tabbed = tmp_path / "tabbed.yaml"
    tabbed.write_text("gravity_m_s2: 9.81\n\tcart: 1\n")            # a tab on line 2
    with pytest.raises(RigParamsError) as info:
        load_rig_params(tabbed)
    assert str(info.value) == f"{tabbed}: not valid YAML at line 2"
    control = tmp_path / "control.yaml"
    control.write_bytes(b"gravity_m_s2: \x07\n")                     # the reader refuses it, no mark
    with pytest.raises(RigParamsError) as info:
        load_rig_params(control)
    assert str(info.value) == f"{control}: not valid YAML"


def test_an_unreadable_file_gives_the_system_reason(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(RigParamsError) as info:
        load_rig_params(missing)
    assert str(info.value) == f"{missing}: cannot read: No such file or directory"
