"""What the benchmarks share: the suite started as users run it, and the benchmark's own ROS node.

`start_suite` starts the suite's processes through ipcs_bringup.stack.Stack (the one start-up of the
suite, also the integration tests' and the experiments'): hub, controller, rig and driver in this
order, each waited for on the graph before the next (the rig holds the pendulum until the driver
enables the card, so nothing moves before the controller is up). `BenchNode` follows commands,
states and diagnostics in a thread of its own.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
from pathlib import Path

from ipcs_bringup.stack import HUB_PRIORITY, Stack
from ipcs_bringup.suite import fifo_allowed
from ipcs_common import names
from ipcs_control.controller_node import DIAGNOSTIC_NAME as CONTROLLER_STATUS  # noqa: F401  (the benchmarks')
from ipcs_driver.driver_node import DIAGNOSTIC_NAME as DRIVER_STATUS  # noqa: F401
from ipcs_experiments.fullstack import start_managed_driver
from ipcs_model.params import load_rig_params
from ipcs_sim.rig_node import DIAGNOSTIC_NAME as RIG_STATUS  # noqa: F401

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results" / "bench"
PARAMS = load_rig_params()
DT = PARAMS.sample_time_s
DRIVER_ARMED = 2
# Balancing without the disturbance observer: with the card's one-sample hold the DOB of the default
# "hybrid" strategy drives both axes into a saturated limit cycle (docs/performance.md), which would end
# every run at a soft limit; timing, not control, is measured here.
STRATEGY = "hinf_tustin"
NEAR_UPRIGHT = [0.0, 0.0, math.radians(0.5), math.radians(-0.3), 0.0, 0.0, 0.0, 0.0]   # H-inf catches it at once
CONTROLLER_PRIORITY = 25         # the controller's realtime_priority default: between the rig's 20, the driver's 30
FIFO = fifo_allowed(1)


def write_result(result: dict, out: Path | None) -> dict:
    """Write a benchmark's result as JSON to `out` (none when it is None); the result, for the caller to return."""
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2))
    return result


def load_average() -> float:
    return round(os.getloadavg()[0], 2)


