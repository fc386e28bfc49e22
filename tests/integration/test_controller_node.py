"""The controller node over real DDS: the test publishes states, the node (another process) answers.

Expected laws follow from the controller's own switching thresholds and the force signs from
the linear model of eq. (13), not from figures written into the test.
"""

from __future__ import annotations

import math
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from harness import TestNode
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from ipcs_bringup.launcher import find_executable
from ipcs_bringup.suite import NODES
from ipcs_common import names, qos
from ipcs_control.controller_node import DIAGNOSTIC_NAME
from ipcs_control.design import controller_config
from ipcs_model.actuator import force_to_volts, volts_to_code
from ipcs_model.linear import linear_axis_model
from ipcs_model.params import load_rig_params
from ipcs_msgs.msg import ActuatorCommand, ControllerStatus, PendulumState, Setpoint
from ipcs_msgs.srv import SetStrategy

pytestmark = pytest.mark.integration

CONTROLLER_YAML = Path(__file__).resolve().parents[2] / "ros2_ws" / "src" / "ipcs_control" / "config" / \
    "controller.yaml"
PARAMS = load_rig_params()
CONFIG = controller_config()
T = PARAMS.sample_time_s
HINF, FL, SWING_UP = (ControllerStatus.LAW_HINF, ControllerStatus.LAW_FEEDBACK_LINEARIZATION,
                      ControllerStatus.LAW_SWING_UP)
OFF, FAULT = ControllerStatus.LAW_OFF, ControllerStatus.LAW_FAULT
SMALL, LARGE = math.radians(2.0), math.radians(6.0)


def restoring_sign(axis: str, angle: float) -> float:
    """The force sign that pushes the angle back toward upright in the linear model: B's angle row."""
    b_angle = linear_axis_model(PARAMS, axis).B[3, 0]
    assert b_angle != 0.0
    return -np.sign(b_angle) * np.sign(angle)


