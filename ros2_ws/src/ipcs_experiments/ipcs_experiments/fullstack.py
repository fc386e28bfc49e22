"""The full-stack backend: an Experiment on the suite as users run it, recorded, and read back.

The CAN hub, the simulated rig, the driver and the controller run as separate processes
(ipcs_bringup.stack.Stack, the one start-up of the suite), talking DDS on loopback in a ROS domain of
their own and CAN through the hub; `record` writes every suite topic to a rosbag2. A small node
in this process (the conductor) follows the driver's samples, applies the experiment's
disturbances through the rig's ApplyDisturbance service and publishes its setpoints at their
times, and ends the run. The bag is then read back into a metrics.Trace.

Start order: hub, controller (the slowest to come up), rig, recorder, and once the recorder and the
controller are up, the driver, without autostart; when the recorder, the controller and the
conductor all follow its state, the conductor configures and activates it (lifecycle), which
enables the card: the rig holds the pendulum at its initial state until then. Time zero is the
first sample the driver reports ARMED (it arms itself once the controller answers).
"""

from __future__ import annotations

import json
import math
import re
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import yaml

from ipcs_bringup.launcher import find_executable
from ipcs_bringup.processes import ProcessGroup, local_ros_domain
from ipcs_bringup.stack import HUB_PRIORITY, Stack
from ipcs_bringup.suite import LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S
from ipcs_common import names
from ipcs_model.params import dump_rig_params
from ipcs_sim.scenario import CartForce, HeadImpulse
from ipcs_tools.recorder import SUBSCRIBER_NODE_NAME

from .definitions import Experiment
from .metrics import LAW_FAULT, AppliedEvent, Trace

ARMED = 2                      # ipcs_msgs/PendulumState DRIVER_ARMED
FAULT_STATES = (3, 4)          # DRIVER_FAULT, DRIVER_ESTOP
STARTUP_TIMEOUT_S = 90.0       # wall time for the suite to come up (a loaded 2-core machine is slow)
STALL_TIMEOUT_S = 20.0         # wall time without a sample once running
FAULT_END_S = 1.0              # a run whose driver stays in FAULT this long (run time) ends early
DIAGNOSTICS_GRACE_S = 1.3      # real time: keep running after the end so the 1 Hz diagnostics cover it
RECORDER_NODE = SUBSCRIBER_NODE_NAME   # the recorder's node that subscribes
DRIVER_NODE = names.DRIVER_NODE
CONTROLLER_NODE = names.CONTROLLER_NODE
_SAMPLE_IN_MESSAGE = re.compile(r"during sample (\d+)")
# SCHED_FIFO of the conductor's thread where allowed: above normal work, below the suite's real-time nodes
# (rig 20, controller 25, driver 30) and the hub.
CONDUCTOR_PRIORITY = 10


# How many samples apart the two streams' last counters may be at the recorder's stop (both pass it).
STREAM_END_SPREAD_SAMPLES = 50


class FullStackError(RuntimeError):
    """A run that could not be made; the message names the process or the cause."""


@dataclass
class FullStackRun:
    experiment: Experiment
    trace: Trace
    bag: Path
    diagnostics: dict[str, list[dict[str, str]]]   # status name -> every /diagnostics status, in order
    wall_time_s: float
    ended_early: str = ""
    log_dir: Path | None = None
    message_counts: dict[str, int] = field(default_factory=dict)

    def node_diagnostics(self, prefix: str) -> dict[str, str]:
        """The last values the node (status name starting with `prefix`) reported."""
        history = self.diagnostics_history(prefix)
        return history[-1] if history else {}

    def diagnostics_history(self, prefix: str) -> list[dict[str, str]]:
        for name, history in self.diagnostics.items():
            if name.startswith(prefix):
                return history
        return []


Progress = Callable[[str], None]


# ---------------------------------------------------------------- parameter files

def _write_yaml(path: Path, node: str, values: dict) -> Path:
    path.write_text(yaml.safe_dump({node: {"ros__parameters": values}}, sort_keys=False))
    return path


