"""What the rig, driver and fault tests share (test_rig_driver.py, test_faults.py): the processes and the probe.

`Stack` starts the CAN hub and the nodes (rig, driver, controller) one by one, from the installed
workspace with the packages' parameter files plus `-p` overrides; `Probe` is the test's own ROS
node: it records states, ground truth, the card's DAC output, the controller's commands and the
diagnostics, and can act as the controller. The `probe` fixture (conftest.py) makes probes and
closes them. Imported as a plain module: conftest.py puts this directory on sys.path (pytest runs
with --import-mode=importlib, which does not).
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.srv import ChangeState
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ipcs_bringup.processes import can_hub_command, free_tcp_port, remote_can_channel, wait_for_port
from ipcs_bringup.suite import fifo_allowed
from ipcs_common import names, qos
from ipcs_common.realtime import freeze_startup_objects
from ipcs_msgs.msg import ActuatorCommand, PendulumState

try:
    from rclpy.experimental import EventsExecutor
except ImportError:  # pragma: no cover
    EventsExecutor = None

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "ros2_ws" / "src"
CONFIG = {"rig": SRC / "ipcs_sim" / "config" / "rig.yaml", "driver": SRC / "ipcs_driver" / "config" / "driver.yaml",
          "controller": SRC / "ipcs_control" / "config" / "controller.yaml"}
EXECUTABLES = {"rig": ("ipcs_sim", "rig"), "driver": ("ipcs_driver", "driver"),
               "controller": ("ipcs_control", "controller")}
RIG_STATUS = names.RIG_DIAGNOSTIC
DRIVER_STATUS = names.DRIVER_DIAGNOSTIC
PROBE_PRIORITY = 10               # SCHED_FIFO of the probe's executor: a test controller answers in time
HUB_PRIORITY = 10                 # the hub stands in for the CAN wire


FIFO_ALLOWED = fifo_allowed(max(PROBE_PRIORITY, HUB_PRIORITY))


def installed(package: str, name: str) -> str:
    for prefix in os.environ["AMENT_PREFIX_PATH"].split(":"):
        path = Path(prefix) / "lib" / package / name
        if path.exists():
            return str(path)
    raise FileNotFoundError(f"{package}/{name} is not installed")


def ros_args(params: dict, params_file: Path | None) -> list[str]:
    args = ["--ros-args"] + (["--params-file", str(params_file)] if params_file else [])
    for key, value in params.items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, (list, tuple)):
            text = "[" + ", ".join(repr(float(v)) for v in value) + "]"
        else:
            text = str(value)
        args += ["-p", f"{key}:={text}"]
    return args


def _keep_last(depth: int, reliable: bool, durability=DurabilityPolicy.VOLATILE) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, durability=durability,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def codes_of(msg) -> tuple[int, int]:
    return (msg.dac_code_x, msg.dac_code_y)


class Stack:
    """The hub and the nodes of one test in one ProcessGroup, started one by one with the packages' files.

    Every node asks for its own SCHED_FIFO priority (realtime_priority: rig 20, controller 25, driver 30);
    the hub, which has no such parameter, runs under chrt when the OS allows it."""

    def __init__(self, processes, port: int | None = None, hub_channel: str = "ipcs") -> None:
        self.processes = processes
        self.port = port or free_tcp_port()
        self.channel = remote_can_channel(self.port)
        self.hub_channel = hub_channel
        self.children = {}
        self.hub_starts = 0

    def start_hub(self):
        self.hub_starts += 1
        command = can_hub_command(self.port, self.hub_channel, HUB_PRIORITY if FIFO_ALLOWED else 0)
        label = "can_hub" if self.hub_starts == 1 else f"can_hub_{self.hub_starts}"
        self.children["can_hub"] = self.processes.start(label, command)
        wait_for_port(self.port)
        return self.children["can_hub"]

    def start(self, name: str, params: dict | None = None, label: str | None = None):
        params = dict(params or {})
        if name in ("rig", "driver"):
            params = {"can_channel": self.channel, **params}
        command = [installed(*EXECUTABLES[name]), *ros_args(params, CONFIG[name])]
        self.children[name] = self.processes.start(label or name, command)
        return self.children[name]

    def check_alive(self) -> None:
        for name, child in self.children.items():
            code = child.process.poll()
            if code is not None:
                raise AssertionError(f"{name} exited with {code}:\n{self.processes.log_tail(child)}")


class TestNode:
    """A test's own ROS node in its own context, spun by a background thread."""

    def __init__(self, name: str, domain_id: int | None = None) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context, start_parameter_services=False)
        self.lock = threading.Lock()

    def start_spinning(self, executor) -> None:
        self.executor = executor
        self.executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # shutting down
                if self._running:
                    raise

    def call(self, srv_type, service: str, request=None, timeout: float = 10.0):
        client = self.node.create_client(srv_type, service)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise AssertionError(f"service {service} is not available")
            future = client.call_async(request if request is not None else srv_type.Request())
            deadline = time.monotonic() + timeout
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.005)
            if not future.done():
                raise AssertionError(f"service {service} did not answer within {timeout:g} s")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self._running = False
        self._thread.join(2.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


class Probe(TestNode):
    """The test's ROS node. `answer(state_msg) -> (fx, fy) | None` makes it a controller.

    Records the driver's states (and when they came), and if asked the rig's ground truth (reliable: a
    lockstep comparison needs every sample), the controller's commands, the driver's DAC frames; always
    the card's DAC output changes and the diagnostics."""

    def __init__(self, name: str = "rig_test_probe", domain_id: int | None = None, answer=None,
                 truth: bool = False, commands: bool = False, driver_dac: bool = False) -> None:
        # The test process's own start-up objects (pytest, hypothesis, scipy, ...: about 95 000) out of the
        # garbage collector, as the nodes do: a full collection of them took 50 ms, and a test controller
        # that pauses for that under load misses the driver's lockstep timeout (0.2 s).
        freeze_startup_objects()
        super().__init__(name, domain_id)
        self.states: list[PendulumState] = []
        self.state_times: list[float] = []                     # time.monotonic() at receipt
        self.truth: list[PendulumState] = []
        self.rig_dac: list[ActuatorCommand] = []
        self.driver_dac: list[ActuatorCommand] = []
        self.commands: list[tuple[int, float, float]] = []     # the controller's: (state_sample_counter, fx, fy)
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.answer = answer
        self.sequence = 0
        self.last_command_wall: float | None = None            # time.time() of the latest command published
        deep, reliable, deep_reliable = _keep_last(500, False), _keep_last(200, True), _keep_last(1000, True)
        latched = _keep_last(100, True, DurabilityPolicy.TRANSIENT_LOCAL)
        self.command_pub = self.node.create_publisher(ActuatorCommand, names.COMMAND, qos.CONTROL) \
            if answer is not None else None
        self.node.create_subscription(PendulumState, names.STATE, self._on_state, deep)
        if truth:
            self.node.create_subscription(PendulumState, names.RIG_TRUTH, self._on_truth, deep_reliable)
        if commands:
            self.node.create_subscription(ActuatorCommand, names.COMMAND, self._on_command, deep)
        if driver_dac:
            self.node.create_subscription(ActuatorCommand, names.DAC, self._on_driver_dac, deep)
        self.node.create_subscription(ActuatorCommand, names.RIG_DAC, self._on_rig_dac, latched)
        self.node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diagnostics, reliable)
        self.start_spinning(EventsExecutor(context=self.context) if EventsExecutor is not None
                            else SingleThreadedExecutor(context=self.context))

    def _spin(self) -> None:
        if FIFO_ALLOWED:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PROBE_PRIORITY))
        super()._spin()

    def _on_state(self, msg: PendulumState) -> None:
        if self.answer is not None:
            forces = self.answer(msg)
            if forces is not None:
                self.publish_command(*forces, answers=msg.sample_counter, stamp=msg.header.stamp)
        with self.lock:
            self.states.append(msg)
            self.state_times.append(time.monotonic())

    def _on_truth(self, msg) -> None:
        with self.lock:
            self.truth.append(msg)

    def _on_command(self, msg) -> None:
        with self.lock:
            self.commands.append((msg.state_sample_counter, msg.force_x, msg.force_y))

    def _on_rig_dac(self, msg) -> None:
        with self.lock:
            self.rig_dac.append(msg)

    def _on_driver_dac(self, msg) -> None:
        with self.lock:
            self.driver_dac.append(msg)

    def _on_diagnostics(self, msg) -> None:
        with self.lock:
            for status in msg.status:
                self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    def publish_command(self, fx: float, fy: float, answers: int = 0, stamp=None) -> None:
        msg = ActuatorCommand()
        msg.header.stamp = stamp if stamp is not None else self.node.get_clock().now().to_msg()
        self.sequence += 1
        msg.sequence = self.sequence
        msg.state_sample_counter = answers
        msg.force_x, msg.force_y = float(fx), float(fy)
        self.command_pub.publish(msg)
        self.last_command_wall = time.time()

    def wait_for(self, predicate, timeout: float, what: str, stack: Stack | None = None):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            if stack is not None:
                stack.check_alive()
            time.sleep(0.02)
        raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")

    def fresh_diag(self, status: str, timeout: float = 3.0) -> dict[str, str]:
        """The next diagnostics of `status` published after now."""
        with self.lock:
            self.diagnostics.pop(status, None)
        return self.wait_for(lambda: self.diagnostics.get(status), timeout, f"diagnostics '{status}'")

    def latest_diag(self, status: str) -> dict[str, str]:
        """The latest diagnostics of `status` seen (empty if none), without waiting."""
        with self.lock:
            return dict(self.diagnostics.get(status, {}))

    def armed(self) -> bool:
        with self.lock:
            return bool(self.states) and self.states[-1].driver_state == PendulumState.DRIVER_ARMED

    def snapshot(self):
        with self.lock:
            return list(self.states), list(self.truth), list(self.rig_dac)

    def change_driver_state(self, transition_id: int) -> bool:
        request = ChangeState.Request()
        request.transition.id = transition_id
        return self.call(ChangeState, names.DRIVER_CHANGE_STATE, request).success

