"""The safety supervisor at its boundaries: each timeout at the exact limit and just past it, asymmetric
soft limits, the stop angles either side, both signs of the output clip, and every configuration bound.

Times are exact binary-friendly values (the last event at t = 0) so "at the limit" is exact; the
documented contract is the module docstring of ipcs_driver.safety: a timeout trips when the time
since the event EXCEEDS the timeout, the sample watchdog looks one sample ahead.
"""

import math

import pytest

from ipcs_driver.safety import SafetyConfig, SafetyConfigError, SafetyState, SafetySupervisor
from ipcs_model.actuator import dac_code_limits
from ipcs_model.params import load_rig_params

PARAMS = load_rig_params()
DT = PARAMS.sample_time_s
FULL_SCALE = dac_code_limits(PARAMS)[1]
EPS = 1e-6


def state8(x=0.0, y=0.0, theta=0.0, phi=0.0):
    return [x, y, theta, phi, 0.0, 0.0, 0.0, 0.0]


def armed(config, t=0.0, **angles):
    sup = SafetySupervisor(config)
    sup.on_sample(t, state8(**angles))
    sup.on_heartbeat(t)
    assert sup.arm(t), sup.last_refusal
    return sup


def only(**changes):
    """A config where only the timeout under test can trip first."""
    base = {"watchdog_s": 1.0, "sample_timeout_s": 1.0, "heartbeat_timeout_s": None}
    return SafetyConfig.from_params(PARAMS, **{**base, **changes})


# -- the back-stop watchdog (no samples, polled) -------------------------------------------------

def test_back_stop_watchdog_holds_at_exactly_the_watchdog_and_trips_just_after():
    config = only(watchdog_s=0.05)
    sup = armed(config)
    sup.on_command(0.0, (1.0, 1.0))
    assert sup.dac_codes(0.05) != (0, 0) and sup.state is SafetyState.ARMED
    assert sup.dac_codes(0.05 + EPS) == (0, 0)
    assert sup.state is SafetyState.FAULT and sup.counters["watchdog_trips"] == 1
    assert sup.reason == "no command for 50 ms"


def test_back_stop_watchdog_runs_on_heartbeats_and_commands_too():
    sup = armed(only(watchdog_s=0.05, heartbeat_timeout_s=1.0))
    sup.on_command(0.0, (1.0, 1.0))
    sup.on_heartbeat(0.05)
    assert sup.state is SafetyState.ARMED
    sup.on_heartbeat(0.05 + EPS)
    assert sup.state is SafetyState.FAULT and sup.counters["watchdog_trips"] == 1


# -- the look-ahead watchdog at samples -------------------------------------------------------------

@pytest.mark.parametrize("watchdog_s", [0.05, 0.01])
def test_sample_watchdog_trips_at_the_sample_whose_successor_is_past_the_deadline(watchdog_s):
    config = only(watchdog_s=watchdog_s)
    sup = armed(config)
    sup.on_command(0.0, (1.0, 1.0))
    last_ok = round(watchdog_s / DT) - 1           # its successor is exactly at the deadline: not past it
    sup.on_sample(last_ok * DT, state8())
    assert sup.state is SafetyState.ARMED and sup.dac_codes(last_ok * DT) != (0, 0)
    sup.on_sample((last_ok + 1) * DT, state8())
    assert sup.state is SafetyState.FAULT and sup.counters["watchdog_trips"] == 1


def test_sample_watchdog_look_ahead_is_one_sample_at_other_sample_rates():
    params = PARAMS.with_changes(hardware=PARAMS.hardware.__class__(
        **{**PARAMS.hardware.__dict__, "sample_rate_hz": 250.0}))
    dt = params.sample_time_s
    sup = armed(SafetyConfig.from_params(params, watchdog_s=0.04, sample_timeout_s=1.0, heartbeat_timeout_s=None))
    sup.on_command(0.0, (1.0, 1.0))
    sup.on_sample(0.04 - dt, state8())            # the next sample, at 40 ms, is not past it
    assert sup.state is SafetyState.ARMED
    sup.on_sample(0.04 - dt + 1e-4, state8())
    assert sup.state is SafetyState.FAULT


