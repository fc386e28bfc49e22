"""Faults end with the motors off (issue 7): the real processes, DDS on loopback, CAN through the hub.

Every check is made where the motors are: at the simulated card, from its DAC output
(/ipcs/rig/dac: every change of the card's output, stamped with the tick it takes effect) and,
where said, from the CAN frames themselves (a python-can client on the hub; the hub stamps each
frame when it receives it). Covered elsewhere, not repeated here: the watchdog with a test
process as controller and hand-made malformed frames (test_rig_driver.py), bad parameters given
with -p (test_rig_driver.py, test_controller_node.py), a recording interrupted by SIGINT
(test_recorder.py::test_sigint_mid_stream_closes_a_complete_mcap_bag), and no DDS packet off
loopback (tools/run_tests.sh captures the other interfaces during the whole test run).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from collections import Counter
from pathlib import Path

import can
import pytest
import yaml
from harness import Probe, codes_of, stamp_s
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from std_srvs.srv import Trigger

from ipcs_bringup.can_tap import CanTap
from ipcs_bringup.launcher import find_executable
from ipcs_bringup.stack import Stack
from ipcs_bringup.suite import LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S, NODES
from ipcs_card.protocol import CardProtocolConfig
from ipcs_common import names
from ipcs_control.controller_node import DIAGNOSTIC_NAME as CONTROLLER_STATUS
from ipcs_control.design import DEFAULT_CONFIG
from ipcs_driver.driver_node import DIAGNOSTIC_NAME as DRIVER_STATUS
from ipcs_model.actuator import force_to_code, volts_to_code
from ipcs_model.params import default_params_path, load_rig_params
from ipcs_msgs.msg import PendulumState
from ipcs_sim.rig_node import DIAGNOSTIC_NAME as RIG_STATUS

pytestmark = pytest.mark.integration

PAPER_YAML = default_params_path()
PARAMS = load_rig_params()
DT = PARAMS.sample_time_s
WATCHDOG_S = 0.05                 # the driver's default (driver.yaml)
PROTOCOL = CardProtocolConfig()   # the IDs of node 1, as both config files say
NEAR_UPRIGHT = [0.0, 0.0, math.radians(0.5), math.radians(-0.3), 0.0, 0.0, 0.0, 0.0]
HINF_EXIT_RAD = math.radians(DEFAULT_CONFIG["switching"]["hinf_exit_deg"])   # balanced = the H-inf region
# H-inf + Tustin, no disturbance observer: with the card's one-sample hold the DOB of the default "hybrid"
# strategy keeps both axes in a saturated limit cycle (docs/performance.md); these tests are about faults.
STRATEGY = "hinf_tustin"
TRIP_COUNTERS = ("watchdog_trips", "sample_timeouts", "heartbeat_losses", "card_faults", "can_errors",
                 "limit_trips", "over_stop_trips", "fall_trips", "bad_samples")


@pytest.fixture
def can_clients():
    clients = []

    def make(channel):
        clients.append(CanTap(channel))
        return clients[-1]

    yield make
    for c in clients:
        c.close()


def assert_no_trip(diag: dict[str, str], what: str) -> None:
    assert diag["state"] == "armed", f"{what}: the driver left ARMED: {diag.get('reason')}"
    tripped = {k: diag.get(k) for k in TRIP_COUNTERS if diag.get(k, "0") != "0"}
    assert not tripped, f"{what}: false trips {tripped}"


# ---------------------------------------------------------------------------------------------------- tests


WATCHDOG_SAMPLES = round(WATCHDOG_S / DT)
BALANCE_SAMPLES = 2000            # 4 s of simulated balancing before the fault


def start_balancing_lockstep(processes, p: Probe, driver: dict | None = None) -> Stack:
    """Hub, controller, rig (pendulum held near upright) and driver in lockstep: the rig steps once per driver
    cycle and the driver's supervisor counts simulated time (index x T), so a busy machine slows the run down
    but changes no sample of it. The driver enables the card once the controller follows it (its lockstep gate)
    and arms itself (auto_arm) once the controller talks; returns when the driver is ARMED."""
    stack = Stack(mode="lockstep", group=processes, hub_channel="faults")
    stack.start_hub()
    stack.start("controller", {"strategy": STRATEGY})
    p.wait_for(lambda: p.node.count_publishers(names.COMMAND) > 0, 60, "the controller", stack)
    stack.start("rig", {"initial_state": NEAR_UPRIGHT})
    stack.start("driver", {"auto_arm": True, **(driver or {})})
    # A hang guard, not a timing: the gate waits for the controller, then arming takes 50 samples.
    p.wait_for(p.armed, 60, "the driver to arm", stack)
    return stack


def wait_samples(p: Probe, count: int, stack: Stack | None, what: str, truth: bool = False) -> None:
    """Until `count` more driver states (and with `truth`, as many more true states of the rig) have arrived
    (a hang guard: lockstep runs at about real time). The two streams come on two subscriptions: on a busy
    machine the probe took the truth 69 samples behind the states (2026-12-17)."""
    with p.lock:
        first, first_truth = len(p.states), len(p.truth)
    p.wait_for(lambda: len(p.states) >= first + count and (not truth or len(p.truth) >= first_truth + count),
               30 + count * DT * 10, what, stack)


def test_a_killed_controller_leaves_0_v_at_the_card_from_the_first_tick_past_the_watchdog(processes, probe):
    """Lockstep: SIGKILL the controller node while it balances the pendulum; the card's DAC reads 0 V from the
    first tick past the 50 ms watchdog after the controller's last command, counted in samples. The answer to
    sample c acts from tick c + 1 = L; the watchdog's deadline is c T + 50 ms; the zero acts from tick
    L + 25. Until the kill the pendulum stays in the H-inf region with no trip; after it the output stays at
    0 V and the card's own watchdog never trips (the driver keeps answering every sample). How long the zero
    takes in real time is `make bench`'s (bench/loop_latency.py --soak), not a pass/fail here."""
    p = probe(truth=True, commands=True)
    stack = start_balancing_lockstep(processes, p)
    wait_samples(p, BALANCE_SAMPLES, stack, f"{BALANCE_SAMPLES} samples of balancing")
    assert_no_trip(p.fresh_diag(DRIVER_STATUS), "balancing before the kill")
    controller_diag = p.fresh_diag(CONTROLLER_STATUS)
    assert (controller_diag["law_x"], controller_diag["law_y"]) == ("hinf", "hinf"), controller_diag
    with p.lock:
        armed_from = next(i for i, s in enumerate(p.states) if s.driver_state == PendulumState.DRIVER_ARMED)
        window, truth = p.states[armed_from:], list(p.truth)
    assert all(s.driver_state == PendulumState.DRIVER_ARMED for s in window)
    assert max(max(abs(m.theta), abs(m.phi)) for m in truth) < HINF_EXIT_RAD, "balanced before the kill"

    os.kill(stack.children["controller"].process.pid, signal.SIGKILL)
    with p.lock:
        killed_after = p.states[-1].sample_counter

    def zeroed() -> bool:
        with p.lock:
            return any(codes_of(m) == (0, 0) and m.state_sample_counter > killed_after for m in p.rig_dac)

    # A hang guard: the driver waits 0.2 s of wall time for each of the first five unanswered samples.
    p.wait_for(zeroed, 60, "0 V at the card after the kill")      # (the stack's check would see the kill)
    wait_samples(p, 50, None, "samples after the zero")
    # The sample whose answer was the last command the driver took, by its watchdog clock (lockstep: index x T).
    taken = round(float(p.fresh_diag(DRIVER_STATUS)["last_command_t_s"]) / DT)
    with p.lock:
        changes = sorted(p.rig_dac, key=lambda m: m.state_sample_counter)
        last_command = max(c for c, _fx, _fy in p.commands)
    zero_at = next(i for i, m in enumerate(changes)
                   if codes_of(m) == (0, 0) and m.state_sample_counter > killed_after)
    zero, last_live = changes[zero_at], changes[zero_at - 1]
    silent_from = last_live.state_sample_counter
    print(f"killed after sample {killed_after}; the controller's last command answers sample {last_command}, "
          f"the card's last live change at tick {silent_from}; the driver's last command answers {taken}; "
          f"0 V from tick {zero.state_sample_counter} (watchdog {WATCHDOG_SAMPLES} samples)")
    # The last output at the card comes from the controller's last command, or from the one before when the
    # SIGKILL cut the last one off on its way to the driver (with one core busy the test's subscription got a
    # command, answering sample 2296, that the driver never took: its last live change was at tick 2296).
    # Its output acts from tick taken + 1. The card's last change can be earlier: a command whose codes repeat
    # the one before changes nothing (busy run 37, 2026-12-18: the last change at tick 2438, the zero at 2464).
    assert taken in (last_command - 1, last_command, last_command + 1), (taken, last_command)
    assert codes_of(last_live) != (0, 0) and silent_from <= taken + 1, \
        "the last output at the card comes from the driver's last command, or from one whose codes it repeats"
    assert zero.state_sample_counter == taken + 1 + WATCHDOG_SAMPLES, \
        "0 V from the first tick past the watchdog after the last command taken, not a tick later or earlier"
    assert all(codes_of(m) == (0, 0) for m in changes[zero_at:]), "and the output stays at 0 V"
    diag = p.fresh_diag(DRIVER_STATUS)
    assert diag["state"] == "fault" and "no command" in diag["reason"] and diag["watchdog_trips"] == "1", diag
    rig = p.fresh_diag(RIG_STATUS)
    assert (rig["dac_code_x"], rig["dac_code_y"], rig["card_watchdog_trips"]) == ("0", "0", "0"), rig


