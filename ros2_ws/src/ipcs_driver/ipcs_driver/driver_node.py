"""The driver node: the motion card on CAN <-> the ROS graph, with the safety supervisor in between.

A managed (lifecycle) node: configure opens the bus and starts reading it, activate enables the
card (NMT ENABLE) and the outputs, deactivate zeros the DAC and disables the card, cleanup closes
the bus. `autostart: true` (the default) configures and activates at start. Arming stays explicit
(service names.ARM) unless `auto_arm: true`, which arms once: at the first sample with the card
enabled, a steady sample stream and a controller commanding (driver_core.py).

Threads: the CAN reader blocks on bus.recv() and does the whole per-sample path (decode,
estimate, supervise, publish, answer); the executor thread runs the command subscription (the
command frame goes out from its callback), the services and the diagnostics. One lock guards
the core and bus.send. See docs/driver.md.
"""

from __future__ import annotations

import math
import random
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ipcs_card.node_params import (
    bus_specs,
    card_protocol_from,
    card_protocol_specs,
    load_params_file,
    open_bus,
)
from ipcs_card.protocol import CardState, NmtCommand
from ipcs_common import names, qos
from ipcs_common.histogram import Histogram, quantile
from ipcs_common.parameters import (
    ParameterError,
    ParamSpec,
    declare_parameters,
    in_range,
    integer_in,
    watch_live_parameters,
)
from ipcs_common.realtime import set_realtime_priority
from ipcs_common.runner import StartupError, run_node
from ipcs_common.stamps import set_stamp as _stamp
from ipcs_msgs.msg import ActuatorCommand, PendulumState

from .driver_core import DriverCore
from .safety import SafetyConfig, SafetyConfigError, SafetyState

PROGRAM = "driver"
NODE_NAME = names.DRIVER_NODE
DIAGNOSTIC_NAME = f"{NODE_NAME}: card and safety"     # its /diagnostics status
_STATE_CODES = {SafetyState.UNCONFIGURED: PendulumState.DRIVER_UNCONFIGURED,
                SafetyState.DISARMED: PendulumState.DRIVER_DISARMED,
                SafetyState.ARMED: PendulumState.DRIVER_ARMED,
                SafetyState.FAULT: PendulumState.DRIVER_FAULT,
                SafetyState.ESTOP: PendulumState.DRIVER_ESTOP}
_LEVELS = {SafetyState.ARMED: DiagnosticStatus.OK, SafetyState.DISARMED: DiagnosticStatus.OK,
           SafetyState.UNCONFIGURED: DiagnosticStatus.WARN, SafetyState.FAULT: DiagnosticStatus.ERROR,
           SafetyState.ESTOP: DiagnosticStatus.ERROR}
_MAX_BUS_ERRORS = 50            # consecutive recv/send failures before the bus counts as lost
_GATE_SETTLE_S = 0.3            # lockstep: let DDS finish matching both ways before the first sample
COMMAND_GAP_LIMITS_S = (0.01, 0.02, 0.05, 0.1)   # wall-time gaps between commands counted in /diagnostics
_SAMPLE_RING = 64               # reception times of the latest samples, to time the answers that come late