# -- the sample and heartbeat timeouts ---------------------------------------------------------------

def test_sample_timeout_holds_at_exactly_the_timeout_and_trips_just_after():
    sup = armed(only(sample_timeout_s=0.02))
    for t in (0.005, 0.01, 0.02):
        sup.on_command(t, (1.0, 1.0))
    assert sup.state is SafetyState.ARMED and sup.dac_codes(0.02) != (0, 0)
    sup.on_command(0.02 + EPS, (1.0, 1.0))
    assert sup.state is SafetyState.FAULT and sup.counters["sample_timeouts"] == 1
    assert sup.reason == "no sample for 20 ms"


def test_heartbeat_timeout_holds_at_exactly_the_timeout_and_trips_just_after():
    sup = armed(only(heartbeat_timeout_s=0.25))
    sup.on_sample(0.25, state8())
    sup.on_command(0.25, (1.0, 1.0))
    assert sup.state is SafetyState.ARMED
    sup.on_sample(0.25 + EPS, state8())
    assert sup.state is SafetyState.FAULT and sup.counters["heartbeat_losses"] == 1
    assert sup.reason == "no card heartbeat for 250 ms"


def test_the_watchdog_is_checked_before_the_sample_timeout():
    sup = armed(only(watchdog_s=0.02, sample_timeout_s=0.02))
    assert sup.dac_codes(0.03) == (0, 0)
    assert sup.counters["watchdog_trips"] == 1 and sup.counters["sample_timeouts"] == 0


@pytest.mark.parametrize("kind", ["sample", "heartbeat"])
def test_arming_accepts_inputs_exactly_one_timeout_old_and_refuses_older(kind):
    config = SafetyConfig.from_params(PARAMS, sample_timeout_s=0.02, heartbeat_timeout_s=0.25)
    timeout = 0.02 if kind == "sample" else 0.25
    for age, ok in ((timeout, True), (timeout + EPS, False)):
        sup = SafetySupervisor(config)
        sup.on_sample(0.0, state8())
        sup.on_heartbeat(0.0)
        if kind == "heartbeat":
            sup.on_sample(age, state8())
        assert sup.arm(age) is ok, (age, sup.last_refusal)
        if not ok:
            assert ("samples are not fresh" if kind == "sample" else "no fresh card heartbeat") == sup.last_refusal


def test_arming_without_any_heartbeat_is_refused_when_one_is_expected():
    sup = SafetySupervisor(SafetyConfig.from_params(PARAMS))
    sup.on_sample(0.0, state8())
    assert not sup.arm(0.0) and sup.last_refusal == "no fresh card heartbeat"


# -- asymmetric soft limits ---------------------------------------------------------------------------

LIMITS = (0.10, 0.14)


@pytest.mark.parametrize("axis", [0, 1])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_each_axis_trips_at_its_own_soft_limit(axis, sign):
    config = SafetyConfig.from_params(PARAMS, position_limit_m=LIMITS)
    for position, trips in ((LIMITS[axis], False), (LIMITS[axis] + 1e-5, True)):
        sup = armed(config)
        sup.on_command(0.0, (1.0, 1.0))
        sup.on_sample(DT, state8(**{"xy"[axis]: sign * position}))
        assert (sup.state is SafetyState.FAULT) is trips, (axis, sign, position)
        assert sup.counters["limit_trips"] == int(trips)
        if trips:
            assert sup.reason.startswith(f"{'xy'[axis]} = {sign * position:+.4f} m beyond the soft limit "
                                         f"{LIMITS[axis]} m")


def test_y_between_the_two_limits_is_fine_and_x_there_is_not():
    config = SafetyConfig.from_params(PARAMS, position_limit_m=LIMITS)
    sup = armed(config, y=0.12)
    assert sup.state is SafetyState.ARMED
    sup = SafetySupervisor(config)
    sup.on_sample(0.0, state8(x=0.12))
    sup.on_heartbeat(0.0)
    assert not sup.arm(0.0) and "soft limit" in sup.last_refusal


# -- the stop: over-stop tolerance and falls --------------------------------------------------------

CONFIG = SafetyConfig.from_params(PARAMS)
STOP = CONFIG.stop_angle_rad


