"""The driver without ROS and without a bus: CAN frames in, CAN frames out, safety decided by SafetySupervisor.

The node (driver_node.py) feeds every received frame to `on_frame`, every controller command to
`on_command`, and calls `poll` when `next_deadline()` passes; it sends the frames these return, in
order, under one lock. Times are passed in (seconds, monotonic); nothing here sleeps or reads a clock.

Timebase of the safety supervisor:
  * real time: the wall time passed in;
  * lockstep: the sample's own time, index * T, so a run does not depend on how fast the loop
    goes (the watchdog counts simulated time: 50 ms = 25 samples without a command).

Command frames (see docs/driver.md, "the lockstep handshake"):
  * real time: a frame goes out at once for every accepted controller command, one keeps the card
    fed at every sample for which nothing was sent, and a zero frame goes out the moment a
    timeout trips (the node wakes at `next_deadline()`);
  * lockstep: exactly one frame per sample, numbered with the sample's counter: the controller's
    answer to that sample as soon as it comes, at once if no controller is running, or the
    supervisor's output (the held command, zero after a trip) when `controller_timeout_s` of wall
    time passes first (counted as a controller miss). After SILENT_CONTROLLER_MISSES misses in a
    row the driver stops waiting until the controller's next command.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import can

from ipcs_card.protocol import (
    CardProtocolConfig,
    CardState,
    EncoderSample,
    FaultReport,
    Heartbeat,
    NmtCommand,
    PcDecoder,
    PcEncoder,
    SampleStatus,
)
from ipcs_model.actuator import code_to_volts
from ipcs_model.estimation import StateEstimator
from ipcs_model.params import RigParams
from ipcs_model.sensors import resolutions

from .safety import SafetyConfig, SafetyState, SafetySupervisor

AUTO_ARM_STEADY_SAMPLES = 50     # auto_arm waits for 50 samples without a gap of half the sample timeout
                                 # (a process starting up stutters)
SILENT_CONTROLLER_MISSES = 5      # lockstep: after this many timeouts in a row, stop waiting until it speaks
HEALTHY_CARD_STATES = (CardState.BOOT, CardState.DISABLED, CardState.ENABLED)
_U32 = 1 << 32


@dataclass(frozen=True)
class Sample:
    """One accepted sample, as the driver publishes it."""

    index: int                      # samples since the first one the driver saw (lockstep: the rig's index)
    time_s: float                   # supervisor time: wall (real time) or index * T (lockstep)
    counts: tuple[int, int, int, int]
    state: tuple[float, ...]        # [x, y, theta, phi] as measured (counts in SI), rates estimated
    safety_state: SafetyState
    status: SampleStatus


@dataclass(frozen=True)
class Written:
    """One command frame the driver put on the bus, and what it means."""

    frame: can.Message
    seq: int
    answers: int | None             # index of the sample it answers (None: a command or a trip in real time)
    codes: tuple[int, int]
    volts: tuple[float, float]
    output_enable: bool
    wall_s: float


class DriverCore:
    def __init__(self, params: RigParams, protocol: CardProtocolConfig, safety: SafetyConfig,
                 lockstep: bool = False, controller_timeout_s: float = 0.2,
                 alpha: float | None = None, beta: float | None = None) -> None:
        if not controller_timeout_s > 0:
            raise ValueError(f"driver: controller_timeout_s must be > 0, got {controller_timeout_s}")
        self.params = params
        self.lockstep = lockstep
        self.controller_timeout_s = float(controller_timeout_s)
        self.dt = params.sample_time_s
        self.decoder = PcDecoder(protocol)
        self.encoder = PcEncoder(protocol)
        self.supervisor = SafetySupervisor(safety)
        self.estimator = StateEstimator(params, alpha, beta)
        self._filters = self.estimator.filters
        self._per_count = resolutions(params)
        self.auto_arm = False            # arm once: card ENABLED, steady samples, a controller commanding
        self.controller_present = False  # lockstep: wait for the controller's answer to each sample
        self.want_enabled = False        # the card should be ENABLED: re-send ENABLE when it says DISABLED
        self.nmt_outbox: list[can.Message] = []   # NMT frames decided here, for the node to send
        self.card_state: CardState | None = None
        self.index: int | None = None
        self.counters: Counter[str] = Counter()
        self._last_counter: int | None = None
        self._sim_now: float | None = None
        self._last_status = SampleStatus(0)
        self._sent_since_sample = False
        self._pending: tuple[int, float] | None = None   # lockstep: (sample index, wall deadline)
        self._last_output: tuple[tuple[int, int], bool] | None = None
        self._armed_once = False
        self._silent_misses = 0          # lockstep: controller timeouts in a row
        self._steady_samples = 0         # samples in a row on time (lockstep: all of them)
        self.last_sample_wall: float | None = None
        # The supervisor's three timeout references, mirrored to know when to wake for a trip.
        self._command_t = -math.inf
        self._sample_t = -math.inf
        self._heartbeat_t: float | None = None

    # ------------------------------------------------------------------ time

    def supervisor_time(self, wall: float) -> float:
        if not self.lockstep:
            return wall
        return self._sim_now if self._sim_now is not None else 0.0

    @property
    def safety_state(self) -> SafetyState:
        return self.supervisor.state

    # ------------------------------------------------------------------ inputs

    def on_frame(self, msg, wall: float, index_hint: int | None = None) -> tuple[Sample | None, list[Written]]:
        """One received frame. `index_hint`: the sample index the clock suggests (lockstep start)."""
        decoded = self.decoder.decode(msg)
        if decoded is None:
            if isinstance(msg, can.Message) and msg.is_error_frame:
                self.supervisor.on_can_error(self.supervisor_time(wall), "error frame on the bus")
                return None, self._after_trip(wall)
            return None, []
        if isinstance(decoded, EncoderSample):
            return self._on_sample(decoded, wall, index_hint)
        t = self.supervisor_time(wall)
        if isinstance(decoded, Heartbeat):
            self.card_state = decoded.state
            self._heartbeat_t = t
            self.supervisor.on_heartbeat(t, decoded.state in HEALTHY_CARD_STATES)
            if decoded.state is CardState.DISABLED:
                if self.supervisor.state is SafetyState.ARMED:
                    self.supervisor.on_card_fault(t, "(card disabled itself)")
                if self.want_enabled:      # it missed our ENABLE (started after us) or restarted
                    self.nmt_outbox.append(self.encoder.nmt_frame(NmtCommand.ENABLE))
        elif isinstance(decoded, FaultReport) and decoded.code != 0:
            self.counters["card_fault_frames"] += 1
            self.supervisor.on_card_fault(t, f"{decoded.code:#06x}")
        return None, self._after_trip(wall)

    def _on_sample(self, sample: EncoderSample, wall: float, index_hint: int | None):
        if self.index is None:
            self.index = sample.counter if index_hint is None else _nearest_with_low_byte(index_hint, sample.counter)
            steps = 0
        else:
            steps = (sample.counter - self._last_counter) & 0xFF or 256
            self.index += steps
        self._last_counter = sample.counter
        gap = 0.0 if self.lockstep or self.last_sample_wall is None else wall - self.last_sample_wall
        if gap > 1.5 * self.dt:
            self.counters["late_samples"] += 1
        if gap > 0.5 * self.supervisor.config.sample_timeout_s:
            self._steady_samples = 0
        else:
            self._steady_samples += 1
        self.last_sample_wall = wall
        counts = sample.counts
        per_count = self._per_count
        measured = (counts[0] * per_count[0], counts[1] * per_count[1], counts[2] * per_count[2],
                    counts[3] * per_count[3])
        filters = self._filters
        if steps == 0:
            for f, q in zip(filters, measured, strict=True):
                f.reset(q)
        else:
            for f, q in zip(filters, measured, strict=True):
                f.update(q, steps)
        # Positions as measured (exact multiples of a count); rates from the alpha-beta filters.
        state = (*measured, filters[0].rate, filters[1].rate, filters[2].rate, filters[3].rate)
        if self.lockstep:
            self._sim_now = self.index * self.dt
        t = self.supervisor_time(wall)
        supervisor = self.supervisor
        supervisor.on_sample(t, state)
        self._sample_t = t
        trouble = sample.status & (SampleStatus.FAULT | SampleStatus.ESTOP)
        if trouble and not self._last_status & (SampleStatus.FAULT | SampleStatus.ESTOP):
            supervisor.on_card_fault(t, "(sample status)")
        self._last_status = sample.status
        if self.auto_arm and not self._armed_once and supervisor.state is SafetyState.DISARMED \
                and self.card_state is CardState.ENABLED and self._steady_samples >= AUTO_ARM_STEADY_SAMPLES \
                and t - self._command_t <= supervisor.config.watchdog_s:    # a controller is talking
            self.arm(wall)
        out: list[Written] = []
        if self.lockstep:
            if self._pending is not None:      # a sample was lost before we answered it
                self.counters["unanswered_samples"] += 1
            self._pending = (self.index, wall + self.controller_timeout_s)
            if not self.controller_present or self._silent_misses >= SILENT_CONTROLLER_MISSES:
                out.append(self._answer(wall))
        else:
            if not self._sent_since_sample:
                out.append(self._write(wall, answers=self.index))
            else:
                out += self._after_trip(wall)
            self._sent_since_sample = False
        return Sample(self.index, t, counts, state, supervisor.state, sample.status), out

    def on_command(self, forces: Sequence[float], sequence: int | None, answers: int | None,
                   wall: float) -> list[Written]:
        """A controller command (forces in N); `answers` is its state_sample_counter."""
        t = self.supervisor_time(wall)
        accepted = self.supervisor.on_command(t, forces, sequence)
        if accepted:
            self._command_t = t
        self.counters["commands" if accepted else "refused_commands"] += 1
        if self.lockstep:
            self._silent_misses = 0
            if self._pending is not None and answers is not None and answers % _U32 == self._pending[0] % _U32:
                return [self._answer(wall)]
            return []
        if accepted or self.supervisor.state is SafetyState.ARMED:
            return [self._write(wall, answers=None)]
        return self._after_trip(wall)

    def on_lost_command(self, answers: int | None, wall: float) -> list[Written]:
        """A command that came and was thrown away (fault injection): in lockstep its sample is answered now
        with the held output, as a timeout would, without waiting for one (the controller did answer)."""
        self.counters["lost_commands"] += 1
        if self.lockstep and self._pending is not None and answers is not None \
                and answers % _U32 == self._pending[0] % _U32:
            return [self._answer(wall)]
        return []

    def poll(self, wall: float) -> list[Written]:
        """Run the timeouts: the zero frame of a trip (real time), a controller miss (lockstep)."""
        if self.lockstep:
            if self._pending is not None and wall >= self._pending[1]:
                self.counters["controller_misses"] += 1
                self._silent_misses += 1
                return [self._answer(wall)]
            return []
        self.supervisor.dac_codes(wall)       # runs the watchdog and the sample and heartbeat timeouts
        return self._after_trip(wall)

    def next_deadline(self) -> float | None:
        """Wall time at which `poll` must run next (None: nothing pending)."""
        if self.lockstep:
            return None if self._pending is None else self._pending[1]
        if self.supervisor.state is not SafetyState.ARMED:
            return None
        c = self.supervisor.config
        deadlines = [self._command_t + c.watchdog_s, self._sample_t + c.sample_timeout_s]
        if c.heartbeat_timeout_s is not None and self._heartbeat_t is not None:
            deadlines.append(self._heartbeat_t + c.heartbeat_timeout_s)
        return min(deadlines) + 1e-6     # the supervisor trips strictly after each limit

    # ------------------------------------------------------------------ operator

    def arm(self, wall: float) -> bool:
        t = self.supervisor_time(wall)
        if not self.supervisor.arm(t):
            return False
        self._command_t = t     # the watchdog runs from arming
        self._armed_once = True  # auto_arm arms a driver never armed; after that arming is the operator's
        return True

    def disarm(self) -> None:
        self.supervisor.disarm()

    def estop(self) -> None:
        self.supervisor.estop()

    def release_estop(self) -> None:
        self.supervisor.release_estop()

    def nmt(self, command: NmtCommand) -> can.Message:
        return self.encoder.nmt_frame(command)

    def zero_frame(self, wall: float) -> Written:
        """A frame with 0 V and the output disabled, whatever the supervisor says (shutdown, deactivate)."""
        return self._write(wall, answers=None, force_zero=True)

    # ------------------------------------------------------------------ outputs

    def _answer(self, wall: float) -> Written:
        index = self._pending[0]
        self._pending = None
        return self._write(wall, answers=index)

    def _write(self, wall: float, answers: int | None, force_zero: bool = False) -> Written:
        t = self.supervisor_time(wall)
        live = not force_zero and self.supervisor.state is SafetyState.ARMED
        codes = self.supervisor.dac_codes(t) if live else (0, 0)
        live = live and self.supervisor.state is SafetyState.ARMED   # dac_codes may just have tripped
        if not live:
            codes = (0, 0)
        if self.lockstep and answers is not None:
            self.encoder.next_seq = answers & 0xFF
        seq = self.encoder.next_seq
        frame = self.encoder.command_frame(codes[0], codes[1], output_enable=live)
        self._sent_since_sample = True
        self._last_output = (codes, live)
        self.counters["frames_written"] += 1
        volts = (code_to_volts(self.params, codes[0]), code_to_volts(self.params, codes[1]))
        return Written(frame, seq, answers, codes, volts, live, wall)

    def _after_trip(self, wall: float) -> list[Written]:
        """Real time: a zero frame at once when the output was live and the supervisor no longer allows it."""
        if self.lockstep or self._last_output is None:
            return []
        _, live = self._last_output
        if live and self.supervisor.state is not SafetyState.ARMED:
            return [self._write(wall, answers=None)]
        return []


def _nearest_with_low_byte(hint: int, counter: int) -> int:
    """The integer nearest `hint` whose low byte is `counter` (the rig's sample index from the sim clock)."""
    base = hint - ((hint - counter) & 0xFF)
    return base + 256 if hint - base > 128 else base
