"""The driver against the simulated rig: separate processes, real DDS, a real python-can bus (issue 3, section 5).

Each test starts a python-can-remote hub, the rig node and the driver node; the test process is
the controller (it publishes ActuatorCommand itself) and records what it needs.
"""

from __future__ import annotations

import math
import subprocess
import time

import can
import pytest
from harness import Probe, codes_of
from lifecycle_msgs.msg import Transition

from ipcs_bringup.launcher import find_executable
from ipcs_bringup.processes import DomainLease, ProcessGroup, ros_environment
from ipcs_bringup.stack import Stack
from ipcs_bringup.suite import LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S, NodeSpec
from ipcs_common import names
from ipcs_driver.driver_node import DIAGNOSTIC_NAME as DRIVER_STATUS
from ipcs_model.actuator import force_to_code
from ipcs_model.estimation import StateEstimator
from ipcs_model.params import load_rig_params
from ipcs_model.sensors import quantise, resolutions
from ipcs_msgs.msg import PendulumState
from ipcs_msgs.srv import ApplyDisturbance
from ipcs_sim.plant import RigPlant
from ipcs_sim.rig_node import DIAGNOSTIC_NAME as RIG_STATUS

pytestmark = pytest.mark.integration

STOP = math.radians(18.0)


class Bench(Stack):
    """The hub, the rig and the driver (ipcs_bringup.stack.Stack) in the test's process group."""

    def __init__(self, processes, rig: dict | None = None, driver: dict | None = None, start_driver: bool = True,
                 mode: str = "realtime"):
        super().__init__(mode=mode, group=processes, hub_channel="rigtest")
        self.hub = self.start_hub()
        self.rig = self.start("rig", rig)
        self.driver = None
        if start_driver:
            self.start_driver(driver)

    def start_driver(self, driver: dict | None = None):
        self.driver = self.start("driver", driver)
        return self.driver


PARAMS = load_rig_params()
DT = PARAMS.sample_time_s
WATCHDOG_S = 0.05          # the driver's default (driver.yaml)


def wait_states(probe, bench, count, timeout=45.0, what="driver states"):
    start = len(probe.states)
    probe.wait_for(lambda: len(probe.states) >= start + count, timeout, what, bench)


def by_counter(messages):
    return {m.sample_counter: m for m in messages}


def counts_of(m):
    return (m.x_counts, m.y_counts, m.theta_counts, m.phi_counts)


def fields_of(m):
    return (m.header.stamp.sec, m.header.stamp.nanosec, m.sample_counter, m.x, m.y, m.theta, m.phi, m.x_dot,
            m.y_dot, m.theta_dot, m.phi_dot, *counts_of(m), m.driver_state)


def follow_truth(probe, bench) -> None:
    """Wait until the probe follows the rig's ground truth, before the driver lets the plant go: on a loaded
    machine the reliable truth subscription matched up to 2 s after the driver's state (957 lockstep
    samples missing; half the real-time samples)."""
    probe.wait_for(lambda: probe.node.count_publishers(names.RIG_TRUTH) > 0, 30, "the rig's truth publisher", bench)
    time.sleep(0.5)


def realtime_offset(states, truth):
    """Rig index - driver index (a multiple of 256): the driver counts from the first sample it saw."""
    rig = {m.sample_counter & 0xFF: [] for m in truth}
    for m in truth:
        rig[m.sample_counter & 0xFF].append(m)
    for s in states:
        stamp = s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec
        for t in rig.get(s.sample_counter & 0xFF, []):
            if abs(t.header.stamp.sec + 1e-9 * t.header.stamp.nanosec - stamp) < 0.1:
                return t.sample_counter - s.sample_counter
    raise AssertionError(f"no driver sample matches a rig sample in counter and time ({len(states)} states, "
                         f"{len(truth)} truth samples, rig indices "
                         f"{[truth[0].sample_counter, truth[-1].sample_counter] if truth else '-'})")


# ----------------------------------------------------------------------------------------------------------


