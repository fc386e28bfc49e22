"""A listener on the CAN hub: every frame with the hub's timestamp, read back with the card protocol's decoders.

The tests and the benchmarks that watch the wire (sample -> answer latency, the watchdog's zero frame)
use it: the frames are decoded by ipcs_card.protocol's CardDecoder (what the card accepts: commands) and
PcDecoder (what the driver accepts: samples), so a frame is read here exactly as the two ends read it.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass

import can

from ipcs_card.protocol import CardDecoder, CardProtocolConfig, CommandFlags, EncoderSample, PcDecoder

# (hub time s, arrival time.time() s, arbitration id, data) of one frame
Frame = tuple[float, float, int, bytes]


@dataclass(frozen=True)
class TappedCommand:
    hub_time_s: float
    codes: tuple[int, int]        # (dac_x, dac_y)
    output_enabled: bool


@dataclass(frozen=True)
class TappedSample:
    hub_time_s: float             # of the sample's first half on the wire
    index: int                    # the u8 sample counter unwrapped (first sample: its counter)
    sample: EncoderSample


def _message(can_id: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def command_frames(frames: list[Frame], config: CardProtocolConfig | None = None) -> list[TappedCommand]:
    """The command frames among `frames` (hub order) that the card with `config` (default: node 1's)
    would accept, in order."""
    decoder = CardDecoder(config)
    out = []
    for hub_t, _arrival, can_id, data in frames:
        if can_id != decoder.config.command_id:
            continue
        command = decoder.decode(_message(can_id, data))
        if command is not None:
            out.append(TappedCommand(hub_t, (command.dac_x, command.dac_y),
                                     bool(command.flags & CommandFlags.OUTPUT_ENABLE)))
    return out


def sample_frames(frames: list[Frame], config: CardProtocolConfig | None = None) -> list[TappedSample]:
    """The samples among `frames` (hub order) that the driver would decode from the card with `config`,
    each with the hub time of its first half; `index` also counts the samples lost between two."""
    decoder = PcDecoder(config)
    halves = (decoder.config.sample_xy_id, decoder.config.sample_angles_id)
    out: list[TappedSample] = []
    first_half_t = None
    for hub_t, _arrival, can_id, data in frames:
        if can_id not in halves:
            continue
        result = decoder.decode(_message(can_id, data))
        if result is None:
            first_half_t = hub_t          # half a sample (or a rejected one: the next pair starts afresh)
            continue
        if isinstance(result, EncoderSample):
            index = result.counter if not out else out[-1].index + 1 + result.gap
            out.append(TappedSample(first_half_t if first_half_t is not None else hub_t, index, result))
            first_half_t = None
    return out


class CanTap:
    """Every frame on the hub at `channel` (a python-can `remote` bus), in a thread of its own.

    Parameters
    ----------
    channel : str
        The hub's URL (ipcs_bringup.stack.Stack.channel).
    priority : int
        SCHED_FIFO priority of the tap's thread where the OS allows it; 0: normal scheduling.
    """

    def __init__(self, channel: str, priority: int = 0) -> None:
        self.bus = can.Bus(interface="remote", channel=channel)
        self.frames: list[Frame] = []
        self.priority = priority
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="can-tap", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        if self.priority:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
            except (PermissionError, OSError):
                pass
        append = self.frames.append
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(0.1)
            except Exception:      # the hub went away: the tap ends, what it has stays
                return
            if msg is not None:
                append((msg.timestamp, time.time(), msg.arbitration_id, bytes(msg.data)))

    def send(self, msg: can.Message) -> None:
        """Put a frame on the bus (a third sender: a stray or a forged frame)."""
        self.bus.send(msg)

    def snapshot(self) -> list[Frame]:
        return list(self.frames)

    def commands(self) -> list[TappedCommand]:
        return command_frames(self.snapshot())

    def samples(self) -> list[TappedSample]:
        return sample_frames(self.snapshot())

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        try:
            self.bus.shutdown()
        except Exception:
            pass
