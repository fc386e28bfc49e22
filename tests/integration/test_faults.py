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

from ipcs_bringup.can_tap import CanTap, command_frames, sample_frames
from ipcs_bringup.launcher import find_executable
from ipcs_bringup.stack import Stack
from ipcs_bringup.suite import NODES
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
# A stall of the shared machine trips the default 20 ms sample timeout several times a minute; the tests
# that balance keep the watchdog at its default (50 ms) and give the sample timeout room.
SAMPLE_TIMEOUT_S = 0.2
DISCOVERY_SETTLE_S = 2.5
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


def start_balancing(processes, p: Probe, driver: dict | None = None) -> Stack:
    """Hub, controller, rig (pendulum held near upright) and driver; the driver is activated once the
    controller follows it, so the controller answers from the first sample and the H-inf law catches the
    pendulum within a degree of upright (real time, the defaults otherwise). The controller runs with
    the SCHED_FIFO priority the driver's and the rig's threads take (when the OS grants it): on a
    loaded machine a controller with normal scheduling is preempted for tens of ms at a time."""
    stack = Stack(group=processes, hub_channel="faults")
    stack.start_hub()
    stack.start("controller", {"strategy": STRATEGY})     # SCHED_FIFO 25: its realtime_priority default
    p.wait_for(lambda: p.node.count_publishers(names.COMMAND) > 0, 60, "the controller", stack)
    stack.start("rig", {"initial_state": NEAR_UPRIGHT})
    stack.start("driver", {"auto_arm": True, "autostart": False, "safety.sample_timeout_s": SAMPLE_TIMEOUT_S,
                           **(driver or {})})

    def following() -> bool:
        readers = {i.node_name for i in p.node.get_subscriptions_info_by_topic(names.STATE)}
        drivers = {i.node_name for i in p.node.get_subscriptions_info_by_topic(names.COMMAND)}
        return (names.CONTROLLER_NODE in readers and names.DRIVER_NODE in drivers
                and p.node.count_publishers(names.STATE) > 0)

    p.wait_for(following, 60, "the controller and the driver to match", stack)
    # The graph shows both endpoints before the two processes have matched each other; a controller that
    # answers late lets the pendulum fall before the driver can arm.
    time.sleep(DISCOVERY_SETTLE_S)
    assert p.change_driver_state(1), "configure"
    assert p.change_driver_state(3), "activate: the card is enabled, the rig lets the pendulum go"
    try:
        # Armed within half a second, or the pendulum has left the H-inf region.
        p.wait_for(p.armed, 0.5, "the driver to arm", stack)
    except AssertionError:
        diag = p.fresh_diag(DRIVER_STATUS)
        raise AssertionError(f"the driver did not arm within 0.5 s of activation: state {diag.get('state')}, "
                             f"samples {diag.get('samples')}, rejected "
                             f"{ {k: v for k, v in diag.items() if k.startswith('rejected.')} }") from None
    return stack


def assert_no_trip(diag: dict[str, str], what: str) -> None:
    assert diag["state"] == "armed", f"{what}: the driver left ARMED: {diag.get('reason')}"
    tripped = {k: diag.get(k) for k in TRIP_COUNTERS if diag.get(k, "0") != "0"}
    assert not tripped, f"{what}: false trips {tripped}"


# ---------------------------------------------------------------------------------------------------- tests


BOUND_S = 2e-3                    # issue 7: 0 V at the card within the watchdog + 2 ms