def test_driver_reports_the_rig_state_exactly(processes, probe):
    """Lockstep: a known, moving plant state: the driver's counts equal the rig's true state quantised, its
    positions are those counts in SI, and its rates are the alpha-beta filter's on them. The driver is started
    by hand through its lifecycle; the rig holds the pendulum at the initial state until the card is enabled.
    In real time, with one core kept busy, the card did not show DISABLED within 5 s of the deactivation
    (2026-12-17; not reproduced in 6 runs beside a mutation run). The likely cause: a driver stall of 50 ms lets
    the card's own watchdog latch FAULT, which DISABLE does not leave. What is tested here is the decoding and
    the conversion, not this machine's timing. No controller: the driver enables the
    card after `lockstep_controller_wait_s` and then answers each sample itself (0 V, disarmed)."""
    initial = [0.0123, -0.0456, math.radians(2.0), math.radians(-1.0), 0.0, 0.0, 0.0, 0.0]
    p = probe(truth=True)
    bench = Bench(processes, mode="lockstep", rig={"initial_state": initial},
                  driver={"autostart": False, "lockstep_controller_wait_s": 0.5})
    p.wait_for(lambda: p.node.count_publishers(names.STATE) > 0, 20, "the driver node", bench)
    follow_truth(p, bench)
    assert p.change_driver_state(Transition.TRANSITION_CONFIGURE)
    assert p.change_driver_state(Transition.TRANSITION_ACTIVATE)
    wait_states(p, bench, 1200)      # the pendulum falls onto its stops within ~1 s
    assert p.change_driver_state(Transition.TRANSITION_DEACTIVATE)
    p.wait_for(lambda: p.fresh_diag(RIG_STATUS)["card_state"] == "DISABLED", 12, "the card disabled", bench)
    states, truth, _ = p.snapshot()
    offset = realtime_offset(states, truth)
    rig = by_counter(truth)
    per_count = resolutions(PARAMS)
    matched = 0
    for s in states:
        t = rig.get(s.sample_counter + offset)
        if t is None:
            continue
        matched += 1
        true_q = (t.x, t.y, t.theta, t.phi)
        assert counts_of(s) == tuple(quantise(q, r) for q, r in zip(true_q, per_count, strict=True)), s
        assert (s.x, s.y, s.theta, s.phi) == tuple(c * r for c, r in zip(counts_of(s), per_count, strict=True))
    assert matched >= 0.9 * len(states) and matched > 1000
    first = states[0]
    assert counts_of(first) == tuple(quantise(q, r) for q, r in zip(initial[:4], per_count, strict=True)), \
        "the first sample shows the initial state"
    assert len({counts_of(s)[2] for s in states}) > 50, "the pendulum should have fallen through many counts"

    # Rates: the project's alpha-beta filter run on the same counts, over a stretch without lost samples.
    run = [states[0]]
    for s in states[1:]:
        if s.sample_counter != run[-1].sample_counter + 1:
            break
        run.append(s)
    assert len(run) > 200
    estimator = StateEstimator(PARAMS)
    estimator.reset(counts_of(run[0]))
    for s in run[1:]:
        expected = estimator.update(counts_of(s))[4:]
        assert (s.x_dot, s.y_dot, s.theta_dot, s.phi_dot) == pytest.approx(tuple(expected), abs=1e-12)
    last, last_truth = states[-1], rig.get(states[-1].sample_counter + offset)
    assert abs(last.theta) == pytest.approx(STOP, abs=per_count[2]) and abs(last.phi) == pytest.approx(
        STOP, abs=per_count[3]), "both angles end on their stops"
    if last_truth is not None:
        assert (last_truth.theta_dot, last_truth.phi_dot) == (0.0, 0.0)
    assert max(abs(last.theta_dot), abs(last.phi_dot)) < 0.05


