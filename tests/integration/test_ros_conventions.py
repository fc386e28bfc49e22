"""The suite behaves like ROS 2 packages to a ROS 2 user (issue #14): names, parameters, lifecycle, the CLI.

One lockstep suite (hub, rig, driver, controller from the packages' YAML) serves every test of the
module; the `ros2` verbs are this checkout's shim (ros2_ws/src/ipcs_tools/scripts/ros2).
"""

import math
import os
import subprocess
import time
from pathlib import Path

import pytest
from harness import Probe
from lifecycle_msgs.srv import GetState
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from ipcs_bringup.launcher import find_executable
from ipcs_bringup.processes import DomainLease, ProcessGroup, ros_environment
from ipcs_bringup.stack import Stack
from ipcs_common import names
from ipcs_msgs.msg import ActuatorCommand, ControllerStatus
from ipcs_msgs.srv import SetStrategy

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
SHIM = ROOT / "ros2_ws" / "src" / "ipcs_tools" / "scripts" / "ros2"
NODES = (names.node_name(names.CONTROLLER_NODE), names.node_name(names.DRIVER_NODE), names.node_name(names.RIG_NODE))
MARKER_WINDOW_S = 1.5      # wall-clock window over which the marker publisher's rate is counted
UNANSWERED_STATES = 5      # states the driver publishes to an inactive controller before the check
DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=500, reliability=ReliabilityPolicy.BEST_EFFORT)


@pytest.fixture(scope="module")
def suite():
    lease = DomainLease()
    env = ros_environment(lease.domain_id)
    saved = {key: os.environ.get(key) for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ.update({key: env[key] for key in saved})
    group = ProcessGroup(env=env, log_dir=Path(os.environ.get("TMPDIR", "/tmp")) / f"ros_conventions_{os.getpid()}")
    stack = Stack("lockstep", group)
    probe = None
    try:
        stack.start_hub()
        stack.start("rig")
        stack.start("driver")
        stack.start("controller")
        probe = Probe("conventions_probe", lease.domain_id, commands=True)
        probe.statuses = []
        probe.node.create_subscription(ControllerStatus, names.CONTROLLER_STATUS, probe.statuses.append, DEEP)
        probe.wait_for(lambda: len(probe.commands) > 20, 90, "the controller answering states", stack)
        yield env, stack, probe
    finally:
        if probe is not None:
            probe.close()
        group.stop_all()
        lease.release()
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def ros2(env, *arguments, timeout=60):
    return subprocess.run([str(SHIM), *arguments], env=env, capture_output=True, text=True, timeout=timeout)


def ros2_at_once(env, *calls, timeout=90):
    """Independent `ros2` calls (argument tuples) run side by side: each its own process and DDS participant
    that discovers the graph by itself, as from as many terminals; their CompletedProcesses in order."""
    started = [subprocess.Popen([str(SHIM), *arguments], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True) for arguments in calls]
    results = []
    for arguments, process in zip(calls, started):
        try:
            stdout, stderr = process.communicate(timeout=timeout)
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
        results.append(subprocess.CompletedProcess([str(SHIM), *arguments], process.returncode, stdout, stderr))
    return results


def describe_all(probe, node):
    listed = probe.call(ListParameters, f"{node}/list_parameters").result.names
    described = probe.call(DescribeParameters, f"{node}/describe_parameters",
                           DescribeParameters.Request(names=list(listed))).descriptors
    values = probe.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=list(listed))).values
    return list(zip(listed, described, values))


def parameter(probe, node, name):
    """The ParameterValue of `name` on `node`, read with the probe's client (the shim's `param get` output is
    checked in test_setting_the_strategy_live_changes_what_the_controller_reports)."""
    return probe.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=[name])).values[0]


def test_node_and_topic_lists_are_the_whole_graph_every_time(suite):
    env, _, _ = suite
    nodes, *listings = ros2_at_once(env, ("node", "list"), ("topic", "list"), ("topic", "list"),
                                    ("topic", "list", "-t"))
    assert nodes.returncode == 0, nodes.stderr
    assert set(NODES) <= set(nodes.stdout.split()), nodes.stdout
    assert not any(name.split("/")[-1].startswith("_") for name in nodes.stdout.split()), \
        "the other ros2 calls' nodes are hidden, as in ros2cli"
    assert all(r.returncode == 0 for r in listings), [r.stderr for r in listings]
    typed = listings[2].stdout.splitlines()
    assert f"{names.STATE} [ipcs_msgs/msg/PendulumState]" in typed
    assert all(" [" in line for line in typed), "-t prints each topic's type"
    expected = {names.STATE, names.JOINT_STATES, names.COMMAND, names.DAC, names.CONTROLLER_STATUS,
                names.RIG_TRUTH, names.RIG_DAC, names.DIAGNOSTICS, names.CLOCK, names.SETPOINT}
    topic_sets = [listings[0].stdout.split(), listings[1].stdout.split(), [line.split(" [")[0] for line in typed]]
    assert all("[" not in listing.stdout for listing in listings[:2]), "names only without -t"
    for topics in topic_sets:
        assert expected <= set(topics), topics
    assert topic_sets[0] == topic_sets[1] == topic_sets[2], "the same whole graph on every call"


