"""The controller node: one ActuatorCommand for every PendulumState, from the hybrid controller.

Event-driven: the state callback runs one step of ipcs_control's HybridController and publishes
the answer at once (no control timer). The controller's time t is the state's header stamp, so
a lockstep run (use_sim_time, the rig's /clock) and a real-time run behave alike.

Arming: the laws run only after the controller is armed (service names.CONTROLLER_ARM, or
`auto_arm` at the first state it may run on) and, with `require_driver_armed`, only on states the
driver reports as ARMED: when the driver leaves ARMED the controller disarms (zero force, law
OFF) so that its swing-up clock and integrators do not run on while nothing acts on the rig.
Non-finite inputs give zero force and law FAULT. See docs/controller_node.md.

A managed (lifecycle) node: configure designs the H-infinity laws (HybridController), activate
starts commanding, deactivate publishes one zero command and stops, cleanup drops the design.
`autostart: true` (the default) configures and activates at start. Live parameters (on-set
callback): `strategy`, `status_decimation` and `hinf.setpoint_rate_m_s`; the rest is read once.

Real time (no use_sim_time): the executor thread and DDS's threads (through which every state
arrives) run at SCHED_FIFO `realtime_priority` (25: between the rig's 20 and the driver's 30), as the driver's and
the rig's do; on a loaded machine a controller with normal scheduling goes silent for tens of ms.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping
from typing import Any

import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from ipcs_common import names, qos
from ipcs_common.histogram import quantile
from ipcs_common.parameters import (
    ParameterError,
    ParamSpec,
    Range,
    at_least,
    declare_parameters,
    in_range,
    integer_in,
    one_of,
    watch_live_parameters,
)
from ipcs_common.realtime import set_realtime_priority
from ipcs_common.runner import fail, run_node
from ipcs_common.sample_schedule import SampleSchedule
from ipcs_model.actuator import force_to_volts, volts_to_code
from ipcs_model.params import RigParamsError, load_rig_params
from ipcs_msgs.msg import ActuatorCommand, ControllerStatus, PendulumState, Setpoint
from ipcs_msgs.srv import SetStrategy

from .catch_lp import CatchPlannerError
from .design import DEFAULT_CONFIG
from .hybrid_controller import HybridController
from .strategies import STRATEGIES

PROGRAM = "controller"
NODE_NAME = names.CONTROLLER_NODE
DIAGNOSTIC_NAME = f"{NODE_NAME}: hybrid control"     # its /diagnostics status
LAW_NAMES = {ControllerStatus.LAW_OFF: "off", ControllerStatus.LAW_SWING_UP: "swing_up",
             ControllerStatus.LAW_FEEDBACK_LINEARIZATION: "feedback_linearization",
             ControllerStatus.LAW_HINF: "hinf", ControllerStatus.LAW_FAULT: "fault"}
_U32 = 0xFFFFFFFF


def config_leaves(tree: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """The controller configuration as (dotted name, value) pairs: its ROS parameter names."""
    leaves = []
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            leaves += config_leaves(value, name + ".")
        else:
            leaves.append((name, value))
    return leaves


def nested(values: Mapping[str, Any]) -> dict:
    """Dotted names back to the nested mapping that ipcs_control.design validates."""
    tree: dict = {}
    for name, value in values.items():
        *parents, leaf = name.split(".")
        node = tree
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


NODE_SPECS = [
    ParamSpec("rig_params_file", "", "rig parameter YAML ('' = the paper's values)"),
    ParamSpec("autostart", True, "configure and activate at start (else: lifecycle transitions)"),
    ParamSpec("strategy", "hybrid", "compensation strategy (also: service controller/set_strategy)",
              one_of(*STRATEGIES), f"must be one of {', '.join(STRATEGIES)}", live=True),
    ParamSpec("auto_arm", True, "arm at the first state the controller may run on (see require_driver_armed)"),
    ParamSpec("require_driver_armed", True, "run the laws only on states whose driver_state is ARMED"),
    ParamSpec("status_decimation", 1, "publish the status every N control steps (and on every law change)",
              integer_in(1, 1_000_000), "must be an integer >= 1", live=True),
    ParamSpec("diagnostics_period_s", 1.0, "period of /diagnostics (wall time)", in_range(0.05, 60.0, unit="s")),
    ParamSpec("realtime_priority", 25, "real time: SCHED_FIFO priority of the executor and DDS threads (0: normal "
              "scheduling; needs CAP_SYS_NICE, else a warning)",
              integer_in(0, 99)),
]
# The descriptors' ranges of the configuration keys; ipcs_control.design.controller_config checks
# them (and more: the switching order, the DOB cutoff below Nyquist) when configure designs the laws.
_ANGLE_DEG = in_range(0.0, 90.0, low_open=True, unit="deg")
CONFIG_RANGES: dict[str, Range] = {
    "friction_compensation.zero_band_counts_per_sample": at_least(0.0),
    "dob.cutoff_hz": at_least(0.0, strictly=True, unit="Hz"),
    "timing.command_delay_samples": integer_in(0, 10),
    **{f"feedback_linearization.{gains}.{axis}": at_least(0.0, strictly=True)
       for gains in ("k_angle", "k_rate") for axis in ("x", "y")},
    **{f"hinf.{name}": at_least(0.0, strictly=True)
       for name in ("w1_gain", "w1_zero_rad_s", "w1_pole_rad_s", "w2_position", "w2_angle")},
    "hinf.gamma_factor": in_range(1.0, 10.0),
    "hinf.setpoint_rate_m_s": at_least(0.0, strictly=True, unit="m/s"),
    "hinf.angle_trim_s": at_least(0.0, unit="s"),
    "hinf.angle_trim_limit_deg": in_range(0.0, 3.0, low_open=True, unit="deg"),
    "hinf.reduced_order": integer_in(1, 6),
    "switching.start_cost.position": at_least(0.0),
    "switching.start_cost.angle": at_least(0.0),
    "switching.start_cost.force": at_least(0.0, strictly=True),
    **{f"switching.{name}": _ANGLE_DEG for name in ("hinf_enter_deg", "hinf_exit_deg", "fl_max_deg", "fault_deg")},
    "swing_up.voltage_v": at_least(0.0, strictly=True, unit="V"),
    "swing_up.reference_angle_deg": in_range(0.0, 89.0, low_open=True, unit="deg"),
    "swing_up.push_duration_s": at_least(0.0, strictly=True, unit="s"),
    "swing_up.timeout_s": at_least(0.0, strictly=True, unit="s"),
    "swing_up.travel_margin_m": in_range(0.0, 0.5, unit="m"),
    "dither.frequency_hz": at_least(0.0, strictly=True, unit="Hz"),
    **{f"dither.amplitude_n.{axis}": at_least(0.0, unit="N") for axis in ("x", "y")},
    "dither.max_angle_deg": in_range(0.0, 18.0, unit="deg"),
    "catch.horizon_s": in_range(0.0, 10.0, low_open=True, unit="s"),
    "catch.block_samples": integer_in(1, 100),
    "catch.travel_limit_m": in_range(0.0, 0.5, low_open=True, unit="m"),
    "catch.force_fraction": in_range(0.0, 1.0, low_open=True),
    "catch.handover_rate_deg_s": at_least(0.0, strictly=True, unit="deg/s"),
    "catch.handover_speed_m_s": at_least(0.0, strictly=True, unit="m/s"),
}
LIVE_CONFIG = ("hinf.setpoint_rate_m_s",)
CONFIG_SPECS = [ParamSpec(name, default, f"controller configuration {name} (ipcs_control.design; "
                          "docs/controller_node.md)", CONFIG_RANGES.get(name), live=name in LIVE_CONFIG)
                for name, default in config_leaves(DEFAULT_CONFIG)]
_TYPE_NAMES = {Parameter.Type.BOOL: "a boolean", Parameter.Type.INTEGER: "an integer",
               Parameter.Type.DOUBLE: "a float", Parameter.Type.STRING: "a string"}


def check_override_types(node: Node, specs: list[ParamSpec]) -> None:
    """A clearer message than rclpy's for a value of another type, e.g. `30` for a float key."""
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    for spec in specs:
        given = overrides.get(spec.name)
        if given is None:
            continue
        expected = Parameter.Type.from_parameter_value(spec.default)
        if given.type_ != expected:
            got = _TYPE_NAMES.get(given.type_, given.type_.name.lower())
            hint = f" (write {given.value}.0)" if given.type_ == Parameter.Type.INTEGER and \
                expected == Parameter.Type.DOUBLE else ""
            raise ParameterError(f"parameter '{spec.name}': expected {_TYPE_NAMES.get(expected, expected.name)}, "
                                 f"got {got} {given.value!r}{hint}")


