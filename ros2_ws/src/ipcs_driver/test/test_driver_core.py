"""The driver's ROS-free core (ipcs_driver.driver_core): frames in, frames out, safety by SafetySupervisor."""

import math

import can
import pytest

from ipcs_card import protocol
from ipcs_driver.driver_core import (
    AUTO_ARM_STEADY_SAMPLES,
    SILENT_CONTROLLER_MISSES,
    DriverCore,
    _nearest_with_low_byte,
)
from ipcs_driver.safety import SafetyConfig, SafetyState
from ipcs_model.actuator import force_to_code
from ipcs_model.estimation import StateEstimator
from ipcs_model.params import load_rig_params
from ipcs_model.sensors import resolutions

PARAMS = load_rig_params()
CONFIG = protocol.CardProtocolConfig(sync_id=None)
DT = PARAMS.sample_time_s
STOP_COUNTS = round(PARAMS.pendulum.stop_angle_deg / 360 * PARAMS.hardware.angle_counts_per_rev)
REST = (0, 0, STOP_COUNTS, 0)


class Rig:
    """The card's side of the bus, to feed a core and read back what it wrote."""

    def __init__(self, core, t0=100.0):
        self.core = core
        self.encoder = protocol.CardEncoder(CONFIG)
        self.decoder = protocol.CardDecoder(CONFIG)
        self.t = t0
        self.k = 0
        self.written = []
        self.sequence = 0

    def heartbeat(self, state=protocol.CardState.ENABLED):
        return self.core.on_frame(self.encoder.heartbeat_frame(state), self.t)

    def sample(self, counts=REST, status=0x01, dt=DT):
        """One sample: returns the published Sample and the frames written in answer."""
        self.t += dt
        out = []
        sample = None
        for frame in self.encoder.sample_frames(self.k, list(counts), status):
            s, written = self.core.on_frame(frame, self.t)
            sample = s or sample
            out += written
        self.k += 1
        self.written += out
        return sample, out

    def command(self, fx, fy, answers=None, delay=0.0005):
        """A controller command `delay` after the latest sample; it answers that sample unless told."""
        self.sequence += 1
        out = self.core.on_command((fx, fy), self.sequence, self.k - 1 if answers is None else answers,
                                   self.t + delay)
        self.written += out
        return out

    def decoded(self, written):
        return [self.decoder.decode(w.frame) for w in written]


def make_core(lockstep=False, **safety):
    return DriverCore(PARAMS, CONFIG, SafetyConfig.from_params(PARAMS, **safety), lockstep=lockstep)


def armed(lockstep=False, **safety):
    core = make_core(lockstep, **safety)
    rig = Rig(core)
    rig.heartbeat()
    rig.sample()
    assert core.arm(rig.t)
    return core, rig


def test_counts_become_exact_si_positions_and_filtered_rates():
    core = make_core()
    rig = Rig(core)
    per_count = resolutions(PARAMS)
    ramp = [(10 * k, -3 * k, STOP_COUNTS - k, 2 * k) for k in range(200)]
    estimator = StateEstimator(PARAMS)
    estimator.reset(ramp[0])
    samples = []
    for k, counts in enumerate(ramp):
        samples.append(rig.sample(counts)[0])
        if k:
            estimator.update(counts)
    last = samples[-1]
    assert last.counts == ramp[-1]
    assert last.state[:4] == tuple(c * r for c, r in zip(ramp[-1], per_count, strict=True))
    assert last.state[4:] == pytest.approx(tuple(estimator.state[4:]), abs=1e-12)
    slopes = (10 * per_count[0] / DT, -3 * per_count[1] / DT, -per_count[2] / DT, 2 * per_count[3] / DT)
    assert last.state[4:] == pytest.approx(slopes, rel=1e-6), "a ramp's rate is estimated without error"
    assert [s.index for s in samples[:3]] == [0, 1, 2]