def test_stiction_holds_the_cart_still_on_the_stop(processes, probe):
    """Lockstep: resting on the 18 deg stop, armed, zero command and then a force below the breakaway: nothing
    moves. A disturbance above the breakaway then does move it."""
    below_x = 0.8 * min(PARAMS.cart["x"].friction.positive.stiction_n, PARAMS.cart["x"].friction.negative.stiction_n)
    below_y = 0.8 * min(PARAMS.cart["y"].friction.positive.stiction_n, PARAMS.cart["y"].friction.negative.stiction_n)
    phase = {"forces": (0.0, 0.0)}
    p = probe(answer=lambda m: phase["forces"], truth=True)
    # Timing is not under test here: in lockstep the rig waits for every answer (a stall of a busy machine is
    # waited for).
    bench = Bench(processes, mode="lockstep", start_driver=False)
    follow_truth(p, bench)
    bench.start_driver({"auto_arm": True, "lockstep_controller_timeout_s": LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S})
    p.wait_for(lambda: any(s.driver_state == PendulumState.DRIVER_ARMED for s in p.states), 20, "armed", bench)
    start = len(p.states)
    wait_states(p, bench, 750)
    phase["forces"] = (below_x, below_y)
    p.wait_for(lambda: p.rig_dac and p.rig_dac[-1].dac_code_x != 0, 5, "the force at the card", bench)
    wait_states(p, bench, 750)
    states, truth, dac = p.snapshot()
    window = states[start:]
    assert len(window) >= 1500
    assert all(s.driver_state == PendulumState.DRIVER_ARMED for s in window), "the driver stayed armed"
    stop_counts = quantise(STOP, resolutions(PARAMS)[2])
    assert {counts_of(s) for s in window} == {(0, 0, stop_counts, 0)}
    assert all(t.x_dot == t.y_dot == t.theta_dot == t.phi_dot == 0.0 for t in truth[-1000:])
    expected = (force_to_code(PARAMS, "x", below_x), force_to_code(PARAMS, "y", below_y))
    assert (dac[-1].dac_code_x, dac[-1].dac_code_y) == expected, "the card outputs the commanded force"

    # The same stiction gives way to a push above the breakaway (the rig's disturbance service).
    request = ApplyDisturbance.Request(kind="cart_force", axis="x", magnitude=3.0, duration_s=0.2)
    assert p.call(ApplyDisturbance, names.APPLY_DISTURBANCE, request).success
    p.wait_for(lambda: p.states[-1].x_counts > 100, 5, "the pushed cart to move", bench)
    bad = ApplyDisturbance.Request(kind="cart_force", axis="z", magnitude=3.0, duration_s=0.2)
    assert not p.call(ApplyDisturbance, names.APPLY_DISTURBANCE, bad).success


def test_constant_force_moves_the_cart_as_the_plant_model_predicts(processes, probe):
    """Lockstep: F_x = 1.5 N for 0.5 s; the rig's true trajectory equals the ROS-free plant's, step for step."""
    force, start, length = 1.5, 50, 250

    def answer(m):
        return (force if start <= m.sample_counter < start + length else 0.0, 0.0)

    p = probe(answer=answer, truth=True)
    bench = Bench(processes, mode="lockstep", start_driver=False)
    follow_truth(p, bench)
    bench.start_driver({"auto_arm": True, "lockstep_controller_timeout_s": LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S})
    p.wait_for(lambda: len(p.truth) > start + length + 200, 30, "the run", bench)
    states, truth, dac = p.snapshot()
    changes = sorted((m.state_sample_counter, (m.dac_code_x, m.dac_code_y)) for m in dac)
    code = force_to_code(PARAMS, "x", force)
    # The answer to sample k acts from tick k + 1 (the card's zero-order hold at the next sample).
    assert changes[:2] == [(start + 1, (code, 0)), (start + length + 1, (0, 0))]

    plant = RigPlant(PARAMS, seed=0)
    plant.reset([0.0, 0.0, STOP, 0.0, 0.0, 0.0, 0.0, 0.0])
    rig = by_counter(truth)
    held = (0, 0)
    compared = 0
    for k in range(max(rig) + 1):
        for index, codes in changes:
            if index == k:
                held = codes
        if k in rig:
            t = rig[k]
            assert (t.x, t.y, t.theta, t.phi, t.x_dot, t.y_dot, t.theta_dot, t.phi_dot) == tuple(plant.state), k
            assert counts_of(t) == plant.counts
            compared += 1
        plant.step(held)
    assert compared > 0.9 * (max(rig) + 1)
    # And it moved as a force above the friction must move it (the model, not a tuned number).
    k0 = PARAMS.k0("x")
    coulomb = PARAMS.cart["x"].friction.positive.coulomb_n
    at_end = rig[start + length].x - rig[start].x
    rigid = 0.5 * (force - coulomb) / k0 * (length * DT) ** 2
    assert 0.5 * rigid < at_end < 1.5 * rigid
    both = sorted(set(rig) & {s.sample_counter for s in states})
    assert both and all(counts_of(rig[k]) == counts_of(s) for s in states for k in both[-1:] if s.sample_counter == k)