# Its precondition is 4 s of real-time balancing without a false trip; in the fresh clone of 2026-12-17 09:25 the
# driver faulted before the kill (card fault 0x8250) once, and the test passed in the run before. A rerun starts a
# new stack; the property itself (0 V within the watchdog + 2 ms) is checked in full on every attempt.
@pytest.mark.flaky(reruns=2)
def test_a_killed_controller_leaves_0_v_at_the_card_within_the_watchdog(processes, probe, can_clients):
    """SIGKILL the controller while it balances: the card's DAC reads 0 V within the watchdog + 2 ms of the
    tick at which the controller's last command took effect.

    Measured at the card, from the CAN traffic: the probe records the controller's commands (DDS), the tap
    every frame with the hub's timestamp and the rig its ticks (/ipcs/rig/true_state) and its output
    (/ipcs/rig/dac, stamped with the tick a change takes effect). The last answer frame is the first
    command frame after the sample a command answers that carries the codes the driver makes of it (the
    latest command that has one: one the driver never got cannot count). It takes effect at the first tick
    after the hub relayed it; 0 V takes effect at the tick of the rig's zero change. The driver's
    keep-alives repeat the held codes and the controller's consecutive answers often coincide, so neither
    the last change at the card nor the first frame of a run of equal codes identifies the last answer."""
    p = probe(truth=True, commands=True)
    stack = start_balancing(processes, p)
    tap = can_clients(stack.channel)
    first = len(p.states)
    time.sleep(4.0)                    # 2000 samples of balancing, watched for false trips
    assert_no_trip(p.fresh_diag(DRIVER_STATUS), "balancing before the kill")
    controller_diag = p.fresh_diag(CONTROLLER_STATUS)
    assert (controller_diag["law_x"], controller_diag["law_y"]) == ("hinf", "hinf"), controller_diag
    with p.lock:
        window = p.states[first:]
    assert len(window) > 1500 and all(s.driver_state == PendulumState.DRIVER_ARMED for s in window)

    killed_at = time.time()
    os.kill(stack.children["controller"].process.pid, signal.SIGKILL)
    p.wait_for(lambda: any(codes_of(m) == (0, 0) and stamp_s(m) > killed_at - 0.1 for m in p.rig_dac), 3,
               "0 V at the card")
    time.sleep(0.5)
    with p.lock:
        changes, commands, ticks = list(p.rig_dac), list(p.commands), [stamp_s(m) for m in p.truth]
    zero_at = next(i for i, m in enumerate(changes) if codes_of(m) == (0, 0) and stamp_s(m) > killed_at - 0.1)
    zero, last_live = changes[zero_at], changes[zero_at - 1]
    assert codes_of(last_live) != (0, 0) and stamp_s(last_live) < killed_at + 0.02, "driven until the kill"
    wire = tap.snapshot()
    frames = [(c.hub_time_s, c.codes, c.output_enabled) for c in command_frames(wire)]
    z = next(i for i, (t, c, live) in enumerate(frames) if t > killed_at - 0.1 and (c == (0, 0) or not live))
    zero_frame_t = frames[z][0]
    samples = [(s.hub_time_s, s.sample.counter) for s in sample_frames(wire) if s.hub_time_s < zero_frame_t]
    answer_t = None
    for counter, fx, fy in reversed(commands[-50:]):       # the latest command the driver wrote a frame for
        codes = (force_to_code(PARAMS, "x", fx), force_to_code(PARAMS, "y", fy))
        sample_t = next((t for t, c in reversed(samples) if c == counter & 0xFF), None)
        if sample_t is None:
            continue
        answer_t = next((t for t, c, live in frames[:z] if t > sample_t and c == codes and live), None)
        if answer_t is not None:
            break
    assert answer_t is not None, "no command frame answers any of the controller's last 50 commands"
    took_effect = next(t for t in ticks if t > answer_t)
    at_card = stamp_s(zero) - took_effect
    on_bus = zero_frame_t - answer_t
    print(f"killed controller: the last answer's tick -> 0 V at the card {at_card * 1e3:.2f} ms; last answer frame "
          f"-> zero frame on the bus {on_bus * 1e3:.2f} ms (watchdog {WATCHDOG_S * 1e3:.0f} ms)")
    print("frames around the last answer and the zero (hub time after the zero frame, id, data):")
    for t, _arrival, can_id, data in wire:
        if -6e-3 < t - zero_frame_t < 4e-3 or -3e-3 < t - answer_t < 3e-3:
            print(f"  {1e3 * (t - zero_frame_t):+8.3f} ms  {can_id:#05x} {data.hex()}")
    print(f"  the last answer took effect at {1e3 * (took_effect - zero_frame_t):+8.3f} ms; the card's output: "
          + ", ".join(f"{codes_of(m)} at {1e3 * (stamp_s(m) - zero_frame_t):+.3f} ms"
                      for m in changes[max(0, zero_at - 3):zero_at + 1]))
    # The bound: the watchdog + 2 ms. The driver decides the zero at the last sample at or before the
    # deadline (safety.py: the next sample would be past it), so the zero frame leaves 0-2 ms before the
    # deadline and the card, which latches a frame at its next tick, holds 0 V from the first tick past it:
    # nominally exactly the watchdog at the card, with one tick (2 ms) to spare for the machine's stalls.
    assert WATCHDOG_S - 2 * DT <= at_card <= WATCHDOG_S + BOUND_S, "card: 0 V within the watchdog + 2 ms"
    assert WATCHDOG_S - DT - 1e-3 <= on_bus <= WATCHDOG_S + BOUND_S, "bus: the zero frame within the watchdog + 2 ms"
    assert all(codes_of(m) == (0, 0) for m in changes[zero_at:]), "and the output stays at 0 V"
    diag = p.fresh_diag(DRIVER_STATUS)
    assert diag["state"] == "fault" and "no command" in diag["reason"] and diag["watchdog_trips"] == "1", diag
    rig = p.fresh_diag(RIG_STATUS)
    assert (rig["dac_code_x"], rig["dac_code_y"], rig["card_watchdog_trips"]) == ("0", "0", "0"), rig