def test_lost_samples_advance_the_index_and_the_filter_prediction():
    core = make_core()
    rig = Rig(core)
    for k in range(50):
        rig.sample((4 * k, 0, STOP_COUNTS, 0))
    rig.k += 3                                    # three samples lost on the bus
    sample, _ = rig.sample((4 * 53, 0, STOP_COUNTS, 0), dt=4 * DT)
    assert sample.index == 53
    assert sample.state[4] == pytest.approx(4 * resolutions(PARAMS)[0] / DT, rel=1e-6)


def test_real_time_keeps_the_card_fed_with_zero_while_not_armed():
    core = make_core()
    rig = Rig(core)
    rig.heartbeat()
    for _ in range(5):
        _, out = rig.sample()
        assert len(out) == 1 and (out[0].codes, out[0].output_enable) == ((0, 0), False)
    rig.command(3.0, 3.0)       # disarmed: taken, but the DAC stays at zero
    commands = [d for d in rig.decoded(rig.written) if isinstance(d, protocol.DacCommand)]
    assert all(d.dac_x == d.dac_y == 0 and d.flags == protocol.CommandFlags(0) for d in commands)
    assert core.safety_state is SafetyState.DISARMED


def test_armed_commands_go_out_at_once_saturated_and_non_finite_never_reach_the_dac():
    core, rig = armed()
    out = rig.command(1.0, -2.0)
    assert len(out) == 1 and out[0].output_enable
    assert out[0].codes == (force_to_code(PARAMS, "x", 1.0), force_to_code(PARAMS, "y", -2.0))
    _, keep = rig.sample()
    assert keep == [], "a command was written since the last sample: no keep-alive"
    out = rig.command(1e6, -1e6)
    assert out[0].codes == (32767, -32767), "saturated, symmetric: -32768 never goes out"
    out = rig.command(math.nan, 1.0)
    assert out[0].codes == (0, 0)
    out = rig.command(math.inf, 1.0)
    assert out[0].codes == (0, 0)
    assert core.supervisor.counters["rejected_commands"] == 2
    decoded = rig.decoded(rig.written)
    assert all(isinstance(d, protocol.DacCommand) for d in decoded), "every frame is one the card accepts"


def test_watchdog_deadline_and_the_zero_frame_of_the_trip():
    core, rig = armed(watchdog_s=0.05)
    rig.command(1.0, 1.0)
    t_command = rig.t + 0.0005
    assert core.next_deadline() == pytest.approx(min(t_command + 0.05, rig.t + core.supervisor.config.sample_timeout_s)
                                                 + 1e-6)
    for _ in range(24):                        # samples keep coming, commands do not
        rig.sample()
    assert core.next_deadline() == pytest.approx(t_command + 0.05 + 1e-6)
    assert core.poll(t_command + 0.0499) == [] and core.safety_state is SafetyState.ARMED
    out = core.poll(t_command + 0.0501)
    assert [(w.codes, w.output_enable) for w in out] == [((0, 0), False)]
    assert core.safety_state is SafetyState.FAULT and "no command" in core.supervisor.reason
    assert core.supervisor.counters["watchdog_trips"] == 1
    assert core.poll(t_command + 0.06) == [], "one zero frame per trip; the keep-alives carry on"
    _, out = rig.sample()
    assert out == [], "the zero frame fed the card for this sample"
    _, out = rig.sample()
    assert [(w.codes, w.output_enable) for w in out] == [((0, 0), False)]


def test_the_zero_frame_answers_the_last_sample_before_the_watchdog_deadline():
    """The card holds a frame from its next tick: the zero goes out in answer to the last sample at or before
    the deadline, so the card's output is 0 V from the first tick past the watchdog."""
    core, rig = armed(watchdog_s=0.05)
    rig.command(1.0, 1.0)
    t_command = rig.t + 0.0005
    for _ in range(24):
        _, out = rig.sample()
        assert core.safety_state is SafetyState.ARMED and all(w.output_enable for w in out)
    _, out = rig.sample()                       # 49.5 ms after the command; the next sample is past 50 ms
    assert rig.t < t_command + 0.05
    assert [(w.codes, w.output_enable) for w in out] == [((0, 0), False)]
    assert core.safety_state is SafetyState.FAULT and core.supervisor.counters["watchdog_trips"] == 1