class ControllerNode(LifecycleNode):
    """The managed `controller` node: answers each PendulumState with one ActuatorCommand while active.

    Parameters come from the node's ROS parameters (docs/controller_node.md lists them); a bad
    value raises ParameterError with a one-line message naming the parameter.
    """

    def __init__(self, **node_options) -> None:
        # node_options: rclpy Node keywords, e.g. a composed process's cli_args for this node alone
        node_options.setdefault("namespace", names.NAMESPACE)
        super().__init__(NODE_NAME, **node_options)
        self.specs = NODE_SPECS + CONFIG_SPECS
        check_override_types(self, self.specs)
        values = declare_parameters(self, self.specs)
        self.values = values
        try:
            self.rig = load_rig_params(values["rig_params_file"] or None)
        except RigParamsError as exc:
            raise ParameterError(f"parameter 'rig_params_file': {exc}") from None
        self.controller: HybridController | None = None
        self.design_time_s = 0.0
        self.strategy = values["strategy"]
        self.auto_arm = values["auto_arm"]
        self.require_driver_armed = values["require_driver_armed"]
        self.decimation = values["status_decimation"]
        self.sample_time_s = self.rig.sample_time_s
        self.setpoint = (0.0, 0.0)
        self._scheduled_setpoints: SampleSchedule[tuple[float, float]] = SampleSchedule()
        self._setpoint_limit = 0.5 * self.rig.hardware.table_travel_m

        self.active = False
        self.running = False
        self.arm_pending = self.auto_arm
        self.driver_state = None
        self.cycles = 0
        self.sequence = 0
        self.counts = {"nonfinite_inputs": 0, "sample_gaps": 0, "rejected_setpoints": 0, "late_setpoints": 0,
                       "arms": 0}
        self._last_counter: int | None = None
        self._last_stamp = None
        self._laws = (ControllerStatus.LAW_OFF, ControllerStatus.LAW_OFF)
        self._published_laws = None
        self._compute_times: list[float] = []
        self._callback_times: list[float] = []
        self._cycles_at_diag = 0
        self._diag_wall = time.monotonic()
        self._nonfinite_logged = False
        self._startup_error = ""

        self._command = ActuatorCommand()
        self._command.header.frame_id = names.FRAME_TABLE
        self._status = ControllerStatus()
        self._status.header.frame_id = names.FRAME_TABLE
        self.command_pub = self.create_lifecycle_publisher(ActuatorCommand, names.relative(names.COMMAND),
                                                           qos.STREAM)
        self.status_pub = self.create_publisher(ControllerStatus, names.relative(names.CONTROLLER_STATUS),
                                                qos.STREAM)
        self.diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.RELIABLE)
        self.create_subscription(PendulumState, names.relative(names.STATE), self._on_state, qos.SENSOR_DATA)
        self.create_subscription(Setpoint, names.relative(names.SETPOINT), self._on_setpoint, qos.RELIABLE)
        self.create_service(SetStrategy, names.relative(names.SET_STRATEGY), self._srv_set_strategy)
        self.create_service(Trigger, names.relative(names.CONTROLLER_ARM), self._srv_arm)
        watch_live_parameters(self, self.specs, self._apply_live_parameters)
        # Wall time: diagnostics must not stop when /clock does.
        self.create_timer(values["diagnostics_period_s"], self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        if not self.get_parameter("use_sim_time").value:     # lockstep needs no priority: it waits for us
            set_realtime_priority(values["realtime_priority"], self.get_logger(), with_middleware=True)
        if values["autostart"]:
            self.trigger_configure()
            if self.controller is None:
                raise ParameterError(self._startup_error or "configure failed")
            self.trigger_activate()

    # ------------------------------------------------------------------ lifecycle

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Design the H-infinity laws for the rig and the configuration parameters."""
        config = nested({spec.name: self.values[spec.name] for spec in CONFIG_SPECS})
        started = time.perf_counter()
        try:
            # Against the wall clock the MPC catch's plans are solved on a worker thread (a solve takes ms,
            # the step 2 ms); in lockstep the rig waits for each command, so they are solved in the step.
            self.controller = HybridController(self.rig, config, self.strategy,
                                               background_catch=not self.get_parameter("use_sim_time").value)
        except CatchPlannerError as exc:
            self._startup_error = f"parameter 'catch.law': {exc}"
            if not self.values["autostart"]:
                self.get_logger().error(self._startup_error)
            return TransitionCallbackReturn.FAILURE
        except ValueError as exc:   # ControllerConfigError, or a design that cannot be solved
            self._startup_error = str(exc).replace("controller config key '", "parameter '")
            if not self.values["autostart"]:
                self.get_logger().error(self._startup_error)
            return TransitionCallbackReturn.FAILURE
        self.design_time_s = time.perf_counter() - started
        gammas = ", ".join(f"{d.axis} {d.gamma:.3f}" for d in getattr(self.controller, "designs", ()))
        self.get_logger().info(
            f"configured: strategy {self.strategy}, H-inf design {self.design_time_s * 1e3:.0f} ms"
            + (f" (gamma {gammas})" if gammas else "") + f", auto_arm {self.auto_arm}, "
            f"require_driver_armed {self.require_driver_armed}")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_activate(state)
        self.active = True
        self.arm_pending = self.arm_pending or self.auto_arm
        self.get_logger().info("active: commanding")
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_commanding("deactivated")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.controller is not None:
            self.controller.close()
        self.controller = None
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.active:
            self._stop_commanding("shut down")
        return TransitionCallbackReturn.SUCCESS

    def _stop_commanding(self, why: str) -> None:
        """Disarm, publish one zero command (while the publisher is still active), then stay silent."""
        if self.controller is not None:
            self.controller.disarm()
        self.running = False
        self.arm_pending = False
        self._laws = (ControllerStatus.LAW_OFF, ControllerStatus.LAW_OFF)
        if self._last_stamp is not None:
            self._publish_command(self._last_stamp, self._last_counter or 0, 0.0, 0.0)
        self.active = False
        self.get_logger().info(f"{why}: zero command sent, commanding stopped")

    def _apply_live_parameters(self, changes: dict) -> str | None:
        """strategy, status_decimation, hinf.setpoint_rate_m_s (checked against their specs already)."""
        if "strategy" in changes and self.controller is not None:
            try:
                self.controller.set_strategy(changes["strategy"])
            except ValueError as exc:
                return str(exc)
        if "hinf.setpoint_rate_m_s" in changes and self.controller is not None:
            self.controller.set_setpoint_rate(changes["hinf.setpoint_rate_m_s"])
        self.values.update(changes)
        self.strategy = self.values["strategy"]
        self.decimation = self.values["status_decimation"]
        self.get_logger().info("set: " + ", ".join(f"{k} = {v}" for k, v in changes.items()))
        return None

    # ------------------------------------------------------------------ the control step

    def _on_state(self, msg: PendulumState) -> None:
        if not self.active:      # unconfigured or inactive (lifecycle): no command at all
            return
        entered = time.perf_counter()
        stamp = msg.header.stamp
        self._last_stamp = stamp
        t = stamp.sec + stamp.nanosec * 1e-9
        state = (msg.x, msg.y, msg.theta, msg.phi, msg.x_dot, msg.y_dot, msg.theta_dot, msg.phi_dot)
        counter = msg.sample_counter
        if self._last_counter is not None and counter != (self._last_counter + 1) & _U32:
            self.counts["sample_gaps"] += 1
        self._last_counter = counter
        for target in self._scheduled_setpoints.due(counter):
            self.setpoint = target
        finite = all(map(math.isfinite, state))
        if not finite:
            self._on_nonfinite(counter)
        elif self._nonfinite_logged:
            self._nonfinite_logged = False

        compute = 0.0
        info = None
        if self._may_run(t, msg.driver_state):
            before = time.perf_counter()
            fx, fy = self.controller.step(t, state, self.setpoint)
            compute = time.perf_counter() - before
            info = self.controller.last_info
            laws = (int(info["law_x"]), int(info["law_y"]))
            if not (math.isfinite(fx) and math.isfinite(fy)):   # never NaN out, whatever happened
                fx = fy = 0.0
                laws = (ControllerStatus.LAW_FAULT, ControllerStatus.LAW_FAULT)
        else:
            fx = fy = 0.0
            laws = ((ControllerStatus.LAW_OFF,) if finite else (ControllerStatus.LAW_FAULT,)) * 2
        self._laws = laws

        self._publish_command(stamp, counter, fx, fy)
        self.cycles += 1
        if self.cycles % self.decimation == 0 or laws != self._published_laws:
            self._publish_status(stamp, laws, info, compute)
        self._compute_times.append(compute)
        self._callback_times.append(time.perf_counter() - entered)

    def _publish_command(self, stamp, counter: int, fx: float, fy: float) -> None:
        cmd = self._command
        cmd.header.stamp = stamp
        self.sequence = (self.sequence + 1) & _U32
        cmd.sequence = self.sequence
        cmd.state_sample_counter = counter
        rig = self.rig
        vx, vy = force_to_volts(rig, "x", fx), force_to_volts(rig, "y", fy)
        cmd.force_x, cmd.force_y = float(fx), float(fy)
        cmd.volts_x, cmd.volts_y = vx, vy
        cmd.dac_code_x, cmd.dac_code_y = volts_to_code(rig, vx), volts_to_code(rig, vy)
        self.command_pub.publish(cmd)

    def _may_run(self, t: float, driver_state: int) -> bool:
        """Arming bookkeeping for this state; True when the laws run on it."""
        self.driver_state = driver_state
        if self.require_driver_armed and driver_state != PendulumState.DRIVER_ARMED:
            if self.running:
                self.controller.disarm()
                self.running = False
                self.arm_pending = self.arm_pending or self.auto_arm
                self.get_logger().info(f"driver state {driver_state} (not ARMED): controller disarmed")
            return False
        if self.arm_pending:
            self.controller.arm(t)
            self.arm_pending = False
            self.running = True
            self.counts["arms"] += 1
            self.get_logger().info(f"armed at t = {t:.3f} s")
        return self.running

    def _on_nonfinite(self, counter: int) -> None:
        self.counts["nonfinite_inputs"] += 1
        if not self._nonfinite_logged:
            self._nonfinite_logged = True
            self.get_logger().error(f"non-finite state at sample {counter}: zero force, law FAULT")

    def _publish_status(self, stamp, laws, info, compute: float) -> None:
        status = self._status
        status.header.stamp = stamp
        status.law_x, status.law_y = laws
        status.strategy = self.strategy
        if info is None:
            status.friction_comp_x = status.friction_comp_y = status.dob_x = status.dob_y = 0.0
            status.disturbance_x = status.disturbance_y = 0.0
        else:
            status.friction_comp_x, status.friction_comp_y = info["friction_comp_x"], info["friction_comp_y"]
            status.dob_x, status.dob_y = info["dob_x"], info["dob_y"]
            status.disturbance_x, status.disturbance_y = info["disturbance_x"], info["disturbance_y"]
        status.compute_time_us = compute * 1e6
        self.status_pub.publish(status)
        self._published_laws = laws

    def _on_setpoint(self, msg: Setpoint) -> None:
        target = (msg.x_d, msg.y_d)
        limit = self._setpoint_limit
        if not all(math.isfinite(v) and abs(v) <= limit for v in target):
            self.counts["rejected_setpoints"] += 1
            self.get_logger().warning(f"setpoint ({msg.x_d}, {msg.y_d}) m rejected: must be finite and within "
                                      f"+-{limit:g} m (half the table travel)")
            return
        target = (float(msg.x_d), float(msg.y_d))
        if msg.scheduled and self._scheduled_setpoints.offer(msg.apply_at_sample_counter, target, self._last_counter):
            return
        if msg.scheduled:
            self.counts["late_setpoints"] += 1
            self.get_logger().warning(f"setpoint ({msg.x_d}, {msg.y_d}) m for sample {msg.apply_at_sample_counter} "
                                      f"came after it (sample {self._last_counter}): taken at once")
        self.setpoint = target

    # ------------------------------------------------------------------ services

    def _srv_set_strategy(self, request, response):
        """The service and `param set strategy` are one path: the parameter's on-set callback."""
        result = self.set_parameters([Parameter("strategy", value=request.strategy)])[0]
        if not result.successful:
            response.success, response.message = False, result.reason
            return response
        response.success = True
        response.message = f"strategy {request.strategy}: {STRATEGIES[request.strategy].description}"
        return response

    def _srv_arm(self, _request, response):
        self.arm_pending = True
        waiting = self.require_driver_armed and self.driver_state != PendulumState.DRIVER_ARMED
        response.success = True
        response.message = "arms at the next state" + (" the driver reports as ARMED" if waiting else "")
        return response

    # ------------------------------------------------------------------ diagnostics

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        elapsed = max(now - self._diag_wall, 1e-9)
        compute, self._compute_times = sorted(self._compute_times), []
        callback, self._callback_times = sorted(self._callback_times), []
        values: dict[str, Any] = {
            "running": self.running, "arm_pending": self.arm_pending, "strategy": self.strategy,
            "law_x": LAW_NAMES.get(self._laws[0], str(self._laws[0])),
            "law_y": LAW_NAMES.get(self._laws[1], str(self._laws[1])),
            "cycles": self.cycles, "rate_hz": round((self.cycles - self._cycles_at_diag) / elapsed, 1),
            "setpoint_x_m": self.setpoint[0], "setpoint_y_m": self.setpoint[1],
            "design_time_ms": round(self.design_time_s * 1e3, 1), **self.counts,
        }
        catches = getattr(self.controller, "catches", None)
        if catches is not None:     # the MPC catch: plans solved, and plans not back within their block
            for axis, c in zip("xy", catches):
                values[f"catch_plans_{axis}"] = c.planner.solves
                values[f"catch_late_plans_{axis}"] = c.late_plans
                solves = c.planner.take_solve_times()
                if solves:
                    values[f"catch_solve_p50_ms_{axis}"] = round(quantile(solves, 0.5) * 1e3, 2)
                    values[f"catch_solve_max_ms_{axis}"] = round(solves[-1] * 1e3, 2)
        self._cycles_at_diag, self._diag_wall = self.cycles, now
        for label, samples in (("compute_time", compute), ("callback_time", callback)):
            if samples:
                for q_label, q in (("p50", 0.5), ("p99", 0.99), ("max", 1.0)):
                    values[f"{label}_{q_label}_us"] = round(quantile(samples, q) * 1e6, 1)
        status = DiagnosticStatus()
        status.name = DIAGNOSTIC_NAME
        status.hardware_id = "ipcs_control"
        if ControllerStatus.LAW_FAULT in self._laws:
            status.level, status.message = DiagnosticStatus.ERROR, "FAULT (arm to restart)"
        elif callback and quantile(callback, 0.99) > self.sample_time_s:
            status.level, status.message = DiagnosticStatus.WARN, "p99 callback time above the sample time"
        else:
            status.level = DiagnosticStatus.OK
            status.message = f"running, {values['law_x']} / {values['law_y']}" if self.running else "disarmed"
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self.diag_pub.publish(array)


def params_file_error(argv: list[str]) -> str | None:
    """One line for a --params-file that cannot be read or is not YAML (rcl would add an [ERROR] log line)."""
    for flag, path in zip(argv, argv[1:]):
        if flag != "--params-file":
            continue
        try:
            with open(path, encoding="utf-8") as handle:
                yaml.safe_load(handle)
        except OSError as exc:
            return f"parameter file '{path}': cannot read: {exc.strerror}"
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            return f"parameter file '{path}': not valid YAML: {problem}{where}"
    return None


def main(argv=None) -> int:
    args = sys.argv if argv is None else argv
    error = params_file_error(args)
    if error is not None:
        return fail(PROGRAM, error)
    return run_node(PROGRAM, ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