def _new_stack(bench, mode, log_dir, hub_priority, rig, driver, controller, controller_priority):
    """A Stack in a domain of its own (this process's ROS environment follows it) and each node's overrides."""
    stack = Stack(mode=mode, log_dir=Path(log_dir or RESULTS / "logs"), hub_priority=hub_priority)
    os.environ["ROS_DOMAIN_ID"] = str(stack.domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    stack.bench = bench
    params = {"rig": dict(rig or {}), "driver": dict(driver or {}),
              "controller": {"realtime_priority": controller_priority, **(controller or {})}}
    return stack, params


def start_suite(bench: BenchNode | None, mode: str = "realtime", rig: dict | None = None,
                driver: dict | None = None, controller: dict | None = None, log_dir: Path | None = None,
                controller_priority: int = CONTROLLER_PRIORITY, hub_priority: int = HUB_PRIORITY,
                nodes: tuple[str, ...] = ("controller", "rig", "driver"), wait_s: float = 60.0) -> Stack:
    """The suite's processes in a ROS domain of their own, `bench` (opened here) on the same domain.

    Parameters
    ----------
    bench : BenchNode | None
        The benchmark's node: it waits for each node on the graph before the next starts, and with a
        driver started with `autostart: false` configures and activates it once the controller follows it.
    mode : str
        "realtime" or "lockstep".
    rig, driver, controller : dict | None
        Each node's parameter overrides (over its package's file).
    log_dir : Path | None
        Each process's output (NAME.log).
    controller_priority : int
        The controller's realtime_priority (SCHED_FIFO for its executor and DDS threads); 0: normal.
    hub_priority : int
        SCHED_FIFO of the hub (it stands in for the CAN wire) where allowed, in either mode.
    nodes : tuple[str, ...]
        The nodes, in start order.
    wait_s : float
        Wall time each node may take to appear.

    Returns
    -------
    Stack
        Started; stop it with `stop_suite`.
    """
    stack, params = _new_stack(bench, mode, log_dir, hub_priority, rig, driver, controller, controller_priority)
    try:
        stack.start_hub()
        if bench is not None:
            bench.open(stack.domain_id)
        for name in nodes:
            stack.start(name, params[name])
            if bench is None:
                continue
            if name == "controller":
                bench.wait_publisher(names.COMMAND, wait_s, stack)
            elif name == "rig":
                bench.wait_publisher(names.RIG_TRUTH, wait_s, stack)
            elif name == "driver" and params["driver"].get("autostart") is False:
                bench.start_driver(stack, wait_s)
    except BaseException:
        stop_suite(stack)
        raise
    return stack


def start_composed(bench: BenchNode | None, mode: str = "realtime", rig: dict | None = None,
                   driver: dict | None = None, controller: dict | None = None, log_dir: Path | None = None,
                   controller_priority: int = CONTROLLER_PRIORITY, wait_s: float = 60.0) -> Stack:
    """The rig, the driver and the controller composed in one process (`ros2 run ipcs_bringup composed`).

    The same parameters as start_suite's; no hub (python-can's virtual bus inside the process). With a
    driver started with `autostart: false`, `bench` configures and activates it once the controller
    follows it. Returns a Stack whose one child is the composed process; stop it with `stop_suite`.
    """
    stack, params = _new_stack(bench, mode, log_dir, HUB_PRIORITY, rig, driver, controller, controller_priority)
    try:
        if bench is not None:
            bench.open(stack.domain_id)
        stack.start_composed(params)
        if bench is not None:
            bench.wait_publisher(names.COMMAND, wait_s, stack)
            if params["driver"].get("autostart") is False:
                bench.start_driver(stack, wait_s)
    except BaseException:
        stop_suite(stack)
        raise
    return stack


def stop_suite(stack: Stack) -> None:
    """Stop the processes, then the benchmark's node, and give the domain back."""
    try:
        stack.stop()
    finally:
        if getattr(stack, "bench", None) is not None:
            stack.bench.close()


class BenchNode:
    """Commands, states and diagnostics as they arrive, in a thread of its own."""

    def __init__(self, record_commands: bool = True, record_states: bool = True, record_rig_dac: bool = False) -> None:
        self.record_commands = record_commands
        self.record_states = record_states
        self.record_rig_dac = record_rig_dac
        self.rig_dac: list[tuple[float, int, int]] = []                 # (stamp_s, code_x, code_y): the card's output
        self.lock = threading.Lock()
        self.commands: list[tuple[int, float, float, float]] = []    # (state_sample_counter, fx, fy, wall)
        self.states = 0
        self.first_armed_counter: int | None = None
        self.last_state: tuple[int, int] | None = None                # (counter, driver_state)
        self.max_angle_rad = 0.0                                       # while armed
        self.armed_states = 0
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.node = None

    def open(self, domain_id: int) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from ipcs_common.client import BackgroundNode
        from ipcs_msgs.msg import ActuatorCommand, PendulumState
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:  # pragma: no cover
            EventsExecutor = None

        self.ros = BackgroundNode("ipcs_bench", domain_id)
        self.node = self.ros.node
        context = self.ros.context
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
        reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        if self.record_commands:
            self.node.create_subscription(ActuatorCommand, names.COMMAND, self._on_command, deep)
        self._state_sub = (self.node.create_subscription(PendulumState, names.STATE, self._on_state, deep)
                           if self.record_states else None)
        self.node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diagnostics, reliable)
        if self.record_rig_dac:
            changes = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.node.create_subscription(ActuatorCommand, names.RIG_DAC, self._on_rig_dac, changes)
        # Normal scheduling: the bench must not take CPU from the suite (its figures come from the hub's
        # timestamps and the nodes' own diagnostics, not from when this process gets to run).
        self.ros.start("bench-ros", executor=EventsExecutor(context=context) if EventsExecutor is not None
                       else SingleThreadedExecutor(context=context))

    def stop_states(self) -> None:
        """Stop following the 500 Hz states (once armed: the CAN tap gives the angles, at less cost)."""
        if self._state_sub is not None:
            self.node.destroy_subscription(self._state_sub)
            self._state_sub = None

    def _on_command(self, msg) -> None:
        with self.lock:
            self.commands.append((msg.state_sample_counter, msg.force_x, msg.force_y, time.time()))

    def _on_state(self, msg) -> None:
        with self.lock:
            self.states += 1
            self.last_state = (msg.sample_counter, msg.driver_state)
            if msg.driver_state == DRIVER_ARMED:
                self.armed_states += 1
                if self.first_armed_counter is None:
                    self.first_armed_counter = msg.sample_counter
                self.max_angle_rad = max(self.max_angle_rad, abs(msg.theta), abs(msg.phi))

    def _on_rig_dac(self, msg) -> None:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        with self.lock:
            self.rig_dac.append((stamp, msg.dac_code_x, msg.dac_code_y))

    def _on_diagnostics(self, msg) -> None:
        with self.lock:
            for status in msg.status:
                self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    def diag(self, name: str) -> dict[str, str]:
        with self.lock:
            return dict(self.diagnostics.get(name, {}))

    def fresh_diag(self, name: str, timeout: float = 3.0) -> dict[str, str]:
        with self.lock:
            self.diagnostics.pop(name, None)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            values = self.diag(name)
            if values:
                return values
            time.sleep(0.02)
        return {}

    def wait_publisher(self, topic: str, timeout: float, stack: Stack | None = None) -> None:
        deadline = time.monotonic() + timeout
        while self.node.count_publishers(topic) == 0:
            if time.monotonic() > deadline:
                raise RuntimeError(f"no publisher of {topic} after {timeout:g} s")
            if stack is not None:
                stack.check_alive()
            time.sleep(0.05)

    def start_driver(self, stack: Stack, timeout: float = 30.0) -> None:
        """configure + activate the driver (started with autostart: false) once the controller follows it,
        so that the card is enabled (and the rig lets the pendulum go) when a controller already answers."""
        from lifecycle_msgs.srv import ChangeState
        deadline = time.monotonic() + timeout
        while not any(info.node_name == "controller" for info in self.node.get_subscriptions_info_by_topic(
                names.STATE)) or self.node.count_subscribers(names.COMMAND) == 0:
            if time.monotonic() > deadline:
                raise RuntimeError("the controller and the driver did not match within the timeout")
            stack.check_alive()
            time.sleep(0.05)
        # The graph shows both endpoints before the two processes have matched each other: a controller
        # that answers late lets the pendulum fall before the driver can arm.
        time.sleep(2.5)
        client = self.node.create_client(ChangeState, names.DRIVER_CHANGE_STATE)
        try:
            start_managed_driver(client, ChangeState, timeout, stack.group)
        finally:
            self.node.destroy_client(client)

    def arm_driver(self, timeout: float = 5.0) -> bool:
        from std_srvs.srv import Trigger
        client = self.node.create_client(Trigger, names.ARM)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                return False
            future = client.call_async(Trigger.Request())
            deadline = time.monotonic() + timeout
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.01)
            return future.done() and future.result().success
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        if self.node is None:
            return
        self.ros.close()
        self.node = None