def test_error_frames_fault_and_heartbeat_disabled_asks_for_enable_again():
    core, rig = armed()
    rig.command(1.0, 0.0)
    core.want_enabled = True
    _, out = core.on_frame(can.Message(is_error_frame=True), rig.t)
    assert core.safety_state is SafetyState.FAULT and "CAN error" in core.supervisor.reason
    assert [w.codes for w in out] == [(0, 0)]
    rig.heartbeat(protocol.CardState.DISABLED)
    enable = protocol.NmtRequest(protocol.NmtCommand.ENABLE, CONFIG.node_id)
    assert [rig.decoder.decode(f) for f in core.nmt_outbox] == [enable]


def test_a_card_fault_frame_faults_the_driver():
    core, rig = armed()
    core.on_frame(rig.encoder.fault_frame(int(protocol.FaultCode.COMMAND_TIMEOUT)), rig.t)
    assert core.safety_state is SafetyState.FAULT and core.counters["card_fault_frames"] == 1
    assert not core.arm(rig.t + 0.001), "no arming while the card reports a fault"
    rig.heartbeat(protocol.CardState.ENABLED)
    rig.sample()
    assert core.arm(rig.t)


def test_auto_arm_waits_for_the_card_enabled_a_steady_stream_and_a_controller():
    core = make_core()
    core.auto_arm = True
    rig = Rig(core)
    rig.heartbeat(protocol.CardState.DISABLED)
    for _ in range(60):
        rig.sample()
        rig.command(0.0, 0.0)
    assert core.safety_state is SafetyState.DISARMED, "card not enabled"
    rig.t += 0.1                               # the controller goes quiet
    rig.heartbeat(protocol.CardState.ENABLED)
    for _ in range(60):
        rig.sample()
    assert core.safety_state is SafetyState.DISARMED, "no controller talking"
    rig.command(0.0, 0.0)
    rig.sample(dt=0.05)                        # a stutter restarts the count of steady samples
    steady = 0
    while core.safety_state is not SafetyState.ARMED and steady < 60:
        rig.command(0.0, 0.0)
        rig.sample()
        steady += 1
    assert core.safety_state is SafetyState.ARMED and steady == AUTO_ARM_STEADY_SAMPLES
    core.supervisor.on_can_error(rig.t)
    for _ in range(60):
        rig.command(0.0, 0.0)
        rig.sample()
    assert core.safety_state is SafetyState.FAULT, "auto_arm arms once; re-arming is explicit"


def test_auto_arm_never_re_arms_a_driver_the_operator_armed_and_disarmed():
    core = make_core()
    core.auto_arm = True
    rig = Rig(core)
    rig.heartbeat(protocol.CardState.ENABLED)
    rig.sample()
    assert core.arm(rig.t), "the arm service, before auto_arm's count of steady samples"
    core.disarm()
    for _ in range(2 * AUTO_ARM_STEADY_SAMPLES):
        rig.command(0.0, 0.0)
        rig.sample()
    assert core.safety_state is SafetyState.DISARMED, "disarmed by the operator, it stays disarmed"


def test_lockstep_one_frame_per_sample_numbered_with_its_counter():
    core, rig = armed(lockstep=True)
    core.controller_present = True
    rig.written.clear()
    for k in range(1, 300):
        _, out = rig.sample()
        assert out == [], "waiting for the controller's answer"
        assert rig.command(0.5, 0.0, answers=k - 2) == [], "an answer to another sample is no answer"
        out = rig.command(0.5, 0.0, answers=k)
        assert len(out) == 1 and out[0].seq == k & 0xFF and out[0].answers == k
        assert rig.command(0.5, 0.0, answers=k) == [], "exactly one frame per sample"
    assert len(rig.written) == 299
    assert all(isinstance(d, protocol.DacCommand) and d.gap == 0 for d in rig.decoded(rig.written))