@pytest.mark.parametrize("angle", ["theta", "phi"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_over_stop_is_tolerated_up_to_the_tolerance_and_trips_past_it(angle, sign):
    for over, trips in ((CONFIG.over_stop_tolerance_rad, False), (CONFIG.over_stop_tolerance_rad + 1e-6, True)):
        sup = armed(CONFIG, **{angle: sign * STOP})
        sup.on_command(0.0, (1.0, 1.0))
        sup.on_sample(DT, state8(**{angle: sign * (STOP + over)}))
        assert (sup.state is SafetyState.FAULT) is trips and sup.counters["over_stop_trips"] == int(trips)
        if trips:
            assert sup.reason.startswith(f"{angle} = {math.degrees(sign * (STOP + over)):+.2f} deg beyond")


def run_angles(config, angles, axis="theta"):
    sup = armed(config, **{axis: angles[0]})
    for k, a in enumerate(angles, start=1):
        sup.on_sample(k * DT, state8(**{axis: a}))
        sup.on_command(k * DT, (1.0, 1.0))
    return sup


@pytest.mark.parametrize("axis", ["theta", "phi"])
def test_leaving_the_stop_needs_an_angle_strictly_below_the_off_stop_margin(axis):
    off = STOP - CONFIG.left_stop_margin_rad
    down = STOP - 0.5 * CONFIG.fall_margin_rad
    assert run_angles(CONFIG, [STOP, off, down], axis).state is SafetyState.ARMED      # never left the stop
    fell = run_angles(CONFIG, [STOP, off - 1e-6, down], axis)
    assert fell.state is SafetyState.FAULT and fell.counters["fall_trips"] == 1
    assert fell.reason == f"pendulum fell ({axis} = {math.degrees(down):.2f} deg)"


@pytest.mark.parametrize("axis", ["theta", "phi"])
def test_a_fall_is_an_angle_strictly_within_the_fall_margin_of_the_stop(axis):
    edge = STOP - CONFIG.fall_margin_rad
    assert run_angles(CONFIG, [0.0, -edge], axis).state is SafetyState.ARMED
    assert run_angles(CONFIG, [0.0, -(edge + 1e-6)], axis).state is SafetyState.FAULT


def test_arming_upright_marks_only_that_angle_off_the_stop():
    sup = armed(CONFIG, theta=0.0, phi=STOP)
    down = STOP - 0.5 * CONFIG.fall_margin_rad
    sup.on_sample(DT, state8(theta=0.0, phi=down))
    sup.on_command(DT, (1.0, 1.0))
    assert sup.state is SafetyState.ARMED
    sup.on_sample(2 * DT, state8(theta=down, phi=down))
    assert sup.state is SafetyState.FAULT and "theta" in sup.reason


# -- the output clip, both signs, and what counts as saturated ---------------------------------------

@pytest.mark.parametrize("command, codes", [
    ((9.0, -9.0), (FULL_SCALE // 2, -(FULL_SCALE // 2))),
    ((-9.0, 9.0), (-(FULL_SCALE // 2), FULL_SCALE // 2)),
])
def test_the_output_cap_clips_both_signs_on_both_axes(command, codes):
    sup = armed(SafetyConfig.from_params(PARAMS, command_units="V", max_output_v=5.0))
    sup.on_command(0.0, command)
    got = sup.dac_codes(0.0)
    assert all(abs(g - c) <= 1 for g, c in zip(got, codes)), got
    assert sup.counters["saturated_commands"] == 1


def test_a_command_exactly_at_the_cap_is_not_counted_as_saturated():
    sup = armed(SafetyConfig.from_params(PARAMS, command_units="V", max_output_v=5.0))
    sup.on_command(0.0, (5.0, -5.0))
    assert sup.counters["saturated_commands"] == 0
    sup.on_command(DT, (5.0 + 1e-9, 0.0))
    assert sup.counters["saturated_commands"] == 1


def test_force_commands_use_each_axis_servo_gain():
    sup = armed(CONFIG)
    kx, ky = PARAMS.cart["x"].servo_gain_n_per_v, PARAMS.cart["y"].servo_gain_n_per_v
    volts = 2.0
    sup.on_command(0.0, (kx * volts, -ky * volts))
    codes = sup.dac_codes(0.0)
    expected = round(FULL_SCALE * volts / PARAMS.hardware.dac_range_v)
    assert abs(codes[0] - expected) <= 1 and abs(codes[1] + expected) <= 1


def test_a_rejected_command_zeroes_the_output_even_before_it_is_refused_on_sequence():
    sup = armed(CONFIG)
    assert sup.on_command(0.0, (5.0, 5.0), seq=3)
    assert not sup.on_command(0.0, (float("nan"), 0.0), seq=4)
    assert sup.dac_codes(0.0) == (0, 0)
    assert sup.on_command(0.0, (5.0, 5.0), seq=4)             # the NaN did not take sequence number 4


def test_a_command_without_sequence_number_keeps_the_last_one():
    sup = armed(CONFIG)
    assert sup.on_command(0.0, (1.0, 1.0), seq=7)
    assert sup.on_command(0.0, (1.0, 1.0))
    assert not sup.on_command(0.0, (1.0, 1.0), seq=7) and sup.on_command(0.0, (1.0, 1.0), seq=8)


def test_timestamps_that_are_not_numbers_count_and_fault():
    for bad in (True, "0.1", None, float("inf")):
        sup = armed(CONFIG)
        sup.on_sample(bad, state8())
        assert sup.state is SafetyState.FAULT and sup.counters["bad_times"] == 1
        assert sup.reason == f"invalid timestamp {bad!r}"


def test_arm_without_a_time_uses_the_latest_time_seen():
    sup = SafetySupervisor(SafetyConfig.from_params(PARAMS, heartbeat_timeout_s=None))
    sup.on_sample(0.0, state8())
    sup.dac_codes(0.03)               # "now" is 30 ms: the sample is stale
    sup.dac_codes(0.01)               # an older time does not rewind it
    assert not sup.arm() and sup.last_refusal == "samples are not fresh"
    sup.on_sample(0.035, state8())
    assert sup.arm() and sup.state is SafetyState.ARMED


# -- configuration bounds: the bound itself is allowed, one step past it is not -------------------

@pytest.mark.parametrize("key, good, bad", [
    ("watchdog_s", 1.0, 1.0 + 1e-9),
    ("watchdog_s", 2 * DT, 2 * DT - 1e-6),
    ("sample_timeout_s", 1.0, 1.0 + 1e-9),
    ("heartbeat_timeout_s", 10.0, 10.0 + 1e-9),
    ("max_output_v", PARAMS.hardware.dac_range_v, PARAMS.hardware.dac_range_v + 1e-9),
    ("position_limit_m", (PARAMS.hardware.table_travel_m / 2, 0.1), (PARAMS.hardware.table_travel_m / 2 + 1e-9, 0.1)),
    ("position_limit_m", (0.1, PARAMS.hardware.table_travel_m / 2), (0.1, PARAMS.hardware.table_travel_m / 2 + 1e-9)),
    ("over_stop_tolerance_rad", math.radians(10), math.radians(10) + 1e-9),
    ("left_stop_margin_rad", math.radians(18), math.radians(18) + 1e-9),
    ("max_output_v", 1e-9, 0.0),
    ("sample_timeout_s", 1e-3, -1e-3),
    ("watchdog_s", 0.05, True),
    ("position_limit_m", (0.1, 0.1), (0.1, float("inf"))),
])
def test_config_bound_is_allowed_and_one_step_past_is_refused(key, good, bad):
    assert getattr(SafetyConfig.from_params(PARAMS, **{key: good}), key) == good
    with pytest.raises(SafetyConfigError, match=f"'{key}'"):
        SafetyConfig.from_params(PARAMS, **{key: bad})


def test_fall_margin_may_reach_the_stop_angle_but_not_pass_it():
    stop = math.radians(PARAMS.pendulum.stop_angle_deg)
    c = SafetyConfig.from_params(PARAMS, fall_margin_rad=stop - 1e-3, left_stop_margin_rad=stop)
    assert c.fall_margin_rad == stop - 1e-3
    with pytest.raises(SafetyConfigError, match="'fall_margin_rad'"):
        SafetyConfig.from_params(PARAMS, fall_margin_rad=stop + 1e-9, left_stop_margin_rad=stop)


def test_left_stop_margin_equal_to_the_fall_margin_is_refused():
    with pytest.raises(SafetyConfigError, match="'left_stop_margin_rad'"):
        SafetyConfig.from_params(PARAMS, fall_margin_rad=0.02, left_stop_margin_rad=0.02)
    assert SafetyConfig.from_params(PARAMS, fall_margin_rad=0.02, left_stop_margin_rad=0.0201).left_stop_margin_rad


def test_from_mapping_errors_are_one_line_and_name_the_key():
    with pytest.raises(SafetyConfigError, match=r"^safety: expected a mapping, got list$"):
        SafetyConfig.from_mapping([1], PARAMS)
    with pytest.raises(SafetyConfigError, match=r"^safety key 'position_limit_m': expected a pair \[x, y\]"):
        SafetyConfig.from_mapping({"position_limit_m": [0.1, 0.1, 0.1]}, PARAMS)
    assert SafetyConfig.from_mapping(None, PARAMS).watchdog_s == 0.05


# -- what the operator is told, and counters that keep counting --------------------------------------

def test_reasons_and_refusals_name_each_state_exactly():
    sup = SafetySupervisor(CONFIG)
    assert (sup.reason, sup.last_refusal) == ("no sample yet", "")
    sup.estop()
    sup.release_estop()
    assert sup.reason == "no sample yet" and sup.state is SafetyState.UNCONFIGURED
    sup.on_sample(0.0, state8())
    assert sup.reason == "not armed"
    sup.on_heartbeat(0.0)
    assert sup.arm(0.0) and sup.reason == ""
    sup.disarm()
    assert sup.reason == "disarmed"
    sup.estop()
    assert sup.reason == "e-stop latched"
    assert not sup.arm(0.0) and sup.last_refusal == "e-stop latched (release_estop first)"
    sup.release_estop()
    assert sup.reason == "e-stop released, not armed" and sup.state is SafetyState.DISARMED


@pytest.mark.parametrize("event, reason", [
    (lambda s, t: s.on_sample(t, [0.0] * 7), "invalid sample (not 8 finite numbers)"),
    (lambda s, t: s.on_sample(t, "abcdefgh"), "invalid sample (not 8 finite numbers)"),
    (lambda s, t: s.on_heartbeat(t, card_ok=False), "card reports a fault"),
    (lambda s, t: s.on_card_fault(t), "card fault"),
    (lambda s, t: s.on_card_fault(t, "0x7305"), "card fault 0x7305"),
    (lambda s, t: s.on_can_error(t), "CAN error"),
    (lambda s, t: s.on_can_error(t, "bus-off"), "CAN error bus-off"),
])
def test_trip_reasons_are_exact(event, reason):
    sup = armed(CONFIG)
    sup.on_command(0.0, (1.0, 1.0))
    event(sup, DT)
    assert sup.state is SafetyState.FAULT and sup.reason == reason


@pytest.mark.parametrize("event, counter", [
    (lambda s, t: s.on_sample(t, [0.0] * 7), "bad_samples"),
    (lambda s, t: s.on_heartbeat(t, card_ok=False), "card_faults"),
    (lambda s, t: s.on_card_fault(t), "card_faults"),
    (lambda s, t: s.on_can_error(t), "can_errors"),
    (lambda s, t: s.on_sample(t, state8(x=1.0)), "limit_trips"),
    (lambda s, t: s.on_command(t, (1e6, 0.0)), "saturated_commands"),
    (lambda s, t: s.dac_codes(math.nan), "bad_times"),
    (lambda s, t: s.dac_codes(t + 1.0), "watchdog_trips"),
    (lambda s, t: s.estop(), "estops"),
])
def test_counters_count_every_event_not_just_the_first(event, counter):
    sup = SafetySupervisor(SafetyConfig.from_params(PARAMS, heartbeat_timeout_s=None))
    for k in range(3):
        t = 10.0 * k
        sup.release_estop()
        sup.on_sample(t, state8())
        sup.on_heartbeat(t)             # a healthy heartbeat clears a card fault
        sup.disarm()
        assert sup.arm(t), sup.last_refusal
        sup.on_command(t, (1.0, 1.0))
        event(sup, t)
    assert sup.counters[counter] == 3


def test_arm_refusals_count_every_refusal():
    sup = SafetySupervisor(CONFIG)
    for _ in range(3):
        assert not sup.arm()
    sup.on_sample(0.0, state8())
    assert not sup.arm(0.0) and sup.last_refusal == "no fresh card heartbeat"
    assert sup.counters["arm_refusals"] == 4


def test_arm_with_a_bad_time_is_refused_and_faults_nothing_else():
    sup = SafetySupervisor(SafetyConfig.from_params(PARAMS, heartbeat_timeout_s=None))
    sup.on_sample(0.0, state8())
    assert not sup.arm(math.nan) and sup.state is SafetyState.DISARMED and sup.counters["bad_times"] == 1
    assert not sup.on_command(math.nan, (1.0, 1.0))


def test_a_card_fault_blocks_arming_until_a_healthy_heartbeat():
    sup = armed(CONFIG)
    sup.on_card_fault(DT, "0x1000")
    sup.on_sample(2 * DT, state8())
    assert not sup.arm(2 * DT) and sup.last_refusal == "card reports a fault"
    sup.on_heartbeat(3 * DT, card_ok=True)
    sup.on_sample(3 * DT, state8())
    assert sup.arm(3 * DT)


def test_only_armed_output_is_live_after_every_way_out_of_armed():
    """Leaving ARMED drops the held command: re-arming without a new command sends zero."""
    for leave in (lambda s: s.disarm(), lambda s: s.on_can_error(DT), lambda s: s.estop()):
        sup = armed(SafetyConfig.from_params(PARAMS, heartbeat_timeout_s=None))
        sup.on_command(0.0, (30.0, -30.0))
        assert sup.dac_codes(0.0) != (0, 0)
        leave(sup)
        sup.release_estop()
        sup.on_sample(DT, state8())
        assert sup.dac_codes(DT) == (0, 0)
        assert sup.arm(DT) and sup.dac_codes(DT) == (0, 0)


def test_nothing_reaches_the_dac_before_the_first_command_after_arming():
    sup = armed(SafetyConfig.from_params(PARAMS, heartbeat_timeout_s=None))
    assert sup.dac_codes(0.0) == (0, 0)
    sup.on_command(0.0, (30.0, 0.0))
    codes = sup.dac_codes(0.0)
    assert codes[0] > 0 and codes[1] == 0
    sup.on_command(0.0, (0.0, -30.0))
    codes = sup.dac_codes(0.0)
    assert codes[0] == 0 and codes[1] < 0


def test_a_fresh_supervisor_trips_the_watchdog_from_the_arming_time_not_from_minus_infinity():
    sup = armed(only(watchdog_s=0.05))
    assert sup.dac_codes(0.05) == (0, 0) and sup.state is SafetyState.ARMED
    assert sup.dac_codes(0.05 + EPS) == (0, 0) and sup.state is SafetyState.FAULT


def test_numbered_commands_are_taken_before_the_first_arming():
    sup = SafetySupervisor(CONFIG)
    sup.on_sample(0.0, state8())
    assert sup.on_command(0.0, (1.0, 1.0), seq=1) and not sup.on_command(0.0, (1.0, 1.0), seq=1)


def test_config_messages_are_exact():
    with pytest.raises(SafetyConfigError, match=r"^safety: params must be RigParams, got NoneType$"):
        SafetyConfig(params=None)
    with pytest.raises(SafetyConfigError) as info:
        SafetyConfig.from_mapping({"watchdog": 0.05}, PARAMS)
    assert str(info.value).startswith("safety key 'watchdog': unknown key (expected one of max_output_v, "
                                      "command_units, watchdog_s, sample_timeout_s, ")
    with pytest.raises(SafetyConfigError) as info:
        SafetyConfig.from_params(PARAMS, watchdog_s=0.003)
    assert str(info.value) == "safety key 'watchdog_s': must be at least two sample periods (0.004 s), got 0.003"
    with pytest.raises(SafetyConfigError) as info:
        SafetyConfig.from_params(PARAMS, sample_timeout_s=2.0)
    assert str(info.value) == "safety key 'sample_timeout_s': must be a number in (0, 1.0], got 2.0"


@pytest.mark.parametrize("value", ["0.05", None, [0.05]])
def test_a_timeout_that_is_not_a_number_is_a_config_error(value):
    with pytest.raises(SafetyConfigError, match="'sample_timeout_s'"):
        SafetyConfig.from_params(PARAMS, sample_timeout_s=value)


def test_a_watchdog_of_two_samples_is_allowed_within_the_time_tolerance():
    assert SafetyConfig.from_params(PARAMS, watchdog_s=2 * DT - 1e-9).watchdog_s == 2 * DT - 1e-9


# -- timeouts measured from the last event, not from time zero ---------------------------------------

START = 1.0


@pytest.mark.parametrize("kind, timeout", [("watchdog", 0.05), ("sample", 0.02), ("heartbeat", 0.25)])
def test_each_timeout_runs_from_its_last_event_at_a_late_start(kind, timeout):
    config = only(**{{"watchdog": "watchdog_s", "sample": "sample_timeout_s",
                      "heartbeat": "heartbeat_timeout_s"}[kind]: timeout})
    sup = SafetySupervisor(config)
    sup.on_sample(START, state8())
    sup.on_heartbeat(START)
    assert sup.arm(START)
    sup.on_command(START, (1.0, 1.0))
    poll = sup.on_command if kind != "watchdog" else (lambda t, _: sup.dac_codes(t))
    poll(START + timeout - EPS, (1.0, 1.0))         # (START + timeout) - START is not exactly timeout
    assert sup.state is SafetyState.ARMED, kind
    poll(START + timeout + EPS, (1.0, 1.0))
    assert sup.state is SafetyState.FAULT, kind


@pytest.mark.parametrize("key, event, reason", [
    ("watchdog_s", lambda s, t: s.dac_codes(t), "no command for 900 ms"),
    ("sample_timeout_s", lambda s, t: s.on_command(t, (1.0, 1.0)), "no sample for 900 ms"),
    ("heartbeat_timeout_s", lambda s, t: s.on_command(t, (1.0, 1.0)), "no card heartbeat for 900 ms"),
])
def test_timeout_reasons_give_the_timeout_in_milliseconds(key, event, reason):
    sup = armed(only(**{key: 0.9}))
    sup.on_command(0.0, (1.0, 1.0))
    event(sup, 0.9 + EPS)
    assert sup.state is SafetyState.FAULT and sup.reason == reason


def test_the_look_ahead_watchdog_reason_gives_the_watchdog_in_milliseconds():
    sup = armed(only(watchdog_s=0.9))
    sup.on_command(0.0, (1.0, 1.0))
    sup.on_sample(0.9, state8())
    assert sup.state is SafetyState.FAULT and sup.reason == "no command for 900 ms"


def test_the_look_ahead_is_inclusive_at_exactly_the_watchdog_plus_its_tolerance():
    sup = armed(only(watchdog_s=0.05))
    sup.on_command(0.0, (1.0, 1.0))
    t = (0.05 + 1e-9) - DT            # the next sample lands exactly at the deadline plus the tolerance
    assert t + DT == 0.05 + 1e-9
    sup.on_sample(t, state8())
    assert sup.state is SafetyState.ARMED


def test_arming_exactly_at_the_off_stop_angle_does_not_count_as_off_the_stop():
    off = STOP - CONFIG.left_stop_margin_rad
    sup = armed(CONFIG, theta=off)
    sup.on_sample(DT, state8(theta=STOP - 0.5 * CONFIG.fall_margin_rad))
    sup.on_command(DT, (1.0, 1.0))
    assert sup.state is SafetyState.ARMED


def test_refusals_without_a_sample_are_exact():
    sup = SafetySupervisor(CONFIG)
    assert not sup.arm() and sup.last_refusal == "no sample yet"
    sup.dac_codes(0.0)
    assert not sup.arm() and sup.last_refusal == "no sample yet"
    with pytest.raises(SafetyConfigError, match=r"^safety: params must be RigParams, got str$"):
        SafetyConfig(params="paper.yaml")