DROP_SAMPLES = 5000               # 10 s of simulated balancing
# In lockstep a dropped command leaves the driver waiting for the controller's answer until this wall-time
# timeout, then it answers the sample with the held command (what the card does with a lost frame in real
# time); 20 ms keeps the 250 drops at 5 s of waiting.
# A dropped command's sample is answered at once (DriverCore.on_lost_command): the timeout is only for a
# late controller. At 0.02 s a busy core made the controller miss 25 samples in a row (fresh clone, load 4):
# the watchdog tripped.
DROP_TIMEOUT_S = 2.0


def test_five_percent_of_commands_dropped_the_pendulum_stays_balanced(processes, probe):
    """Lockstep: the driver drops 5 % of the controller's commands at random (fault injection, seeded); each
    dropped sample gets the held command. The H-inf law keeps the pendulum in its region, with no trip."""
    p = probe(truth=True)
    stack = start_balancing_lockstep(processes, p, driver={"fault_injection.drop_command_fraction": 0.05,
                                                           "fault_injection.seed": 7,
                                                           "lockstep_controller_timeout_s": DROP_TIMEOUT_S})
    before = p.fresh_diag(DRIVER_STATUS)
    with p.lock:
        first_state, first_truth = len(p.states), len(p.truth)
    wait_samples(p, DROP_SAMPLES, stack, f"{DROP_SAMPLES} samples with dropped commands", truth=True)
    after = p.fresh_diag(DRIVER_STATUS)
    controller = p.fresh_diag(CONTROLLER_STATUS)
    with p.lock:
        states, truth = p.states[first_state:], p.truth[first_truth:]
    dropped = int(after["fault_injection.dropped_commands"]) - int(before["fault_injection.dropped_commands"])
    taken = int(after["commands"]) - int(before["commands"])
    total = dropped + taken
    share = dropped / total
    sigma = math.sqrt(total * 0.05 * 0.95)
    worst = max(max(abs(m.theta), abs(m.phi)) for m in truth)
    print(f"dropped {dropped} of {total} commands ({100 * share:.1f} %); largest angle "
          f"{math.degrees(worst):.2f} deg over {len(truth)} samples")
    assert total > 4000 and abs(dropped - 0.05 * total) <= 4 * sigma, "the injection drops 5 % (binomial, 4 sigma)"
    assert_no_trip(after, "with dropped commands")
    assert len(states) >= DROP_SAMPLES and all(s.driver_state == PendulumState.DRIVER_ARMED for s in states)
    assert len(truth) >= DROP_SAMPLES and worst < HINF_EXIT_RAD, "the pendulum stays in the H-inf region"
    assert (controller["law_x"], controller["law_y"]) == ("hinf", "hinf"), controller


