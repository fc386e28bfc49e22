"""The identification's sequencer as a node: the controller's stand-in, one /ipcs/command per /ipcs/state.

`ros2 run ipcs_experiments identify` composes it with the rig and the driver in lockstep
(`ros2 run ipcs_bringup composed nodes:=rig,driver,sequencer`): one executor spins the three, so a
sample's round trip (rig -> driver -> sequencer -> driver -> rig) never leaves the process, and
`ros2 topic echo` still sees /ipcs/state and /ipcs/command. In real time identify keeps its
sequencer in its own process (`ipcs_experiments.identification.Sequencer`); both answer a sample
through `SequenceAnswer`.

Parameters (read once): `session` (carts | joints), `plan_file` (the session's CartPlan or JointPlan
as YAML, `write_plan`; empty: the defaults), `rig_params_file` (what is known before the
identification; empty: the paper's file), `trailing_samples`, `command_readers`, `stall_timeout_s`,
`progress_period_s`.

Its log lines, which identify reads: "ready: ..." once `command_readers` subscriptions of its command
(the driver's, the recorder's) are matched by this process (being on the graph is not being matched:
identify starts the driver after this line); "progress: PHASE: t = ... s" every `progress_period_s`
(wall clock); "done: SESSION after N armed samples", `trailing_samples` samples (0 V) after the
session's end, after which it answers no more (the lockstep stops); "fault: ..." when the driver
trips while the session runs or no sample came for `stall_timeout_s` (it ends the process, exit 1).
After "done" it ends the process (`finished`, exit 0) once no reader of its command but the driver
is left: the recorder, stopped after "done", has taken every sample by then (a writer that ends
first loses what a lagging reader had not yet taken: the end of a joints session at load 7).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import yaml
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ipcs_common import names, qos
from ipcs_common.parameters import ParamSpec, at_least, declare_parameters, integer_in, one_of
from ipcs_common.runner import StartupError
from ipcs_identification.rig_friction.sequence import CartPlan, CartSession, JointPlan, JointSession
from ipcs_model.params import RigParams, RigParamsError, default_params_path, load_rig_params
from ipcs_msgs.msg import ActuatorCommand, PendulumState

NODE_NAME = "identification_sequencer"
ARMED = 2
FAULT_STATES = (3, 4)
SESSIONS = {"carts": (CartPlan, CartSession), "joints": (JointPlan, JointSession)}
PROGRESS_MARK = "progress: "
FAULT_MARK = "fault: "
DONE_MARK = "done: "
READY_MARK = "ready: "
REPORT_MARK = "the sequence reports: "

SPECS = [
    ParamSpec("session", "carts", "which session: carts (rod on the stops) or joints (pendulum hanging)",
              one_of(*SESSIONS), "must be one of: " + ", ".join(SESSIONS)),
    ParamSpec("plan_file", "", "the session's plan as YAML (ipcs_experiments.sequencer_node.write_plan); "
              "empty: the plan's defaults"),
    ParamSpec("rig_params_file", "", "rig parameters known before the identification; empty: the paper's file"),
    ParamSpec("trailing_samples", 100, "samples answered with 0 V after the session is done, before the node ends "
              "the process (the bag ends at rest)", integer_in(0, 100000)),
    ParamSpec("command_readers", 0, "subscriptions of /ipcs/command (the driver's, a recorder's) to be matched "
              "before the node logs 'ready: ...' (0: no such line)", integer_in(0, 100)),
    ParamSpec("stall_timeout_s", 20.0, "wall time without a sample after the first one that ends the session",
              at_least(0.0, strictly=True, unit="s")),
    ParamSpec("progress_period_s", 5.0, "wall time between two progress lines in the log",
              at_least(0.0, strictly=True, unit="s")),
]


def write_plan(plan: CartPlan | JointPlan, path: Path) -> Path:
    """Write `plan` as the YAML mapping of its fields (floats as their repr: they read back bit for bit).

    Parameters
    ----------
    plan : CartPlan or JointPlan
    path : Path

    Returns
    -------
    Path
        `path`.
    """
    path.write_text(yaml.safe_dump(json.loads(json.dumps(dataclasses.asdict(plan))), sort_keys=False))
    return path


def _tuples(value):
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    return value


def read_plan(session: str, path: str) -> CartPlan | JointPlan:
    """The plan of `session` ("carts" or "joints") from the YAML file `path` (empty: the defaults).

    Raises
    ------
    StartupError
        One line naming the file: unreadable, not a mapping, or an unknown field.
    """
    plan_type = SESSIONS[session][0]
    if not path:
        return plan_type()
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise StartupError(f"plan file {path}: cannot read: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise StartupError(f"plan file {path}: expected a mapping of {plan_type.__name__}'s fields")
    known = {f.name for f in dataclasses.fields(plan_type)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise StartupError(f"plan file {path}: '{unknown[0]}': unknown field of {plan_type.__name__}")
    return plan_type(**_tuples(data))


class SequenceAnswer:
    """One sample's answer from a session object: the volts, and whether the driver tripped meanwhile."""

    def __init__(self, session, params: RigParams) -> None:
        self.session = session
        self.gains = (params.cart["x"].servo_gain_n_per_v, params.cart["y"].servo_gain_n_per_v)
        self.sequence = 0
        self.samples = 0
        self.armed_samples = 0
        self.fault = ""

    def command(self, msg, cmd) -> None:
        """Fill `cmd` (an ActuatorCommand) as the answer to the PendulumState `msg`."""
        self.samples += 1
        volts = (0.0, 0.0)
        if msg.driver_state == ARMED and not self.session.done:
            volts = self.session.step((msg.x, msg.y, msg.theta, msg.phi))
            self.armed_samples += 1
        elif msg.driver_state in FAULT_STATES and self.armed_samples and not self.fault:
            self.fault = f"the driver tripped (state {msg.driver_state}) in phase '{self.session.phase}'"
        cmd.header.stamp = msg.header.stamp
        self.sequence += 1
        cmd.sequence = self.sequence
        cmd.state_sample_counter = msg.sample_counter
        cmd.volts_x, cmd.volts_y = float(volts[0]), float(volts[1])
        cmd.force_x, cmd.force_y = volts[0] * self.gains[0], volts[1] * self.gains[1]