def test_lockstep_timeout_answers_with_the_held_output_and_a_silent_controller_is_not_waited_for():
    core, rig = armed(lockstep=True, watchdog_s=0.05)
    core.controller_present = True
    _, _ = rig.sample()
    rig.command(1.0, 0.0, answers=1)
    held = force_to_code(PARAMS, "x", 1.0)
    wall = rig.t
    for _ in range(SILENT_CONTROLLER_MISSES):
        _, out = rig.sample()
        assert out == [] and core.next_deadline() == pytest.approx(rig.t + core.controller_timeout_s)
        out = core.poll(rig.t + core.controller_timeout_s)
        assert len(out) == 1 and out[0].codes == (held, 0), "held: the watchdog counts sim time"
    assert core.counters["controller_misses"] == SILENT_CONTROLLER_MISSES
    _, out = rig.sample()
    assert len(out) == 1, "a silent controller is no longer waited for"
    assert rig.t > wall


def test_a_lost_command_in_lockstep_answers_its_sample_at_once_with_the_held_output():
    core, rig = armed(lockstep=True)
    core.controller_present = True
    _, _ = rig.sample()
    rig.command(1.0, 0.0, answers=1)
    _, _ = rig.sample()
    assert core.on_lost_command(answers=1, wall=rig.t) == [], "not the sample it waits for"
    out = core.on_lost_command(answers=2, wall=rig.t)
    assert len(out) == 1 and out[0].codes == (force_to_code(PARAMS, "x", 1.0), 0) and out[0].answers == 2
    assert core.next_deadline() is None and core.counters["controller_misses"] == 0
    assert rig.command(0.5, 0.0, answers=2) == [], "the sample is answered already"


def test_lockstep_watchdog_counts_samples_not_wall_time():
    core, rig = armed(lockstep=True, watchdog_s=0.05)
    rig.command(1.0, 0.0, answers=0)
    trips = []
    for k in range(1, 40):
        _, out = rig.sample(dt=1.0)               # a second of wall time per sample: irrelevant
        trips.append((k, core.safety_state))
        if core.safety_state is SafetyState.FAULT:
            break
    first_fault = next(k for k, state in trips if state is SafetyState.FAULT)
    assert first_fault == 25, "the 25th sample without a command: its zero is held from 50 ms of sim time on"
    assert out[0].codes == (0, 0)


def test_lockstep_index_follows_the_sim_clock_hint():
    core = make_core(lockstep=True)
    rig = Rig(core)
    rig.k = 1000 & 0xFF
    encoder = rig.encoder
    for frame in encoder.sample_frames(rig.k, list(REST), 1):
        sample, _ = core.on_frame(frame, 0.0, index_hint=1003)
    assert sample.index == 1000 and sample.time_s == pytest.approx(1000 * DT)
    assert _nearest_with_low_byte(1003, 1000 & 0xFF) == 1000
    assert _nearest_with_low_byte(5, 250) == -6
    assert _nearest_with_low_byte(200, 90) == 90 and _nearest_with_low_byte(250, 90) == 346
    assert all(_nearest_with_low_byte(h, c) & 0xFF == c and abs(_nearest_with_low_byte(h, c) - h) <= 128
               for h in range(0, 600, 7) for c in range(0, 256, 5))


def test_zero_frame_is_zero_whatever_the_supervisor_says():
    core, rig = armed()
    rig.command(2.0, 2.0)
    w = core.zero_frame(rig.t)
    assert (w.codes, w.output_enable) == ((0, 0), False)
    assert core.safety_state is SafetyState.ARMED


def test_controller_timeout_must_be_positive():
    with pytest.raises(ValueError, match="controller_timeout_s"):
        DriverCore(PARAMS, CONFIG, SafetyConfig.from_params(PARAMS), controller_timeout_s=0.0)