def test_five_percent_of_commands_dropped_the_pendulum_stays_balanced(processes, probe):
    """The driver drops 5 % of the commands at random (fault injection); the H-inf law keeps the pendulum up."""
    p = probe(truth=True)
    start_balancing(processes, p, driver={"fault_injection.drop_command_fraction": 0.05,
                                          "fault_injection.seed": 7})
    before = p.fresh_diag(DRIVER_STATUS)
    with p.lock:
        first_state, first_truth = len(p.states), len(p.truth)
    time.sleep(10.0)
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
    print(f"dropped {dropped} of {dropped + taken} commands ({100 * share:.1f} %); largest angle "
          f"{math.degrees(worst):.2f} deg over {len(truth)} samples")
    assert total > 4000 and abs(dropped - 0.05 * total) <= 4 * sigma, "the injection drops 5 % (binomial, 4 sigma)"
    assert_no_trip(after, "with dropped commands")
    assert len(states) > 4000 and all(s.driver_state == PendulumState.DRIVER_ARMED for s in states)
    assert len(truth) > 4000 and worst < HINF_EXIT_RAD, "the pendulum stays in the H-inf region"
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
    stack = Stack(group=processes, hub_channel="faults")
    stack.start_hub()
    stack.start("rig")
    # Frames are under test, not timing: generous timeouts keep a loaded machine from tripping the driver.
    stack.start("driver", {"auto_arm": True, "safety.watchdog_s": 0.5, "safety.sample_timeout_s": 0.5})
    p.wait_for(p.armed, 30, "the driver to arm", stack)
    driver_before, rig_before = p.fresh_diag(DRIVER_STATUS), p.fresh_diag(RIG_STATUS)
    intruder = can_clients(stack.channel)
    with p.lock:
        counter_before = p.states[-1].sample_counter
    for i, (msg, _pc, _card) in enumerate(frames):
        intruder.bus.send(msg)
        if i % 20 == 19:
            time.sleep(0.01)
    time.sleep(0.5)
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


def test_nan_inf_and_huge_commands_never_reach_the_dac(processes, probe):
    """A test controller sends NaN, Inf and 1e9 N between sane commands; the card shows 0 V or the clip."""
    limit_v = 0.2                       # the driver's clip; below the breakaway force on both axes
    saturated = volts_to_code(PARAMS, limit_v)
    nan, inf = math.nan, math.inf
    phases = [("sane", (0.2, 1.0)), ("nan", (nan, nan)), ("sane", (0.2, 1.0)), ("inf", (inf, -inf)),
              ("sane", (-0.2, -1.0)), ("nan_x", (nan, 1.0)), ("sane", (0.2, 1.0)), ("inf_y", (0.2, inf)),
              ("sane", (0.2, 1.0)), ("huge", (1e9, -1e9)), ("sane", (-0.2, -1.0)), ("huge", (-1e9, 1e9)),
              ("sane", (0.2, 1.0))]
    current = {"forces": (0.0, 0.0)}
    p = probe(answer=lambda m: current["forces"])
    stack = Stack(group=processes, hub_channel="faults")
    stack.start_hub()
    stack.start("rig")                  # at rest on the 18 deg stop; the clipped forces cannot move it
    stack.start("driver", {"auto_arm": True, "safety.max_output_v": limit_v, "safety.watchdog_s": 0.5,
                           "safety.sample_timeout_s": 0.5})
    p.wait_for(p.armed, 30, "the driver to arm", stack)
    before = p.fresh_diag(DRIVER_STATUS)
    first = len(p.states)
    windows = []
    for name, forces in phases:
        start = time.time()
        current["forces"] = forces
        time.sleep(0.3)
        windows.append((name, forces, start, time.time()))
    after = p.fresh_diag(DRIVER_STATUS)
    with p.lock:
        changes, states = list(p.rig_dac), p.states[first:]

    def held_at(t):
        held = [m for m in changes if stamp_s(m) <= t]
        return codes_of(held[-1]) if held else None

    assert all(max(abs(c) for c in codes_of(m)) <= saturated for m in changes), "no code beyond the clip"
    for name, forces, start, end in windows:
        if name == "sane":
            expected = (force_to_code(PARAMS, "x", forces[0]), force_to_code(PARAMS, "y", forces[1]))
        elif name == "huge":
            expected = tuple(int(math.copysign(saturated, f)) for f in forces)
        else:
            expected = (0, 0)          # a command with any non-finite value is refused whole
        settled = [codes_of(m) for m in changes if start + 0.1 <= stamp_s(m) <= end]
        assert held_at(start + 0.2) == expected, (name, forces)
        assert all(c == expected for c in settled), (name, settled)
    refused = int(after["rejected_commands"]) - int(before["rejected_commands"])
    assert refused > 4 * 0.3 * 400, "the driver refused the NaN and Inf commands (4 phases)"
    assert int(after["saturated_commands"]) > int(before["saturated_commands"])
    assert all(s.driver_state == PendulumState.DRIVER_ARMED for s in states), "0 V was the refusal, not a fault"
    assert_no_trip(after, "bad commands")