class SequencerNode(Node):
    """The sequencer in a composed process; `finished` and `exit_code` end it (ipcs_common.runner.run_nodes)."""

    def __init__(self, **node_options) -> None:
        super().__init__(NODE_NAME, **names.suite_node_options(node_options))
        values = declare_parameters(self, SPECS)
        try:
            known = load_rig_params(values["rig_params_file"] or str(default_params_path()))
        except RigParamsError as exc:
            raise StartupError(str(exc).splitlines()[0]) from None
        self.session_name = values["session"]
        plan = read_plan(self.session_name, values["plan_file"])
        self.session = SESSIONS[self.session_name][1](known, plan)
        self.answer = SequenceAnswer(self.session, known)
        self.sample_time_s = known.sample_time_s
        self.stall_timeout_s = values["stall_timeout_s"]
        self.trailing_samples = values["trailing_samples"]
        self.finished = False
        self.exit_code = 0
        self._done_at = -1
        self.ended = False      # the session and its trailing samples are done: no more answers
        self._last_sample_wall = time.monotonic()
        self._command = ActuatorCommand()
        self.pub = self.create_publisher(ActuatorCommand, names.relative(names.COMMAND), qos.STREAM)
        # reliable: in lockstep every state must reach the session (a best-effort queue drops under load)
        self.create_subscription(PendulumState, names.relative(names.STATE), self._on_state, qos.STREAM)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(values["progress_period_s"], self._report_progress, clock=steady)
        self.create_timer(0.5, self._check_stall, clock=steady)
        self.command_readers = values["command_readers"]
        self._ready_timer = self.create_timer(0.02, self._check_readers, clock=steady) if self.command_readers \
            else None

    def _on_state(self, msg) -> None:
        if self.finished or self.ended:
            return      # ended: no answer, the lockstep stops here until the process ends
        self._last_sample_wall = time.monotonic()
        self.answer.command(msg, self._command)
        self.pub.publish(self._command)
        if self.answer.fault:
            self._end(1, FAULT_MARK + self.answer.fault)
        elif self.session.done:
            if self._done_at < 0:
                self._done_at = self.answer.samples
                failures = getattr(self.session, "failures", [])
                if failures:
                    self.get_logger().warning(REPORT_MARK + "; ".join(failures))
            if self.answer.samples - self._done_at >= self.trailing_samples:
                self.ended = True
                self.get_logger().info(f"{DONE_MARK}{self.session_name} after {self.answer.armed_samples} armed "
                                       "samples")

    def _check_readers(self) -> None:
        # Matching is per writer and reader: a recorder on the graph may not have been matched by this
        # process yet, and a state published before that is lost to it.
        matched = self.pub.get_subscription_count()
        if matched >= self.command_readers and self._ready_timer is not None:
            self._ready_timer.cancel()
            self.get_logger().info(f"{READY_MARK}{matched} subscriptions of the command matched")

    def _report_progress(self) -> None:
        t = self.answer.armed_samples * self.sample_time_s
        self.get_logger().info(f"{PROGRESS_MARK}{self.session.phase}: t = {t:6.1f} s")

    def _check_stall(self) -> None:
        if self.ended:
            # The recorder's subscription outlives the session: a writer that ends before a lagging
            # reader has taken its samples loses them (the end of a session, at load 7).
            if not self.finished and self.pub.get_subscription_count() <= 1:
                self._end(0, f"{self.session_name}: the recorder has left; ending")
            return
        idle = time.monotonic() - self._last_sample_wall
        if self.answer.samples and not self.finished and idle > self.stall_timeout_s:
            self._end(1, f"{FAULT_MARK}no sample for {self.stall_timeout_s:g} s (phase '{self.session.phase}')")

    def _end(self, code: int, line: str) -> None:
        (self.get_logger().error if code else self.get_logger().info)(line)
        self.exit_code = code
        self.finished = True
