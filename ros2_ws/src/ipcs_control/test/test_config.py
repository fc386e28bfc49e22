"""Controller configuration: defaults are the paper's; bad keys, types and values name the key."""

import pytest

from ipcs_control.design import DEFAULT_CONFIG, PAPER_DESIGN, ControllerConfigError, controller_config
from ipcs_control.hybrid_controller import HybridController
from ipcs_model.params import load_rig_params


def test_the_defaults_depart_from_the_paper_only_where_issue_12_says():
    c = controller_config()
    assert c["nominal_cart"]["damping"] == "none" and c["hinf"]["anti_windup"] == "observer"
    assert (c["hinf"]["w2_position"], c["hinf"]["w2_angle"]) == (400.0, 360.0)
    assert c["dither"]["amplitude_n"] == {"x": 0.0, "y": 0.0} and c["hinf"]["angle_trim_s"] == 5.0


def test_the_paper_design_preset_has_the_paper_values():
    c = controller_config(PAPER_DESIGN)
    assert c["feedback_linearization"]["k_angle"] == {"x": 254.5, "y": 145.6}
    assert c["feedback_linearization"]["k_rate"] == {"x": 32.02, "y": 24.3}
    assert (c["hinf"]["w1_gain"], c["hinf"]["w1_zero_rad_s"], c["hinf"]["w1_pole_rad_s"]) == (2.4, 5.0, 12.0)
    assert (c["hinf"]["w2_position"], c["hinf"]["w2_angle"]) == (30.0, 90.0)
    assert c["hinf"]["angle_trim_s"] == 0.0 and c["dither"]["amplitude_n"] == {"x": 0.0, "y": 0.0}
    assert c["hinf"]["reduced_order"] == 4 and c["dob"]["cutoff_hz"] == 100.0
    assert c["switching"]["hinf_enter_deg"] == 3.0 and c["switching"]["fl_max_deg"] == 12.0
    assert c["swing_up"]["voltage_v"] == 6.0 and c["swing_up"]["push_duration_s"] == 0.5


def test_partial_mapping_is_merged_and_defaults_untouched():
    c = controller_config({"hinf": {"gamma_factor": 1.1}, "feedback_linearization": {"k_angle": {"y": 100.0}}})
    assert c["hinf"]["gamma_factor"] == 1.1 and c["hinf"]["w2_angle"] == 360.0
    assert c["feedback_linearization"]["k_angle"] == {"x": 254.5, "y": 100.0}
    assert DEFAULT_CONFIG["feedback_linearization"]["k_angle"]["y"] == 145.6


@pytest.mark.parametrize("mapping, key", [
    ({"hinf": {"gama_factor": 1.1}}, "hinf.gama_factor"),
    ({"bogus": 1}, "bogus"),
    ({"feedback_linearization": {"k_angle": {"z": 1.0}}}, "feedback_linearization.k_angle.z"),
    ({"hinf": {"gamma_factor": "1.1"}}, "hinf.gamma_factor"),
    ({"hinf": {"reduced_order": 4.0}}, "hinf.reduced_order"),
    ({"dob": {"cutoff_hz": True}}, "dob.cutoff_hz"),
    ({"hinf": 3}, "hinf"),
    ({"hinf": {"gamma_factor": 0.9}}, "hinf.gamma_factor"),
    ({"feedback_linearization": {"k_rate": {"x": -1.0}}}, "feedback_linearization.k_rate.x"),
    ({"dob": {"cutoff_hz": float("nan")}}, "dob.cutoff_hz"),
    ({"switching": {"hinf_exit_deg": 2.0}}, "switching"),
    ({"swing_up": {"first_push": "sideways"}}, "swing_up.first_push"),
    ({"hinf": {"w1_scaling": "mass"}}, "hinf.w1_scaling"),
    ({"swing_up": {"timeout_s": 0.0}}, "swing_up.timeout_s"),
    ({"nominal_cart": {"damping": "half"}}, "nominal_cart.damping"),
    ({"hinf": {"anti_windup": "hanus"}}, "hinf.anti_windup"),
    ({"hinf": {"angle_trim_s": -1.0}}, "hinf.angle_trim_s"),
    ({"hinf": {"angle_trim_limit_deg": 0.0}}, "hinf.angle_trim_limit_deg"),
    ({"dither": {"amplitude_n": {"x": -1.0}}}, "dither.amplitude_n.x"),
    ({"dither": {"frequency_hz": 0.0}}, "dither.frequency_hz"),
    ({"catch": {"law": "lqr"}}, "catch.law"),
    ({"catch": {"block_samples": 0}}, "catch.block_samples"),
    ({"catch": {"force_fraction": 1.5}}, "catch.force_fraction"),
])
def test_bad_configuration_names_the_key(mapping, key):
    with pytest.raises(ControllerConfigError, match=f"'{key}'"):
        controller_config(mapping)
    assert issubclass(ControllerConfigError, ValueError)


def test_rig_dependent_checks():
    params = load_rig_params()
    with pytest.raises(ValueError, match="'dob.cutoff_hz'.*Nyquist"):
        HybridController(params, {"dob": {"cutoff_hz": 260.0}})
    with pytest.raises(ValueError, match="'dither.frequency_hz'.*Nyquist"):
        HybridController(params, {"dither": {"frequency_hz": 250.0}})
    with pytest.raises(ValueError, match="'hinf.reduced_order'"):
        HybridController(params, {"hinf": {"reduced_order": 6}})   # the optimal K has 5 states
