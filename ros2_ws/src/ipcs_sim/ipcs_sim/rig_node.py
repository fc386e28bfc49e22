"""The simulated rig node: the stand-in motion card and the plant, on the same CAN bus and protocol.

The driver cannot tell it from the real card. Two timing modes (parameter `mode`):

* realtime: a dedicated thread ticks on absolute perf_counter deadlines at the sample rate (or,
  with card_protocol.sync_id >= 0, on each SYNC frame);
* lockstep: after sending sample k the rig waits for the command numbered k (the driver's answer)
  up to `lockstep_timeout_s` of wall time, else it advances with the held output and counts a miss.
  It publishes /clock (sample k at k T), so a run is reproducible bit for bit for a seed. The first
  sample waits for the card's first ENABLE (the driver's activation).

Topics: names.RIG_TRUTH (true state and the counts sent, every sample), RIG_DAC (the card's DAC
output, at every change, stamped with the tick it takes effect), /diagnostics (1 Hz: tick
jitter, overruns, lockstep misses, frames applied, rejected frames per reason). Service
names.APPLY_DISTURBANCE (head impulse, cart force). See docs/driver.md.
"""

from __future__ import annotations

import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg

from ipcs_card.node_params import (
    bus_specs,
    card_protocol_from,
    card_protocol_specs,
    load_params_file,
    open_bus,
)
from ipcs_card.protocol import DacCommand, SyncTick
from ipcs_common import names, qos
from ipcs_common.histogram import Histogram
from ipcs_common.parameters import ParameterError, ParamSpec, declare_parameters, in_range, integer_in, one_of
from ipcs_common.realtime import set_realtime_priority
from ipcs_common.runner import run_node
from ipcs_common.sample_schedule import SampleSchedule
from ipcs_common.stamps import set_stamp as _stamp
from ipcs_model.actuator import code_to_volts
from ipcs_msgs.msg import ActuatorCommand, PendulumState
from ipcs_msgs.srv import ApplyDisturbance

from .card_emulator import CardEmulator
from .plant import DEFAULT_SUBSTEPS, RigPlant

PROGRAM = "rig"
NODE_NAME = names.RIG_NODE
DIAGNOSTIC_NAME = f"{NODE_NAME}: simulated card and plant"     # its /diagnostics status
RIG_DAC = names.RIG_DAC
LATE_TICK_S = 0.5e-3               # a tick this late counts as late in the diagnostics
_RESYNC_PERIODS = 10               # further behind than this: restart the deadlines from now
_STOP_18_DEG = math.radians(18.0)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# Output changes are rare and each one matters: reliable, and the last 100 kept for late subscribers.
CHANGES_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _finite_list(length: int):
    return lambda v: len(v) == length and all(math.isfinite(e) for e in v)


