"""The hybrid controller's law selection exactly at each threshold and one step past it, on both axes,
and the force clamp on both signs of both axes (each axis has its own DAC force range).

Contract (module docstring of ipcs_control.hybrid_controller, thresholds from controller.yaml's switching
section: hinf_enter 3.0, hinf_exit 3.5, fl_max 12.0, fault 12.5 deg, swing-up timeout 3 s):
  fresh: SWING_UP if |angle| > fl_max, FL if hinf_enter <= |angle| <= fl_max, HINF below;
  SWING_UP -> FL when |angle| <= fl_max, FAULT when t - t_arm > timeout;
  FL -> HINF when |angle| < hinf_enter; HINF -> FL when |angle| > hinf_exit;
  FAULT when |angle| > fault outside the swing-up, on both axes.
"""

import math

import numpy as np
import pytest

from ipcs_control.hybrid_controller import HybridController, Law
from ipcs_model.params import load_rig_params

P = load_rig_params()
DT = P.sample_time_s
ENTER, EXIT, FL_MAX, FAULT_DEG, TIMEOUT_S = 3.0, 3.5, 12.0, 12.5, 3.0
STEP_DEG = 1e-6
F, H, S, X = Law.FEEDBACK_LINEARIZATION, Law.HINF, Law.SWING_UP, Law.FAULT


@pytest.fixture(scope="module")
def controller():
    c = HybridController(P)
    sw = c.config["switching"]
    assert (sw["hinf_enter_deg"], sw["hinf_exit_deg"], sw["fl_max_deg"], sw["fault_deg"]) == \
        (ENTER, EXIT, FL_MAX, FAULT_DEG)
    assert c.config["swing_up"]["timeout_s"] == TIMEOUT_S
    return c


def state(angle_deg, axis, other_deg=0.0, **kw):
    s = np.zeros(8)
    s[2 + axis] = math.radians(angle_deg)
    s[3 - axis] = math.radians(other_deg)
    for i, name in enumerate(("x", "y", "theta", "phi", "vx", "vy", "wt", "wp")):
        if name in kw:
            s[i] = kw[name]
    return s


def laws_along(c, angles_deg, axis, strategy="hybrid"):
    c.set_strategy(strategy)
    c.arm(0.0)
    out = []
    for k, a in enumerate(angles_deg):
        c.step(k * DT, state(a, axis))
        out.append(c.last.law[axis])
    c.set_strategy("hybrid")
    return out


@pytest.mark.parametrize("axis", [0, 1])
@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("angle, law", [
    (FL_MAX + STEP_DEG, S), (FL_MAX, F), (ENTER, F), (ENTER - STEP_DEG, H),
])
def test_the_first_law_at_each_threshold(controller, axis, sign, angle, law):
    assert laws_along(controller, [sign * angle], axis) == [law]


@pytest.mark.parametrize("axis", [0, 1])
def test_fl_hands_to_hinf_only_strictly_below_hinf_enter(controller, axis):
    assert laws_along(controller, [5.0, ENTER, ENTER - STEP_DEG], axis) == [F, F, H]


@pytest.mark.parametrize("axis", [0, 1])
def test_hinf_hands_back_to_fl_only_strictly_above_hinf_exit(controller, axis):
    assert laws_along(controller, [1.0, EXIT, -EXIT, EXIT + STEP_DEG], axis) == [H, H, H, F]


@pytest.mark.parametrize("axis", [0, 1])
def test_swing_up_hands_to_fl_at_fl_max(controller, axis):
    assert laws_along(controller, [15.0, FL_MAX + STEP_DEG, FL_MAX], axis) == [S, S, F]


@pytest.mark.parametrize("axis", [0, 1])
def test_fl_faults_only_strictly_beyond_the_fault_angle(controller, axis):
    assert laws_along(controller, [10.0, FAULT_DEG], axis) == [F, F]
    laws = laws_along(controller, [10.0, FAULT_DEG + STEP_DEG], axis)
    assert laws == [F, X] and controller.last.law == (X, X)


@pytest.mark.parametrize("axis", [0, 1])
def test_hinf_faults_beyond_the_fault_angle_even_when_the_fl_band_is_skipped(controller, axis):
    assert laws_along(controller, [1.0, FAULT_DEG + STEP_DEG], axis) == [H, X]
    assert controller.last.law == (X, X)