# -- fuzzed frames: what each decoder must make of them
# (ros2_ws/src/ipcs_card/docs/card_protocol.md, "Checks and rejection reasons")

PC_IDS = {PROTOCOL.sample_xy_id: 8, PROTOCOL.sample_angles_id: 8, PROTOCOL.heartbeat_id: 1, PROTOCOL.fault_id: 8}
CARD_IDS = {PROTOCOL.command_id: 6, PROTOCOL.nmt_id: 2}
USED_IDS = set(PC_IDS) | set(CARD_IDS) | {0x080}
CARD_STATES = {0x00, 0x04, 0x05, 0x06, 0x07}
NMT_COMMANDS = {0x01, 0x02, 0x03, 0x81}
FD_LENGTHS = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64]


def _frame(can_id, data=b"", pc="", card="", **flags):
    return (can.Message(arbitration_id=can_id, data=data, is_extended_id=flags.pop("extended", False), **flags),
            pc, card)


@st.composite
def malformed_frame(draw):
    """A frame neither the driver nor the card may use, with the reason each must give."""
    kind = draw(st.sampled_from(["extended", "remote", "fd", "unknown_id", "pc_dlc", "card_dlc", "heartbeat_state",
                                 "sample_status", "nmt_command", "nmt_node", "command_flags", "command_code"]))
    data8 = st.binary(min_size=8, max_size=8)
    if kind == "extended":
        return _frame(draw(st.integers(0, 0x1FFFFFFF)), draw(st.binary(max_size=8)), "bad_frame_type",
                      "bad_frame_type", extended=True)
    if kind == "remote":
        return (can.Message(arbitration_id=draw(st.integers(0, 0x7FF)), is_remote_frame=True,
                            dlc=draw(st.integers(0, 8)), is_extended_id=False), "bad_frame_type", "bad_frame_type")
    if kind == "fd":
        size = draw(st.sampled_from(FD_LENGTHS))
        return _frame(draw(st.integers(0, 0x7FF)), draw(st.binary(min_size=size, max_size=size)), "bad_frame_type",
                      "bad_frame_type", is_fd=True)
    if kind == "unknown_id":
        can_id = draw(st.integers(0, 0x7FF).filter(lambda i: i not in USED_IDS))
        return _frame(can_id, draw(st.binary(max_size=8)), "unknown_id", "unknown_id")
    if kind == "pc_dlc":
        can_id = draw(st.sampled_from(sorted(PC_IDS)))
        data = draw(st.binary(max_size=8).filter(lambda d, n=PC_IDS[can_id]: len(d) != n))
        return _frame(can_id, data, "wrong_dlc", "unknown_id")
    if kind == "card_dlc":
        can_id = draw(st.sampled_from(sorted(CARD_IDS)))
        data = draw(st.binary(max_size=8).filter(lambda d, n=CARD_IDS[can_id]: len(d) != n))
        return _frame(can_id, data, "unknown_id", "wrong_dlc")
    if kind == "heartbeat_state":
        state = draw(st.integers(0, 255).filter(lambda s: s not in CARD_STATES))
        return _frame(PROTOCOL.heartbeat_id, bytes([state]), "bad_value", "unknown_id")
    if kind == "sample_status":
        can_id = draw(st.sampled_from([PROTOCOL.sample_xy_id, PROTOCOL.sample_angles_id]))
        status = draw(st.integers(0, 255).filter(lambda s: s & 0xC0))        # reserved bits 6-7
        return _frame(can_id, draw(data8)[:7] + bytes([status]), "bad_value", "unknown_id")
    if kind == "nmt_command":
        command = draw(st.integers(0, 255).filter(lambda c: c not in NMT_COMMANDS))
        return _frame(PROTOCOL.nmt_id, bytes([command, draw(st.integers(0, 255))]), "unknown_id", "bad_value")
    if kind == "nmt_node":
        node = draw(st.integers(2, 255))
        return _frame(PROTOCOL.nmt_id, bytes([draw(st.sampled_from(sorted(NMT_COMMANDS))), node]), "unknown_id",
                      "wrong_node")
    if kind == "command_flags":
        flags = draw(st.integers(2, 255).filter(lambda f: f & 0xFE))
        return _frame(PROTOCOL.command_id, draw(st.binary(min_size=5, max_size=5)) + bytes([flags]), "unknown_id",
                      "bad_value")
    # command_code: -32768 on one axis (the DAC's codes are symmetric, +-32767)
    code = (-32768).to_bytes(2, "little", signed=True)
    other = draw(st.integers(-32767, 32767)).to_bytes(2, "little", signed=True)
    data = (code + other) if draw(st.booleans()) else (other + code)
    return _frame(PROTOCOL.command_id, data + bytes([draw(st.integers(0, 255)), draw(st.sampled_from([0, 1]))]),
                  "unknown_id", "bad_value")