class Client(TestNode):
    """The test's node: publishes states and setpoints, records commands, status and diagnostics."""

    def __init__(self) -> None:
        super().__init__("controller_test_client")
        deep_best_effort = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                      reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
        deep_reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                   reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        self.commands: dict[int, ActuatorCommand] = {}
        self.sequences: list[int] = []
        self.statuses: list[ControllerStatus] = []
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.state_pub = self.node.create_publisher(PendulumState, names.STATE, qos.SENSOR_DATA)
        self.setpoint_pub = self.node.create_publisher(Setpoint, names.SETPOINT, qos.RELIABLE)
        self.command_sub = self.node.create_subscription(ActuatorCommand, names.COMMAND, self._on_command,
                                                         deep_best_effort)
        self.status_sub = self.node.create_subscription(ControllerStatus, names.CONTROLLER_STATUS,
                                                        self._on_status, deep_reliable)
        self.node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diagnostics, deep_reliable)
        self.start_spinning(SingleThreadedExecutor(context=self.context))

    def _on_command(self, msg: ActuatorCommand) -> None:
        with self.lock:
            self.commands[msg.state_sample_counter] = msg
            self.sequences.append(msg.sequence)

    def _on_status(self, msg: ControllerStatus) -> None:
        with self.lock:
            self.statuses.append(msg)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        with self.lock:
            for status in msg.status:
                self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    def wait_for(self, predicate, timeout: float, what: str, processes=None):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                value = predicate()
            if value:
                return value
            if processes is not None and processes.exited():
                child = processes.exited()[0]
                raise AssertionError(f"{child.name} exited with {child.process.poll()}:\n"
                                     f"{processes.log_tail(child)}")
            time.sleep(0.002)
        raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")

    def wait_connected(self, processes) -> None:
        self.wait_for(lambda: (self.state_pub.get_subscription_count() > 0
                               and self.command_sub.get_publisher_count() > 0
                               and self.status_sub.get_publisher_count() > 0), 30.0, "the controller", processes)
        time.sleep(0.3)    # let discovery settle both ways

    def state(self, counter: int, theta: float = 0.0, phi: float = 0.0, x: float = 0.0, y: float = 0.0,
              driver_state: int = PendulumState.DRIVER_ARMED) -> PendulumState:
        msg = PendulumState(sample_counter=counter, x=x, y=y, theta=theta, phi=phi, driver_state=driver_state)
        ns = counter * round(T * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        return msg

    def exchange(self, msg: PendulumState, with_status: bool = True, timeout: float = 10.0, resend_s: float = 2.0):
        """Publish a state, return (command, status) answering it; republish if a best-effort sample was lost.

        A republished state that was not lost is a second control step for the node: on a busy machine
        (load 8-9) an answer took over 0.5 s, and the status decimation counted one step more. Loopback
        loses a sample far less often than a busy machine delays one, hence the long resend_s."""
        counter = msg.sample_counter
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.state_pub.publish(msg)
            resend = time.monotonic() + resend_s
            while time.monotonic() < min(resend, deadline):
                with self.lock:
                    command = self.commands.get(counter)
                    status = next((s for s in reversed(self.statuses) if s.header.stamp == msg.header.stamp), None)
                if command is not None and (status is not None or not with_status):
                    return command, status
                time.sleep(0.0002)
        raise AssertionError(f"no answer to the state with sample_counter {counter} within {timeout:g} s")

    def fresh_diagnostics(self, timeout: float = 10.0) -> dict[str, str]:
        """The controller's next diagnostics (a hang guard: harness.Probe.fresh_diag says why 10 s)."""
        with self.lock:
            self.diagnostics.pop(DIAGNOSTIC_NAME, None)
        return self.wait_for(lambda: self.diagnostics.get(DIAGNOSTIC_NAME), timeout, "the controller's diagnostics")



@pytest.fixture
def client(ros_env):
    c = Client()
    yield c
    c.close()


def start_controller(processes, **params):
    args = ["--ros-args", "--params-file", str(CONTROLLER_YAML), "-p", "use_sim_time:=true"]
    for key, value in params.items():
        args += ["-p", f"{key}:={str(value).lower() if isinstance(value, bool) else value}"]
    return processes.start("controller", [find_executable(*NODES["controller"]), *args])


def check_command(command: ActuatorCommand, state: PendulumState) -> None:
    assert command.state_sample_counter == state.sample_counter
    assert command.header.stamp == state.header.stamp
    for axis, force, volts, code in (("x", command.force_x, command.volts_x, command.dac_code_x),
                                     ("y", command.force_y, command.volts_y, command.dac_code_y)):
        assert math.isfinite(force)
        assert volts == pytest.approx(force_to_volts(PARAMS, axis, force), abs=1e-12)
        assert code == volts_to_code(PARAMS, volts)


def test_answers_each_state_with_the_law_and_the_sign_of_the_model(processes, client):
    switching = CONFIG["switching"]
    # The test's angles sit inside the regions the configuration defines.
    assert SMALL < math.radians(switching["hinf_enter_deg"])
    assert math.radians(switching["hinf_exit_deg"]) < LARGE < math.radians(switching["fl_max_deg"])
    start_controller(processes, auto_arm=True)
    client.wait_connected(processes)
    counter = 100

    def arm_then(**state):
        nonlocal counter
        assert client.call(Trigger, names.CONTROLLER_ARM).success
        counter += 1
        msg = client.state(counter, **state)
        command, status = client.exchange(msg)
        check_command(command, msg)
        return command, status

    # Per axis: H-inf on the small angle, feedback linearization on the large one; both signs restoring.
    for theta, phi, laws in ((SMALL, LARGE, (HINF, FL)), (-LARGE, -SMALL, (FL, HINF))):
        command, status = arm_then(theta=theta, phi=phi)
        assert (status.law_x, status.law_y) == laws, (theta, phi)
        assert np.sign(command.force_x) == restoring_sign("x", theta) != 0
        assert np.sign(command.force_y) == restoring_sign("y", phi) != 0
        assert status.strategy == "hybrid"
        assert status.compute_time_us > 0.0

    # At rest on the theta stop: swing-up, whose first push goes the configured way.
    stop = math.radians(PARAMS.pendulum.stop_angle_deg)
    command, status = arm_then(theta=stop)
    assert status.law_x == SWING_UP and status.law_y == HINF
    toward_head = 1.0 if CONFIG["swing_up"]["first_push"] == "toward_head" else -1.0
    assert np.sign(command.force_x) == toward_head * np.sign(stop)

    # A driver that is not armed: zero force, law OFF; armed again, the controller re-arms (auto_arm).
    counter += 1
    command, status = client.exchange(client.state(counter, theta=SMALL, driver_state=PendulumState.DRIVER_DISARMED))
    assert (command.force_x, command.force_y, status.law_x, status.law_y) == (0.0, 0.0, OFF, OFF)
    counter += 1
    command, status = client.exchange(client.state(counter, theta=SMALL))
    assert (status.law_x, status.law_y) == (HINF, HINF) and command.force_x != 0.0

    # Non-finite input: zero force and FAULT, latched until the arm service.
    counter += 1
    nan_state = client.state(counter, theta=SMALL)
    nan_state.theta_dot = float("nan")
    command, status = client.exchange(nan_state)
    assert (command.force_x, command.force_y, status.law_x, status.law_y) == (0.0, 0.0, FAULT, FAULT)
    assert (command.dac_code_x, command.dac_code_y) == (0, 0)
    counter += 1
    command, status = client.exchange(client.state(counter, theta=SMALL))
    assert (command.force_x, status.law_x, status.law_y) == (0.0, FAULT, FAULT)
    command, status = arm_then(theta=SMALL)
    assert (status.law_x, status.law_y) == (HINF, HINF)

    # Strategies: a known name switches, an unknown one is refused and changes nothing.
    reply = client.call(SetStrategy, names.SET_STRATEGY, SetStrategy.Request(strategy="hinf_tustin"))
    assert reply.success, reply.message
    counter += 1
    assert client.exchange(client.state(counter, theta=SMALL))[1].strategy == "hinf_tustin"
    reply = client.call(SetStrategy, names.SET_STRATEGY, SetStrategy.Request(strategy="no_such_strategy"))
    assert not reply.success and "no_such_strategy" in reply.message
    counter += 1
    assert client.exchange(client.state(counter, theta=SMALL))[1].strategy == "hinf_tustin"

    # A setpoint beyond the table is refused (counted in the diagnostics).
    client.setpoint_pub.publish(Setpoint(x_d=PARAMS.hardware.table_travel_m, y_d=0.0))
    deadline = time.monotonic() + 10.0
    while client.fresh_diagnostics().get("rejected_setpoints") != "1":
        assert time.monotonic() < deadline, "the out-of-range setpoint was not rejected"

    # Lockstep-like burst near upright: every state answered; the node's step and callback times.
    sent = 500
    started = time.monotonic()
    for k in range(sent):
        counter += 1
        msg = client.state(counter, theta=SMALL * math.cos(0.05 * k), phi=-0.5 * SMALL * math.sin(0.05 * k))
        check_command(client.exchange(msg, with_status=False)[0], msg)
    round_trip_ms = (time.monotonic() - started) / sent * 1e3
    with client.lock:
        sequences = list(client.sequences)
    assert all(b > a for a, b in zip(sequences, sequences[1:])), "sequence must increase with every command"
    diag = client.fresh_diagnostics()
    assert int(diag["cycles"]) >= counter - 100
    assert diag["strategy"] == "hinf_tustin" and diag["running"] == "True"
    figures = {k: float(diag[k]) for k in ("compute_time_p50_us", "compute_time_p99_us", "compute_time_max_us",
                                           "callback_time_p50_us", "callback_time_p99_us", "callback_time_max_us")}
    assert 0 < figures["compute_time_p50_us"] <= figures["compute_time_p99_us"] <= figures["compute_time_max_us"]
    assert figures["compute_time_p50_us"] <= figures["callback_time_p50_us"]
    print(f"\ncontroller node: round trip {round_trip_ms:.2f} ms/state over {sent} states; {figures}; "
          f"design {diag['design_time_ms']} ms")


def test_status_decimation_keeps_law_changes(processes, client):
    start_controller(processes, status_decimation=5)
    client.wait_connected(processes)
    for counter in range(1, 21):
        client.exchange(client.state(counter, theta=SMALL), with_status=False)
    client.exchange(client.state(21, theta=LARGE), with_status=True)   # a law change is published at once
    time.sleep(0.3)
    with client.lock:
        stamps = [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in client.statuses]
    step = round(T * 1e9)
    # The first step (a law change from none), every fifth, and the change to feedback linearization.
    assert [s // step for s in stamps] == [1, 5, 10, 15, 20, 21]


BAD_PARAMS = {
    "not YAML": ("/**:\n  ros__parameters:\n    strategy: [hybrid\n", "not valid YAML"),
    "unknown key": ("/**:\n  ros__parameters:\n    hinf:\n      gamma: 1.2\n", "parameter 'hinf.gamma'"),
    "wrong type": ("/**:\n  ros__parameters:\n    hinf:\n      w1_gain: big\n", "parameter 'hinf.w1_gain'"),
    "integer for a float": ("/**:\n  ros__parameters:\n    hinf:\n      w2_angle: 90\n",
                            "parameter 'hinf.w2_angle'"),
    "gamma below optimal": ("/**:\n  ros__parameters:\n    hinf:\n      gamma_factor: 0.5\n",
                            "parameter 'hinf.gamma_factor'"),
    "switching order": ("/**:\n  ros__parameters:\n    switching:\n      hinf_exit_deg: 20.0\n",
                        "parameter 'switching'"),
    "DOB above Nyquist": ("/**:\n  ros__parameters:\n    dob:\n      cutoff_hz: 300.0\n",
                          "parameter 'dob.cutoff_hz'"),
    "unknown strategy": ("/**:\n  ros__parameters:\n    strategy: fastest\n", "parameter 'strategy'"),
    "missing rig file": ("/**:\n  ros__parameters:\n    rig_params_file: /nonexistent/rig.yaml\n",
                         "parameter 'rig_params_file'"),
    "zero decimation": ("/**:\n  ros__parameters:\n    status_decimation: 0\n", "parameter 'status_decimation'"),
}


def test_bad_parameters_exit_2_with_one_line(ros_env, tmp_path):
    # All at once: each process spends its time importing, not waiting.
    running = {}
    try:
        for case, (text, _) in BAD_PARAMS.items():
            path = tmp_path / f"{case.replace(' ', '_')}.yaml"
            path.write_text(text)
            running[case] = subprocess.Popen([find_executable(*NODES["controller"]), "--ros-args",
                                              "--params-file", str(path)], env=ros_env, stdout=subprocess.PIPE,
                                             stderr=subprocess.PIPE, text=True, start_new_session=True)
        for case, process in running.items():
            stdout, stderr = process.communicate(timeout=60)
            expected = BAD_PARAMS[case][1]
            assert process.returncode == 2, (case, stderr)
            lines = stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("controller: error: ") and expected in lines[0], \
                (case, stderr)
            assert "Traceback" not in stdout + stderr, case
    finally:
        for process in running.values():
            if process.poll() is None:
                process.kill()
                process.wait()