SPECS = [
    *bus_specs(),
    *card_protocol_specs(),
    ParamSpec("autostart", True, "configure and activate at start (else: lifecycle transitions)"),
    ParamSpec("auto_arm", False, "arm once, when the card is enabled, samples are steady and a controller "
              "commands (simulator, demo); re-arming after a trip stays explicit"),
    ParamSpec("estimator_alpha", 0.0, "alpha-beta filter alpha (0: critically damped at 228.6 rad/s)",
              in_range(0.0, 1.0, high_open=True)),
    ParamSpec("safety.watchdog_s", 0.05, "no fresh command for this long -> DAC 0 and FAULT",
              in_range(0.0, 1.0, low_open=True, unit="s"), live=True),
    ParamSpec("safety.sample_timeout_s", 0.02, "no sample for this long -> FAULT",
              in_range(0.0, 1.0, low_open=True, unit="s"), live=True),
    ParamSpec("safety.heartbeat_timeout_s", 0.35, "no card heartbeat for this long -> FAULT (0: none)",
              in_range(0.0, 10.0, unit="s"), live=True),
    ParamSpec("safety.position_limit_m", [0.15, 0.15], "soft limits |x|, |y| (m)",
              lambda v: len(v) == 2 and all(0.0 < e for e in v), "must be two values > 0", live=True),
    ParamSpec("safety.max_output_v", 0.0, "clip of the DAC output (0: the DAC's full range)",
              in_range(0.0, 10.0, unit="V"), live=True),
    ParamSpec("safety.over_stop_tolerance_rad", 0.008726646259971648, "angle past the stop that faults (0.5 deg)",
              in_range(0.0, 0.5, low_open=True, unit="rad"), live=True),
    ParamSpec("safety.fall_margin_rad", 0.017453292519943295, "back within this of the stop = a fall (1 deg)",
              in_range(0.0, 0.5, low_open=True, unit="rad"), live=True),
    ParamSpec("safety.left_stop_margin_rad", 0.03490658503988659, "this far off the stop = left it (2 deg)",
              in_range(0.0, 0.5, low_open=True, unit="rad"), live=True),
    ParamSpec("lockstep_controller_timeout_s", 0.2, "lockstep: wall time to wait for the controller's answer",
              in_range(0.0, 10.0, low_open=True, unit="s")),
    ParamSpec("lockstep_controller_wait_s", 5.0, "lockstep: wall time to wait for a controller before the first "
              "sample (0: do not wait)", in_range(0.0, 600.0, unit="s")),
    ParamSpec("realtime_priority", 30, "real time: SCHED_FIFO priority of the CAN reader, the executor and the DDS "
              "threads "
              "(0: normal scheduling; needs CAP_SYS_NICE, else a warning)",
              integer_in(0, 99)),
    ParamSpec("diagnostics_period_s", 1.0, "period of /diagnostics (wall time)",
              in_range(0.05, 60.0, unit="s")),
    ParamSpec("publish_joint_states", True, "also publish sensor_msgs/JointState"),
    # Fault injection, for tests only (tests/integration/test_faults.py): off by default.
    ParamSpec("fault_injection.drop_command_fraction", 0.0, "testing: ignore this fraction of the controller's "
              "commands, at random, as if DDS had lost them (0: none)", in_range(0.0, 1.0, high_open=True)),
    ParamSpec("fault_injection.seed", 0, "testing: seed of the command drops", integer_in(0, 2**31 - 1)),
]


def safety_config_from(values: dict, params) -> SafetyConfig:
    heartbeat = values["safety.heartbeat_timeout_s"]
    max_out = values["safety.max_output_v"]
    try:
        return SafetyConfig.from_params(
            params, command_units="N", watchdog_s=values["safety.watchdog_s"],
            sample_timeout_s=values["safety.sample_timeout_s"],
            heartbeat_timeout_s=heartbeat if heartbeat > 0 else None,
            position_limit_m=tuple(values["safety.position_limit_m"]),
            max_output_v=max_out if max_out > 0 else None,
            over_stop_tolerance_rad=values["safety.over_stop_tolerance_rad"],
            fall_margin_rad=values["safety.fall_margin_rad"],
            left_stop_margin_rad=values["safety.left_stop_margin_rad"])
    except SafetyConfigError as exc:
        raise ParameterError(str(exc).replace("safety key '", "parameter 'safety.")) from None


