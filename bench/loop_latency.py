"""Benchmark (not a test): the 500 Hz loop in real time, sample -> DAC, measured from the CAN traffic.

    python bench/loop_latency.py [--seconds 60] [--out results/bench/loop_latency.json]

The suite runs as users run it (CAN hub, rig, driver, controller: separate processes, DDS on
loopback in a domain of its own), balancing the pendulum from near upright with the hybrid
controller. A CAN tap (a python-can-remote client on the hub) records every frame with the hub's
own timestamp, taken when the hub received the frame from its sender; a DDS subscriber records
the controller's commands. The answer to sample k is the first command frame after sample k's
first frame that carries the codes the driver makes of the controller's answer to k (the driver's
conversion, recomputed here), so the keep-alive frames the driver sends for a late sample are
not mistaken for answers.

Measured: latency = hub time of the answer frame - hub time of sample k's first frame. That is
hub -> driver, the driver, DDS, the controller, DDS, the driver, driver -> hub; it leaves out the
two legs rig -> hub and hub -> rig (one hub relay each). The rig's own figure over both legs
(`command_after_tick`, which counts every command frame after the latest tick, keep-alives included,
so a late answer shows as an early one) is reported next to it; the difference of the medians is
the two legs' share.

A late cycle is an answer after 1 ms; a deadline miss an answer that comes after the next
sample's first frame (the card applies it one sample late) or never comes.

The module also holds the pieces the other benchmarks share (Stack, BenchNode, CanTap).
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import os
import statistics
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results" / "bench"
SRC = ROOT / "ros2_ws" / "src"

from ipcs_bringup.launcher import child_specs  # noqa: E402
from ipcs_bringup.processes import (  # noqa: E402
    DomainLease,
    ProcessGroup,
    can_hub_command,
    ros_environment,
    wait_for_port,
)
from ipcs_bringup.suite import SuiteOptions, build_suite, fifo_allowed, package_config  # noqa: E402
from ipcs_card.protocol import CardProtocolConfig  # noqa: E402
from ipcs_common import names  # noqa: E402
from ipcs_model.actuator import force_to_volts, volts_to_code  # noqa: E402
from ipcs_model.params import load_rig_params  # noqa: E402

PARAMS = load_rig_params()
DT = PARAMS.sample_time_s
PROTOCOL = CardProtocolConfig()
DRIVER_STATUS = names.DRIVER_DIAGNOSTIC
RIG_STATUS = names.RIG_DIAGNOSTIC
CONTROLLER_STATUS = "controller: hybrid control"
DRIVER_ARMED = 2
LATE_S = 1e-3
# Balancing without the disturbance observer: with the card's one-sample hold the DOB of the default
# "hybrid" strategy drives both axes into a saturated limit cycle (docs/performance.md), which would end
# every run at a soft limit; timing, not control, is measured here.
STRATEGY = "hinf_tustin"
# A rig or hub stall on this shared machine trips the default 20 ms sample timeout several times a
# minute; the run reports those gaps (sample_gaps_at_the_hub) instead of ending at the first. The
# watchdog (the controller's side) keeps its default.
SAMPLE_TIMEOUT_S = 0.2
NEAR_UPRIGHT = [0.0, 0.0, math.radians(0.5), math.radians(-0.3), 0.0, 0.0, 0.0, 0.0]   # H-inf catches it at once
CONFIG_FILES = {"rig": ("ipcs_sim", "rig"), "driver": ("ipcs_driver", "driver"),
                "controller": ("ipcs_control", "controller")}
OVERLAY_NODE = {"rig": "/**", "driver": "/**", "controller": "/**"}


FIFO = fifo_allowed(1)


def set_fifo(priority: int) -> None:
    """SCHED_FIFO for the calling thread when the OS allows it (the bench's CAN tap, like the rig's threads)."""
    if FIFO and priority:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))


def load_average() -> float:
    return round(os.getloadavg()[0], 2)


# ---------------------------------------------------------------- the suite's processes

@dataclass
class Stack:
    """Hub, controller, rig and driver started in this order (the rig holds the pendulum until the driver
    enables the card, so nothing moves before the controller is up). Parameters: the packages' files plus
    one overlay per node. `hub_priority`: SCHED_FIFO for the hub, which stands in for a CAN wire;
    `controller_priority`: the controller's realtime_priority (SCHED_FIFO for its executor and DDS threads;
    25, its default, is between the rig's 20 and the driver's 30); 0 runs it with normal scheduling."""

    mode: str = "realtime"
    rig: dict = field(default_factory=dict)
    driver: dict = field(default_factory=dict)
    controller: dict = field(default_factory=dict)
    log_dir: Path | None = None
    hub_priority: int = 10
    controller_priority: int = 25    # the controller's realtime_priority parameter
    nodes: tuple[str, ...] = ("controller", "rig", "driver")

    def start(self, bench: BenchNode | None = None, wait_s: float = 60.0) -> None:
        self.lease = DomainLease()
        self.env = ros_environment(self.lease.domain_id)
        os.environ["ROS_DOMAIN_ID"] = str(self.lease.domain_id)
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.log_dir = Path(self.log_dir or RESULTS / "logs")
        self.log_dir.mkdir(parents=True, exist_ok=True)
        files = {}
        for name, (package, executable) in CONFIG_FILES.items():
            values = {"rig": self.rig, "driver": self.driver,
                      "controller": {"realtime_priority": self.controller_priority, **self.controller}}[name]
            overlay = self.log_dir / f"{name}_overlay.yaml"
            overlay.write_text(yaml.safe_dump({OVERLAY_NODE[name]: {"ros__parameters": values}}))
            files[name] = tuple(f for f in (package_config(package, executable), str(overlay)) if f)
        # The bench sets the hub's priority itself, in either mode (the suite's own only applies in real time).
        self.suite = build_suite(SuiteOptions(mode=self.mode, params_files=files, hub_priority=0))
        self.specs = {spec.name: spec for spec in child_specs(self.suite)}
        self.group = ProcessGroup(env=self.env, log_dir=self.log_dir)
        hub = can_hub_command(self.suite.hub.port, self.suite.hub.channel, self.hub_priority if FIFO else 0)
        self.children = {"can_hub": self.group.start("can_hub", hub)}
        wait_for_port(self.suite.hub.port, timeout=30.0)
        self.bench = bench
        if bench is not None:
            bench.open(self.lease.domain_id)
        for name in self.nodes:
            self.children[name] = self.group.start(name, self.specs[name].command)
            if name == "controller" and bench is not None:
                bench.wait_publisher("/ipcs/command", wait_s, self)
            if name == "rig" and bench is not None:
                bench.wait_publisher("/ipcs/rig/true_state", wait_s, self)
            if name == "driver" and bench is not None and self.driver.get("autostart") is False:
                bench.start_driver(self, wait_s)

    @property
    def channel(self) -> str:
        return self.suite.hub.url

    def pids(self) -> dict[str, int]:
        return {name: child.process.pid for name, child in self.children.items()}

    def check_alive(self) -> None:
        for name, child in self.children.items():
            code = child.process.poll()
            if code is not None:
                raise RuntimeError(f"{name} exited with code {code}:\n{self.group.log_tail(child, 15)}")

    def stop(self) -> None:
        try:
            self.group.stop_all()
        finally:
            if self.bench is not None:
                self.bench.close()
            self.lease.release()


# ---------------------------------------------------------------- the bench's ROS node

class BenchNode:
    """Commands, states and diagnostics as they arrive, in a thread of its own."""

    def __init__(self, record_commands: bool = True, record_states: bool = True) -> None:
        self.record_commands = record_commands
        self.record_states = record_states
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
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from ipcs_msgs.msg import ActuatorCommand, PendulumState
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:  # pragma: no cover
            EventsExecutor = None

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node("ipcs_bench", context=self.context, start_parameter_services=False)
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
        reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        if self.record_commands:
            self.node.create_subscription(ActuatorCommand, "/ipcs/command", self._on_command, deep)
        self._state_sub = (self.node.create_subscription(PendulumState, "/ipcs/state", self._on_state, deep)
                           if self.record_states else None)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, reliable)
        self.executor = (EventsExecutor(context=self.context) if EventsExecutor is not None
                         else SingleThreadedExecutor(context=self.context))
        self.executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, name="bench-ros", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        # Normal scheduling: the bench must not take CPU from the suite (its figures come from the hub's
        # timestamps and the nodes' own diagnostics, not from when this process gets to run).
        while self._running and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:
                if self._running:
                    raise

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

    def start_driver(self, stack: Stack | None = None, timeout: float = 30.0) -> None:
        """configure + activate the driver (started with autostart: false) once the controller follows it,
        so that the card is enabled (and the rig lets the pendulum go) when a controller already answers."""
        from lifecycle_msgs.srv import ChangeState
        deadline = time.monotonic() + timeout
        while not any(info.node_name == "controller" for info in self.node.get_subscriptions_info_by_topic(
                "/ipcs/state")) or self.node.count_subscribers("/ipcs/command") == 0:
            if time.monotonic() > deadline:
                raise RuntimeError("the controller and the driver did not match within the timeout")
            if stack is not None:
                stack.check_alive()
            time.sleep(0.05)
        # The graph shows both endpoints before the two processes have matched each other: a controller
        # that answers late lets the pendulum fall before the driver can arm.
        time.sleep(2.5)
        client = self.node.create_client(ChangeState, names.DRIVER_CHANGE_STATE)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise RuntimeError("the driver's lifecycle service did not appear")
            for transition in (1, 3):      # configure, activate
                request = ChangeState.Request()
                request.transition.id = transition
                future = client.call_async(request)
                end = time.monotonic() + timeout
                while not future.done():
                    if time.monotonic() > end:
                        raise RuntimeError(f"the driver did not answer transition {transition}")
                    time.sleep(0.01)
                if not future.result().success:
                    raise RuntimeError(f"the driver refused transition {transition}")
        finally:
            self.node.destroy_client(client)

    def arm_driver(self, timeout: float = 5.0) -> bool:
        from std_srvs.srv import Trigger
        client = self.node.create_client(Trigger, "/ipcs/driver/arm")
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
        import rclpy
        self._running = False
        self._thread.join(2.0)
        self.executor.shutdown(timeout_sec=0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.node = None


# ---------------------------------------------------------------- the CAN tap

class CanTap:
    """Every frame on the hub: (hub timestamp, our arrival time, id, data), in a thread of its own."""

    def __init__(self, channel: str, priority: int = 0) -> None:
        import can
        self.bus = can.Bus(interface="remote", channel=channel)
        self.frames: list[tuple[float, float, int, bytes]] = []
        self.priority = priority
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="can-tap", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        set_fifo(self.priority)
        append = self.frames.append
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(0.1)
            except Exception:
                return
            if msg is not None:
                append((msg.timestamp, time.time(), msg.arbitration_id, bytes(msg.data)))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        try:
            self.bus.shutdown()
        except Exception:
            pass


# ---------------------------------------------------------------- analysis

def driver_codes(force_x: float, force_y: float) -> tuple[int, int] | None:
    """The DAC codes the driver writes for these forces (its supervisor: volts, clipped to the DAC's range)."""
    limit = PARAMS.hardware.dac_range_v
    codes = []
    for axis, force in (("x", force_x), ("y", force_y)):
        if not math.isfinite(force):
            return None
        volts = force_to_volts(PARAMS, axis, force)
        codes.append(volts_to_code(PARAMS, max(-limit, min(limit, volts))))
    return codes[0], codes[1]


def percentiles(values: list[float], scale: float = 1e6) -> dict[str, float]:
    if not values:
        return {"n": 0}
    ordered = sorted(values)

    def q(p: float) -> float:
        return ordered[min(len(ordered) - 1, int(math.ceil(p * len(ordered))) - 1)] * scale

    return {"n": len(ordered), "p50": round(q(0.50), 1), "p99": round(q(0.99), 1), "p999": round(q(0.999), 1),
            "max": round(ordered[-1] * scale, 1), "mean": round(statistics.fmean(ordered) * scale, 1)}


def sample_frames(frames) -> list[tuple[float, int]]:
    """(hub time, rig sample index) of each sample's first frame; the index unwraps the u8 counter."""
    out, index, last = [], None, None
    for hub_t, _arrival, can_id, data in frames:
        if can_id != PROTOCOL.sample_xy_id or len(data) != 8:
            continue
        counter = data[6]
        index = counter if index is None else index + (((counter - last) & 0xFF) or 256)
        last = counter
        out.append((hub_t, index))
    return out


def command_frames(frames) -> list[tuple[float, tuple[int, int], bool]]:
    out = []
    for hub_t, _arrival, can_id, data in frames:
        if can_id == PROTOCOL.command_id and len(data) == 6:
            codes = (int.from_bytes(data[0:2], "little", signed=True), int.from_bytes(data[2:4], "little", signed=True))
            out.append((hub_t, codes, bool(data[5] & 1)))
    return out


def index_offset(samples, commands) -> int | None:
    """driver index - rig index (a multiple of 256): the one that puts each command just after its sample."""
    if not samples or not commands:
        return None
    by_index = {index: t for t, index in samples}
    lo, hi = samples[0][1], samples[-1][1]
    start, end = samples[0][0], samples[-1][0]
    probe = [c for c in commands if start <= c[3] <= end][:300]
    if not probe:
        return None
    best = None
    for wraps in range(-((hi - lo) // 256) - 2, (hi - lo) // 256 + 3):
        offset = 256 * wraps
        delays = [wall - by_index[k - offset] for k, _fx, _fy, wall in probe if (k - offset) in by_index]
        if len(delays) < len(probe) // 2:
            continue
        delay = statistics.median(delays)
        if delay >= 0 and (best is None or delay < best[0]):
            best = (delay, offset)
    return None if best is None else best[1]


def answer_latencies(frames, commands, armed_from: int | None = None) -> dict:
    """Match every sample to the command frame answering it; the latencies and the misses."""
    samples = sample_frames(frames)
    cmd_frames = command_frames(frames)
    offset = index_offset(samples, commands)
    if offset is None:
        return {"error": "no sample or no command recorded"}
    expected = {k: driver_codes(fx, fy) for k, fx, fy, _wall in commands}
    frame_times = [t for t, _c, _live in cmd_frames]
    first = next((i for i, (_t, _c, live) in enumerate(cmd_frames) if live), None)
    if first is None:
        return {"error": "the driver never enabled the output"}
    # The armed stretch: from the first live frame to the last one before the output was disabled again.
    end = next((i for i in range(first, len(cmd_frames)) if not cmd_frames[i][2]), len(cmd_frames))
    first_live, last_live = cmd_frames[first][0], cmd_frames[end - 1][0]
    latencies, unobserved, missing, after_next, late, equal_codes = [], 0, 0, 0, 0, 0
    j = 0
    previous = None
    for i, (t, index) in enumerate(samples):
        k = index + offset
        if t < first_live or t > last_live or (armed_from is not None and k < armed_from):
            continue
        if i + 1 >= len(samples):
            break
        codes = expected.get(k)
        if codes is None:
            unobserved += 1
            previous = None
            continue
        if codes == previous:
            equal_codes += 1
        previous = codes
        j = max(j, bisect.bisect_right(frame_times, t))
        found = None
        for m in range(j, len(cmd_frames)):
            ft, fcodes, live = cmd_frames[m]
            if ft - t > 0.1:
                break
            if live and fcodes == codes:
                found = m
                break
        if found is None:
            missing += 1
            continue
        j = found + 1
        latency = cmd_frames[found][0] - t
        latencies.append(latency)
        if latency > LATE_S:
            late += 1
        if cmd_frames[found][0] > samples[i + 1][0]:
            after_next += 1
    answered = len(latencies)
    considered = answered + missing
    return {
        "armed_s": round(last_live - first_live, 3), "output_disabled_during_run": end < len(cmd_frames),
        "max_abs_angle_while_armed_deg": max_angle_deg(frames, first_live, last_live),
        "samples_considered": considered, "answered": answered, "no_answer_frame": missing,
        "answers_not_recorded_by_the_bench": unobserved, "same_codes_as_previous_answer": equal_codes,
        "latency_us": percentiles(latencies), "late_cycles_over_1ms": late,
        "deadline_misses": after_next + missing,
        "deadline_miss_percent": round(100.0 * (after_next + missing) / considered, 4) if considered else None,
        "offset_driver_minus_rig": offset,
    }


def max_angle_deg(frames, start: float, end: float) -> float | None:
    """The largest |theta|, |phi| in the angle frames between hub times start and end (0.05 deg per count)."""
    per_count = 360.0 / PARAMS.hardware.angle_counts_per_rev
    worst = None
    for hub_t, _arrival, can_id, data in frames:
        if can_id != PROTOCOL.sample_angles_id or len(data) != 8 or not start <= hub_t <= end:
            continue
        for raw in (data[0:3], data[3:6]):
            counts = int.from_bytes(raw, "little", signed=True)
            worst = max(worst or 0.0, abs(counts) * per_count)
    return worst


def sample_gaps(frames) -> dict:
    """Gaps between consecutive samples as the hub saw them: what the driver's sample timeout sees."""
    times = [t for t, _index in sample_frames(frames)]
    gaps = [b - a for a, b in zip(times, times[1:])]
    if not gaps:
        return {}
    return {"max_ms": round(max(gaps) * 1e3, 2), "over_10ms": sum(g > 0.010 for g in gaps),
            "over_20ms_default_sample_timeout": sum(g > 0.020 for g in gaps), "over_50ms": sum(g > 0.050 for g in gaps)}


def diag_number(values: dict, key: str, default=None):
    try:
        return float(values[key])
    except (KeyError, ValueError):
        return default


# ---------------------------------------------------------------- the run

def start_armed(make_stack, record_commands: bool = True, attempts: int = 5, arm_within_s: float = 5.0,
                max_angle_deg: float = 2.0, progress=print) -> tuple[Stack, BenchNode, list[str]]:
    """A started stack whose driver armed with the pendulum still within `max_angle_deg` of upright.

    A start that fails is retried, and the notes say why: on this code base the driver sometimes never
    decodes a sample (it pairs the halves of two different samples for ever: rejected.inconsistent_sample),
    and a controller that answers late lets the pendulum fall before the driver arms."""
    notes = []
    for attempt in range(1, attempts + 1):
        stack, bench = make_stack(), BenchNode(record_commands=record_commands)
        try:
            stack.start(bench)
            deadline = time.monotonic() + arm_within_s
            while bench.first_armed_counter is None and time.monotonic() < deadline:
                stack.check_alive()
                time.sleep(0.02)
            time.sleep(0.3)
        except BaseException:
            stack.stop()
            raise
        driver = bench.diag(DRIVER_STATUS)
        if bench.first_armed_counter is None:
            rejected = {k: v for k, v in driver.items() if k.startswith("rejected.")}
            notes.append(f"start {attempt}: the driver did not arm within {arm_within_s:g} s (driver samples "
                         f"{driver.get('samples')}, state {driver.get('state')}, {rejected or 'no rejected frames'})")
        elif math.degrees(bench.max_angle_rad) > max_angle_deg:
            notes.append(f"start {attempt}: the driver armed with the pendulum {math.degrees(bench.max_angle_rad):.1f}"
                         f" deg off upright (it had fallen: the controller answered late)")
        else:
            return stack, bench, notes
        progress("loop latency: " + notes[-1] + "; starting again")
        stack.stop()
    raise RuntimeError("; ".join(notes))


def run(seconds: float, out: Path | None, theta0_deg: float = 0.5, phi0_deg: float = -0.3,
        memory: bool = True, progress=print, controller_priority: int = 25, strategy: str = STRATEGY,
        sample_timeout_s: float = SAMPLE_TIMEOUT_S, dump: Path | None = None) -> dict:
    from node_memory import MemoryWatch

    initial = [0.0, 0.0, math.radians(theta0_deg), math.radians(phi0_deg), 0.0, 0.0, 0.0, 0.0]
    driver_params = {"auto_arm": True, "autostart": False, "safety.sample_timeout_s": sample_timeout_s}

    def make_stack() -> Stack:
        return Stack(rig={"initial_state": initial}, driver=driver_params, controller={"strategy": strategy},
                     log_dir=RESULTS / "logs" / "loop_latency", controller_priority=controller_priority)

    tap = None
    watch = None
    load_before = load_average()
    stack, bench, notes = start_armed(make_stack, progress=progress)
    ended_early = ""
    try:
        tap = CanTap(stack.channel)
        bench.stop_states()
        watch = MemoryWatch(stack.pids()) if memory else None
        before = {name: bench.fresh_diag(name) for name in (DRIVER_STATUS, RIG_STATUS)}
        progress(f"loop latency: armed; running {seconds:g} s in real time (load average {load_before})")
        started = time.monotonic()
        cpu_before = cpu_jiffies()
        next_report = started + 15
        controller_running = bench.fresh_diag(CONTROLLER_STATUS)
        while time.monotonic() - started < seconds:
            stack.check_alive()
            if watch is not None:
                watch.sample()
            now = time.monotonic()
            driver_now = bench.diag(DRIVER_STATUS)
            if driver_now and driver_now.get("state") != "armed":
                ended_early = f"the driver left ARMED after about {now - started:.1f} s: {driver_now.get('reason')}"
                progress(f"loop latency: {ended_early}")
                break
            if now >= next_report:
                next_report += 15
                progress(f"loop latency: {now - started:5.0f} / {seconds:g} s")
            time.sleep(0.2)
        cpu = cpu_share(cpu_before, cpu_jiffies())
        time.sleep(1.2)                  # one more diagnostics period covers the end
        after = {name: bench.fresh_diag(name) for name in (DRIVER_STATUS, RIG_STATUS, CONTROLLER_STATUS)}
        memory_mb = watch.peaks() if watch is not None else {}
        tap.close()
        with bench.lock:
            commands = list(bench.commands)
            start_angle = bench.max_angle_rad
    finally:
        if tap is not None:
            tap.close()
        stack.stop()
    result = {"benchmark": "loop_latency", "date": time.strftime("%Y-%m-%d %H:%M"), "seconds": seconds,
              "ended_early": ended_early, "start_notes": notes,
              "load_average_1min": [load_before, load_average()], "fifo_priorities": FIFO,
              "controller_priority": controller_priority if FIFO else 0, "strategy": strategy,
              "driver_overrides": driver_params, "initial_angles_deg": [theta0_deg, phi0_deg],
              "machine_cpu_during_run": cpu}
    if dump is not None:
        import pickle
        dump.write_bytes(pickle.dumps({"frames": tap.frames, "commands": commands}))
    result.update(answer_latencies(tap.frames, commands, armed_from=None))
    result["sample_gaps_at_the_hub"] = sample_gaps(tap.frames)
    driver, rig, controller = after[DRIVER_STATUS], after[RIG_STATUS], after[CONTROLLER_STATUS]
    safety_keys = ("watchdog_trips", "sample_timeouts", "heartbeat_losses", "card_faults", "can_errors", "fall_trips",
                   "limit_trips", "over_stop_trips", "bad_samples")
    result["driver"] = {
        "state_at_end": driver.get("state"), "reason": driver.get("reason"),
        "late_cycles": _delta(driver, before[DRIVER_STATUS], "late_cycles"),
        "lost_samples": _delta(driver, before[DRIVER_STATUS], "lost_samples"),
        "samples": _delta(driver, before[DRIVER_STATUS], "samples"),
        "command_gap_max_ms": diag_number(driver, "command_gap_max_ms"),
        "command_gaps_over_10ms": diag_number(driver, "command_gaps_over_10ms"),
        "answer_latency_last_period_us": {k: diag_number(driver, f"answer_latency_{k}_us") for k in
                                          ("p50", "p99", "max")},
        **{k: diag_number(driver, k) for k in safety_keys},
    }
    result["rig"] = {
        "late_ticks_over_0.5ms": _delta(rig, before[RIG_STATUS], "late_ticks"),
        "ticks": _delta(rig, before[RIG_STATUS], "ticks"),
        "overruns": _delta(rig, before[RIG_STATUS], "overruns"),
        "card_watchdog_trips": diag_number(rig, "card_watchdog_trips"),
        "tick_lateness_us": {k: diag_number(rig, f"tick_lateness_{k}_us") for k in ("p50", "p99", "p999", "max")},
        "command_after_tick_us": {k: diag_number(rig, f"command_after_tick_{k}_us")
                                  for k in ("p50", "p99", "p999", "max")},
        "note": "rig histograms cover the whole run (from the rig's start), 10 us bins",
    }
    result["controller"] = {k: diag_number(controller, k) for k in
                            ("compute_time_p50_us", "compute_time_p99_us", "compute_time_max_us",
                             "callback_time_p50_us", "callback_time_p99_us", "callback_time_max_us", "sample_gaps")}
    result["controller"]["laws_while_armed"] = [controller_running.get("law_x"), controller_running.get("law_y")]
    result["balance"] = {"max_abs_angle_deg": result.get("max_abs_angle_while_armed_deg"),
                         "max_abs_angle_at_arming_deg": round(math.degrees(start_angle), 3)}
    result["memory_peak_rss_mb"] = memory_mb
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2))
    return result


def soak(seconds: float, out: Path | None, progress=print, controller_priority: int = 25) -> dict:
    """The default watchdog over `seconds` of real time: false trips, re-arming after each.

    The pendulum rests on its 18 deg stop and the controller (strategy hinf_only: no swing-up, so law
    FAULT beyond 12.5 deg, zero force) answers every state: the command stream the watchdog guards is
    the real controller's, at 500 Hz, and nothing moves, so the driver can be re-armed after a trip and
    the run goes on. All safety parameters are the defaults.

    Latency (every answer is 0 N here, so the frames cannot tell an answer from a keep-alive): the
    driver's own since-start figure, sample in -> the frame of the controller's answer to it out, late
    answers included (`answer_latency_total_*`, `late_answers`: written after the next sample came),
    and the rig's `command_after_tick` (its tick -> the next command frame at the card, both hub legs;
    a frame later than a tick counts from the next one). The load averages are os.getloadavg() (as
    `uptime` shows them) before and after."""
    def make_stack() -> Stack:
        return Stack(driver={"auto_arm": True, "autostart": False}, controller={"strategy": "hinf_only"},
                     log_dir=RESULTS / "logs" / "soak", controller_priority=controller_priority)

    load_before = [round(v, 2) for v in os.getloadavg()]
    stack, bench, notes = start_armed(make_stack, record_commands=False, max_angle_deg=90.0, progress=progress)
    trips: list[dict] = []
    try:
        bench.stop_states()
        before = {name: bench.fresh_diag(name) for name in (DRIVER_STATUS, RIG_STATUS)}
        progress(f"soak: armed; {seconds:g} s in real time, defaults (load average {load_before})")
        started = time.monotonic()
        cpu_before = cpu_jiffies()
        next_report = started + 60
        while time.monotonic() - started < seconds:
            stack.check_alive()
            time.sleep(0.25)
            driver = bench.diag(DRIVER_STATUS)
            if driver and driver.get("state") != "armed":
                trips.append({"after_s": round(time.monotonic() - started, 1), "reason": driver.get("reason")})
                progress(f"soak: trip at {trips[-1]['after_s']} s: {trips[-1]['reason']}; re-arming")
                time.sleep(0.2)
                trips[-1]["rearmed"] = bench.arm_driver()
                bench.fresh_diag(DRIVER_STATUS)
            if time.monotonic() >= next_report:
                next_report += 60
                progress(f"soak: {time.monotonic() - started:5.0f} / {seconds:g} s, {len(trips)} trips")
        cpu = cpu_share(cpu_before, cpu_jiffies())
        time.sleep(1.2)
        after = {name: bench.fresh_diag(name) for name in (DRIVER_STATUS, RIG_STATUS)}
    finally:
        stack.stop()
    driver, rig = after[DRIVER_STATUS], after[RIG_STATUS]
    counters = ("watchdog_trips", "sample_timeouts", "heartbeat_losses", "card_faults", "can_errors", "fall_trips",
                "limit_trips", "over_stop_trips")
    gaps = ("command_gaps_over_10ms", "command_gaps_over_20ms", "command_gaps_over_50ms", "command_gaps_over_100ms")
    result = {"benchmark": "soak", "date": time.strftime("%Y-%m-%d %H:%M"), "seconds": seconds,
              "start_notes": notes, "load_average_1_5_15min": {"before": load_before,
                                                               "after": [round(v, 2) for v in os.getloadavg()]},
              "machine_cpu_during_run": cpu, "fifo_priorities": FIFO,
              "controller_priority": controller_priority if FIFO else 0, "strategy": "hinf_only (on the stop)",
              "trips": trips,
              "driver": {**{k: _delta(driver, before[DRIVER_STATUS], k) for k in (*counters, "samples", "late_cycles")},
                         **{k: diag_number(driver, k) for k in (*gaps, "command_gap_max_ms")},
                         "answer_latency_us": {k: diag_number(driver, f"answer_latency_total_{k}_us")
                                               for k in ("p50", "p99", "p999", "max")},
                         "answers_timed": diag_number(driver, "answers_timed"),
                         "late_answers": diag_number(driver, "late_answers"),
                         "state_at_end": driver.get("state")},
              "rig": {"late_ticks_over_0.5ms": _delta(rig, before[RIG_STATUS], "late_ticks"),
                      "ticks": _delta(rig, before[RIG_STATUS], "ticks"),
                      "tick_lateness_us": {k: diag_number(rig, f"tick_lateness_{k}_us") for k in
                                           ("p50", "p99", "p999", "max")},
                      "card_watchdog_trips": _delta(rig, before[RIG_STATUS], "card_watchdog_trips"),
                      "command_after_tick_us": {k: diag_number(rig, f"command_after_tick_{k}_us")
                                                for k in ("p50", "p99", "p999", "max")}}}
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2))
    return result