def overlay_files(experiment: Experiment, run_dir: Path) -> dict[str, tuple[Path]]:
    """One parameter file per node for one experiment, applied over the package's own."""
    run_dir.mkdir(parents=True, exist_ok=True)
    rig_values = {"initial_state": [float(v) for v in experiment.initial_state],
                  "inclination_rad": [float(v) for v in experiment.inclination_rad],
                  "seed": int(experiment.seed), "hold_until_enabled": True}
    if experiment.plant_params is not None:
        plant_file = run_dir / "plant_params.yaml"
        dump_rig_params(experiment.plant_params, plant_file)
        rig_values["rig_params_file"] = str(plant_file)
    controller_values = {"strategy": experiment.strategy, "auto_arm": True, **_plain(experiment.controller_config)}
    return {
        "rig": (_write_yaml(run_dir / "rig_overlay.yaml", "/**", rig_values),),
        # The conductor drives the driver's lifecycle (configure, activate) once everyone is matched; the
        # driver then arms itself as soon as the controller talks. In lockstep the driver waits up to
        # LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S for each answer (a hang guard: ipcs_bringup.suite).
        "driver": (_write_yaml(run_dir / "driver_overlay.yaml", "/**",
                               {"autostart": False, "auto_arm": True, "lockstep_controller_wait_s": 10.0,
                                "lockstep_controller_timeout_s": LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S}),),
        "controller": (_write_yaml(run_dir / "controller_overlay.yaml", "/**", controller_values),),
    }


def _plain(tree) -> dict:
    """A (possibly read-only) nested mapping as plain dicts for YAML."""
    return {key: _plain(value) if isinstance(value, Mapping) else value for key, value in dict(tree).items()}


# ---------------------------------------------------------------- the conductor node

@dataclass
class _Scheduled:
    time_s: float
    kind: str                   # "setpoint" or a disturbance kind
    axis: str = ""
    magnitude: float = 0.0
    duration_s: float = 0.0
    xy: tuple[float, float] = (0.0, 0.0)


def schedule_of(experiment: Experiment) -> list[_Scheduled]:
    items = [_Scheduled(t, "setpoint", xy=(float(xy[0]), float(xy[1]))) for t, xy in experiment.setpoints]
    for event in experiment.events:
        if isinstance(event, HeadImpulse):
            for axis, value in zip(("x", "y"), event.impulse_ns[:2]):
                if value != 0.0:
                    items.append(_Scheduled(event.time_s, "head_impulse", axis, float(value)))
        elif isinstance(event, CartForce):
            for axis, value in zip(("x", "y"), event.force_n):
                if value != 0.0:
                    items.append(_Scheduled(event.time_s, "cart_force", axis, float(value), float(event.duration_s)))
        else:
            raise FullStackError(f"event {event!r}: the full stack applies head impulses and cart forces only "
                                 "(an inclination is a rig parameter, set from the start)")
    return sorted(items, key=lambda s: s.time_s)


