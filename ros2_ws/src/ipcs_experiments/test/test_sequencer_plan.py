"""The sequencer node's plan file: what identify writes is the plan the composed sequencer runs."""

import pytest

from ipcs_common.runner import StartupError
from ipcs_experiments.sequencer_node import read_plan, write_plan
from ipcs_identification.rig_friction.sequence import CartPlan, JointPlan


def test_a_written_cart_plan_reads_back_equal_to_the_last_bit(tmp_path):
    plan = CartPlan(step_s=0.2, max_step_s=0.6, first_step_extra_s=1.0 / 3.0, ramp_v_per_sample=2.0 ** -14 * 0.7)
    back = read_plan("carts", str(write_plan(plan, tmp_path / "plan.yaml")))
    assert back == plan
    assert [float(v).hex() for v in back.speeds_m_s["x"]] == [float(v).hex() for v in plan.speeds_m_s["x"]]


def test_a_written_joint_plan_reads_back_equal(tmp_path):
    plan = JointPlan(decay_s=6.0, release_deg=15.5)
    assert read_plan("joints", str(write_plan(plan, tmp_path / "plan.yaml"))) == plan


def test_no_plan_file_gives_the_defaults():
    assert read_plan("joints", "") == JointPlan()


def test_a_plan_file_with_an_unknown_field_is_one_line_naming_it(tmp_path):
    path = tmp_path / "plan.yaml"
    write_plan(JointPlan(), path)
    path.write_text(path.read_text() + "decay_seconds: 3.0\n")
    with pytest.raises(StartupError, match=r"'decay_seconds': unknown field of JointPlan") as info:
        read_plan("joints", str(path))
    assert "\n" not in str(info.value)


def test_a_cart_plan_given_to_the_joint_session_is_refused(tmp_path):
    path = write_plan(CartPlan(), tmp_path / "plan.yaml")
    with pytest.raises(StartupError, match="unknown field of JointPlan"):
        read_plan("joints", str(path))