def _delta(after: dict, before: dict, key: str):
    a, b = diag_number(after, key), diag_number(before, key, 0.0)
    return None if a is None else a - (b or 0.0)


def cpu_jiffies() -> tuple[int, int, int] | None:
    """(idle, steal, total) CPU time of the machine so far, from /proc/stat (steal: a VM's vCPUs waiting
    for the host)."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().splitlines()[0].split()[1:9]]
    except (OSError, IndexError, ValueError):
        return None
    return fields[3] + fields[4], fields[7], sum(fields)


def cpu_share(before, after) -> dict:
    if before is None or after is None or after[2] <= before[2]:
        return {}
    total = after[2] - before[2]
    return {"busy_percent": round(100.0 * (1 - (after[0] - before[0]) / total), 1),
            "steal_percent": round(100.0 * (after[1] - before[1]) / total, 2)}


def describe(result: dict) -> str:
    lat = result.get("latency_us", {})
    return (f"sample -> answer frame at the hub ({result.get('answered')} samples): p50 {lat.get('p50')} us, "
            f"p99 {lat.get('p99')} us, max {lat.get('max')} us; late (> 1 ms) {result.get('late_cycles_over_1ms')}, "
            f"deadline misses {result.get('deadline_misses')} ({result.get('deadline_miss_percent')} %); "
            f"watchdog trips {result['driver'].get('watchdog_trips')}, driver {result['driver'].get('state_at_end')}, "
            f"max |angle| {result['balance']['max_abs_angle_deg']} deg")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--out", type=Path, default=RESULTS / "loop_latency.json")
    parser.add_argument("--controller-priority", type=int, default=25,
                        help="the controller's realtime_priority (0: normal scheduling)")
    parser.add_argument("--dump", type=Path, help="also write the raw frames and commands (pickle) here")
    parser.add_argument("--soak", action="store_true", help="the soak instead (default watchdog, --seconds of real "
                        "time, results/bench/soak.json)")
    args = parser.parse_args(argv)
    if args.soak:
        out = args.out if args.out != RESULTS / "loop_latency.json" else RESULTS / "soak.json"
        print(json.dumps(soak(args.seconds, out, controller_priority=args.controller_priority), indent=2))
        return 0
    result = run(args.seconds, args.out, controller_priority=args.controller_priority, dump=args.dump)
    print(describe(result))
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