class DriverNode(LifecycleNode):
    def __init__(self, **node_options) -> None:
        super().__init__(NODE_NAME, **names.suite_node_options(node_options))
        values = declare_parameters(self, SPECS)
        self.values = values
        watch_live_parameters(self, SPECS, self._apply_live_parameters)
        self.rig = load_params_file(values["rig_params_file"])
        self.protocol = card_protocol_from(values, self.rig)
        self.lockstep = bool(self.get_parameter("use_sim_time").value)
        if self.lockstep and self.protocol.sync_id is not None:
            raise ParameterError("parameter 'card_protocol.sync_id': lockstep (use_sim_time) needs -1: the rig "
                                 "paces the samples")
        alpha = values["estimator_alpha"] or None
        self.core = DriverCore(self.rig, self.protocol, safety_config_from(values, self.rig), lockstep=self.lockstep,
                               controller_timeout_s=values["lockstep_controller_timeout_s"], alpha=alpha)
        self._gains = (self.rig.cart["x"].servo_gain_n_per_v, self.rig.cart["y"].servo_gain_n_per_v)
        self._lock = threading.Lock()
        self._bus = None
        self._reader: threading.Thread | None = None
        self._sync_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._active = False
        self._bus_lost = ""
        self._gate_open = not self.lockstep
        self._gate_started = 0.0
        self._gate_ready_since: float | None = None
        self._latencies: list[float] = []
        self._answer_latency = Histogram()                  # since start: sample in -> its answer's frame out
        self._late_answers = 0                              # answers written after the next sample came
        self._sample_walls: list[tuple[int, float] | None] = [None] * _SAMPLE_RING
        self._last_command_wall: float | None = None       # gaps between commands: what a watchdog would see
        self._command_gap_max = 0.0
        self._command_gaps = dict.fromkeys(COMMAND_GAP_LIMITS_S, 0)
        self._drop_fraction = values["fault_injection.drop_command_fraction"]
        self._drop_random = random.Random(values["fault_injection.seed"])
        self._dropped_commands = 0
        self._samples_in_period = 0
        self._diag_last = time.monotonic()
        self._closed = False
        self._startup_error = ""
        self._logged_state = SafetyState.UNCONFIGURED
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)

        self.state_pub = self.create_lifecycle_publisher(PendulumState, names.relative(names.STATE), qos.STREAM)
        self.joint_pub = (self.create_lifecycle_publisher(JointState, names.relative(names.JOINT_STATES),
                                                          qos.STREAM)
                          if values["publish_joint_states"] else None)
        self.dac_pub = self.create_lifecycle_publisher(ActuatorCommand, names.relative(names.DAC), qos.STREAM)
        self.diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.RELIABLE)
        self.command_sub = self.create_subscription(ActuatorCommand, names.relative(names.COMMAND), self._on_command,
                                                    qos.CONTROL)
        self.create_service(Trigger, names.relative(names.ARM), self._srv_arm)
        self.create_service(Trigger, names.relative(names.DISARM), self._srv_disarm)
        self.create_service(Trigger, names.relative(names.ESTOP), self._srv_estop)
        self.create_timer(values["diagnostics_period_s"], self._publish_diagnostics, clock=self.steady)
        if self.lockstep:
            self.create_timer(0.02, self._lockstep_gate, clock=self.steady)
            self.create_timer(0.2, self._refresh_controller_presence, clock=self.steady)
        self._joint_msg = JointState()
        self._joint_msg.name = list(names.JOINT_NAMES)
        self._joint_msg.header.frame_id = names.FRAME_TABLE

        if not self.lockstep:
            # The executor (commands), the reader started below (it shares the GIL with the executor) and
            # DDS's threads, through which every controller command arrives.
            set_realtime_priority(values["realtime_priority"], self.get_logger(), with_middleware=True)
        self._autostarting = bool(values["autostart"])
        if self._autostarting:
            self.trigger_configure()
            if self._bus is None:
                raise StartupError(self._startup_error or "configure failed")
            self.trigger_activate()
            if not self._active:
                raise StartupError("activate failed")
            self._autostarting = False

    # ------------------------------------------------------------------ lifecycle

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        v = self.values
        try:
            bus = open_bus(v["can_interface"], v["can_channel"], v["can_bitrate"])
        except StartupError as exc:
            self._startup_error = str(exc)
            if not self._autostarting:       # else run_node prints it, once
                self.get_logger().error(str(exc))
            return TransitionCallbackReturn.FAILURE
        self._bus, self._bus_lost = bus, ""
        self._stop.clear()
        self._reader = threading.Thread(target=self._read_loop, name="can-reader", daemon=True)
        self._reader.start()
        if self.protocol.sync_id is not None:
            self._sync_thread = threading.Thread(target=self._sync_loop, name="can-sync", daemon=True)
            self._sync_thread.start()
        self.get_logger().info(f"bus open: {v['can_interface']} {v['can_channel']} "
                               f"({'lockstep' if self.lockstep else 'real time'})")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_activate(state)
        with self._lock:
            self.core.auto_arm = bool(self.values["auto_arm"])
            self._active = True
            if self._gate_open:
                self._send_nmt(NmtCommand.ENABLE)
            else:
                self._gate_started = time.monotonic()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._lock:
            self._active = False
            self.core.auto_arm = False
            self.core.disarm()
            self._send_frames([self.core.zero_frame(time.monotonic())])
            self._send_nmt(NmtCommand.DISABLE)
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close_bus()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.close()
        return TransitionCallbackReturn.SUCCESS

    def close(self) -> None:
        """Zero the DAC, disable the card, stop the threads, close the bus (run_node calls this)."""
        if self._closed:
            return
        self._closed = True
        with self._lock:
            self._active = False
            self.core.disarm()
            if self._bus is not None:
                self._send_frames([self.core.zero_frame(time.monotonic())])
                self._send_nmt(NmtCommand.DISABLE)
        self._close_bus()

    def _close_bus(self) -> None:
        self._stop.set()
        for thread in (self._reader, self._sync_thread):
            if thread is not None and thread is not threading.current_thread():
                thread.join(2.0)
        self._reader = self._sync_thread = None
        with self._lock:
            bus, self._bus = self._bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception as exc:  # closing a broken bus must not stop the node from exiting
                self.get_logger().warning(f"closing the bus: {exc}")

    # ------------------------------------------------------------------ the CAN reader

    def _read_loop(self) -> None:
        if not self.lockstep:
            set_realtime_priority(self.values["realtime_priority"], self.get_logger())
        core, lock = self.core, self._lock
        errors = 0
        while not self._stop.is_set():
            with lock:
                bus = self._bus
                deadline = core.next_deadline()
            if bus is None:
                return
            timeout = 0.05 if deadline is None else min(0.05, max(0.0, deadline - time.monotonic()))
            try:
                msg = bus.recv(timeout)
                errors = 0
            except Exception as exc:  # any interface's failure: FAULT, and keep trying a while
                errors += 1
                self._bus_error(f"receive failed: {exc}", errors)
                if errors >= _MAX_BUS_ERRORS:
                    return
                time.sleep(0.01)
                continue
            wall = time.monotonic()
            sample = None
            with lock:
                written = []
                if msg is not None:
                    hint = self._index_hint() if (self.lockstep and core.index is None) else None
                    sample, written = core.on_frame(msg, wall, hint)
                deadline = core.next_deadline()
                if deadline is not None and wall >= deadline:
                    written += core.poll(wall)
                self._send_frames(written)
                if core.nmt_outbox:
                    for frame in core.nmt_outbox:
                        self._send_raw(frame)
                    core.nmt_outbox.clear()
                if sample is not None:
                    self._samples_in_period += 1
                    self._sample_walls[sample.index % _SAMPLE_RING] = (sample.index, wall)
                state = core.safety_state
            if state is not self._logged_state:
                self._log_state(state)
            if self._active:
                try:
                    if sample is not None:
                        self._publish_sample(sample)
                    self._publish_written(written)
                except Exception:
                    if self.context.ok() and not self._stop.is_set():
                        raise
                    return      # ROS shut down under us (SIGINT): close() follows

    def _log_state(self, state: SafetyState) -> None:
        self._logged_state = state
        if not self.context.ok():
            return
        reason = self.core.supervisor.reason
        text = f"safety: {state.value}" + (f" ({reason})" if reason else "")
        if state in (SafetyState.FAULT, SafetyState.ESTOP):
            self.get_logger().error(text)    # rclpy wants one severity per call site
        else:
            self.get_logger().info(text)

    def _sync_loop(self) -> None:
        """SYNC master for cards that sample on SYNC (card_protocol.sync_id >= 0): absolute deadlines."""
        period = 1.0 / self.protocol.sample_rate_hz
        frame = self.core.encoder.sync_frame()
        next_t = time.perf_counter()
        while not self._stop.is_set():
            next_t += period
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -10 * period:
                next_t = time.perf_counter()     # fell far behind: start again from now
            with self._lock:
                self._send_raw(frame)

    def _index_hint(self) -> int | None:
        ns = self.get_clock().now().nanoseconds
        return round(ns * 1e-9 / self.core.dt) if ns > 0 else None

    def _send_frames(self, written) -> None:
        for w in written:
            self._send_raw(w.frame)

    def _send_nmt(self, command: NmtCommand) -> None:
        """Send an NMT request and remember whether the card should be enabled (under the lock)."""
        if command is NmtCommand.ENABLE:
            self.core.want_enabled = True
        elif command in (NmtCommand.DISABLE, NmtCommand.ESTOP):
            self.core.want_enabled = False
        if self._bus is not None:
            self._send_raw(self.core.nmt(command))

    def _send_raw(self, frame) -> None:
        """bus.send under the caller's lock; a failure is a CAN error (FAULT)."""
        bus = self._bus
        if bus is None:
            return
        try:
            bus.send(frame)
        except Exception as exc:
            self.core.counters["send_errors"] += 1
            self.core.supervisor.on_can_error(self.core.supervisor_time(time.monotonic()), f"send failed: {exc}")

    def _bus_error(self, what: str, count: int) -> None:
        with self._lock:
            self.core.counters["receive_errors"] += 1
            self.core.supervisor.on_can_error(self.core.supervisor_time(time.monotonic()), what)
            if count >= _MAX_BUS_ERRORS:
                self._bus_lost = what
        if count == 1 or count >= _MAX_BUS_ERRORS:
            self.get_logger().error(what if count == 1 else f"CAN bus lost: {what}")

    # ------------------------------------------------------------------ publishing

    def _stamp_for(self, msg_stamp, sim_seconds: float) -> None:
        if self.lockstep:
            _stamp(msg_stamp, sim_seconds)
        else:
            msg_stamp.sec, msg_stamp.nanosec = self.get_clock().now().seconds_nanoseconds()

    def _publish_sample(self, sample) -> None:
        msg = PendulumState()
        msg.header.frame_id = names.FRAME_TABLE
        self._stamp_for(msg.header.stamp, sample.time_s)
        msg.sample_counter = sample.index & 0xFFFFFFFF
        s = sample.state
        msg.x, msg.y, msg.theta, msg.phi = s[0], s[1], s[2], s[3]
        msg.x_dot, msg.y_dot, msg.theta_dot, msg.phi_dot = s[4], s[5], s[6], s[7]
        c = sample.counts
        msg.x_counts, msg.y_counts, msg.theta_counts, msg.phi_counts = c[0], c[1], c[2], c[3]
        msg.driver_state = _STATE_CODES[sample.safety_state]
        self.state_pub.publish(msg)
        if self.joint_pub is not None:
            joints = self._joint_msg
            joints.header.stamp = msg.header.stamp
            joints.position = [s[0], s[1], s[2], s[3]]
            joints.velocity = [s[4], s[5], s[6], s[7]]
            self.joint_pub.publish(joints)

    def _publish_written(self, written) -> None:
        for w in written:
            msg = ActuatorCommand()
            msg.header.frame_id = names.FRAME_TABLE
            index = w.answers if w.answers is not None else (self.core.index or 0)
            self._stamp_for(msg.header.stamp, index * self.core.dt)
            msg.sequence = w.seq
            msg.state_sample_counter = index & 0xFFFFFFFF
            msg.volts_x, msg.volts_y = w.volts
            msg.force_x, msg.force_y = w.volts[0] * self._gains[0], w.volts[1] * self._gains[1]
            msg.dac_code_x, msg.dac_code_y = w.codes
            self.dac_pub.publish(msg)

    # ------------------------------------------------------------------ commands and services

    def _on_command(self, msg: ActuatorCommand) -> None:
        if self._drop_fraction and self._drop_random.random() < self._drop_fraction:
            self._dropped_commands += 1      # fault injection: as if the message never came
            with self._lock:                 # lockstep: its sample gets the held output now, not after a timeout
                lost = self.core.on_lost_command(msg.state_sample_counter, time.monotonic()) \
                    if self._bus is not None and self._active else []
                self._send_frames(lost)
            if lost:
                self._publish_written(lost)
            return
        wall = time.monotonic()
        with self._lock:
            if self._bus is None or not self._active:
                return
            if self._last_command_wall is not None:
                gap = wall - self._last_command_wall
                self._command_gap_max = max(self._command_gap_max, gap)
                for limit in COMMAND_GAP_LIMITS_S:
                    if gap > limit:
                        self._command_gaps[limit] += 1
            self._last_command_wall = wall
            written = self.core.on_command((msg.force_x, msg.force_y), msg.sequence, msg.state_sample_counter, wall)
            self._send_frames(written)
            answered = self._sample_walls[msg.state_sample_counter % _SAMPLE_RING]
            if written and answered is not None and answered[0] & 0xFFFFFFFF == msg.state_sample_counter:
                latency = written[0].wall_s - answered[1]
                self._latencies.append(latency)
                self._answer_latency.add(latency)
                if self.core.index is not None and self.core.index > answered[0]:
                    self._late_answers += 1
        if written:
            self._publish_written(written)

    def _apply_live_parameters(self, changes: dict) -> str | None:
        """Live safety limits: a new SafetyConfig, only while the driver is not armed."""
        with self._lock:
            if self.core.safety_state is SafetyState.ARMED:
                return "safety limits change only while disarmed: call driver/disarm first"
            values = {**self.values, **changes}
            try:
                config = safety_config_from(values, self.rig)
            except ParameterError as exc:
                return str(exc)
            self.core.supervisor.config = config
            self.values = values
        self.get_logger().info("safety limits set: " + ", ".join(f"{k} = {v}" for k, v in changes.items()))
        return None

    def _srv_arm(self, _request, response):
        if not self._active:
            response.success, response.message = False, "driver is not active (lifecycle)"
            return response
        with self._lock:
            if self.core.safety_state is SafetyState.ESTOP:
                response.success, response.message = False, "e-stop latched: call disarm to release it first"
                return response
            card = self.core.card_state
            if card in (CardState.FAULT, CardState.ESTOP):
                self._send_nmt(NmtCommand.RESET)
            if card is not CardState.ENABLED:
                self._gate_open = True
                self._send_nmt(NmtCommand.ENABLE)
        deadline = time.monotonic() + 0.5
        while self.core.card_state is not CardState.ENABLED and time.monotonic() < deadline:
            time.sleep(0.005)      # the card announces its new state with a heartbeat
        with self._lock:
            ok = self.core.arm(time.monotonic())
            message = "armed" if ok else f"refused: {self.core.supervisor.last_refusal}"
        response.success, response.message = ok, message
        self.get_logger().info(f"arm: {message}")
        return response

    def _srv_disarm(self, _request, response):
        with self._lock:
            if self.core.safety_state is SafetyState.ESTOP:
                self.core.release_estop()
                self._send_nmt(NmtCommand.RESET)
                if self._active:
                    self._send_nmt(NmtCommand.ENABLE)
                message = "e-stop released, disarmed"
            else:
                self.core.disarm()
                message = "disarmed"
            if not self.lockstep and self._bus is not None:
                self._send_frames([self.core.zero_frame(time.monotonic())])
        response.success, response.message = True, message
        return response

    def _srv_estop(self, _request, response):
        with self._lock:
            self.core.estop()
            self._send_nmt(NmtCommand.ESTOP)
            if not self.lockstep and self._bus is not None:
                self._send_frames([self.core.zero_frame(time.monotonic())])
        response.success, response.message = True, "e-stop latched"
        self.get_logger().warning("e-stop")
        return response

    # ------------------------------------------------------------------ lockstep start

    def _lockstep_gate(self) -> None:
        """Enable the card (the rig's first sample) once a controller is matched, or after the wait."""
        if self._gate_open or not self._active:
            return
        now = time.monotonic()
        # Matched endpoints, not the graph: a controller in the graph (ros_discovery_info) may not be matched yet,
        # and its first answers would be lost.
        ready = self.command_sub.get_publisher_count() > 0 and self.state_pub.get_subscription_count() > 0
        if ready and self._gate_ready_since is None:
            self._gate_ready_since = now
        settled = self._gate_ready_since is not None and now - self._gate_ready_since >= _GATE_SETTLE_S
        if settled or now - self._gate_started >= self.values["lockstep_controller_wait_s"]:
            with self._lock:
                self.core.controller_present = ready
                self._gate_open = True
                self._send_nmt(NmtCommand.ENABLE)
            self.get_logger().info("lockstep: card enabled " + ("(controller matched)" if ready
                                                                 else "(no controller)"))

    def _refresh_controller_presence(self) -> None:
        if self._gate_open:
            present = self.command_sub.get_publisher_count() > 0
            with self._lock:
                self.core.controller_present = present

    # ------------------------------------------------------------------ diagnostics

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        with self._lock:
            core, sup = self.core, self.core.supervisor
            elapsed = max(now - self._diag_last, 1e-9)
            rate = self._samples_in_period / elapsed
            self._samples_in_period, self._diag_last = 0, now
            latencies, self._latencies = sorted(self._latencies), []
            values = {
                "state": sup.state.value, "reason": sup.reason or "-", "last_arm_refusal": sup.last_refusal or "-",
                "mode": "lockstep" if self.lockstep else "realtime", "active": self._active,
                "card_state": core.card_state.name if core.card_state is not None else "unknown",
                "samples": core.index if core.index is not None else 0, "loop_rate_hz": round(rate, 1),
                "late_cycles": core.counters["late_samples"], "lost_samples": core.decoder.lost_samples,
                "accepted_frames": core.decoder.accepted, "rejected_frames": core.decoder.rejected_total,
                "frames_written": core.counters["frames_written"], "commands": core.counters["commands"],
                "refused_commands": core.counters["refused_commands"],
                "controller_misses": core.counters["controller_misses"],
                # Supervisor time (lockstep: sample index x T) the watchdog counts from: the last command, or arming.
                "last_command_t_s": (round(sup.last_command_t, 6) if math.isfinite(sup.last_command_t) else "-"),
                "card_fault_frames": core.counters["card_fault_frames"],
                "bus_errors": core.counters["receive_errors"] + core.counters["send_errors"],
                "bus_lost": self._bus_lost or "-", "auto_arm": core.auto_arm,
                "steady_samples": core._steady_samples,
            }
            for reason, count in sorted(core.decoder.rejected.items()):
                values[f"rejected.{reason}"] = count
            values.update(sup.counters)
            values["command_gap_max_ms"] = round(self._command_gap_max * 1e3, 2)
            if self._drop_fraction:
                values["fault_injection.dropped_commands"] = self._dropped_commands
            for limit, count in self._command_gaps.items():
                values[f"command_gaps_over_{limit * 1e3:g}ms"] = count
            total = self._answer_latency.copy()       # its quantiles outside the lock the reader needs
            values["answers_timed"] = total.total
            values["late_answers"] = self._late_answers
        if total.total:
            for label, q in (("p50", 0.5), ("p99", 0.99), ("p999", 0.999), ("max", 1.0)):
                values[f"answer_latency_total_{label}_us"] = round(total.quantile(q) * 1e6, 1)
        if latencies:
            for label, q in (("p50", 0.5), ("p99", 0.99), ("max", 1.0)):
                values[f"answer_latency_{label}_us"] = round(quantile(latencies, q) * 1e6, 1)
        status = DiagnosticStatus()
        status.level = DiagnosticStatus.ERROR if self._bus_lost else _LEVELS[sup.state]
        status.name = DIAGNOSTIC_NAME
        status.hardware_id = f"{self.values['can_interface']}:{self.values['can_channel']}"
        status.message = f"{values['state']}" + (f": {values['reason']}" if values["reason"] != "-" else "")
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self.diag_pub.publish(array)


def main(argv=None) -> int:
    return run_node(PROGRAM, DriverNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
