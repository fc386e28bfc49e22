"""The driver's safety supervisor: every state transition, every trip, the DAC conversion."""

import math

import pytest

from ipcs_driver.safety import SafetyConfig, SafetyConfigError, SafetyState, SafetySupervisor
from ipcs_model.actuator import dac_code_limits
from ipcs_model.params import load_rig_params

PARAMS = load_rig_params()
CONFIG = SafetyConfig.from_params(PARAMS)
STOP = CONFIG.stop_angle_rad
FULL_SCALE = dac_code_limits(PARAMS)[1]
SERVO_GAINS = (PARAMS.cart["x"].servo_gain_n_per_v, PARAMS.cart["y"].servo_gain_n_per_v)
DT = PARAMS.sample_time_s


def state8(x=0.0, y=0.0, theta=0.0, phi=0.0):
    return [x, y, theta, phi, 0.0, 0.0, 0.0, 0.0]


def disarmed(config=CONFIG, t=0.0, **angles):
    sup = SafetySupervisor(config)
    sup.on_sample(t, state8(**angles))
    sup.on_heartbeat(t)
    return sup


def armed(config=CONFIG, t=0.0, **angles):
    sup = disarmed(config, t, **angles)
    assert sup.arm(t), sup.last_refusal
    return sup


def feed(sup, t, command=(0.0, 0.0), seq=None, **angles):
    """One healthy 2 ms cycle: sample, command, and the codes that go to the DAC."""
    sup.on_sample(t, state8(**angles))
    sup.on_command(t, command, seq)
    return sup.dac_codes(t)


# -- configuration --------------------------------------------------------------

def test_config_from_params_takes_the_rig_values():
    assert math.degrees(CONFIG.stop_angle_rad) == pytest.approx(PARAMS.pendulum.stop_angle_deg)
    assert CONFIG.output_limit_v == PARAMS.hardware.dac_range_v


def test_config_from_mapping_overrides_and_pairs():
    c = SafetyConfig.from_mapping({"watchdog_s": 0.03, "position_limit_m": [0.1, 0.12], "heartbeat_timeout_s": None},
                                  PARAMS)
    assert (c.watchdog_s, c.position_limit_m, c.heartbeat_timeout_s) == (0.03, (0.1, 0.12), None)


@pytest.mark.parametrize("mapping, key", [
    ({"watchdog": 0.02}, "watchdog"),
    ({"watchdog_s": 0.0}, "watchdog_s"),
    ({"watchdog_s": float("nan")}, "watchdog_s"),
    ({"watchdog_s": 0.003}, "watchdog_s"),                        # under two samples: it would trip at every one
    ({"position_limit_m": [0.15, 0.2]}, "position_limit_m"),     # beyond half the 320 mm table
    ({"position_limit_m": 0.1}, "position_limit_m"),
    ({"max_output_v": 12.0}, "max_output_v"),
    ({"command_units": "A"}, "command_units"),
    ({"left_stop_margin_rad": math.radians(0.5)}, "left_stop_margin_rad"),   # must exceed the fall margin
    ({"params": None}, "params"),
    ({"heartbeat_timeout_s": -1}, "heartbeat_timeout_s"),
])
def test_bad_config_names_the_key(mapping, key):
    with pytest.raises(SafetyConfigError, match=f"'{key}'"):
        SafetyConfig.from_mapping(mapping, PARAMS)


# -- UNCONFIGURED -----------------------------------------------------------------

def test_unconfigured_until_the_first_valid_sample():
    sup = SafetySupervisor(CONFIG)
    assert sup.state is SafetyState.UNCONFIGURED and sup.dac_codes(0.0) == (0, 0)
    assert not sup.arm(0.0) and "no sample" in sup.last_refusal
    assert not sup.arm() and "no sample" in sup.last_refusal and sup.counters["bad_times"] == 0
    sup.on_sample(0.0, state8(theta=float("nan")))
    assert sup.state is SafetyState.UNCONFIGURED and sup.counters["bad_samples"] == 1
    sup.on_sample(0.002, state8())
    assert sup.state is SafetyState.DISARMED


