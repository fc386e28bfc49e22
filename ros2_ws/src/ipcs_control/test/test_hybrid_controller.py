"""Hybrid supervisor: law selection with hysteresis, bumpless transfer, faults, strategies, interface."""

import math

import numpy as np
import pytest

from ipcs_control.hybrid_controller import HybridController, Law
from ipcs_control.strategies import STRATEGIES, TABLE_VI, get_strategy
from ipcs_model.params import load_rig_params

P = load_rig_params()
DT = P.sample_time_s


def state(theta_deg=0.0, phi_deg=0.0, **kw):
    s = np.zeros(8)
    s[2], s[3] = math.radians(theta_deg), math.radians(phi_deg)
    for i, name in enumerate(("x", "y", "theta", "phi", "vx", "vy", "wt", "wp")):
        if name in kw:
            s[i] = kw[name]
    return s


@pytest.fixture(scope="module")
def controller():
    return HybridController(P)


def laws_along(c, angles_deg, axis=0):
    out = []
    for k, a in enumerate(angles_deg):
        c.step(k * DT, state(a, 0.0) if axis == 0 else state(0.0, a))
        out.append(c.last.law[axis])
    return out


def test_initial_law_follows_the_angle(controller):
    for angle, law in ((18.0, Law.SWING_UP), (8.0, Law.FEEDBACK_LINEARIZATION), (1.0, Law.HINF)):
        controller.arm(0.0)
        controller.step(0.0, state(angle, 0.0))
        assert controller.last.law == (law, Law.HINF)


def test_hysteresis_between_fl_and_hinf(controller):
    controller.arm(0.0)
    laws = laws_along(controller, [5.0, 3.2, 2.9, 3.2, 3.4, 3.6, 3.2, 2.9])
    F, H = Law.FEEDBACK_LINEARIZATION, Law.HINF
    assert laws == [F, F, H, H, H, F, F, H]


def test_swing_up_hands_over_and_times_out(controller):
    controller.arm(0.0)
    assert laws_along(controller, [18.0, 15.0, 12.5, 11.9]) == [Law.SWING_UP] * 3 + [Law.FEEDBACK_LINEARIZATION]
    controller.arm(0.0)
    controller.step(0.0, state(18.0))
    controller.step(3.5, state(18.0))
    assert controller.last.law == (Law.FAULT, Law.FAULT)


def test_beyond_the_fl_region_is_a_latched_fault_on_both_axes(controller):
    controller.arm(0.0)
    laws_along(controller, [8.0, 12.4])
    assert controller.last.law[0] == Law.FEEDBACK_LINEARIZATION
    forces = controller.step(1.0, state(12.6))
    assert controller.last.law == (Law.FAULT, Law.FAULT) and np.all(forces == 0.0)
    controller.step(1.002, state(1.0))
    assert controller.last.law == (Law.FAULT, Law.FAULT)
    controller.arm(2.0)
    controller.step(2.0, state(1.0))
    assert controller.last.law == (Law.HINF, Law.HINF)


def test_non_finite_state_faults(controller):
    controller.arm(0.0)
    assert np.all(controller.step(0.0, state(1.0, vx=float("nan"))) == 0.0)
    assert controller.last.law == (Law.FAULT, Law.FAULT)


def test_wrong_state_length_raises(controller):
    with pytest.raises(ValueError, match="8 values"):
        controller.step(0.0, [0.0] * 7)


def test_off_until_armed_without_auto_arm():
    c = HybridController(P, auto_arm=False)
    assert np.all(c.step(0.0, state(2.0)) == 0.0) and c.last.law == (Law.OFF, Law.OFF)
    c.arm(0.0)
    assert np.any(c.step(0.0, state(2.0)) != 0.0)
    c.disarm()
    assert np.all(c.step(0.01, state(2.0)) == 0.0) and c.last.law == (Law.OFF, Law.OFF)


