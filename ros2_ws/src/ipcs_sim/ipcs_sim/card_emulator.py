"""The stand-in motion card: CAN frames in and out, the plant behind it. No ROS, no bus, no clock.

It implements the card's side of ros2_ws/src/ipcs_card/docs/card_protocol.md. One sample tick is two calls:

* `begin_sample()` latches the newest valid command (zero-order hold from this tick to the next),
  runs the card's own checks (command watchdog, limit switches) and returns the frames to send now:
  the two sample frames with the counts read at this tick, a fault frame if one tripped, and the
  heartbeat when it is due (every `heartbeat_period_s` worth of samples);
* `finish_sample()` advances the plant one sample with the latched output, so the next tick's
  counts are ready before the tick.

A command that arrives between tick k and tick k+1 therefore acts from tick k+1 on: the card
writes its DAC at the tick after the frame came, and the plant sees the voltage held over one
whole sample. The card's outputs are 0 V unless it is ENABLED and the command has OUTPUT_ENABLE.

Card states: DISABLED (after power-up) --ENABLE--> ENABLED --DISABLE--> DISABLED; a watchdog or
limit-switch trip while ENABLED latches FAULT, ESTOP latches ESTOP, and only RESET leaves either
(to DISABLED). Each state change is announced by an immediate heartbeat, as a CANopen node
announces a boot-up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import can

from ipcs_card.protocol import (
    CardDecoder,
    CardEncoder,
    CardProtocolConfig,
    CardState,
    CommandFlags,
    DacCommand,
    FaultCode,
    NmtCommand,
    NmtRequest,
    SampleStatus,
)


@dataclass(frozen=True)
class OutputChange:
    """The card's DAC output changed: `codes` are held from sample `index` on."""

    index: int
    codes: tuple[int, int]
    seq: int | None          # sequence number of the command frame that set it (None: set by the card)


