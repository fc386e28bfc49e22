"""The one validated loading path of rig parameters."""

import copy

import pytest
import yaml

from ipcs_model.params import (
    RigParamsError,
    default_params_path,
    dump_rig_params,
    load_rig_params,
    rig_params_from_mapping,
)


@pytest.fixture
def paper_mapping():
    return yaml.safe_load(default_params_path().read_text())


def test_paper_values_are_the_defaults():
    params = load_rig_params()
    assert params.cart["x"].mass_kg == 3.1
    assert params.cart["y"].servo_gain_n_per_v == 10.57
    assert params.cart["x"].friction.negative.viscous_n_s_per_m == 12.976
    assert params.pendulum.joint_viscous_kg_per_s["phi"] == 30.0
    assert params.hardware.dac_bits == 16


def test_derived_constants_follow_table_iv(paper_mapping):
    params = rig_params_from_mapping(paper_mapping)
    # Table IV's nominal plants: 2.3/(3.4 s + 12) and 10.57/(14.5 s + 61.68)
    assert params.k0("x") == pytest.approx(3.4)
    assert params.k0("y") == pytest.approx(14.5)
    assert params.nominal_viscous("x") == pytest.approx(12.08, abs=0.01)
    assert params.nominal_viscous("y") == pytest.approx(61.67, abs=0.01)


def mutate(mapping, dotted, value):
    data = copy.deepcopy(mapping)
    node = data
    *parents, leaf = dotted.split(".")
    for key in parents:
        node = node[key]
    if value is KeyError:
        del node[leaf]
    else:
        node[leaf] = value
    return data


@pytest.mark.parametrize("dotted, value, expected", [
    ("cart.x.mass_kg", -1.0, "key 'cart.x.mass_kg': must be > 0"),
    ("cart.x.mass_kg", "heavy", "key 'cart.x.mass_kg': expected a number"),
    ("cart.y.mass_kg", KeyError, "key 'cart.y.mass_kg': missing"),
    ("pendulum.stop_angle_deg", 95.0, "key 'pendulum.stop_angle_deg': must be in (0, 90)"),
    ("hardware.dac_bits", 16.5, "key 'hardware.dac_bits': expected an integer"),
    ("pendulum.head_mass_kg", float("nan"), "key 'pendulum.head_mass_kg': must be finite"),
    ("cart.x.friction.positive.stiction_n", 0.1, "key 'cart.x.friction.positive.stiction_n': must be >= coulomb_n"),
    ("cart.x.friction.positive.colomb_n", 0.4, "key 'cart.x.friction.positive.colomb_n': unknown key"),
    ("gravity_m_s2", True, "key 'gravity_m_s2': expected a number"),
])
def test_bad_values_name_the_key(paper_mapping, dotted, value, expected):
    with pytest.raises(RigParamsError) as info:
        rig_params_from_mapping(mutate(paper_mapping, dotted, value))
    assert expected in str(info.value)
    assert "\n" not in str(info.value)


def test_unknown_top_level_key(paper_mapping):
    paper_mapping["pendulumm"] = {}
    with pytest.raises(RigParamsError, match="key 'pendulumm': unknown key"):
        rig_params_from_mapping(paper_mapping)


def test_imperfections_are_optional_and_validated(paper_mapping):
    assert rig_params_from_mapping(paper_mapping).imperfections.x.servo_gain_ratio == 1.0
    paper_mapping["imperfections"] = {"x": {"dac_offset_v": 0.05}, "input_delay_s": 0.004}
    params = rig_params_from_mapping(paper_mapping)
    assert params.imperfections.x.dac_offset_v == 0.05
    assert params.imperfections.y.dac_offset_v == 0.0
    assert params.imperfections.input_delay_s == 0.004
    paper_mapping["imperfections"] = {"x": {"dac_offest_v": 0.05}}
    with pytest.raises(RigParamsError, match="key 'imperfections.x.dac_offest_v': unknown key"):
        rig_params_from_mapping(paper_mapping)


def test_file_errors_are_one_line(tmp_path):
    broken = tmp_path / "broken.yaml"
    broken.write_text("cart: [1, 2\n")
    with pytest.raises(RigParamsError, match=r"broken.yaml: not valid YAML at line \d+"):
        load_rig_params(broken)
    with pytest.raises(RigParamsError, match="cannot read"):
        load_rig_params(tmp_path / "missing.yaml")
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(RigParamsError, match="expected a mapping"):
        load_rig_params(empty)


def test_dump_round_trips(tmp_path, paper_mapping):
    paper_mapping["imperfections"] = {"y": {"cable_spring_n_per_m": 40.0}}
    params = rig_params_from_mapping(paper_mapping)
    out = tmp_path / "extended.yaml"
    dump_rig_params(params, out)
    assert load_rig_params(out) == params