# -- DISARMED -> ARMED --------------------------------------------------------------

def test_arming_starts_at_zero_output_until_the_first_command():
    sup = disarmed()
    sup.on_command(0.0, (5.0, 5.0))             # a command while disarmed must not be replayed on arming
    assert sup.dac_codes(0.0) == (0, 0)
    assert sup.arm(0.001) and sup.state is SafetyState.ARMED
    assert sup.dac_codes(0.001) == (0, 0)
    assert feed(sup, 0.002, (1.0, -1.0)) != (0, 0)


def test_commands_reach_the_dac_only_while_armed():
    sup = disarmed()
    assert feed(sup, 0.002, (1.0, 1.0)) == (0, 0)
    sup.arm()
    assert feed(sup, 0.004, (1.0, 1.0)) != (0, 0)
    sup.disarm()
    assert sup.state is SafetyState.DISARMED and feed(sup, 0.006, (1.0, 1.0)) == (0, 0)


def test_arming_is_allowed_at_rest_on_the_stop():
    assert armed(theta=STOP, phi=-STOP).state is SafetyState.ARMED
    assert armed(theta=STOP + 0.9 * CONFIG.over_stop_tolerance_rad).state is SafetyState.ARMED


@pytest.mark.parametrize("setup, refusal", [
    (lambda s: s.on_sample(0.0, state8(x=CONFIG.position_limit_m[0] * 1.01)), "soft limit"),
    (lambda s: s.on_sample(0.0, state8(y=-CONFIG.position_limit_m[1] * 1.01)), "soft limit"),
    (lambda s: s.on_sample(0.0, state8(phi=-(STOP + 1.1 * CONFIG.over_stop_tolerance_rad))), "beyond the stop"),
    (lambda s: s.on_card_fault(0.0, "encoder"), "card reports a fault"),
    (lambda s: s.on_heartbeat(0.0, card_ok=False), "card reports a fault"),
])
def test_arming_is_refused_when_the_rig_is_not_sound(setup, refusal):
    sup = disarmed()
    setup(sup)
    assert not sup.arm(0.0) and refusal in sup.last_refusal
    assert sup.state is SafetyState.DISARMED and sup.counters["arm_refusals"] == 1


def test_arming_is_refused_on_stale_samples_or_heartbeats():
    sup = disarmed()
    assert not sup.arm(CONFIG.sample_timeout_s * 1.5) and "samples" in sup.last_refusal
    sup.on_sample(1.0, state8())
    assert not sup.arm(1.0) and "heartbeat" in sup.last_refusal
    sup.on_heartbeat(1.0)
    assert sup.arm(1.0)


def test_a_card_without_heartbeat_can_be_configured():
    sup = SafetySupervisor(SafetyConfig.from_params(PARAMS, heartbeat_timeout_s=None))
    sup.on_sample(0.0, state8())
    assert sup.arm(0.0)
    assert feed(sup, 5 * DT, (1.0, 1.0)) != (0, 0)


def test_arm_while_armed_changes_nothing():
    sup = armed()
    before = feed(sup, DT, (2.0, 2.0), seq=1)
    assert sup.arm() and sup.dac_codes(DT) == before and sup.counters["arm_refusals"] == 0


# -- ARMED -> FAULT ---------------------------------------------------------------

def test_watchdog_zeroes_the_output_and_faults():
    sup = armed()
    assert feed(sup, DT, (1.0, 1.0)) != (0, 0)
    for n in range(1, 25):                              # samples keep coming, commands do not
        sup.on_sample(DT + n * DT, state8())
        assert sup.dac_codes(DT + n * DT) != (0, 0), n
    at_deadline = DT + CONFIG.watchdog_s               # the 25th sample: the next one would be past 50 ms
    sup.on_sample(at_deadline, state8())
    assert sup.dac_codes(at_deadline) == (0, 0) and sup.state is SafetyState.FAULT
    assert sup.counters["watchdog_trips"] == 1 and "no command" in sup.reason
    sup.on_command(at_deadline, (1.0, 1.0))
    assert sup.dac_codes(at_deadline) == (0, 0)                      # a late command does not re-arm