def malformed_frames(count: int, batch: int = 50) -> list:
    """`count` frames drawn with hypothesis, in batches of distinct frames (its first example is the simplest)."""
    drawn = []

    @settings(max_examples=count // batch, phases=[Phase.generate], database=None, deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(st.lists(malformed_frame(), min_size=batch, max_size=batch,
                    unique_by=lambda f: (f[0].arbitration_id, f[0].is_extended_id, f[0].is_remote_frame,
                                         f[0].is_fd, f[0].dlc, bytes(f[0].data))))
    def collect(frames):
        drawn.extend(frames)

    collect()
    return drawn[:count]


def test_a_thousand_fuzzed_frames_are_rejected_counted_and_survived(processes, probe, can_clients):
    frames = malformed_frames(1000)
    assert len(frames) == 1000
    p = probe(answer=lambda m: (0.0, 0.0))
    # Frames are under test, not timing: in lockstep the rig waits for every answer (a stall of a busy
    # machine is waited for), and the intruder's frames come between the samples, however fast they run.
    stack = Stack(mode="lockstep", group=processes, hub_channel="faults")
    stack.start_hub()
    stack.start("rig")
    stack.start("driver", {"auto_arm": True, "lockstep_controller_timeout_s": LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S})
    p.wait_for(p.armed, 30, "the driver to arm", stack)
    driver_before, rig_before = p.fresh_diag(DRIVER_STATUS), p.fresh_diag(RIG_STATUS)
    intruder = can_clients(stack.channel)
    with p.lock:
        counter_before = p.states[-1].sample_counter
    for i, (msg, _pc, _card) in enumerate(frames):
        intruder.bus.send(msg)
        if i % 20 == 19:
            time.sleep(0.01)
    wait_samples(p, 600, stack, "600 samples after the fuzzing")
    driver_after, rig_after = p.fresh_diag(DRIVER_STATUS), p.fresh_diag(RIG_STATUS)
    stack.check_alive()

    def delta(after, before, key):
        return int(after.get(key, 0)) - int(before.get(key, 0))

    pc_reasons, card_reasons = Counter(f[1] for f in frames), Counter(f[2] for f in frames)
    print(f"{len(frames)} fuzzed frames; driver's reasons {dict(pc_reasons)}; card's {dict(card_reasons)}")
    assert delta(driver_after, driver_before, "rejected_frames") == 1000
    assert {r: delta(driver_after, driver_before, f"rejected.{r}") for r in pc_reasons} == dict(pc_reasons)
    assert delta(rig_after, rig_before, "rejected_frames") == 1000, "the card rejects them too"
    assert {r: delta(rig_after, rig_before, f"rejected.{r}") for r in card_reasons} == dict(card_reasons)
    assert delta(driver_after, driver_before, "accepted_frames") > 500, "the card's own frames still decode"
    assert_no_trip(driver_after, "during the fuzzing")
    assert rig_after["card_state"] == "ENABLED"
    with p.lock:
        counters = [s.sample_counter for s in p.states if s.sample_counter > counter_before]
    assert len(counters) > 500 and counters == sorted(counters)


