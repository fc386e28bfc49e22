"""What the rig, driver and fault tests share (test_rig_driver.py, test_faults.py): the probe.

The processes come from ipcs_bringup.stack.Stack (the one start-up of the suite, also the benchmarks'
and the experiments'), in the test's `processes` group; `Probe` is the test's own ROS node: it
records states, ground truth, the card's DAC output, the controller's commands and the
diagnostics, and can act as the controller. The `probe` fixture (conftest.py) makes probes and
closes them. Imported as a plain module: conftest.py puts this directory on sys.path (pytest runs
with --import-mode=importlib, which does not).
"""

from __future__ import annotations

import os
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.srv import ChangeState
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ipcs_bringup.stack import HUB_PRIORITY, Stack
from ipcs_bringup.suite import fifo_allowed
from ipcs_common import names, qos
from ipcs_common.realtime import freeze_startup_objects
from ipcs_msgs.msg import ActuatorCommand, PendulumState

try:
    from rclpy.experimental import EventsExecutor
except ImportError:  # pragma: no cover
    EventsExecutor = None

PROBE_PRIORITY = 10               # SCHED_FIFO of the probe's executor: a test controller answers in time
FIFO_ALLOWED = fifo_allowed(max(PROBE_PRIORITY, HUB_PRIORITY))


def wait_for_line(process, prefix, timeout):
    """The first line a child process prints that starts with `prefix` (AssertionError after `timeout` s)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = process.stdout.readline().decode()
        if line.startswith(prefix):
            return line.strip()
        if not line and process.poll() is not None:
            break
    raise AssertionError(f"publisher did not print '{prefix}...' within {timeout} s")


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def codes_of(msg) -> tuple[int, int]:
    return (msg.dac_code_x, msg.dac_code_y)


def _keep_last(depth: int, reliable: bool, durability=DurabilityPolicy.VOLATILE) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, durability=durability,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)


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
    the card's DAC output changes and the diagnostics. `controller_once_truth_flows`: publish no command
    (so a lockstep driver waits) until the truth subscription is matched."""

    def __init__(self, name: str = "rig_test_probe", domain_id: int | None = None, answer=None,
                 truth: bool = False, commands: bool = False, driver_dac: bool = False,
                 controller_once_truth_flows: bool = False) -> None:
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
        self.command_pub = None
        self.node.create_subscription(PendulumState, names.STATE, self._on_state, deep)
        truth_sub = self.node.create_subscription(PendulumState, names.RIG_TRUTH, self._on_truth, deep_reliable) \
            if truth else None
        if answer is not None and truth_sub is not None and controller_once_truth_flows:
            # A lockstep driver lets the plant go once a controller is matched; on a loaded machine the truth
            # matched up to 3 s after the state (CI: none of 1500 samples in common between two runs). With the
            # rig and the driver started together (composed) the probe shows itself as a controller only once the
            # truth flows to it; started apart, test_rig_driver.follow_truth waits before starting the driver.
            threading.Thread(target=self._become_controller_after, args=(truth_sub,), daemon=True).start()
        elif answer is not None:
            self._become_controller()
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

    def _become_controller(self) -> None:
        self.command_pub = self.node.create_publisher(ActuatorCommand, names.COMMAND, qos.CONTROL)

    def _become_controller_after(self, truth_sub, settle_s: float = 0.5, timeout_s: float = 60.0) -> None:
        """Publish commands once `truth_sub` is matched and `settle_s` has passed (the writer's side too)."""
        deadline = time.monotonic() + timeout_s
        while truth_sub.get_publisher_count() == 0 and time.monotonic() < deadline and self.context.ok():
            time.sleep(0.02)
        time.sleep(settle_s)
        if self.context.ok():
            self._become_controller()

    def _on_state(self, msg: PendulumState) -> None:
        if self.answer is not None and self.command_pub is not None:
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

    def fresh_diag(self, status: str, timeout: float = 10.0) -> dict[str, str]:
        """The next diagnostics of `status` published after now.

        The timeout is a hang guard. Diagnostics are reliable and ordered: one lost datagram holds back every
        later message of that node until Fast DDS repairs it at the writer's next heartbeat (every 3 s), so
        the next one can come 1 s (the period) + 3 s after the pop. With 3 s here the lockstep fuzz test once
        missed the rig's (fresh clone, quiet machine, 2026-12-18); its intervals were 1.000-1.001 s otherwise.
        """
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