def test_losing_the_bus_faults_and_the_dac_stays_at_0_v_until_re_armed(processes, probe, tmp_path):
    """Kill the CAN hub: the card goes to 0 V, the driver to FAULT. A new hub on the same port (and the card,
    which had lost its bus, restarted): reconnected, the DAC stays at 0 V while commands flow, until arm."""
    forces = (0.4, 2.0)                 # below the breakaway: the DAC is live, nothing moves
    code = (force_to_code(PARAMS, "x", forces[0]), force_to_code(PARAMS, "y", forces[1]))
    p = probe(answer=lambda m: forces)
    stack = Stack(group=processes, hub_channel="faults")
    hub = stack.start_hub()
    stack.start("rig")
    stack.start("driver", {"auto_arm": True, "safety.sample_timeout_s": 0.5})
    p.wait_for(lambda: p.rig_dac and codes_of(p.rig_dac[-1]) == code, 30, "the commanded output at the card", stack)

    lost_at = time.time()
    hub.process.kill()
    hub.process.wait(5)
    p.wait_for(lambda: codes_of(p.rig_dac[-1]) == (0, 0), 3, "0 V at the card")
    off_after = stamp_s(p.rig_dac[-1]) - lost_at
    print(f"bus lost: 0 V at the card {off_after * 1e3:.1f} ms after the hub died (the card's own watchdog)")
    assert off_after <= 0.05 + 2 * DT + 0.005
    diag = p.wait_for(lambda: (d := p.latest_diag(DRIVER_STATUS)).get("state") == "fault" and d, 5,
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
    p.wait_for(lambda: p.latest_diag(RIG_STATUS).get("card_state") == "ENABLED", 20,
               "the driver to enable the new card", stack)
    reconnected = len(p.states)
    time.sleep(1.5)                     # commands keep coming all along
    with p.lock:
        changes, states = list(p.rig_dac), p.states[reconnected:]
    assert len(states) > 500, "samples flow again"
    assert all(s.driver_state != PendulumState.DRIVER_ARMED for s in states), "not armed by itself"
    assert all(codes_of(m) == (0, 0) for m in changes), "0 V until re-armed"
    assert p.fresh_diag(RIG_STATUS)[("dac_code_x")] == "0"

    assert p.call(Trigger, names.ARM).success
    p.wait_for(lambda: p.rig_dac and codes_of(p.rig_dac[-1]) == code, 3, "the output after arming", stack)


def test_one_stray_sample_frame_costs_one_sample_not_all(processes, probe, can_clients):
    """One extra, well-formed angles half on the bus (a glitch, a second card, a replayed frame): the driver
    loses at most a sample or two and decodes every sample after it (card_protocol.md: a bad frame costs
    one frame, not every frame after it)."""
    p = probe(answer=lambda m: (0.0, 0.0))
    # Lockstep: what is tested is the decoding, not this shared machine's real-time timing.
    stack = Stack(mode="lockstep", group=processes, hub_channel="faults")
    stack.start_hub()
    stack.start("rig")
    stack.start("driver", {"auto_arm": True})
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