PHASE_SAMPLES = 150               # 0.3 s of simulated time per phase


def test_nan_inf_and_huge_commands_never_reach_the_dac(processes, probe):
    """Lockstep: a test controller sends NaN, Inf and 1e9 N between sane commands, one phase of 150 samples
    each; the card shows the clip for the huge ones and 0 V for any command with a non-finite value (refused
    whole), from the tick after the phase's first sample (the answer to sample k acts from tick k + 1) to
    its last, and the driver stays ARMED (0 V is the refusal, not a fault)."""
    limit_v = 0.2                       # the driver's clip; below the breakaway force on both axes
    saturated = volts_to_code(PARAMS, limit_v)
    nan, inf = math.nan, math.inf
    phases = [("sane", (0.2, 1.0)), ("nan", (nan, nan)), ("sane", (0.2, 1.0)), ("inf", (inf, -inf)),
              ("sane", (-0.2, -1.0)), ("nan_x", (nan, 1.0)), ("sane", (0.2, 1.0)), ("inf_y", (0.2, inf)),
              ("sane", (0.2, 1.0)), ("huge", (1e9, -1e9)), ("sane", (-0.2, -1.0)), ("huge", (-1e9, 1e9)),
              ("sane", (0.2, 1.0))]
    first_phase_at = {"counter": None}  # the sample the first phase answers, set once the driver is armed

    def answer(m):
        start = first_phase_at["counter"]
        if start is None or m.sample_counter < start:
            return (0.0, 0.0)
        index = min((m.sample_counter - start) // PHASE_SAMPLES, len(phases) - 1)
        return phases[index][1]

    p = probe(answer=answer)
    stack = Stack(mode="lockstep", group=processes, hub_channel="faults")
    stack.start_hub()
    stack.start("rig")                  # at rest on the 18 deg stop; the clipped forces cannot move it
    stack.start("driver", {"auto_arm": True, "safety.max_output_v": limit_v, "safety.watchdog_s": 0.5,
                           "lockstep_controller_timeout_s": LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S})
    p.wait_for(p.armed, 60, "the driver to arm", stack)
    before = p.fresh_diag(DRIVER_STATUS)
    with p.lock:
        start = p.states[-1].sample_counter + 20
        first_phase_at["counter"] = start
        first = len(p.states)
    end = start + len(phases) * PHASE_SAMPLES
    p.wait_for(lambda: p.states[-1].sample_counter >= end + 10, 60 + len(phases) * PHASE_SAMPLES * DT * 10,
               "every phase", stack)
    after = p.fresh_diag(DRIVER_STATUS)
    with p.lock:
        changes = sorted(p.rig_dac, key=lambda m: m.state_sample_counter)
        states = [s for s in p.states[first:] if s.sample_counter <= end]

    def held_at(tick):
        held = [m for m in changes if m.state_sample_counter <= tick]
        return codes_of(held[-1]) if held else None

    assert all(max(abs(c) for c in codes_of(m)) <= saturated for m in changes), "no code beyond the clip"
    for index, (name, forces) in enumerate(phases):
        if name == "sane":
            expected = (force_to_code(PARAMS, "x", forces[0]), force_to_code(PARAMS, "y", forces[1]))
        elif name == "huge":
            expected = tuple(int(math.copysign(saturated, f)) for f in forces)
        else:
            expected = (0, 0)          # a command with any non-finite value is refused whole
        first_tick = start + index * PHASE_SAMPLES + 1
        last_tick = first_tick + PHASE_SAMPLES - 1
        inside = [codes_of(m) for m in changes if first_tick <= m.state_sample_counter <= last_tick]
        assert held_at(first_tick) == expected, (name, forces, held_at(first_tick))
        assert all(c == expected for c in inside), (name, inside)
    refused = int(after["rejected_commands"]) - int(before["rejected_commands"])
    assert refused == 4 * PHASE_SAMPLES, "the driver refused every NaN and Inf command (4 phases)"
    assert int(after["saturated_commands"]) > int(before["saturated_commands"])
    assert states and all(s.driver_state == PendulumState.DRIVER_ARMED for s in states), \
        "0 V was the refusal, not a fault"
    assert_no_trip(after, "bad commands")


def test_losing_the_bus_faults_and_the_dac_stays_at_0_v_until_re_armed(processes, probe, tmp_path):
    """Kill the CAN hub: the card goes to 0 V, the driver to FAULT. A new hub on the same port (and the card,
    which had lost its bus, restarted): reconnected, the DAC stays at 0 V while commands flow, until arm."""
    p, stack, _, output_at_card = live_output_stack(processes, probe, auto_arm=True)
    hub = stack.children["can_hub"]
    try:
        p.wait_for(lambda: output_at_card() or card_tripped(p.latest_diag(RIG_STATUS)), 30,
                   "the commanded output at the card", stack)
    except AssertionError as exc:
        driver = p.latest_diag(DRIVER_STATUS)
        raise AssertionError(f"{exc}; the driver: {driver.get('state')} ({driver.get('reason')}; arm refused: "
                             f"{driver.get('last_arm_refusal')}), card "
                             f"{driver.get('card_state')}, {len(p.states)} states seen") from None
    if not output_at_card():
        # Busy runs 12 (2026-12-17) and 26 (2026-12-18): the card's watchdog tripped in a stall before auto_arm
        # (the driver disarmed, the card in FAULT). Arming resets it (the test below).
        print("the card's watchdog tripped before the output came (a real-time stall); arming resets it")
        reply = p.call(Trigger, names.ARM)
        assert reply.success, reply.message
        p.wait_for(output_at_card, 5, "the commanded output at the card after arming", stack)

    trips_before = int(p.fresh_diag(RIG_STATUS)["card_watchdog_trips"])
    lost_at = time.time()
    hub.process.kill()
    hub.process.wait(5)
    # A hang guard: how long the zero takes in real time is make bench's figure (bench/safety_latency.py,
    # bus_lost: target 59 ms); under a busy core it came 89.7 ms after the kill here (2026-12-17).
    p.wait_for(lambda: codes_of(p.rig_dac[-1]) == (0, 0), 3, "0 V at the card")
    off_after = stamp_s(p.rig_dac[-1]) - lost_at
    print(f"bus lost: 0 V at the card {off_after * 1e3:.1f} ms after the hub died (the card's own watchdog)")
    rig = p.wait_for(lambda: (d := p.fresh_diag(RIG_STATUS)) and int(d["card_watchdog_trips"]) > trips_before and d,
                     12, "the card's watchdog trip in the rig's diagnostics")
    assert int(rig["card_watchdog_trips"]) == trips_before + 1, "the card's own watchdog zeroed it, once"
    assert rig["card_state"] == "FAULT", rig
    diag = p.wait_for(lambda: (d := p.latest_diag(DRIVER_STATUS)).get("state") == "fault" and d, 12,
                      "the driver in FAULT")
    assert int(diag["can_errors"]) >= 1, diag

    del stack.children["can_hub"], stack.children["rig"]
    stack.group.stop(next(c for c in stack.group.children if c.name == "rig"))
    stack.start_hub()                   # the same port
    with p.lock:
        p.rig_dac.clear()
    stack.start("rig", label="rig_restarted")
    for transition in (4, 2, 1, 3):     # deactivate, cleanup (closes the dead bus), configure, activate
        assert p.change_driver_state(transition), f"transition {transition}"
    with p.lock:
        p.diagnostics.pop(RIG_STATUS, None)
    try:
        rig = p.wait_for(lambda: (d := p.latest_diag(RIG_STATUS)) and card_was_enabled(d) and d, 20,
                         "the driver to enable the new card", stack)
    except AssertionError as exc:
        raise AssertionError(f"{exc}; {restart_report(p, stack)}") from None
    if rig["card_state"] == "FAULT":
        print("the new card was enabled, then its command watchdog tripped (a real-time stall of >= 50 ms: "
              "docs/performance.md); arming resets it")
    reconnected = len(p.states)
    applied_before = int(p.fresh_diag(RIG_STATUS)["dac_frames_applied"])
    time.sleep(1.5)                     # commands keep coming all along
    with p.lock:
        changes, states = list(p.rig_dac), p.states[reconnected:]
    rig = p.fresh_diag(RIG_STATUS)
    assert len(states) > 500, "samples flow again"
    assert int(rig["dac_frames_applied"]) - applied_before > 500, "the driver answers the new card's samples"
    assert all(s.driver_state != PendulumState.DRIVER_ARMED for s in states), "not armed by itself"
    assert all(codes_of(m) == (0, 0) for m in changes), "0 V until re-armed"
    assert rig["dac_code_x"] == "0"

    assert p.call(Trigger, names.ARM).success
    p.wait_for(output_at_card, 3, "the output after arming", stack)


def live_output_stack(processes, probe, auto_arm: bool):
    """Hub, rig and real-time driver, with a probe that answers every sample with forces below the breakaway
    (the DAC is live, nothing moves). Returns the probe, the stack, the driver's child and output_at_card()."""
    forces = (0.4, 2.0)
    code = (force_to_code(PARAMS, "x", forces[0]), force_to_code(PARAMS, "y", forces[1]))
    p = probe(answer=lambda m: forces)
    stack = Stack(group=processes, hub_channel="faults")
    stack.start_hub()
    stack.start("rig")
    # The driver's own command watchdog is not under test: at 50 ms it tripped 1.7 s after arming in a fresh clone
    # at load 4.5 (the probe's commands late), and the output never reached the card.
    driver = stack.start("driver", {"auto_arm": auto_arm, "safety.sample_timeout_s": 0.5, "safety.watchdog_s": 0.5})

    def output_at_card() -> bool:
        """The card's DAC holds the probe's forces."""
        return bool(p.rig_dac) and codes_of(p.rig_dac[-1]) == code

    return p, stack, driver, output_at_card


def card_tripped(rig: dict[str, str]) -> bool:
    """The card is in FAULT from its command watchdog (25 samples without a command frame)."""
    return rig.get("card_state") == "FAULT" and int(rig.get("card_watchdog_trips", 0)) >= 1


def card_was_enabled(rig: dict[str, str]) -> bool:
    """The card is ENABLED, or was: its command watchdog runs only while ENABLED (card_emulator), so a FAULT
    with a watchdog trip means it was enabled and then went 25 samples without a command."""
    return rig.get("card_state") == "ENABLED" or card_tripped(rig)


def restart_report(p, stack) -> str:
    """What the driver, the restarted rig and the new hub say, for a failed wait after the bus came back."""
    children = {c.name: c for c in stack.group.children}
    return (f"the driver's diagnostics: {p.latest_diag(DRIVER_STATUS) or 'none seen'}; the restarted rig's "
            f"diagnostics: {p.latest_diag(RIG_STATUS) or 'none seen'}; "
            f"nodes the probe sees: {sorted(p.node.get_node_names())}; "
            f"the restarted rig's log:\n{stack.group.log_tail(children['rig_restarted'], 12)}\n"
            f"the driver's log:\n{stack.group.log_tail(children['driver'], 25)}\n"
            f"the new hub's log:\n{stack.group.log_tail(stack.children['can_hub'], 20)}")


DRIVER_STALL_S = 0.3                    # SIGSTOP: six times the card's 25-sample command watchdog


def test_arming_resets_a_card_whose_watchdog_tripped_while_disarmed(processes, probe):
    """The card's command watchdog runs while it is ENABLED, armed or not. A driver that stalls for 25 samples
    (here SIGSTOP) leaves the card in FAULT with 0 V, and nothing re-arms. Arming resets the card, enables it
    and the commanded output reaches it. (A real-time stall of 50 ms does the same after the bus came back:
    test_losing_the_bus_...)"""
    p, stack, driver, output_at_card = live_output_stack(processes, probe, auto_arm=False)
    p.wait_for(lambda: p.latest_diag(RIG_STATUS).get("card_state") == "ENABLED", 20, "the driver to enable the card",
               stack)
    trips_before = int(p.fresh_diag(RIG_STATUS)["card_watchdog_trips"])
    driver.process.send_signal(signal.SIGSTOP)
    try:
        time.sleep(DRIVER_STALL_S)
    finally:
        driver.process.send_signal(signal.SIGCONT)
    rig = p.wait_for(lambda: (d := p.fresh_diag(RIG_STATUS)) and d["card_state"] == "FAULT" and d, 12,
                     "the card in FAULT after the stall", stack)
    assert int(rig["card_watchdog_trips"]) == trips_before + 1, rig
    p.wait_for(lambda: p.fresh_diag(DRIVER_STATUS).get("card_state") == "FAULT", 12, "the driver to hear the FAULT",
               stack)
    with p.lock:
        outputs = list(p.rig_dac)
    assert all(codes_of(m) == (0, 0) for m in outputs), "0 V all along: the driver was disarmed"
    assert not p.armed()

    reply = p.call(Trigger, names.ARM)
    assert reply.success, reply.message
    p.wait_for(output_at_card, 5, "the output after arming", stack)
    assert p.fresh_diag(RIG_STATUS)["card_state"] == "ENABLED"


STRAY_RIG_WAIT_S = 5.0
STRAY_DRIVER_WAIT_S = 2.0


def test_one_stray_sample_frame_costs_one_sample_not_all(processes, probe, can_clients):
    """One extra, well-formed angles half on the bus (a glitch, a second card, a replayed frame): the driver
    loses at most a sample or two and decodes every sample after it (card_protocol.md: a bad frame costs
    one frame, not every frame after it)."""
    p = probe(answer=lambda m: (0.0, 0.0))
    # Lockstep: what is tested is the decoding, not this shared machine's real-time timing. A sample the driver
    # loses is never answered, and the rig waits its whole lockstep_timeout_s for it before it goes on: with the
    # suite's 30 s that outlasted this test's 15 s (a quiet fresh clone, 2026-12-18). Here the rig waits 5 s, the
    # driver 2 s for the probe (the rig's wait must outlast the driver's: ipcs_bringup.suite).
    stack = Stack(mode="lockstep", group=processes, hub_channel="faults")
    stack.start_hub()
    stack.start("rig", {"lockstep_timeout_s": STRAY_RIG_WAIT_S})
    stack.start("driver", {"auto_arm": True, "lockstep_controller_timeout_s": STRAY_DRIVER_WAIT_S})
    p.wait_for(p.armed, 30, "the driver to arm", stack)
    before = p.fresh_diag(DRIVER_STATUS)
    intruder = can_clients(stack.channel)
    with p.lock:
        counter = p.states[-1].sample_counter
        seen = len(p.states)
    stray = bytes(6) + bytes([(counter + 100) & 0xFF, 0x01])       # counts 0, a far counter, status ENABLED
    intruder.bus.send(can.Message(arbitration_id=PROTOCOL.sample_angles_id, data=stray, is_extended_id=False))
    # A stalled decoder never gets here; a machine that is merely slow gets there later.
    p.wait_for(lambda: len(p.states) - seen > 500, 15, "500 samples after the stray frame", stack)
    after = p.fresh_diag(DRIVER_STATUS)
    with p.lock:
        new = p.states[seen:]
    lost = int(after["lost_samples"]) - int(before["lost_samples"])
    rejected = int(after["rejected_frames"]) - int(before["rejected_frames"])
    print(f"one stray frame: {len(new)} samples in the next second, {rejected} frames rejected, {lost} lost")
    rejections = {k: v for k, v in after.items() if k.startswith("rejected")}
    assert len(new) > 400, f"the driver stopped decoding samples ({rejections})"
    assert rejected <= 3 and after["state"] == "armed", after


# -- bad parameters: one clear line, a non-zero exit, no traceback

BAD_YAML = "/**:\n  ros__parameters:\n    mode: [realtime\n"


def _rig_file_with(tmp_path: Path, name: str, key_path: tuple[str, ...], value) -> Path:
    data = yaml.safe_load(PAPER_YAML.read_text())
    node = data
    for key in key_path[:-1]:
        node = node[key]
    node[key_path[-1]] = value
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def bad_parameter_cases(tmp_path: Path) -> list[tuple[str, list[str], str, list[str]]]:
    """(case, command, program's error prefix, texts the error line must name)."""
    bad_params = tmp_path / "params_not_yaml.yaml"
    bad_params.write_text(BAD_YAML)
    bad_rig = tmp_path / "rig_not_yaml.yaml"
    bad_rig.write_text("hardware: {sample_rate_hz: [500\n")
    negative = _rig_file_with(tmp_path, "rig_negative_mass.yaml", ("pendulum", "head_mass_kg"), -0.25)
    cases = []
    for node, program in (("rig", "rig"), ("driver", "driver"), ("controller", "controller")):
        exe = find_executable(*NODES[node])
        if node != "controller":       # the controller's own test covers its parameter file
            cases.append((f"{node}: parameter file not YAML", [exe, "--ros-args", "--params-file", str(bad_params)],
                          f"{program}: error: ", [bad_params.name, "YAML"]))
        cases.append((f"{node}: rig file not YAML", [exe, "--ros-args", "-p", f"rig_params_file:={bad_rig}"],
                      f"{program}: error: ", ["rig_params_file", bad_rig.name, "YAML"]))
        cases.append((f"{node}: rig file non-physical", [exe, "--ros-args", "-p", f"rig_params_file:={negative}"],
                      f"{program}: error: ", ["pendulum.head_mass_kg", "-0.25"]))
    launch = find_executable("ipcs_bringup", "launch")
    record = find_executable("ipcs_tools", "record")
    cases += [
        ("launcher: unknown mode", [launch, "mode:=fast", "--dry-run"], "launch: error: ", ["mode", "fast"]),
        ("launcher: missing parameter file", [launch, "rig_params_files:=/nonexistent/rig.yaml", "--dry-run"],
         "launch: error: ", ["/nonexistent/rig.yaml", "no such file"]),
        ("launcher: port not a number", [launch, "can_port:=abc", "--dry-run"], "launch: error: ", ["can_port", "abc"]),
        ("launcher: a node's file not YAML", [launch, f"rig_params_files:={bad_params}", "mode:=realtime"],
         "launch: error: ", ["rig", bad_params.name]),
        ("recorder: unknown storage", [record, "-o", str(tmp_path / "bag1"), "--storage", "zip", "/ipcs/state"],
         "record: error: ", ["storage", "zip"]),
        ("recorder: duration not a number", [record, "-o", str(tmp_path / "bag2"), "--duration", "soon",
                                             "/ipcs/state"], "record: error: ", ["duration", "soon"]),
    ]
    return cases


def test_bad_parameters_give_one_clear_error_and_no_traceback(ros_env, tmp_path):
    cases = bad_parameter_cases(tmp_path)
    running = {}
    try:
        for case, command, _prefix, _texts in cases:     # all at once: each process spends its time importing
            running[case] = subprocess.Popen(command, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                             stdin=subprocess.DEVNULL, text=True, start_new_session=True)
        problems = []
        for case, _command, prefix, texts in cases:
            stdout, stderr = running[case].communicate(timeout=120)
            code = running[case].returncode
            errors = [line for line in stderr.splitlines() if "error" in line.lower()]
            if case.startswith("launcher: a node"):
                errors = errors[-1:]    # the launcher relays its children's output; its own verdict is the last line
            if code == 0:
                problems.append(f"{case}: exit code 0")
            if "Traceback" in stdout + stderr:
                output = stdout + stderr
                problems.append(f"{case}: a traceback:\n{output[output.index('Traceback'):][:600]}")
            if len(errors) != 1 or not errors[0].startswith(prefix) or not all(t in errors[0] for t in texts):
                problems.append(f"{case}: expected one line '{prefix}...' naming {texts}, got: {errors}")
        assert not problems, "\n".join(problems)
    finally:
        for process in running.values():
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