def test_bumpless_entry_into_hinf(controller):
    """At the switch the H-inf output (plus the DOB term it brings in) equals the FL force of that
    step, and the next step moves by under a tenth of the jump a zero-state start would make."""
    for name in ("hinf", "hybrid"):
        controller.set_strategy(name)
        controller.arm(0.0)
        n = 300   # a steady FL phase first, so that the DOB has settled

        def s_at(k, theta):
            t = k * DT
            return state(theta, 0.5, x=0.03 + 0.2 * t, vx=0.2, wt=-0.6)

        for k in range(n):
            controller.step(k * DT, s_at(k, 3.2))
        assert controller.last.law[0] == Law.FEEDBACK_LINEARIZATION
        before = controller.step(n * DT, s_at(n, 2.95))
        assert controller.last.law[0] == Law.HINF
        # The FL law sees the other axis's net force: its command less the friction expected at its velocity.
        y_net = before[1] - controller._friction_model[1](s_at(n, 2.95)[5])
        fl_force = controller.feedback_linearization.forces(s_at(n, 2.95), (True, False), (0.0, y_net))[0]
        assert controller.last.hinf_force[0] + controller.last.dob[0] == pytest.approx(fl_force, rel=1e-9)
        after = controller.step((n + 1) * DT, s_at(n + 1, 2.94))
        k = controller.hinf[0]
        cold_jump = abs(fl_force - (k.D[0] * 0.0 + k.D[1] * -math.radians(2.95)))
        assert abs(after[0] - before[0]) < 0.1 * cold_jump
    controller.set_strategy("hybrid")


def test_compensation_per_strategy(controller):
    moving = state(1.0, 0.5, vx=0.05, vy=-0.05)
    seen = {}
    for name in STRATEGIES:
        controller.set_strategy(name)
        controller.arm(0.0)
        for k in range(20):
            controller.step(k * DT, moving)
        seen[name] = (controller.last.friction_comp.copy(), controller.last.dob.copy())
    assert np.all(seen["hinf"][0] == 0.0) and np.all(seen["hinf"][1] == 0.0)
    assert np.all(seen["hinf_dob"][0] == 0.0) and np.all(seen["hinf_dob"][1] != 0.0)
    assert seen["hinf_tustin"][0][0] == pytest.approx(0.4151 + 0.1249 * math.exp(-0.05 / 7.389e-4) + 11.1871 * 0.05)
    assert seen["hinf_tustin"][0][1] < 0.0 and np.all(seen["hinf_tustin"][1] == 0.0)
    assert seen["hinf_tustin_no_viscous"][0][0] == pytest.approx(seen["hinf_tustin"][0][0] - 11.1871 * 0.05)
    np.testing.assert_array_equal(seen["hybrid"][0], seen["hinf_dob_tustin"][0])
    controller.set_strategy("hybrid")


def test_strategy_names():
    assert len(TABLE_VI) == 7 and set(TABLE_VI) < set(STRATEGIES)
    assert set(STRATEGIES) == set(TABLE_VI) | {"hinf_only", "hybrid"}
    assert not get_strategy("hinf_only").hybrid and get_strategy("hybrid").hybrid
    with pytest.raises(ValueError, match="unknown strategy 'nope'"):
        get_strategy("nope")


def test_hinf_only_never_uses_fl(controller):
    controller.set_strategy("hinf_only")
    controller.arm(0.0)
    assert set(laws_along(controller, [1.0, 5.0, 9.0, 11.0])) == {Law.HINF}
    controller.arm(0.0)
    controller.step(0.0, state(18.0))
    assert controller.last.law[0] == Law.FAULT
    controller.set_strategy("hybrid")


def test_strategy_change_at_run_time_moves_fl_to_hinf(controller):
    controller.arm(0.0)
    controller.step(0.0, state(6.0))
    assert controller.last.law[0] == Law.FEEDBACK_LINEARIZATION
    controller.set_strategy("hinf_only")
    controller.step(DT, state(6.0))
    assert controller.last.law[0] == Law.HINF
    controller.set_strategy("hybrid")


def test_swing_up_force_is_eq21(controller):
    """6 V worth of force at 18 deg, first away from the head, reversed after 0.5 s."""
    controller.arm(0.0)
    f = controller.step(0.0, state(18.0, -18.0))
    assert f == pytest.approx([-6.0 * 2.3, 6.0 * 10.57])
    f = controller.step(0.6, state(16.0, -16.0))
    scale = math.sin(math.radians(16.0)) / math.sin(math.radians(18.0))
    assert f == pytest.approx([6.0 * 2.3 * scale, -6.0 * 10.57 * scale])


def test_forces_saturate_at_the_dac_range(controller):
    controller.arm(0.0)
    f = controller.step(0.0, state(11.0, 11.0, wt=3.0, wp=3.0))
    assert abs(f[0]) <= 10.0 * 2.3 + 1e-12 and abs(f[1]) <= 10.0 * 10.57 + 1e-12


def test_last_info_is_flat_numbers(controller):
    controller.arm(0.0)
    controller.step(0.0, state(1.0))
    info = controller.last_info
    assert info["law_x"] == float(Law.HINF) and set(info) >= {"dob_x", "friction_comp_y", "compute_time_s"}
    assert all(isinstance(v, float) for v in info.values())
