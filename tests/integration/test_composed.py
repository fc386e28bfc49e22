"""The composed process (ipcs_bringup composed): the same nodes, the same run as the separate processes.

Lockstep makes a run a function of its seed: the rig and the driver composed in one process (one
executor, python-can's in-process virtual bus instead of the hub) and the same two as separate
processes (CAN through the hub) must give the same state sequence, sample for sample, for the same
seed, parameters and initial state, the test answering every state with a fixed law. (With the
controller node as the controller, two lockstep runs are not the same today, composed or not: its
time-based logic follows /clock, which reaches it independently of the states; docs/performance.md.)
Speed is `make bench`'s (bench/lockstep_speed.py).
"""

from __future__ import annotations

import math

import pytest
from harness import Probe

from ipcs_bringup.processes import DomainLease, ProcessGroup, ros_environment
from ipcs_bringup.stack import Stack
from ipcs_bringup.suite import LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S
from ipcs_common import names
from ipcs_driver.driver_node import DIAGNOSTIC_NAME as DRIVER_STATUS

pytestmark = pytest.mark.integration

SAMPLES = 1500
PARAMS = {
    "rig": {"seed": 7, "encoder_noise_counts": 0.4,
            "initial_state": [0.0, 0.0, math.radians(1.0), math.radians(-0.6), 0.0, 0.0, 0.0, 0.0]},
    # A run is a function of its seed only when the controller answers every sample: at load 20 it once
    # took longer than the 0.2 s the driver waits by default, and the driver went on with the held command.
    # The probe shows itself as the controller once the truth reaches it (harness.Probe): the driver waits.
    "driver": {"auto_arm": True, "lockstep_controller_timeout_s": LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S,
               "lockstep_controller_wait_s": 30.0},
}


def answer(m):
    """A fixed law of the measured state: the run has motion worth comparing."""
    return (25.0 * m.theta - 3.0 * m.x_dot, 25.0 * m.phi - 10.0 * m.y_dot)


def state_fields(m):
    return (m.header.stamp.sec, m.header.stamp.nanosec, m.sample_counter, m.x, m.y, m.theta, m.phi, m.x_dot,
            m.y_dot, m.theta_dot, m.phi_dot, m.x_counts, m.y_counts, m.theta_counts, m.phi_counts, m.driver_state)


def _run(tmp_path, composed: bool):
    """One lockstep run in a ROS domain of its own; the driver's states by sample counter."""
    lease = DomainLease()
    log_dir = tmp_path / ("composed" if composed else "separate")
    group = ProcessGroup(env=ros_environment(lease.domain_id), log_dir=log_dir)
    p = Probe(name="composed_test_probe", domain_id=lease.domain_id, truth=True, answer=answer,
              controller_once_truth_flows=True)
    stack = Stack(mode="lockstep", group=group)
    try:
        if composed:
            stack.start_composed(PARAMS, nodes=("rig", "driver"))
        else:
            stack.start_hub()
            for name in ("rig", "driver"):
                stack.start(name, PARAMS[name])
        p.wait_for(lambda: len(p.truth) > SAMPLES, 120, f"{SAMPLES} lockstep samples", stack)
        with p.lock:
            states = {m.sample_counter: state_fields(m) for m in p.states}
            truth = {m.sample_counter: state_fields(m) for m in p.truth}
        driver = p.fresh_diag(DRIVER_STATUS)
        nodes = set(p.node.get_node_names())
    finally:
        p.close()
        group.stop_all()
        lease.release()
    return states, truth, driver, nodes


def test_composed_and_separate_lockstep_runs_of_one_seed_give_the_same_states(tmp_path):
    """Rig and driver composed vs separate, the test process the controller."""
    separate, separate_truth, separate_driver, separate_nodes = _run(tmp_path, composed=False)
    composed, composed_truth, composed_driver, composed_nodes = _run(tmp_path, composed=True)
    assert {names.RIG_NODE, names.DRIVER_NODE} <= composed_nodes, "the same nodes on the graph"
    assert separate_driver["controller_misses"] == composed_driver["controller_misses"] == "0"
    # The rig's ground truth is reliable (every sample); the driver's states are best effort (a loaded
    # machine drops some at the probe): compare every one both runs delivered.
    # (what, run 1, run 2, samples needed in both, distinct theta values that show motion: the driver's
    # are encoder counts of 0.05 deg)
    for what, first, second, least, moving in (("true state", separate_truth, composed_truth, SAMPLES - 100, 50),
                                               ("driver state", separate, composed, 300, 10)):
        common = sorted(set(first) & set(second))
        assert len(common) > least and common[0] < 50, f"{what}: {len(common)} samples in both runs"
        differing = [k for k in common if first[k] != second[k]]
        assert not differing, f"{what}: {len(differing)} of {len(common)} samples differ, first {differing[:3]}: " \
                              f"{first[differing[0]]} != {second[differing[0]]}"
        assert len({first[k][5] for k in common}) > moving, f"{what}: the pendulum should move (theta)"