def test_watchdog_trips_at_the_last_sample_before_the_deadline():
    """The card latches a frame at its next tick: the zero must be decided at the last sample at or before
    the deadline, not at the first one after it (that zero would act a sample past the watchdog)."""
    sup = armed()
    command_t = DT + 0.0007                  # the answer to the sample at DT, 0.7 ms later
    sup.on_sample(DT, state8())
    sup.on_command(command_t, (1.0, 1.0))
    last_safe = DT + 24 * DT                 # the next sample (at DT + 50 ms) is before the deadline
    for n in range(1, 25):
        sup.on_sample(DT + n * DT, state8())
    assert sup.state is SafetyState.ARMED and sup.dac_codes(last_safe) != (0, 0)
    before_deadline = DT + 25 * DT           # 49.3 ms after the command: the next sample would be past 50 ms
    assert before_deadline < command_t + CONFIG.watchdog_s
    sup.on_sample(before_deadline, state8())
    assert sup.state is SafetyState.FAULT and sup.dac_codes(before_deadline) == (0, 0)
    assert sup.counters["watchdog_trips"] == 1 and "no command" in sup.reason


def test_between_samples_the_watchdog_trips_only_once_expired():
    """Commands, heartbeats and polls between samples do not look ahead: they are the back-stop for
    samples that stop coming, at the watchdog itself."""
    sup = armed()
    sup.on_sample(DT, state8())
    sup.on_command(DT, (1.0, 1.0))
    for n in range(1, 21):                   # then the samples stop, 10 ms before the sample timeout
        sup.on_sample(DT + n * DT, state8())
    sup.on_heartbeat(DT + CONFIG.watchdog_s - 1e-4)
    assert sup.dac_codes(DT + CONFIG.watchdog_s - 1e-4) != (0, 0) and sup.state is SafetyState.ARMED
    assert sup.dac_codes(DT + CONFIG.watchdog_s + 1e-4) == (0, 0)
    assert sup.state is SafetyState.FAULT and sup.counters["watchdog_trips"] == 1


def test_watchdog_period_is_configurable():
    sup = armed(SafetyConfig.from_params(PARAMS, watchdog_s=0.004))
    feed(sup, DT, (1.0, 1.0))
    sup.on_sample(DT + 0.005, state8())
    assert sup.state is SafetyState.FAULT and sup.counters["watchdog_trips"] == 1


@pytest.mark.parametrize("event, counter", [
    (lambda s, t: s.on_command(t, (0.0, 0.0)), "sample_timeouts"),          # commands flow, samples stopped
    (lambda s, t: s.on_sample(t, state8()) or s.on_command(t, (0.0, 0.0)), "heartbeat_losses"),
])
def test_missing_samples_or_heartbeats_fault(event, counter):
    sup = armed()
    timeout = CONFIG.sample_timeout_s if counter == "sample_timeouts" else CONFIG.heartbeat_timeout_s
    t = 0.0
    while t <= timeout + 2 * DT and sup.state is SafetyState.ARMED:
        t += DT
        event(sup, t)
        sup.dac_codes(t)
    assert sup.state is SafetyState.FAULT and sup.counters[counter] == 1
    assert t == pytest.approx(timeout, abs=1.5 * DT)


@pytest.mark.parametrize("event, counter", [
    (lambda s, t: s.on_can_error(t, "bus-off"), "can_errors"),
    (lambda s, t: s.on_card_fault(t, "0x8250"), "card_faults"),
    (lambda s, t: s.on_heartbeat(t, card_ok=False), "card_faults"),
    (lambda s, t: s.on_sample(t, state8(x=float("inf"))), "bad_samples"),
    (lambda s, t: s.on_sample(t, [0.0] * 7), "bad_samples"),
    (lambda s, t: s.on_sample(t, state8(x=CONFIG.position_limit_m[0] + 1e-4)), "limit_trips"),
    (lambda s, t: s.on_sample(t, state8(y=-CONFIG.position_limit_m[1] - 1e-4)), "limit_trips"),
    (lambda s, t: s.on_sample(t, state8(theta=STOP + CONFIG.over_stop_tolerance_rad + 1e-4)), "over_stop_trips"),
    (lambda s, t: s.dac_codes(float("nan")), "bad_times"),
])
def test_trips(event, counter):
    sup = armed()
    feed(sup, DT, (1.0, 1.0))
    event(sup, 2 * DT)
    assert sup.state is SafetyState.FAULT and sup.dac_codes(2 * DT) == (0, 0)
    assert sup.counters[counter] == 1 and sup.reason