SPECS = [
    *bus_specs(),
    *card_protocol_specs(),
    ParamSpec("mode", "realtime", "realtime (500 Hz wall clock) or lockstep (one sample per driver answer, /clock)",
              one_of("realtime", "lockstep"), "must be 'realtime' or 'lockstep'"),
    ParamSpec("seed", 0, "seed of the plant's random numbers (encoder noise)",
              integer_in(0, 2**31 - 1)),
    ParamSpec("initial_state", [0.0, 0.0, _STOP_18_DEG, 0.0, 0.0, 0.0, 0.0, 0.0],
              "true state at start [x, y, theta, phi, rates] (SI); default: at rest on the +18 deg theta stop",
              _finite_list(8), "must be 8 finite numbers"),
    ParamSpec("hold_until_enabled", True, "the plant stays at initial_state until the card is first enabled "
              "(real time: the pendulum is held by hand until the driver starts)"),
    ParamSpec("inclination_rad", [0.0, 0.0], "table tilt [about y: +x end up, about x: +y end up] (rad)",
              lambda v: len(v) == 2 and all(abs(e) < 0.5 for e in v), "must be two angles within +-0.5 rad"),
    ParamSpec("pendulum_hanging", False, "the pendulum hangs below the joint (the joint-friction test of the "
              "identification): gravity reversed in table axes; inclination_rad must then be [0, 0]"),
    ParamSpec("substeps", DEFAULT_SUBSTEPS, "integration substeps per sample (default: the plant's)",
              integer_in(1, 100)),
    ParamSpec("encoder_noise_counts", 0.0, "std of the encoder noise (counts)", in_range(0.0, 100.0, unit="counts")),
    ParamSpec("stop_restitution", 0.0, "restitution of the rod's stops", in_range(0.0, 1.0, high_open=True)),
    ParamSpec("lockstep_timeout_s", 1.0, "lockstep: wall time to wait for the driver's answer to a sample",
              in_range(0.0, 60.0, low_open=True, unit="s")),
    ParamSpec("card_watchdog_s", 0.05, "the card's own command watchdog (0: off); latches FAULT",
              in_range(0.0, 10.0, unit="s")),
    ParamSpec("limit_switch_m", 0.155, "cart limit switches at |x|, |y| >= this (0: none); latch FAULT",
              in_range(0.0, 1.0, unit="m")),
    ParamSpec("realtime_priority", 20, "realtime mode: SCHED_FIFO priority of the tick, CAN, executor and DDS "
              "threads; 0: normal scheduling; needs CAP_SYS_NICE, else a warning)",
              integer_in(0, 99)),
    ParamSpec("publish_truth", True, "publish the true state on " + names.RIG_TRUTH),
    ParamSpec("diagnostics_period_s", 1.0, "period of /diagnostics (wall time)",
              in_range(0.05, 60.0, unit="s")),
]


class RigNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__(NODE_NAME, **names.suite_node_options(node_options))
        v = declare_parameters(self, SPECS)
        self.values = v
        self.params = load_params_file(v["rig_params_file"])
        self.protocol = card_protocol_from(v, self.params)
        self.lockstep = v["mode"] == "lockstep"
        if self.lockstep and self.protocol.sync_id is not None:
            raise ParameterError("parameter 'card_protocol.sync_id': lockstep needs -1 (the rig paces the samples)")
        if self.get_parameter("use_sim_time").value:     # e.g. a launch-wide use_sim_time: the rig is the clock
            self.get_logger().warning("use_sim_time ignored: the rig keeps its own clock (and publishes /clock in "
                                      "lockstep)")
        self.dt = self.params.sample_time_s
        try:
            plant = RigPlant(self.params, seed=v["seed"], substeps=v["substeps"],
                             stop_restitution=v["stop_restitution"], encoder_noise_counts=v["encoder_noise_counts"])
            if v["pendulum_hanging"]:
                if any(v["inclination_rad"]):
                    raise ValueError("parameter 'pendulum_hanging': needs inclination_rad [0, 0]")
                plant.set_inclination(math.pi, 0.0)
            else:
                plant.set_inclination(*v["inclination_rad"])
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        try:
            plant.reset(v["initial_state"])
        except ValueError as exc:
            raise ParameterError(f"parameter 'initial_state': {str(exc).removeprefix('plant: ')}") from None
        watchdog = round(v["card_watchdog_s"] / self.dt) if v["card_watchdog_s"] > 0 else None
        self.card = CardEmulator(plant, self.protocol, watchdog_samples=max(1, watchdog) if watchdog else None,
                                 limit_switch_m=v["limit_switch_m"] or None,
                                 hold_until_enabled=v["hold_until_enabled"])
        self.plant = plant
        self._gains = (self.params.cart["x"].servo_gain_n_per_v, self.params.cart["y"].servo_gain_n_per_v)
        self._cond = threading.Condition()      # guards the card and the plant
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._sync = threading.Event()
        self._closed = False
        self.lateness = Histogram()              # tick time - deadline (real time)
        self.counters = {"ticks": 0, "late_ticks": 0, "overruns": 0, "lockstep_misses": 0, "bus_errors": 0}
        self._last_tick_perf: float | None = None
        self.answer_delays = Histogram()          # command frame arrival - the latest tick
        self._diag_ticks, self._diag_last = 0, time.monotonic()
        self._bus_lost = ""
        self._disturbances: SampleSchedule[tuple[str, tuple[float, float], float]] = SampleSchedule()
        self._begun_index: int | None = None      # the sample whose frames are out (its state is sent)

        # Ground truth is for recordings and tests, not for control: reliable, so a loaded
        # subscriber does not lose samples (KEEP_LAST never blocks the rig's loop).
        self.truth_pub = self.create_publisher(PendulumState, names.relative(names.RIG_TRUTH), qos.STREAM) \
            if v["publish_truth"] else None
        self.dac_pub = self.create_publisher(ActuatorCommand, names.relative(RIG_DAC), CHANGES_QOS)
        self.clock_pub = self.create_publisher(ClockMsg, names.CLOCK, CLOCK_QOS) if self.lockstep else None
        self.diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.RELIABLE)
        self.create_service(ApplyDisturbance, names.relative(names.APPLY_DISTURBANCE), self._srv_disturbance)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(v["diagnostics_period_s"], self._publish_diagnostics, clock=steady)

        if not self.lockstep:
            # Our threads (they take the GIL: a preempted holder stalls the ticks; those started below
            # inherit it) and DDS's (they carry the service calls) get the priority.
            set_realtime_priority(v["realtime_priority"], self.get_logger(), with_middleware=True)
        self.bus = open_bus(v["can_interface"], v["can_channel"], v["can_bitrate"])
        self._rx = threading.Thread(target=self._receive_loop, name="can-rx", daemon=True)
        if self.lockstep:
            target = self._lockstep_loop
        elif self.protocol.sync_id is not None:
            target = self._sync_loop
        else:
            target = self._realtime_loop
        self._ticker = threading.Thread(target=self._run_ticks, args=(target,), name="rig-tick", daemon=True)
        self._rx.start()
        self._ticker.start()
        self.get_logger().info(f"rig on {v['can_interface']} {v['can_channel']}, mode {v['mode']}, seed {v['seed']}")

    # ------------------------------------------------------------------ bus

    def _send(self, frames) -> None:
        if not frames:
            return
        with self._send_lock:
            for frame in frames:
                try:
                    self.bus.send(frame)
                except Exception as exc:  # a broken bus: count it and go on; the driver's watchdog acts
                    self.counters["bus_errors"] += 1
                    if self.counters["bus_errors"] == 1:
                        self.get_logger().error(f"send failed: {exc}")

    def _receive_loop(self) -> None:
        if not self.lockstep:     # the tick thread waits for the GIL this thread holds: same priority
            set_realtime_priority(self.values["realtime_priority"], self.get_logger())
        errors = 0
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(0.1)
                errors = 0
            except Exception as exc:  # any interface's failure
                errors += 1
                self.counters["bus_errors"] += 1
                if errors == 1:
                    self.get_logger().error(f"receive failed: {exc}")
                if errors >= 50:
                    self._bus_lost = str(exc) or type(exc).__name__
                    return
                time.sleep(0.01)
                continue
            if msg is None:
                continue
            arrival = time.perf_counter()
            with self._cond:
                decoded, replies = self.card.receive(msg)
                if isinstance(decoded, DacCommand) and self._last_tick_perf is not None:
                    self.answer_delays.add(arrival - self._last_tick_perf)
                # A state-change heartbeat goes out before the next tick can: the driver sees the
                # card ENABLED before sample 0 in every lockstep run.
                self._send(replies)
                if self.lockstep:
                    self._cond.notify_all()     # an answer, or the first ENABLE
            if isinstance(decoded, SyncTick):
                self._sync.set()

    # ------------------------------------------------------------------ ticks

    def _tick(self) -> None:
        """One sample: send this tick's frames and publish, then advance the plant (ZOH)."""
        with self._cond:
            self._last_tick_perf = time.perf_counter()
            for kind, vector, duration in self._disturbances.due(self.card.index):
                self._disturb(kind, vector, duration, self.card.index)
            frames = self.card.begin_sample()
            self._begun_index = self.card.index
            index, state, counts = self.card.index, self.plant.state, self.plant.counts
            changes, self.card.output_changes = self.card.output_changes, []
        if self.clock_pub is not None:
            clock = ClockMsg()
            _stamp(clock.clock, index * self.dt)
            self.clock_pub.publish(clock)
        self._send(frames)
        stamp_s = index * self.dt if self.lockstep else time.time()
        if self.truth_pub is not None:
            msg = PendulumState()
            msg.header.frame_id = names.FRAME_TABLE
            _stamp(msg.header.stamp, stamp_s)
            msg.sample_counter = index & 0xFFFFFFFF
            msg.x, msg.y, msg.theta, msg.phi = (float(e) for e in state[:4])
            msg.x_dot, msg.y_dot, msg.theta_dot, msg.phi_dot = (float(e) for e in state[4:])
            msg.x_counts, msg.y_counts, msg.theta_counts, msg.phi_counts = counts
            self.truth_pub.publish(msg)
        for change in changes:
            self._publish_change(change, stamp_s)
        with self._cond:
            self.card.finish_sample()
        self.counters["ticks"] += 1
        self._diag_ticks += 1

    def _publish_change(self, change, stamp_s: float) -> None:
        msg = ActuatorCommand()
        msg.header.frame_id = names.FRAME_TABLE
        _stamp(msg.header.stamp, stamp_s)
        msg.sequence = change.seq if change.seq is not None else 0
        msg.state_sample_counter = change.index & 0xFFFFFFFF
        msg.dac_code_x, msg.dac_code_y = change.codes
        msg.volts_x, msg.volts_y = (code_to_volts(self.params, c) for c in change.codes)
        msg.force_x, msg.force_y = msg.volts_x * self._gains[0], msg.volts_y * self._gains[1]
        self.dac_pub.publish(msg)

    def _record_lateness(self, late: float) -> None:
        self.lateness.add(late)
        if late > LATE_TICK_S:
            self.counters["late_ticks"] += 1

    def _run_ticks(self, loop) -> None:
        """Run a tick loop; a failure to publish after ROS has shut down (SIGINT) ends it quietly."""
        if not self.lockstep:
            set_realtime_priority(self.values["realtime_priority"], self.get_logger())
        try:
            loop()
        except Exception:
            if self.context.ok() and not self._stop.is_set():
                raise

    def _realtime_loop(self) -> None:
        period = self.dt
        next_t = time.perf_counter() + period
        while not self._stop.is_set():
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            self._record_lateness(time.perf_counter() - next_t)
            self._tick()
            next_t += period
            if time.perf_counter() - next_t > _RESYNC_PERIODS * period:
                self.counters["overruns"] += 1
                next_t = time.perf_counter() + period

    def _sync_loop(self) -> None:
        """Real time paced by the PC's SYNC frames: one tick per SYNC."""
        while not self._stop.is_set():
            if self._sync.wait(0.1):
                self._sync.clear()
                self._tick()

    def _lockstep_loop(self) -> None:
        period = self.protocol.heartbeat_period_s
        while not self._stop.is_set():          # before the first ENABLE: heartbeats only, no samples
            with self._cond:
                if self.card.ever_enabled:
                    break
                beat = [self.card.encoder.heartbeat_frame(self.card.state)]
            self._send(beat)
            with self._cond:
                self._cond.wait_for(lambda: self.card.ever_enabled or self._stop.is_set(), timeout=period)
        timeout = self.values["lockstep_timeout_s"]
        while not self._stop.is_set():
            self._tick()
            with self._cond:
                if not self._cond.wait_for(lambda: self.card.answered() or self._stop.is_set(), timeout=timeout):
                    self.counters["lockstep_misses"] += 1

    # ------------------------------------------------------------------ disturbances

    def _srv_disturbance(self, request, response):
        kind, axis = request.kind, request.axis
        magnitude, duration = request.magnitude, request.duration_s
        problem = ""
        if kind not in (ApplyDisturbance.Request.KIND_HEAD_IMPULSE, ApplyDisturbance.Request.KIND_CART_FORCE):
            problem = f"kind '{kind}': must be 'head_impulse' or 'cart_force'"
        elif axis not in ("x", "y"):
            problem = f"axis '{axis}': must be 'x' or 'y'"
        elif not math.isfinite(magnitude):
            problem = f"magnitude {magnitude}: must be finite"
        elif kind == ApplyDisturbance.Request.KIND_CART_FORCE and not (math.isfinite(duration) and duration > 0):
            problem = f"duration_s {duration}: a cart force needs a finite duration > 0"
        if problem:
            response.success, response.message = False, problem
            return response
        vector = (magnitude, 0.0) if axis == "x" else (0.0, magnitude)
        with self._cond:
            index = self.card.index
            target = request.at_sample_counter
            # A request for a sample whose frames are not out yet waits for it.
            if request.scheduled and self._disturbances.offer(target, (kind, vector, duration), self._begun_index):
                response.success = True
                response.message = f"{kind} {magnitude:+g} on {axis} during sample {target} (scheduled)"
                return response
            self._disturb(kind, vector, duration, index)
        late = f" (scheduled for sample {target}: late)" if request.scheduled else ""
        response.success = True
        response.message = f"{kind} {magnitude:+g} on {axis} during sample {index}{late}"
        return response

    def _disturb(self, kind: str, vector: tuple[float, float], duration: float, index: int) -> None:
        """Apply a checked disturbance now (the caller holds the lock)."""
        if kind == ApplyDisturbance.Request.KIND_HEAD_IMPULSE:
            self.plant.apply_head_impulse(vector)
        else:
            self.plant.set_cart_force(vector, duration)
        self.get_logger().info(f"{kind} {vector} during sample {index}")

    # ------------------------------------------------------------------ diagnostics

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        elapsed = max(now - self._diag_last, 1e-9)
        rate = self._diag_ticks / elapsed
        self._diag_ticks, self._diag_last = 0, now
        with self._cond:
            card = self.card
            values = {"mode": self.values["mode"], "card_state": card.state.name, "sample": card.index,
                      "sim_time_s": round(card.index * self.dt, 3), "tick_rate_hz": round(rate, 1),
                      "dac_code_x": card.output[0], "dac_code_y": card.output[1],
                      "dac_volts_x": round(code_to_volts(self.params, card.output[0]), 4),
                      "dac_volts_y": round(code_to_volts(self.params, card.output[1]), 4),
                      "dac_frames_applied": card.commands_applied, "lost_commands": card.decoder.lost_commands,
                      "card_watchdog_trips": card.watchdog_trips, "limit_switch_trips": card.limit_trips,
                      "rejected_frames": card.decoder.rejected_total, "bus_lost": self._bus_lost or "-"}
            for reason, count in sorted(card.decoder.rejected.items()):
                values[f"rejected.{reason}"] = count
        values.update(self.counters)
        for label, histogram in (("tick_lateness", self.lateness), ("command_after_tick", self.answer_delays)):
            if histogram.total:
                for name, q in (("p50", 0.5), ("p99", 0.99), ("p999", 0.999)):
                    values[f"{label}_{name}_us"] = round(histogram.quantile(q) * 1e6, 1)
                values[f"{label}_max_us"] = round(histogram.max * 1e6, 1)
        status = DiagnosticStatus()
        status.name = DIAGNOSTIC_NAME
        status.hardware_id = f"{self.values['can_interface']}:{self.values['can_channel']}"
        status.level = DiagnosticStatus.ERROR if self._bus_lost else DiagnosticStatus.OK
        status.message = f"{values['mode']}, card {values['card_state']}, sample {values['sample']}"
        status.values = [KeyValue(key=k, value=str(val)) for k, val in values.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self.diag_pub.publish(array)

    # ------------------------------------------------------------------ stop

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        for thread in (self._ticker, self._rx):
            thread.join(2.0)
        try:
            self.bus.shutdown()
        except Exception as exc:  # closing a broken bus must not stop the exit
            self.get_logger().warning(f"closing the bus: {exc}")


def main(argv=None) -> int:
    return run_node(PROGRAM, RigNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