def test_every_parameter_of_the_three_nodes_is_described_with_its_range(suite):
    _, _, probe = suite
    missing = []
    by_node = {node: describe_all(probe, node) for node in NODES}
    for node, parameters in by_node.items():
        for name, descriptor, value in parameters:
            if name in ("use_sim_time", "start_type_description_service") or name.startswith("qos_overrides."):
                continue
            if not descriptor.description:
                missing.append(f"{node} {name}: no description")
            numeric = value.type in (2, 3)      # PARAMETER_INTEGER, PARAMETER_DOUBLE
            if numeric and not (descriptor.integer_range or descriptor.floating_point_range):
                missing.append(f"{node} {name}: no range")
    assert not missing, missing
    described = {name: d for name, d, _ in by_node[NODES[0]]}
    assert not described["strategy"].read_only and described["rig_params_file"].read_only
    gamma = described["hinf.gamma_factor"].floating_point_range[0]
    assert (gamma.from_value, gamma.to_value) == (1.0, 10.0)


def test_param_describe_prints_description_and_range_like_ros2cli(suite):
    env, _, _ = suite
    result = ros2(env, "param", "describe", "/ipcs/driver", "safety.watchdog_s", "realtime_priority")
    assert result.returncode == 0, result.stderr
    text = result.stdout
    assert "Parameter name: safety.watchdog_s\n  Type: double\n  Description: no fresh command" in text
    assert "    Min value: 0.0\n    Max value: 1.0" in text
    assert "Parameter name: realtime_priority\n  Type: integer" in text and "    Read only: true" in text
    assert "    Min value: 0\n    Max value: 99" in text


def test_a_refused_param_set_says_why(suite):
    env, _, _ = suite
    read_only, out_of_range, unknown = ros2_at_once(
        env, ("param", "set", "/ipcs/controller", "rig_params_file", "/tmp/other.yaml"),
        ("param", "set", "/ipcs/controller", "status_decimation", "0"),
        ("param", "set", "/ipcs/controller", "strategy", "fastest"))
    assert read_only.returncode == 1 and "read-only parameter: rig_params_file" in read_only.stderr
    assert out_of_range.returncode == 1 and "status_decimation out of range. Min: 1" in out_of_range.stderr
    assert unknown.returncode == 1 and "must be one of" in unknown.stderr


def test_setting_the_strategy_live_changes_what_the_controller_reports(suite):
    env, _, probe = suite
    result = ros2(env, "param", "set", "/ipcs/controller", "strategy", "hinf_tustin")
    assert result.returncode == 0 and "Set parameter successful" in result.stdout, result.stderr
    count = len(probe.statuses)
    probe.wait_for(lambda: any(s.strategy == "hinf_tustin" for s in probe.statuses[count:]), 30,
                   "a status with the new strategy")
    assert ros2(env, "param", "get", "/ipcs/controller", "strategy").stdout.strip() == \
        "String value is: hinf_tustin"
    answer = probe.call(SetStrategy, names.SET_STRATEGY, SetStrategy.Request(strategy="hybrid"))
    assert answer.success, answer.message
    assert parameter(probe, NODES[0], "strategy").string_value == "hybrid", \
        "the service and the parameter are one setting"


def test_safety_limits_change_only_while_the_driver_is_disarmed(suite):
    env, _, probe = suite
    assert not probe.armed()
    changed = ros2(env, "param", "set", "/ipcs/driver", "safety.watchdog_s", "0.06")
    assert changed.returncode == 0, changed.stderr
    assert parameter(probe, NODES[1], "safety.watchdog_s").double_value == 0.06
    armed = ros2(env, "service", "call", "/ipcs/driver/arm", "std_srvs/srv/Trigger")
    assert "success=True" in armed.stdout, armed.stdout + armed.stderr
    try:
        refused = ros2(env, "param", "set", "/ipcs/driver", "safety.watchdog_s", "0.05")
        assert refused.returncode == 1 and "only while disarmed" in refused.stderr, refused.stderr
    finally:
        probe.call(Trigger, names.DISARM)     # clean-up: `service call` is checked with the arm above
    assert parameter(probe, NODES[1], "safety.watchdog_s").double_value == 0.06, "the refused value is not applied"