def test_events_while_disarmed_are_counted_but_trip_nothing():
    sup = disarmed()
    sup.on_can_error(0.0)
    sup.on_sample(0.0, state8(x=1.0))
    assert sup.state is SafetyState.DISARMED and sup.counters["can_errors"] == 1 and sup.counters["limit_trips"] == 0


# -- the stop, swing-up and falls -------------------------------------------------------

def swing(sup, angles, axis="theta"):
    """Run a trajectory of one angle through the supervisor, commanding as it goes."""
    t = 0.0
    for k, angle in enumerate(angles, start=1):
        t = k * DT
        feed(sup, t, (1.0, 1.0), seq=k, **{axis: angle})
    return sup


def ramp(a, b, n=50):
    return [a + (b - a) * i / (n - 1) for i in range(n)]


def test_swing_up_from_the_stop_to_upright_is_fine():
    sup = swing(armed(theta=STOP), ramp(STOP, 0.0))
    assert sup.state is SafetyState.ARMED


def test_resting_or_rocking_on_the_stop_is_not_a_fall():
    near = STOP - 0.5 * (CONFIG.fall_margin_rad + CONFIG.left_stop_margin_rad)   # between the two thresholds
    sup = swing(armed(phi=-STOP), ramp(-STOP, -near) + ramp(-near, -STOP), axis="phi")
    assert sup.state is SafetyState.ARMED and sup.counters["fall_trips"] == 0


def test_falling_back_onto_the_stop_after_leaving_it_faults():
    down = STOP - 0.5 * CONFIG.fall_margin_rad
    sup = swing(armed(theta=STOP), ramp(STOP, 0.0) + ramp(0.0, down))
    assert sup.state is SafetyState.FAULT and sup.counters["fall_trips"] == 1 and "fell" in sup.reason


def test_falling_from_upright_at_arming_faults():
    sup = swing(armed(phi=0.0), ramp(0.0, -STOP), axis="phi")
    assert sup.state is SafetyState.FAULT and sup.counters["fall_trips"] == 1


def test_upright_at_arming_counts_as_off_the_stop():
    """Armed while balanced, the very next sample near the stop is already a fall."""
    sup = swing(armed(theta=0.0), [STOP - 0.5 * CONFIG.fall_margin_rad])
    assert sup.state is SafetyState.FAULT and sup.counters["fall_trips"] == 1


# -- commands -----------------------------------------------------------------------

def test_non_finite_commands_never_reach_the_dac():
    sup = armed()
    assert feed(sup, DT, (1.0, 1.0)) != (0, 0)
    for bad in ((float("nan"), 0.0), (0.0, float("inf")), (1.0,), ("a", 1.0), None):
        assert not sup.on_command(2 * DT, bad)
        assert sup.dac_codes(2 * DT) == (0, 0) and sup.state is SafetyState.ARMED
    assert sup.counters["rejected_commands"] == 5


def test_rejected_commands_do_not_feed_the_watchdog():
    sup = armed()
    t = 0.0
    while sup.state is SafetyState.ARMED and t < 1.0:
        t += DT
        sup.on_sample(t, state8())
        sup.on_command(t, (float("nan"), 0.0))
        sup.dac_codes(t)
    assert sup.counters["watchdog_trips"] == 1 and t == pytest.approx(CONFIG.watchdog_s, abs=1.5 * DT)