@pytest.mark.parametrize("axis", [0, 1])
def test_hinf_only_faults_at_arming_only_beyond_the_fault_angle(controller, axis):
    assert laws_along(controller, [FAULT_DEG], axis, "hinf_only") == [H]
    assert laws_along(controller, [-(FAULT_DEG + STEP_DEG)], axis, "hinf_only") == [X]
    assert laws_along(controller, [1.0, EXIT + 1.0, FAULT_DEG], axis, "hinf_only") == [H, H, H]


@pytest.mark.parametrize("axis", [0, 1])
def test_swing_up_times_out_only_after_the_timeout(controller, axis):
    controller.arm(0.0)
    controller.step(0.0, state(18.0, axis))
    controller.step(TIMEOUT_S, state(18.0, axis))
    assert controller.last.law[axis] == S
    controller.step(TIMEOUT_S + 1e-6, state(18.0, axis))
    assert controller.last.law == (X, X)


def test_swing_up_timeout_counts_from_the_arming_time(controller):
    controller.arm(10.0)
    controller.step(10.0, state(18.0, 0))
    controller.step(10.0 + TIMEOUT_S, state(18.0, 0))
    assert controller.last.law[0] == S


def test_swing_up_switched_to_hinf_only_leaves_for_hinf_at_once(controller):
    controller.arm(0.0)
    controller.step(0.0, state(15.0, 0))
    assert controller.last.law[0] == S
    controller.set_strategy("hinf_only")
    controller.step(DT, state(11.0, 0))
    law = controller.last.law[0]
    controller.set_strategy("hybrid")
    assert law == H


def test_a_fault_latches_until_arm(controller):
    laws_along(controller, [1.0, FAULT_DEG + 1.0], 1)
    controller.step(2 * DT, state(1.0, 1))
    assert controller.last.law == (X, X)
    assert np.all(controller.step(3 * DT, state(1.0, 1)) == 0.0)
    controller.arm(4 * DT)
    controller.step(4 * DT, state(1.0, 1))
    assert controller.last.law == (H, H)


def test_each_axis_follows_its_own_angle(controller):
    controller.arm(0.0)
    controller.step(0.0, np.array([0.0, 0.0, math.radians(8.0), math.radians(1.0), 0, 0, 0, 0]))
    assert controller.last.law == (F, H)
    controller.arm(0.0)
    controller.step(0.0, np.array([0.0, 0.0, math.radians(1.0), math.radians(15.0), 0, 0, 0, 0]))
    assert controller.last.law == (H, S)


# -- the clamp -------------------------------------------------------------------------------------

LIMITS_N = (P.hardware.dac_range_v * P.cart["x"].servo_gain_n_per_v,
            P.hardware.dac_range_v * P.cart["y"].servo_gain_n_per_v)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_fl_forces_clamp_at_each_axis_own_limit_on_both_signs(controller, sign):
    """A pendulum falling fast inside the FL band asks for far more than the DAC gives."""
    controller.arm(0.0)
    forces = controller.step(0.0, state(sign * 11.0, 0, sign * 11.0, wt=sign * 5.0, wp=sign * 5.0))
    assert controller.last.law == (F, F)
    assert abs(forces[0]) == LIMITS_N[0] and abs(forces[1]) == LIMITS_N[1]


def test_clamp_keeps_the_sign_of_the_demand(controller):
    controller.arm(0.0)
    up = controller.step(0.0, state(11.0, 0, 11.0, wt=5.0, wp=5.0))
    controller.arm(0.0)
    down = controller.step(0.0, state(-11.0, 0, -11.0, wt=-5.0, wp=-5.0))
    assert np.all(np.sign(up) == -np.sign(down)) and np.all(up != 0.0)
    assert np.allclose(np.abs(up), LIMITS_N) and np.allclose(np.abs(down), LIMITS_N)


def test_forces_inside_the_limits_are_not_clamped(controller):
    controller.arm(0.0)
    forces = controller.step(0.0, state(0.2, 0, -0.2))
    assert 0.0 < np.max(np.abs(forces)) and np.all(np.abs(forces) < np.array(LIMITS_N))


def test_swing_up_force_stays_within_the_y_limit_and_is_not_cut_to_the_x_one(controller):
    """The Y axis' limit (105.7 N) is above X's (23 N): a Y swing-up push of 6 V (63.4 N) must pass whole."""
    controller.arm(0.0)
    forces = controller.step(0.0, state(18.0, 1))
    assert forces[1] == pytest.approx(6.0 * P.cart["y"].servo_gain_n_per_v * math.copysign(1.0, forces[1]))
    assert abs(forces[1]) > LIMITS_N[0]