def test_the_controller_is_a_managed_node_that_stops_with_a_zero_command(suite):
    env, _, probe = suite
    assert probe.call(GetState, f"{NODES[0]}/get_state").current_state.label == "active"
    probe.commands.clear()
    result = ros2(env, "lifecycle", "set", "/ipcs/controller", "deactivate")
    assert result.returncode == 0 and "Transitioning successful" in result.stdout, result.stderr
    assert ros2(env, "lifecycle", "get", "/ipcs/controller").stdout.strip() == "inactive [2]"
    assert probe.commands, "commands until the deactivation"
    last_answered, fx, fy = probe.commands[-1]
    assert fx == 0.0 and fy == 0.0, "the last command zeroes the output"
    # Lockstep: the driver goes on without an answer after lockstep_controller_timeout_s; the states it
    # publishes meanwhile are the ones an active controller would have answered.
    silent_since = len(probe.commands)
    probe.wait_for(lambda: sum(s.sample_counter > last_answered for s in probe.states[-50:]) >= UNANSWERED_STATES,
                   30, f"{UNANSWERED_STATES} states after the zero command")
    assert len(probe.commands) == silent_since, f"an inactive controller answers none of {UNANSWERED_STATES} states"
    result = ros2(env, "lifecycle", "set", "/ipcs/controller", "activate")
    assert result.returncode == 0, result.stderr
    probe.wait_for(lambda: len(probe.commands) > silent_since + 10, 30, "commands again after activate")


def test_standard_parameters_do_not_stop_a_node(suite):
    env, _, probe = suite
    common = ["-p", "start_type_description_service:=false", "-p", "use_sim_time:=true",
              "-p", "qos_overrides./parameter_events.publisher.depth:=100", "-p", "realtime_priority:=0"]
    runs = {
        "rig": [find_executable("ipcs_sim", "rig"), "--ros-args", "-r", "__ns:=/standard",
                "-p", "can_interface:=virtual", "-p", "can_channel:=standard", *common],
        "controller": [find_executable("ipcs_control", "controller"), "--ros-args", "-r", "__ns:=/standard", *common],
    }
    started = {name: subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
               for name, command in runs.items()}
    try:
        deadline = time.monotonic() + 60
        seen = set()
        while time.monotonic() < deadline and seen != {"/standard/rig", "/standard/controller"}:
            assert all(p.poll() is None for p in started.values()), \
                {n: p.stderr.read() for n, p in started.items() if p.poll() is not None}
            seen = {f"{ns}/{name}" for name, ns in probe.node.get_node_names_and_namespaces()} & \
                {"/standard/rig", "/standard/controller"}
            time.sleep(0.1)
        assert seen == {"/standard/rig", "/standard/controller"}
        # Answers from the nodes' executors: both finished their start-up with these parameters and spin.
        assert probe.call(GetState, "/standard/controller/get_state", timeout=60).current_state.label == "active"
        assert parameter(probe, "/standard/rig", "use_sim_time").bool_value
        assert all(p.poll() is None for p in started.values())
    finally:
        for process in started.values():
            process.terminate()
            process.wait(20)


def test_states_and_commands_carry_a_frame_id(suite):
    _, _, probe = suite
    probe.wait_for(lambda: probe.states, 10, "a state")
    assert probe.states[-1].header.frame_id == names.FRAME_TABLE
    assert math.isfinite(probe.states[-1].theta)


def test_the_controller_answers_commands_with_its_frame(suite):
    _, _, probe = suite
    received = []
    probe.node.create_subscription(ActuatorCommand, names.COMMAND, received.append, DEEP)
    probe.wait_for(lambda: received, 30, "a command")
    assert received[-1].header.frame_id == names.FRAME_TABLE


def test_the_marker_publisher_draws_the_live_joint_states_decimated(suite):
    env, _, probe = suite
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import MarkerArray
    arrays, joints = [], []
    probe.node.create_subscription(MarkerArray, names.ROBOT_MARKERS, arrays.append, 10)
    probe.node.create_subscription(JointState, names.JOINT_STATES, joints.append, DEEP)
    markers = subprocess.Popen([find_executable("ipcs_description", "robot_markers"), "--ros-args",
                                "-p", "period_s:=0.1"],
                               env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        probe.wait_for(lambda: len(arrays) >= 3, 60, "MarkerArrays from the joint states")
        arrays.clear()
        joints.clear()
        time.sleep(MARKER_WINDOW_S)     # the marker node's period is wall time: a wall-clock window
        assert markers.poll() is None, markers.stderr.read()
        received, samples = len(arrays), len(joints)
    finally:
        markers.terminate()
        markers.wait(20)
    assert 0 < received <= MARKER_WINDOW_S / 0.1 + 3, received     # at most one per period_s
    assert samples > 2 * received, (samples, received)       # decimated: fewer arrays than joint states
    last = arrays[-1]
    assert [m.header.frame_id for m in last.markers] == [names.FRAME_TABLE] * 4
    assert last.markers[3].pose.position.z > 0.0, "the head, above the table"