def test_watchdog_zeroes_the_dac_at_the_card(processes, probe):
    """Lockstep: the controller answers every sample before L and then falls silent; the card's DAC reads 0 V
    from the first tick past the 50 ms watchdog, counted in samples (in lockstep the driver's supervisor time
    is the sample index times T, so the count does not depend on how busy the machine is). The answer to
    sample L - 1 acts from tick L; the deadline is (L - 1) T + watchdog; the zero acts from the tick after it.
    How long the zero takes in real time is `make bench`'s (bench/loop_latency.py --soak) and test_faults'."""
    forces = (0.4, 2.0)           # below the breakaway on both axes: the DAC is live, nothing moves
    code = (force_to_code(PARAMS, "x", forces[0]), force_to_code(PARAMS, "y", forces[1]))
    silent_from = 400             # L: the first sample the controller does not answer
    p = probe(answer=lambda m: forces if m.sample_counter < silent_from else None)
    bench = Bench(processes, mode="lockstep", driver={"auto_arm": True})

    def zeroed_after_silence():
        with p.lock:
            return any(codes_of(m) == (0, 0) and m.state_sample_counter > silent_from for m in p.rig_dac)

    # A hang guard, not a timing: the driver waits up to 0.2 s of wall time for each of the first five
    # unanswered samples, then stops waiting.
    p.wait_for(zeroed_after_silence, 60, "0 V at the card after the controller fell silent", bench)
    with p.lock:
        changes = sorted(p.rig_dac, key=lambda m: m.state_sample_counter)
    live = [m for m in changes if codes_of(m) == code]
    assert live and live[-1].state_sample_counter < silent_from, "the commanded output reached the card"
    zero = next(m for m in changes if codes_of(m) == (0, 0) and m.state_sample_counter > live[-1].state_sample_counter)
    watchdog_samples = round(WATCHDOG_S / DT)
    print(f"last answered sample {silent_from - 1}; 0 V at the card from tick {zero.state_sample_counter} "
          f"(watchdog {watchdog_samples} samples)")
    assert zero.state_sample_counter == silent_from + watchdog_samples, \
        "0 V from the first tick past the watchdog, not a tick later or earlier"
    assert all(codes_of(m) == (0, 0) for m in changes if m.state_sample_counter >= zero.state_sample_counter)
    diag = p.fresh_diag(DRIVER_STATUS)
    assert diag["state"] == "fault" and "no command" in diag["reason"] and diag["watchdog_trips"] == "1", diag


def test_malformed_frames_are_rejected_counted_and_survived(processes, probe):
    """Lockstep: frames injected by a third client on the bus: every one rejected under its reason, the driver
    runs on. Timing is not under test here: the rig waits for every answer (a stall of a busy machine is waited for); in
    real time, with one core busy and a lockstep test beside it, the driver did not arm within 20 s (2026-12-17)."""
    p = probe(answer=lambda m: (0.0, 0.0), truth=False)
    bench = Bench(processes, mode="lockstep",
                  driver={"auto_arm": True, "lockstep_controller_timeout_s": LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S})
    p.wait_for(lambda: p.states and p.states[-1].driver_state == PendulumState.DRIVER_ARMED, 30, "armed", bench)
    before = p.fresh_diag(DRIVER_STATUS)
    injected = {
        "unknown_id": [can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False)] * 5,
        "wrong_dlc": [can.Message(arbitration_id=0x701, data=b"\x05\x00\x00", is_extended_id=False)] * 4,
        "bad_frame_type": [can.Message(arbitration_id=0x181, is_remote_frame=True, dlc=8, is_extended_id=False)] * 3
        + [can.Message(arbitration_id=0x181, data=bytes(8), is_extended_id=True)] * 2,
        "bad_value": [can.Message(arbitration_id=0x701, data=b"\x42", is_extended_id=False)] * 2,
    }
    intruder = can.Bus(interface="remote", channel=bench.channel)
    try:
        for frames in injected.values():
            for frame in frames:
                intruder.send(frame)
                time.sleep(0.003)
        counter_at_injection = p.states[-1].sample_counter
        wait_states(p, bench, 600)
        after = p.fresh_diag(DRIVER_STATUS)
        for reason, frames in injected.items():
            key = f"rejected.{reason}"
            assert int(after.get(key, 0)) - int(before.get(key, 0)) == len(frames), key
        assert after["state"] == "armed", after["reason"]
        counters = [s.sample_counter for s in p.states if s.sample_counter > counter_at_injection]
        assert len(counters) >= 500 and counters == sorted(counters)

        # A CAN error frame is different: the bus itself is in trouble, so the driver faults.
        intruder.send(can.Message(is_error_frame=True, arbitration_id=0, dlc=0))
        p.wait_for(lambda: p.states[-1].driver_state == PendulumState.DRIVER_FAULT, 3, "FAULT", bench)
        error = p.fresh_diag(DRIVER_STATUS)
        assert "CAN error" in error["reason"] and int(error["can_errors"]) == 1
        wait_states(p, bench, 100, what="states after the fault")
    finally:
        intruder.shutdown()