def test_the_force_is_the_clamped_sum_of_law_tustin_dob_and_dither_terms():
    """Force = law + Tustin compensation + DOB compensation + dither (H-inf), saturated: each term with its own
    sign (the dither, off by default, is on here: both angles are inside its band)."""
    controller = HybridController(P, {"dither": {"amplitude_n": {"x": 1.5, "y": 1.5}}})
    controller.set_strategy("hinf_dob_tustin")
    controller.arm(0.0)
    moving = state(0.05, 0, -0.05, vx=0.01, vy=-0.01)
    for k in range(5):
        forces = controller.step(k * DT, moving)
    last = controller.last
    assert last.law == (H, H)
    assert np.all(last.friction_comp != 0.0) and np.all(last.dob != 0.0) and np.all(last.hinf_force != 0.0)
    assert np.all(last.dither != 0.0)
    expected = last.hinf_force + last.friction_comp + last.dob + last.dither
    assert np.all(np.abs(expected) < np.array(LIMITS_N))
    assert forces == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_the_force_limits_are_the_dac_range_times_each_servo_gain(controller):
    assert controller.force_limit == pytest.approx(LIMITS_N, rel=1e-15)
    assert controller.force_limit[0] == pytest.approx(23.0) and controller.force_limit[1] == pytest.approx(105.7)


# -- the constraint-aware catch (catch.law: mpc, opt-in): started on a release in the FL band or an H-inf exit,
# handed over to H-inf once settled (in the region, rod and cart slow), the H-inf output continuing its force

@pytest.fixture(scope="module")
def catching():
    return HybridController(P, {"catch": {"law": "mpc"}})


@pytest.mark.parametrize("axis", [0, 1])
def test_a_release_in_the_fl_band_starts_the_catch_on_that_axis_only(catching, axis):
    # The controller is the module's: count this step's solves, not those of the tests before it (in another
    # order, as mutmut's fastest-first runs them, the count included two earlier solves).
    solves_before = [catch.planner.solves for catch in catching.catches]
    catching.arm(0.0)
    catching.step(0.0, state(6.0, axis))
    assert catching.last.law[axis] == F and catching.last.law[1 - axis] == H
    assert catching.catches[axis].active and not catching.catches[1 - axis].active
    assert catching.catches[axis].planner.solves == solves_before[axis] + 1
    assert catching.catches[1 - axis].planner.solves == solves_before[1 - axis], "no plan on the other axis"


@pytest.mark.parametrize("axis", [0, 1])
def test_the_settled_catch_hands_over_to_hinf_which_continues_its_last_force(catching, axis):
    catching.arm(0.0)
    catching.step(0.0, state(6.0, axis))
    planned = catching.catches[axis].last_force
    assert abs(planned) > 1.0, "a release at 6 deg needs a real push"
    catching.step(DT, state(ENTER - 0.5, axis))        # in the H-inf region, rod and cart at rest: settled
    last = catching.last
    assert last.law[axis] == H and not catching.catches[axis].active
    # bumpless: the H-inf output starts where the catch was, less the DOB's share that is added to it
    assert last.hinf_force[axis] + last.dob[axis] == pytest.approx(planned, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("axis", [0, 1])
def test_the_catch_keeps_the_axis_in_the_region_until_the_rod_is_slow(catching, axis):
    """Below hinf_enter but turning faster than the handover rate (5 deg/s): not settled, the catch goes on."""
    catching.arm(0.0)
    catching.step(0.0, state(6.0, axis))
    fast = state(ENTER - 0.5, axis, **{("wt", "wp")[axis]: math.radians(10.0)})
    catching.step(DT, fast)
    assert catching.last.law[axis] == F and catching.catches[axis].active


@pytest.mark.parametrize("axis", [0, 1])
def test_an_hinf_exit_starts_the_catch(catching, axis):
    catching.arm(0.0)
    catching.step(0.0, state(1.0, axis))
    assert catching.last.law[axis] == H and not catching.catches[axis].active
    catching.step(DT, state(EXIT + STEP_DEG, axis))
    assert catching.last.law[axis] == F and catching.catches[axis].active