def wait_on_graph(node, topic: str, node_name: str | None, publishers: bool, timeout: float,
                  group: ProcessGroup, what: str) -> None:
    """Until `node` sees a publisher (or a subscriber) of `topic` [of node `node_name`] in the graph.

    Raises FullStackError naming `what` after `timeout` s; a child of `group` that exits meanwhile raises too.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        infos = (node.get_publishers_info_by_topic(topic) if publishers
                 else node.get_subscriptions_info_by_topic(topic))
        if any(node_name is None or info.node_name == node_name for info in infos):
            return
        _check_children(group)
        time.sleep(0.05)
    raise FullStackError(f"{what}: not seen on the graph after {timeout:g} s")


def start_managed_driver(client, change_state_type, timeout: float, group: ProcessGroup) -> None:
    """Configure, then activate the driver through its lifecycle service (Transition ids 1 and 3).

    Raises FullStackError (one line, the driver's last log lines where it refused) if the service does
    not appear, a transition is not answered within `timeout` s, or the driver refuses it; a child that
    exits meanwhile raises too.
    """
    if not client.wait_for_service(timeout_sec=timeout):
        raise FullStackError(f"the driver's lifecycle service did not appear within {timeout:g} s")
    for transition, label in ((1, "configure"), (3, "activate")):
        request = change_state_type.Request()
        request.transition.id = transition
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise FullStackError(f"the driver did not answer '{label}' within {timeout:g} s")
            _check_children(group)
            time.sleep(0.01)
        if not future.result().success:
            driver = next((c for c in group.children if c.name in ("driver", "composed")), None)
            tail = group.log_tail(driver, 5) if driver is not None else ""
            raise FullStackError(f"the driver refused '{label}'" + (f":\n{tail}" if tail else ""))


class Conductor:
    """Follows /ipcs/state; applies the schedule; knows when the run is over."""

    def __init__(self, experiment: Experiment, domain_id: int) -> None:
        from ipcs_common import names, qos
        from ipcs_common.client import BackgroundNode
        from ipcs_common.runner import make_executor
        from ipcs_msgs.msg import PendulumState, Setpoint
        from ipcs_msgs.srv import ApplyDisturbance

        self.names = names
        self.experiment = experiment
        self.dt = experiment.params.sample_time_s
        self.ros = BackgroundNode("ipcs_experiment_conductor", domain_id)
        self.node = self.ros.node
        self.lock = threading.Lock()
        self.schedule = schedule_of(experiment)
        self.schedule_sent = False
        self.first_armed: int | None = None
        self.counter: int | None = None
        self.driver_state: int | None = None
        self.samples = 0
        self.last_sample_wall = time.monotonic()
        self.fault_since: float | None = None
        self.applied: list[dict] = []
        self.setpoints: list[dict] = []
        self.errors: list[str] = []
        self._pending = []
        self._held: list[_Scheduled] = []       # real time: disturbances waiting for their sample's state
        self._setpoint_type = Setpoint
        self._request_type = ApplyDisturbance.Request
        self.setpoint_pub = self.node.create_publisher(Setpoint, names.SETPOINT, qos.RELIABLE)
        self.disturbance = self.node.create_client(ApplyDisturbance, names.APPLY_DISTURBANCE)
        # Reliable: the first ARMED sample, which places the schedule, is never missed.
        self.state_sub = self.node.create_subscription(PendulumState, names.STATE, self._on_state, qos.STREAM)
        from lifecycle_msgs.srv import ChangeState
        self._change_state_type = ChangeState
        self.driver_lifecycle = self.node.create_client(ChangeState, names.DRIVER_CHANGE_STATE)
        # The conductor takes every state (the first ARMED one places the schedule): with a SingleThreadedExecutor
        # at normal priority it fell behind on a busy machine, and a schedule sent late missed its first
        # setpoint (2026-12-17: lockstep on two workers, one core busy). Events, and SCHED_FIFO where allowed.
        self.ros.start("conductor", self.errors.append, executor=make_executor("events", self.ros.context),
                       realtime_priority=CONDUCTOR_PRIORITY)

    @property
    def run_time_s(self) -> float | None:
        with self.lock:
            if self.first_armed is None or self.counter is None:
                return None
            return (self.counter - self.first_armed) * self.dt

    def _on_state(self, msg) -> None:
        now = time.monotonic()
        with self.lock:
            self.counter = msg.sample_counter
            self.driver_state = msg.driver_state
            self.samples += 1
            self.last_sample_wall = now
            if self.first_armed is None and msg.driver_state == ARMED:
                self.first_armed = msg.sample_counter
            if self.first_armed is None:
                return
            t = (msg.sample_counter - self.first_armed) * self.dt
            if msg.driver_state in FAULT_STATES:
                self.fault_since = t if self.fault_since is None else self.fault_since
            else:
                self.fault_since = None
            due, self.schedule_sent = ([] if self.schedule_sent else self.schedule), True
            if due and self.experiment.mode == "realtime":
                # The rig counts samples from its own start, the driver from its first frame (the wire carries
                # the low byte only): in real time a disturbance cannot be sent for a sample counter, so it
                # goes out when its sample's state arrives and lands a few samples late (measured, and used).
                self._held = [item for item in due if item.kind != "setpoint"]
                due = [item for item in due if item.kind == "setpoint"]
            held, self._held = [i for i in self._held if i.time_s <= t + 1e-9], [i for i in self._held
                                                                                 if i.time_s > t + 1e-9]
        for item in held:
            self._apply(item, msg.sample_counter, t, None)
        # The whole schedule goes out at the first ARMED sample, each item for its own sample: the rig and
        # the controller hold it until then, so it lands on its sample however late this process runs.
        for item in due:
            if item.time_s <= 0.0:
                self._apply(item, msg.sample_counter, t, None)
            else:
                self._apply(item, msg.sample_counter, t, self.first_armed + int(round(item.time_s / self.dt)))

    def _apply(self, item: _Scheduled, counter: int, t: float, target: int | None) -> None:
        """Send `item` now (target None: it applies with the next sample) or for sample `target`."""
        if item.kind == "setpoint":
            sp = self._setpoint_type()
            sp.header.stamp.sec, sp.header.stamp.nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)
            sp.x_d, sp.y_d = item.xy
            entry = {"time_s": item.time_s, "x": item.xy[0], "y": item.xy[1]}
            if target is None:
                entry["counter"] = counter          # taken with the next state the controller answers
            else:
                sp.scheduled, sp.apply_at_sample_counter = True, target & 0xFFFFFFFF
                entry["from_counter"] = target      # taken with the state of that sample
            self.setpoint_pub.publish(sp)
            with self.lock:
                self.setpoints.append(entry)
            return
        request = self._request_type()
        request.kind, request.axis, request.magnitude, request.duration_s = (item.kind, item.axis, item.magnitude,
                                                                             item.duration_s)
        if target is not None:
            request.scheduled, request.at_sample_counter = True, target & 0xFFFFFFFF
        future = self.disturbance.call_async(request)
        record = {"planned_s": item.time_s, "kind": item.kind, "axis": item.axis, "magnitude": item.magnitude,
                  "duration_s": item.duration_s, "requested_at_counter": counter, "target_counter": target}
        future.add_done_callback(lambda f, record=record: self._done(f, record))
        with self.lock:
            self._pending.append(future)

    def _done(self, future, record: dict) -> None:
        try:
            response = future.result()
        except Exception as exc:
            response = None
            record["error"] = str(exc)
        if response is not None:
            record["success"], record["message"] = bool(response.success), response.message
            match = _SAMPLE_IN_MESSAGE.search(response.message)
            record["applied_counter"] = int(match.group(1)) if match else record["requested_at_counter"]
            record["late"] = "late)" in response.message
            if not response.success:
                record["error"] = response.message
        with self.lock:
            self.applied.append(record)
            if "error" in record:
                self.errors.append(f"disturbance {record['kind']} on {record['axis']}: {record['error']}")

    def wait_ready(self, topic: str, node_name: str | None, publishers: bool, timeout: float,
                   group: ProcessGroup, what: str) -> None:
        """Until `topic` has a publisher (or a subscriber) [of node `node_name`] in the graph."""
        wait_on_graph(self.node, topic, node_name, publishers, timeout, group, what)

    def services_ready(self, timeout: float) -> bool:
        return self.disturbance.wait_for_service(timeout_sec=timeout)

    def wait_following_driver(self, timeout: float, group: ProcessGroup) -> None:
        deadline = time.monotonic() + timeout
        while self.state_sub.get_publisher_count() == 0:
            if time.monotonic() > deadline:
                raise FullStackError(f"the driver's state publisher did not match within {timeout:g} s")
            _check_children(group)
            time.sleep(0.05)

    def start_driver(self, timeout: float, group: ProcessGroup) -> None:
        """configure, then activate the driver (lifecycle_msgs Transition ids 1 and 3)."""
        start_managed_driver(self.driver_lifecycle, self._change_state_type, timeout, group)

    def close(self) -> None:
        self.ros.close()


def _check_children(group: ProcessGroup, allowed: tuple[str, ...] = ()) -> None:
    for child in group.exited():
        if child.name in allowed:
            continue
        tail = group.log_tail(child, 8)
        raise FullStackError(f"{child.name} exited with code {child.process.poll()} during the run"
                             + (f"; its last output:\n{tail}" if tail else ""))


# ---------------------------------------------------------------- the run

def composed_by_default(experiment: Experiment) -> bool:
    """Whether `experiment` runs composed unless told: in lockstep.

    A lockstep run is a function of the sample counter, so composing it changes only how fast it
    runs: the conductor (this process, outside the loop) sends each setpoint and disturbance ahead,
    for its sample, and the controller and the rig hold it until then (a run in which one came late
    fails: `late_schedule`). Real time stays on the separate processes the rig runs. True: composed.
    """
    return experiment.mode == "lockstep"


def run_fullstack(experiment: Experiment, out_dir: Path, progress: Progress | None = None,
                  label: str | None = None, composed: bool | None = None) -> FullStackRun:
    """Run `experiment` on the suite's processes; the bag and logs go to out_dir (created; must not hold a bag).

    `composed`: the rig, the driver and the controller in one process (ipcs_bringup composed: one
    executor, python-can's virtual bus, no hub); None (the default): composed_by_default(experiment)."""
    if composed is None:
        composed = composed_by_default(experiment)
    out_dir = Path(out_dir)
    bag = out_dir / "rosbag2"
    if bag.exists():
        raise FullStackError(f"'{bag}' exists already; a bag is never overwritten")
    out_dir.mkdir(parents=True, exist_ok=True)
    log_dir = out_dir / "logs"
    label = label or experiment.name
    say = progress or (lambda _m: None)
    started = time.monotonic()

    # The hub at SCHED_FIFO (where allowed) in real time only, as the launcher runs it.
    hub_priority = HUB_PRIORITY if experiment.mode == "realtime" else 0
    stack = Stack(mode=experiment.mode, log_dir=log_dir, hub_priority=hub_priority,
                  params_files=overlay_files(experiment, out_dir / "params"))
    group = stack.group
    conductor = None
    ended_early = ""
    with local_ros_domain(stack.domain_id):
        try:
            say(f"{label}: starting the suite ({experiment.mode}, ROS domain {stack.domain_id}, "
                + ("composed, virtual CAN bus)" if composed else f"CAN hub {stack.channel})"))
            if not composed:
                stack.start_hub()
            conductor = Conductor(experiment, stack.domain_id)
            if composed:     # the driver without autostart: nothing moves before the conductor activates it
                stack.start_composed()
            else:
                # The controller is the slowest to start (imports, the H-inf design): it goes first. In lockstep
                # the driver's first sample waits for it; in real time the driver must wait for it.
                stack.start("controller")
                stack.start("rig")
            names = conductor.names
            # Real time on two cores: the recorder records only what the trace needs (a 500 Hz topic costs it
            # a Python callback per message); lockstep records everything.
            topics = ["--all-ipcs"] if experiment.mode == "lockstep" else [
                names.RIG_TRUTH, names.STATE, names.COMMAND, names.CONTROLLER_STATUS, names.SETPOINT, names.DIAGNOSTICS]
            recorder = group.start("recorder", [find_executable("ipcs_tools", "record"), "-o", str(bag), *topics])
            conductor.wait_ready(names.RIG_TRUTH, RECORDER_NODE, False, STARTUP_TIMEOUT_S, group,
                                 "the recorder following the rig")
            conductor.wait_ready(names.COMMAND, CONTROLLER_NODE, True, STARTUP_TIMEOUT_S, group, "the controller")
            conductor.wait_ready(names.STATE, CONTROLLER_NODE, False, STARTUP_TIMEOUT_S, group, "the controller")
            if not composed:
                stack.start("driver")
            # Everyone listens to the driver before its first sample: nothing of the start is missed.
            conductor.wait_ready(names.STATE, RECORDER_NODE, False, STARTUP_TIMEOUT_S, group,
                                 "the recorder following the driver")
            conductor.wait_following_driver(STARTUP_TIMEOUT_S, group)
            if not conductor.services_ready(STARTUP_TIMEOUT_S):
                raise FullStackError("the rig's disturbance service did not appear")
            time.sleep(0.3)    # let the matching settle both ways
            conductor.start_driver(30.0, group)
            ended_early = _follow(experiment, conductor, group, say, label, started)
            if experiment.mode == "realtime" and not ended_early:
                time.sleep(DIAGNOSTICS_GRACE_S)
            _check_children(group)
            _wait_pending(conductor, 5.0)
            group.stop(recorder, timeout=15.0)
            if recorder.process.returncode not in (0, None):
                raise FullStackError(f"the recorder exited with code {recorder.process.returncode}:\n"
                                     f"{group.log_tail(recorder, 8)}")
            log = {"first_armed_counter": conductor.first_armed, "applied": conductor.applied,
                   "setpoints": conductor.setpoints, "errors": conductor.errors, "ended_early": ended_early}
        finally:
            stack.stop()
            if conductor is not None:
                conductor.close()
    if log["errors"]:
        raise FullStackError("; ".join(log["errors"]))
    say(f"{label}: reading the bag")
    trace, diagnostics, counts = load_bag(bag, experiment, log)
    late = late_schedule(log, diagnostics)
    if late and experiment.mode == "lockstep":
        raise FullStackError(f"in lockstep every scheduled input must land on its sample, but {late}")
    wall = time.monotonic() - started
    meta = {"experiment": experiment.name, "mode": experiment.mode, "wall_time_s": wall,
            "configuration": "composed" if composed else "separate", **log}
    trace.meta.update(meta)
    (out_dir / "run.json").write_text(json.dumps(meta, indent=2, default=str))
    return FullStackRun(experiment, trace, bag, diagnostics, wall, ended_early, log_dir, counts)


def late_schedule(log: dict, diagnostics: dict[str, list[dict[str, str]]]) -> str:
    """What of the schedule landed after its sample ('' if nothing): the rig's answers, the controller's count."""
    from ipcs_control.controller_node import DIAGNOSTIC_NAME as CONTROLLER_STATUS_NAME

    late = [f"{r['kind']} on {r['axis']} for sample {r['target_counter']} came during sample {r['applied_counter']}"
            for r in log.get("applied", []) if r.get("late")]
    controller = diagnostics.get(CONTROLLER_STATUS_NAME, [])
    setpoints = int(controller[-1].get("late_setpoints", "0")) if controller else 0
    if setpoints:
        late.append(f"the controller took {setpoints} setpoint(s) after their sample")
    return "; ".join(late)


def _follow(experiment: Experiment, conductor: Conductor, group: ProcessGroup, say: Progress, label: str,
            started: float) -> str:
    """Until the run time reaches the experiment's duration; a reason if it ended early, else ''."""
    next_report = 0.0
    phase = None
    armed_deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while True:
        _check_children(group)
        now = time.monotonic()
        t = conductor.run_time_s
        if t is None:
            if now > armed_deadline:
                raise FullStackError(f"the driver did not arm within {STARTUP_TIMEOUT_S:g} s "
                                     f"(samples seen: {conductor.samples}); logs in {group.log_dir}")
        else:
            if now - conductor.last_sample_wall > STALL_TIMEOUT_S:
                raise FullStackError(f"no sample for {STALL_TIMEOUT_S:g} s at run time {t:.2f} s")
            current = experiment.phase_at(t)
            if current != phase or now >= next_report:
                phase = current
                next_report = now + 2.0
                say(f"{label}: {current}: t = {t:5.1f} / {experiment.duration_s:g} s")
            if t >= experiment.duration_s:
                return ""
            if conductor.fault_since is not None and t - conductor.fault_since >= FAULT_END_S:
                reason = f"driver in FAULT since t = {conductor.fault_since:.2f} s"
                say(f"{label}: ended early: {reason}")
                return reason
        time.sleep(0.05)


def _wait_pending(conductor: Conductor, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with conductor.lock:
            if all(f.done() for f in conductor._pending):
                return
        time.sleep(0.02)
    conductor.errors.append(f"a disturbance request had no answer after {timeout:g} s")


# ---------------------------------------------------------------- reading the bag back

def load_bag(bag: Path, experiment: Experiment, log: dict) -> tuple[Trace, dict[str, list[dict[str, str]]],
                                                                    dict[str, int]]:
    """The recorded run as a Trace (sample counters aligned, t = 0 at the first ARMED sample), every
    /diagnostics status per status name, and the message count per topic."""
    from rosbags.rosbag2 import Reader

    from ipcs_common import names
    from ipcs_tools.recorder import ipcs_typestore

    store = ipcs_typestore()
    truth, measured, driver_state, commands, laws = {}, {}, {}, {}, {}
    state_stamp: dict[int, int] = {}
    truth_stamp: dict[int, int] = {}
    statuses: list[tuple[int, int, int]] = []
    diagnostics: dict[str, list[dict[str, str]]] = {}
    counts: dict[str, int] = {}
    with Reader(bag) as reader:
        for connection in reader.connections:
            counts[connection.topic] = connection.msgcount
        wanted = [c for c in reader.connections if c.topic in (names.RIG_TRUTH, names.STATE, names.COMMAND,
                                                               names.CONTROLLER_STATUS, names.DIAGNOSTICS)]
        for connection, _timestamp, raw in reader.messages(connections=wanted):
            msg = store.deserialize_cdr(raw, connection.msgtype)
            topic = connection.topic
            if topic == names.RIG_TRUTH:
                truth[msg.sample_counter] = (msg.x, msg.y, msg.theta, msg.phi, msg.x_dot, msg.y_dot,
                                             msg.theta_dot, msg.phi_dot)
                truth_stamp[msg.sample_counter] = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            elif topic == names.STATE:
                measured[msg.sample_counter] = (msg.x, msg.y, msg.theta, msg.phi, msg.x_dot, msg.y_dot,
                                                msg.theta_dot, msg.phi_dot)
                driver_state[msg.sample_counter] = msg.driver_state
                state_stamp[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = msg.sample_counter
            elif topic == names.COMMAND:
                commands[msg.state_sample_counter] = (msg.volts_x, msg.volts_y, msg.force_x, msg.force_y)
            elif topic == names.CONTROLLER_STATUS:
                statuses.append((msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                                 msg.law_x, msg.law_y))
            else:
                for status in msg.status:
                    diagnostics.setdefault(status.name, []).append({kv.key: kv.value for kv in status.values})
    for stamp, law_x, law_y in statuses:
        counter = state_stamp.get(stamp)
        if counter is not None:
            laws[counter] = (law_x, law_y)
    if not truth or not measured:
        raise FullStackError(f"the bag {bag} holds no {names.RIG_TRUTH if not truth else names.STATE} message")
    offset = truth_counter_offset(truth_stamp, state_stamp)
    if offset:
        truth = {c - offset: v for c, v in truth.items()}
    # The earliest ARMED sample anyone saw (the conductor's and the recorder's subscriptions are best effort).
    armed = [c for c, s in driver_state.items() if s == ARMED]
    seen = [c for c in (log.get("first_armed_counter"), min(armed) if armed else None) if c is not None]
    first_armed = min(seen) if seen else min(measured)
    dt = experiment.params.sample_time_s
    end = first_armed + int(round(experiment.duration_s / dt))
    _check_both_streams_reach_the_end(bag, truth, measured, end, first_armed, dt)
    lo = max(min(truth), min(measured))
    hi = min(max(truth), max(measured), end)
    counters = np.arange(lo, hi + 1)
    if not counters.size:
        raise FullStackError(f"the bag {bag} holds no sample counter with both {names.RIG_TRUTH} "
                             f"({min(truth)}..{max(truth)}) and {names.STATE} ({min(measured)}..{max(measured)}) "
                             f"before the run's end ({end})")
    nan8, nan4 = (math.nan,) * 8, (math.nan,) * 4
    true_state = np.array([truth.get(c, nan8) for c in counters], dtype=float)
    measured_state = np.array([measured.get(c, nan8) for c in counters], dtype=float)
    command = np.array([commands.get(c, nan4) for c in counters], dtype=float)
    law = np.array([laws.get(c, (-1, -1)) for c in counters], dtype=float)
    # A driver in FAULT or ESTOP zeroes the output whatever the controller says: count it as a fault.
    tripped = np.array([driver_state.get(c) in FAULT_STATES for c in counters], dtype=bool)
    law[tripped] = LAW_FAULT
    t = (counters - first_armed) * dt
    setpoint = np.zeros((len(counters), 2))
    for entry in sorted(log.get("setpoints", []), key=_setpoint_start):
        setpoint[counters >= _setpoint_start(entry)] = (entry["x"], entry["y"])
    events = []
    for record in log.get("applied", []):
        if record.get("success"):
            # The rig reports the sample it applied a disturbance in by its own counter.
            events.append(AppliedEvent((record["applied_counter"] - offset - first_armed) * dt, record["kind"],
                                       record["axis"],
                                       record["magnitude"], record.get("duration_s", 0.0)))
    events.sort(key=lambda e: e.time_s)
    trace = Trace(t, true_state, measured_state, command[:, :2], command[:, 2:], law, setpoint, events,
                  backend=f"full stack ({experiment.mode})",
                  meta={"bag": str(bag), "first_counter": int(lo), "first_armed_counter": int(first_armed),
                        "truth_counter_offset": int(offset)})
    return trace, diagnostics, counts


def truth_counter_offset(truth_stamp: dict[int, int], state_stamp: dict[int, int]) -> int:
    """How far the rig's sample counter runs ahead of the driver's: a multiple of 256, from the stamps.

    The wire carries the card's counter's low byte only, and the driver counts on from its first frame. In
    lockstep it places that frame by the sim clock, so the two counters agree; in real time the rig has been
    counting since it started, so its counter is ahead by a whole number of 256-sample turns. Each state is
    paired with the true state stamped nearest it (the same wall clock; the two stamps a few ms apart), and
    the median difference is rounded to the turn.

    Parameters
    ----------
    truth_stamp : dict of int to int
        The rig's sample counter -> its header stamp (ns).
    state_stamp : dict of int to int
        The driver state's header stamp (ns) -> its sample counter.

    Returns
    -------
    int
        Rig counter less driver counter for the same sample (0 when the stamps do not overlap).
    """
    if not truth_stamp or not state_stamp:
        return 0
    by_stamp = sorted((stamp, counter) for counter, stamp in truth_stamp.items())
    truth_stamps = np.array([stamp for stamp, _ in by_stamp], dtype=np.int64)
    truth_counters = np.array([counter for _, counter in by_stamp], dtype=np.int64)
    stamps = np.array(sorted(state_stamp), dtype=np.int64)
    inside = (stamps >= truth_stamps[0]) & (stamps <= truth_stamps[-1])
    if not inside.any():
        return 0
    stamps = stamps[inside]
    nearest = np.clip(np.searchsorted(truth_stamps, stamps), 1, len(truth_stamps) - 1)
    left_closer = (stamps - truth_stamps[nearest - 1]) < (truth_stamps[nearest] - stamps)
    nearest = nearest - left_closer
    differences = truth_counters[nearest] - np.array([state_stamp[int(s)] for s in stamps], dtype=np.int64)
    return 256 * int(round(float(np.median(differences)) / 256.0))


def _check_both_streams_reach_the_end(bag: Path, truth: dict, measured: dict, end: int, first_armed: int,
                                      dt: float) -> None:
    """Both streams run until the recorder stops, after the run's end: one that stops short of the end while the
    other goes on was lost on the way to the recorder, and the trace would silently end there."""
    from ipcs_common import names

    last = {names.RIG_TRUTH: max(truth), names.STATE: max(measured)}
    short, other = sorted(last, key=last.get)
    if last[short] < end and last[other] - last[short] > STREAM_END_SPREAD_SAMPLES:
        raise FullStackError(f"the bag {bag} holds {short} only to t = {(last[short] - first_armed) * dt:.2f} s and "
                             f"{other} to t = {(last[other] - first_armed) * dt:.2f} s of the "
                             f"{(end - first_armed) * dt:g} s run: the recorder did not get the rest of {short} "
                             "(its log says why)")


def _setpoint_start(entry: dict) -> int:
    """The first sample a logged setpoint applies to: a scheduled one its sample, another the next state answered."""
    return entry["from_counter"] if "from_counter" in entry else entry["counter"] + 1


def run_summary(run: FullStackRun) -> dict:
    return {"experiment": run.experiment.name, "wall_time_s": round(run.wall_time_s, 1), "bag": str(run.bag),
            "ended_early": run.ended_early, "completeness": round(run.trace.completeness(), 4),
            "events": [asdict(e) for e in run.trace.events], "messages": run.message_counts}