def _lockstep_recording(tmp_path, seed):
    """One lockstep run in a ROS domain of its own, the test process answering every state."""
    def answer(m):       # a fixed law of the measured state: the run has motion worth comparing
        return (25.0 * m.theta - 3.0 * m.x_dot, 25.0 * m.phi - 10.0 * m.y_dot)

    lease = DomainLease()
    group = ProcessGroup(env=ros_environment(lease.domain_id), log_dir=tmp_path / f"seed{seed}-{lease.domain_id}")
    p = Probe(answer=answer, truth=True, name=f"rig_test_seed_{seed}", domain_id=lease.domain_id)
    try:
        bench = Bench(group, mode="lockstep", start_driver=False, rig={
            "seed": seed, "encoder_noise_counts": 0.4,
            "initial_state": [0.0, 0.0, math.radians(6.0), math.radians(-4.0), 0, 0, 0, 0]})
        follow_truth(p, bench)
        # Every sample answered, however loaded the machine: the driver's default 0.2 s of wall time for an
        # answer ran out 3 and 1 times in the two runs of seed 7 at load 12 (fresh clone, 2026-12-17).
        bench.start_driver({"auto_arm": True, "lockstep_controller_timeout_s": LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S})
        p.wait_for(lambda: len(p.states) > 1500, 60, "1500 lockstep samples", bench)
        states, truth, _ = p.snapshot()
        misses = int(p.fresh_diag(DRIVER_STATUS)["controller_misses"])
    finally:
        p.close()
        group.stop_all()
        lease.release()
    return by_counter(states), by_counter(truth), misses


def test_lockstep_runs_are_reproducible_for_a_seed(tmp_path):
    first, first_truth, misses = _lockstep_recording(tmp_path, seed=7)
    second, second_truth, misses_again = _lockstep_recording(tmp_path, seed=7)
    other, _, _ = _lockstep_recording(tmp_path, seed=8)
    assert misses == misses_again == 0, "every sample answered by the controller"
    common = sorted(set(first) & set(second))
    assert len(common) > 1400 and common[0] < 50
    assert [fields_of(first[k]) for k in common] == [fields_of(second[k]) for k in common]
    common_truth = sorted(set(first_truth) & set(second_truth))
    assert len(common_truth) > 1000
    assert [fields_of(first_truth[k]) for k in common_truth] == [fields_of(second_truth[k]) for k in common_truth]
    assert len({counts_of(first[k]) for k in common}) > 100, "the run should move"
    differing = [k for k in sorted(set(first) & set(other)) if counts_of(first[k]) != counts_of(other[k])]
    assert differing, "another seed (other encoder noise) gives another run"


BAD_PARAMETERS = [
    ("driver", {"safety.watchdog_s": -1.0}, "parameter 'safety.watchdog_s'"),
    ("driver", {"watchdog": 0.1}, "parameter 'watchdog': unknown"),
    ("driver", {"can_bitrate": "fast"}, "parameter 'can_bitrate'"),
    ("driver", {"card_protocol.sync_id": 5000}, "parameter 'card_protocol.sync_id'"),
    ("driver", {"can_channel": "ws://127.0.0.1:1/"}, "cannot open the CAN bus"),
    ("rig", {"initial_state": [0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]}, "beyond the 18.0 deg mechanical stop"),
    ("rig", {"mode": "fast"}, "parameter 'mode'"),
]


@pytest.mark.parametrize(("node", "params", "message"), BAD_PARAMETERS)
def test_bad_parameters_stop_a_node_with_one_line_and_exit_2(ros_env, node, params, message):
    package, program = ("ipcs_driver", "driver") if node == "driver" else ("ipcs_sim", "rig")
    # No parameter file: rcl lets a file's value win over a -p of another type, and the defaults are the code's.
    result = subprocess.run([find_executable(package, node),
                             *NodeSpec(node, package, node, parameters=tuple(params.items())).ros_args()], env=ros_env,
                            capture_output=True, text=True, timeout=30)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1 and lines[0].startswith(f"{program}: error: ") and message in lines[0], lines