def test_stale_and_duplicate_sequence_numbers_are_rejected():
    sup = armed()
    assert sup.on_command(DT, (1.0, 1.0), seq=10)
    assert not sup.on_command(DT, (9.0, 9.0), seq=10) and not sup.on_command(DT, (9.0, 9.0), seq=3)
    assert sup.counters["stale_commands"] == 2 and sup.dac_codes(DT) == feed(armed(), DT, (1.0, 1.0))


def test_rearming_forgets_the_sequence_of_a_restarted_controller():
    sup = armed()
    sup.on_command(DT, (1.0, 1.0), seq=500)
    sup.disarm()
    sup.on_sample(2 * DT, state8())
    sup.on_heartbeat(2 * DT)
    assert sup.arm(2 * DT) and sup.on_command(3 * DT, (1.0, 1.0), seq=0)


def test_forces_convert_through_the_servo_gain_and_saturate():
    sup = armed()
    kx, ky = SERVO_GAINS
    full_v = PARAMS.hardware.dac_range_v
    assert feed(sup, DT, (kx * full_v, -ky * full_v)) == (FULL_SCALE, -FULL_SCALE)
    half = feed(sup, 2 * DT, (kx * full_v / 2, ky * full_v / 4))
    assert half[0] == pytest.approx(FULL_SCALE / 2, abs=1) and half[1] == pytest.approx(FULL_SCALE / 4, abs=1)
    assert sup.counters["saturated_commands"] == 0
    assert feed(sup, 3 * DT, (-1e6, 1e6)) == (-FULL_SCALE, FULL_SCALE)
    assert sup.counters["saturated_commands"] == 1


def test_volt_commands_and_an_output_cap():
    sup = armed(SafetyConfig.from_params(PARAMS, command_units="V", max_output_v=5.0))
    codes = feed(sup, DT, (2.5, -9.0))
    assert codes[0] == pytest.approx(FULL_SCALE / 4, abs=1) and codes[1] == pytest.approx(-FULL_SCALE / 2, abs=1)


# -- FAULT and ESTOP exits ----------------------------------------------------------------

def test_fault_is_left_only_by_an_explicit_arm_or_disarm():
    sup = armed()
    sup.on_can_error(DT)
    for k in range(2, 10):
        assert feed(sup, k * DT, (1.0, 1.0)) == (0, 0)
    assert sup.state is SafetyState.FAULT
    sup.on_heartbeat(10 * DT)
    assert sup.arm(10 * DT) and sup.state is SafetyState.ARMED
    sup.on_can_error(11 * DT)
    sup.disarm()
    assert sup.state is SafetyState.DISARMED


def test_arm_from_fault_is_refused_while_the_cause_persists():
    sup = armed()
    sup.on_sample(DT, state8(x=1.0))
    assert sup.state is SafetyState.FAULT
    assert not sup.arm(DT) and "soft limit" in sup.last_refusal and sup.state is SafetyState.FAULT
    assert "soft limit" in sup.reason


@pytest.mark.parametrize("make", [lambda: SafetySupervisor(CONFIG), disarmed, armed])
def test_estop_latches_from_any_state(make):
    sup = make()
    sup.on_command(DT, (1.0, 1.0))
    sup.estop()
    assert sup.state is SafetyState.ESTOP and sup.dac_codes(DT) == (0, 0)
    sup.disarm()
    assert not sup.arm(DT) and sup.state is SafetyState.ESTOP and "e-stop" in sup.last_refusal
    assert sup.counters["estops"] == 1


def test_estop_release_goes_to_disarmed_never_armed():
    sup = armed()
    sup.estop()
    sup.release_estop()
    assert sup.state is SafetyState.DISARMED and sup.dac_codes(0.0) == (0, 0)
    assert sup.arm(0.0)


def test_estop_release_without_any_sample_is_unconfigured():
    sup = SafetySupervisor(CONFIG)
    sup.estop()
    sup.release_estop()
    assert sup.state is SafetyState.UNCONFIGURED


def test_estop_from_fault():
    sup = armed()
    sup.on_can_error(DT)
    sup.estop()
    assert sup.state is SafetyState.ESTOP
    assert not sup.arm(DT)