class CardEmulator:
    """The card's logic around a plant with `reset/step/state/counts` (ipcs_sim.plant.RigPlant)."""

    def __init__(self, plant, config: CardProtocolConfig | None = None, watchdog_samples: int | None = 25,
                 limit_switch_m: float | None = None, hold_until_enabled: bool = False) -> None:
        if watchdog_samples is not None and (isinstance(watchdog_samples, bool)
                                             or not isinstance(watchdog_samples, int) or watchdog_samples < 1):
            raise ValueError(f"card: watchdog_samples must be an integer >= 1 or None, got {watchdog_samples!r}")
        if limit_switch_m is not None and not (math.isfinite(limit_switch_m) and limit_switch_m > 0):
            raise ValueError(f"card: limit_switch_m must be finite and > 0 or None, got {limit_switch_m!r}")
        self.plant = plant
        self.config = config or CardProtocolConfig()
        self.encoder = CardEncoder(self.config)
        self.decoder = CardDecoder(self.config)
        self.watchdog_samples = watchdog_samples
        self.limit_switch_m = limit_switch_m
        self.hold_until_enabled = hold_until_enabled   # the plant waits at its initial state for the first ENABLE
        self.heartbeat_every = max(1, round(self.config.heartbeat_period_s * self.config.sample_rate_hz))
        self.state = CardState.DISABLED
        self.index = 0                      # samples since start; the wire carries index mod 256
        self.ever_enabled = False
        self.commands_applied = 0           # valid command frames taken
        self.watchdog_trips = 0
        self.limit_trips = 0
        self.output = (0, 0)                # DAC codes held from the latest tick
        self.output_changes: list[OutputChange] = []   # appended at each change; the owner drains it
        self.last_seq: int | None = None    # sequence number of the latest valid command
        self._commanded = (0, 0)
        self._output_enable = False
        self._command_seen = False          # a valid command since the previous tick
        self._idle_samples = 0
        self._watchdog_latched = False
        self._at_limit = [False, False]
        self._pending: list[can.Message] = []
        self._awaited_seq: int | None = None  # lockstep: the counter of the sample sent last
        self._answer_seen = False

    # ------------------------------------------------------------------ frames from the PC

    def receive(self, msg) -> tuple[object | None, list[can.Message]]:
        """Take one frame; returns what it decoded to (None if rejected) and the frames to send in reply."""
        decoded = self.decoder.decode(msg)
        if isinstance(decoded, DacCommand):
            self._commanded = (decoded.dac_x, decoded.dac_y)
            self._output_enable = bool(decoded.flags & CommandFlags.OUTPUT_ENABLE)
            self._command_seen = True
            self.last_seq = decoded.seq
            self.commands_applied += 1
            if decoded.seq == self._awaited_seq:
                self._answer_seen = True
        elif isinstance(decoded, NmtRequest):
            self._nmt(decoded.command)
        replies, self._pending = self._pending, []
        return decoded, replies

    def _nmt(self, command: NmtCommand) -> None:
        before = self.state
        if command is NmtCommand.ENABLE and self.state is CardState.DISABLED:
            self.state = CardState.ENABLED
            self.ever_enabled = True
            self._commanded, self._output_enable = (0, 0), False   # nothing from before acts on enable
            self._idle_samples = 0
        elif command is NmtCommand.DISABLE and self.state is CardState.ENABLED:
            self.state = CardState.DISABLED
        elif command is NmtCommand.ESTOP:
            self.state = CardState.ESTOP
        elif command is NmtCommand.RESET:
            self.state = CardState.DISABLED
            self._watchdog_latched = False
        if self.state is not before:
            self._pending.append(self.encoder.heartbeat_frame(self.state))

    # ------------------------------------------------------------------ the sample tick

    @property
    def status(self) -> int:
        bits = 0
        if self.state is CardState.ENABLED:
            bits |= SampleStatus.ENABLED
        elif self.state is CardState.ESTOP:
            bits |= SampleStatus.ESTOP
        elif self.state is CardState.FAULT:
            bits |= SampleStatus.FAULT
        if self._watchdog_latched:
            bits |= SampleStatus.WATCHDOG
        if self._at_limit[0]:
            bits |= SampleStatus.LIMIT_X
        if self._at_limit[1]:
            bits |= SampleStatus.LIMIT_Y
        return int(bits)

    def begin_sample(self) -> list[can.Message]:
        """Latch the output for this sample and return the frames of this tick."""
        frames: list[can.Message] = []
        if self.state is CardState.ENABLED:
            self._idle_samples = 0 if self._command_seen else self._idle_samples + 1
            if self.watchdog_samples is not None and self._idle_samples >= self.watchdog_samples:
                self.watchdog_trips += 1
                self._watchdog_latched = True
                frames += self._fault(FaultCode.COMMAND_TIMEOUT, self._idle_samples)
        self._command_seen = False
        if self.limit_switch_m is not None:
            state = self.plant.state
            for i in range(2):
                hit = abs(float(state[i])) >= self.limit_switch_m
                if hit and not self._at_limit[i]:
                    self.limit_trips += 1
                    if self.state is CardState.ENABLED:
                        frames += self._fault(FaultCode.LIMIT_SWITCH, i)
                self._at_limit[i] = hit
        live = self.state is CardState.ENABLED and self._output_enable
        output = self._commanded if live else (0, 0)
        if output != self.output:
            self.output = output
            self.output_changes.append(OutputChange(self.index, output, self.last_seq if live else None))
        frames += self.encoder.sample_frames(self.index, list(self.plant.counts), self.status)
        self._awaited_seq, self._answer_seen = self.index & 0xFF, False
        if self.index % self.heartbeat_every == 0:
            frames.append(self.encoder.heartbeat_frame(self.state))
        return frames

    def finish_sample(self) -> None:
        """Advance the plant over this sample with the output latched by begin_sample()."""
        if self.ever_enabled or not self.hold_until_enabled:
            self.plant.step(self.output)
        self.index += 1

    def answered(self) -> bool:
        """True once a command numbered with the counter of the latest sample sent has come (lockstep)."""
        return self._answer_seen

    def _fault(self, code: FaultCode, info: int) -> list[can.Message]:
        """Latch FAULT: the output goes to 0 V at this tick; the PC gets a fault frame and a heartbeat."""
        self.state = CardState.FAULT
        return [self.encoder.fault_frame(int(code), register=1, counter=self.index, info=info),
                self.encoder.heartbeat_frame(self.state)]
