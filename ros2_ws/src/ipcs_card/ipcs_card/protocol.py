"""The motion card's CAN protocol: frame layout, encoders and rejecting decoders.

Both ends live here. The card side (the simulated rig) encodes samples, heartbeats
and faults and decodes commands; the PC side (the driver) decodes samples and
encodes commands. Decoders never raise: every frame they cannot use is counted
under one reason in `rejected` and dropped. See ros2_ws/src/ipcs_card/docs/card_protocol.md.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from enum import IntEnum, IntFlag
from typing import Any, Literal

import can


class CardProtocolError(ValueError):
    """A protocol configuration or an encoder argument that cannot be put on the bus."""


class NmtCommand(IntEnum):
    """Byte 0 of an NMT-like request (PC -> card)."""

    ENABLE = 0x01       # amplifiers on, DAC follows commands
    DISABLE = 0x02      # amplifiers off, DAC at 0 V
    ESTOP = 0x03        # like DISABLE, and latched until RESET
    RESET = 0x81        # clear a latched e-stop or fault; the card comes back DISABLED


class CardState(IntEnum):
    """Byte 0 of the card's heartbeat (CANopen values where they exist)."""

    BOOT = 0x00
    DISABLED = 0x04     # CANopen "stopped"
    ENABLED = 0x05      # CANopen "operational"
    FAULT = 0x06
    ESTOP = 0x07


class SampleStatus(IntFlag):
    """Status byte of both sample frames."""

    ENABLED = 0x01          # amplifiers on, DAC live
    ESTOP = 0x02            # e-stop latched
    FAULT = 0x04            # card fault latched (see the fault frame)
    WATCHDOG = 0x08         # the card's own command watchdog tripped
    LIMIT_X = 0x10          # hardware limit switch, X
    LIMIT_Y = 0x20          # hardware limit switch, Y


class CommandFlags(IntFlag):
    """Flags byte of the command frame."""

    OUTPUT_ENABLE = 0x01    # clear: the card outputs 0 V whatever the codes say


class FaultCode(IntEnum):
    """Error codes of the fault frame (CANopen EMCY classes where they exist)."""

    NO_ERROR = 0x0000       # fault cleared
    GENERIC = 0x1000
    ENCODER = 0x7305        # incremental encoder error
    CAN_OVERRUN = 0x8110
    HEARTBEAT = 0x8130      # life guard / heartbeat error
    COMMAND_TIMEOUT = 0x8250  # RPDO timeout: the card's command watchdog
    LIMIT_SWITCH = 0xFF01
    ESTOP_INPUT = 0xFF02    # e-stop button on the card


# The card writes its DAC at the SYNC after the one whose sample a command answers: a command
# computed from sample k acts from tick k + 1 (ros2_ws/src/ipcs_card/docs/card_protocol.md).
COMMAND_DELAY_SAMPLES = 1

SAMPLE_STATUS_BITS = int(SampleStatus.ENABLED | SampleStatus.ESTOP | SampleStatus.FAULT | SampleStatus.WATCHDOG
                         | SampleStatus.LIMIT_X | SampleStatus.LIMIT_Y)
COMMAND_FLAG_BITS = int(CommandFlags.OUTPUT_ENABLE)

# Rejection reasons, the keys of every decoder's `rejected` counter.
BAD_FRAME_TYPE = "bad_frame_type"          # not a classic 11-bit data frame (remote, extended, FD, not a Message)
ERROR_FRAME = "error_frame"                # a CAN error frame: the bus itself is in trouble
UNKNOWN_ID = "unknown_id"
WRONG_DLC = "wrong_dlc"
BAD_VALUE = "bad_value"                    # reserved bits set, unknown enum value, DAC code out of range
WRONG_NODE = "wrong_node"                  # an NMT request addressed to another node
DUPLICATE = "duplicate"                    # same sample counter / command sequence number as the last one
STALE = "stale"                            # counter / sequence number behind the last one
COUNTER_JUMP = "counter_jump"              # counter / sequence number too far ahead (more than max_*_gap lost)
COUNT_JUMP = "count_jump"                  # encoder moved further than physically possible since the last sample
INCOMPLETE_SAMPLE = "incomplete_sample"    # one half of a sample never got its other half
INCONSISTENT_SAMPLE = "inconsistent_sample"  # the two halves disagree on counter or status
MALFORMED = "malformed"                    # anything else that made decoding fail

_MAX_STD_ID = 0x7FF
_ID_KEYS = ("nmt_id", "sync_id", "sample_xy_id", "sample_angles_id", "command_id", "heartbeat_id", "fault_id")


@dataclass(frozen=True)
class CardProtocolConfig:
    """Frame IDs, layout and rates; the defaults are CANopen's for `node_id` 1.

    A real card with other IDs or byte order is described by a mapping passed to
    `from_mapping` (for example from the driver's YAML).
    """

    node_id: int = 1
    nmt_id: int = 0x000
    sync_id: int | None = 0x080             # None: the card samples on its own clock, no SYNC frames
    sample_xy_id: int = 0x181               # TPDO1
    sample_angles_id: int = 0x281           # TPDO2
    command_id: int = 0x201                 # RPDO1
    heartbeat_id: int = 0x701
    fault_id: int = 0x081                   # EMCY
    byte_order: Literal["little", "big"] = "little"  # CANopen is little-endian
    count_bytes: int = 3                    # width of each encoder count on the wire (2 or 3)
    sample_rate_hz: float = 500.0
    heartbeat_period_s: float = 0.1
    max_sample_gap: int = 10                # lost samples still accepted (more: rejected and re-synced)
    max_sequence_gap: int = 10              # lost commands still accepted
    max_cart_count_step: int = 4000         # per sample: 1 screw rev = 5 mm in 2 ms = 2.5 m/s
    max_angle_count_step: int = 360         # per sample: 18 deg in 2 ms = 157 rad/s
    dac_code_limit: int = 32767             # symmetric int16: -32768 is out of range

    @classmethod
    def for_node(cls, node_id: int, **changes: Any) -> CardProtocolConfig:
        """CANopen's predefined connection set for `node_id`."""
        return cls(node_id=node_id, sample_xy_id=0x180 + node_id, sample_angles_id=0x280 + node_id,
                   command_id=0x200 + node_id, heartbeat_id=0x700 + node_id, fault_id=0x080 + node_id,
                   **changes)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None) -> CardProtocolConfig:
        """Validate a mapping; IDs not given follow `node_id` as in `for_node`."""
        data = {} if data is None else data
        if not isinstance(data, Mapping):
            raise CardProtocolError(f"card protocol: expected a mapping, got {type(data).__name__}")
        known = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise CardProtocolError(f"card protocol key '{unknown[0]}': unknown key (expected one of "
                                    f"{', '.join(known)})")
        node_id = data.get("node_id", 1)
        _check_int("node_id", node_id, 1, 127)
        config = replace(cls.for_node(node_id), **{k: v for k, v in data.items() if k != "node_id"})
        config.validate()
        return config

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _check_int("node_id", self.node_id, 1, 127)
        for key in _ID_KEYS:
            value = getattr(self, key)
            if key == "sync_id" and value is None:
                continue
            _check_int(key, value, 0, _MAX_STD_ID)
        seen: dict[int, str] = {}
        for key in _ID_KEYS:
            value = getattr(self, key)
            if value is not None and value in seen:
                raise CardProtocolError(f"card protocol key '{key}': CAN ID {value:#05x} already used by "
                                        f"'{seen[value]}'")
            seen[value] = key
        if self.byte_order not in ("little", "big"):
            raise CardProtocolError(f"card protocol key 'byte_order': must be 'little' or 'big', "
                                    f"got {self.byte_order!r}")
        _check_int("count_bytes", self.count_bytes, 2, 3)
        _check_positive("sample_rate_hz", self.sample_rate_hz)
        _check_positive("heartbeat_period_s", self.heartbeat_period_s)
        _check_int("max_sample_gap", self.max_sample_gap, 1, 127)
        _check_int("max_sequence_gap", self.max_sequence_gap, 1, 127)
        _check_int("max_cart_count_step", self.max_cart_count_step, 1, 2 ** (8 * self.count_bytes - 2))
        _check_int("max_angle_count_step", self.max_angle_count_step, 1, 2 ** (8 * self.count_bytes - 2))
        _check_int("dac_code_limit", self.dac_code_limit, 1, 32767)

    @property
    def count_modulus(self) -> int:
        return 1 << (8 * self.count_bytes)

    @property
    def sample_dlc(self) -> int:
        return 2 * self.count_bytes + 2


def _check_int(key: str, value: Any, low: int, high: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise CardProtocolError(f"card protocol key '{key}': expected an integer, got {type(value).__name__} "
                                f"{value!r}")
    if not low <= value <= high:
        raise CardProtocolError(f"card protocol key '{key}': must be in [{low}, {high}], got {value}")


def _check_positive(key: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise CardProtocolError(f"card protocol key '{key}': must be a finite number > 0, got {value!r}")


# ----------------------------------------------------------------------------
# What the decoders hand out.

@dataclass(frozen=True)
class EncoderSample:
    """One complete 500 Hz sample as the PC sees it.

    Counts are unwrapped Python ints (continuous across wire and card-counter wrap);
    `gap` is the number of samples lost just before this one.
    """

    counter: int
    x: int
    y: int
    theta: int
    phi: int
    status: SampleStatus
    gap: int = 0

    @property
    def counts(self) -> tuple[int, int, int, int]:
        return (self.x, self.y, self.theta, self.phi)


@dataclass(frozen=True)
class DacCommand:
    dac_x: int
    dac_y: int
    seq: int
    flags: CommandFlags
    gap: int = 0            # commands lost just before this one


@dataclass(frozen=True)
class NmtRequest:
    command: NmtCommand
    node_id: int            # 0 = every node


@dataclass(frozen=True)
class SyncTick:
    pass


@dataclass(frozen=True)
class Heartbeat:
    state: CardState


@dataclass(frozen=True)
class FaultReport:
    code: int               # a FaultCode value, or a vendor code the PC does not know
    register: int           # CANopen error register
    counter: int            # sample counter when the fault happened
    info: int               # vendor-specific detail


# ----------------------------------------------------------------------------
# Shared helpers.

def _frame(arbitration_id: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False)


def _counter_delta(new: int, last: int) -> int:
    """Steps from `last` to `new` for a uint8 counter: 1..127 ahead, -128..-1 behind, 0 same."""
    delta = (new - last) & 0xFF
    return delta - 256 if delta >= 128 else delta


def _classify_step(delta: int, max_gap: int) -> str | None:
    if delta == 0:
        return DUPLICATE
    if delta < 0:
        return STALE
    if delta > max_gap + 1:
        return COUNTER_JUMP
    return None


class _Decoder:
    """Common front end: frame-type and DLC checks, counting, never raising."""

    def __init__(self, config: CardProtocolConfig) -> None:
        self.config = config
        self.rejected: Counter[str] = Counter()
        self.accepted = 0
        self._expected_dlc: dict[int, int] = {}

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def decode(self, msg: Any) -> Any:
        """The decoded object for a usable frame, None (and one count) otherwise."""
        try:
            result = self._screen(msg)
            if isinstance(result, str):
                self.rejected[result] += 1
                return None
            result = self._decode(msg.arbitration_id, bytes(msg.data))
        except Exception:  # by contract nothing escapes into the caller's loop
            self.rejected[MALFORMED] += 1
            return None
        if isinstance(result, str):
            self.rejected[result] += 1
            return None
        if result is not None:
            self.accepted += 1
        return result

    def _screen(self, msg: Any) -> str | None:
        if not isinstance(msg, can.Message):
            return BAD_FRAME_TYPE
        if msg.is_error_frame:
            return ERROR_FRAME
        if msg.is_remote_frame or msg.is_extended_id or msg.is_fd:
            return BAD_FRAME_TYPE
        if msg.arbitration_id not in self._expected_dlc:
            return UNKNOWN_ID
        if msg.dlc != self._expected_dlc[msg.arbitration_id] or len(msg.data) != msg.dlc:
            return WRONG_DLC
        return None

    def _decode(self, arbitration_id: int, data: bytes) -> Any:
        raise NotImplementedError


# ----------------------------------------------------------------------------
# Card side.

class CardEncoder:
    """Frames the card sends: two sample frames per SYNC, heartbeats, faults."""

    def __init__(self, config: CardProtocolConfig | None = None) -> None:
        self.config = config or CardProtocolConfig()

    def sample_frames(self, counter: int, counts: Sequence[int], status: int = 0) -> list[can.Message]:
        """[x/y frame, theta/phi frame] for the card's raw counts (any ints: the wire keeps them modulo)."""
        c = self.config
        if len(counts) != 4 or not all(isinstance(v, int) and not isinstance(v, bool) for v in counts):
            raise CardProtocolError(f"sample counts: expected 4 integers, got {counts!r}")
        if status & ~SAMPLE_STATUS_BITS or status < 0:
            raise CardProtocolError(f"sample status: unknown bits in {status:#x}")
        tail = bytes([counter & 0xFF, int(status)])

        def pack(a: int, b: int) -> bytes:
            mod = c.count_modulus
            return ((a % mod).to_bytes(c.count_bytes, c.byte_order) + (b % mod).to_bytes(c.count_bytes, c.byte_order)
                    + tail)
        return [_frame(c.sample_xy_id, pack(counts[0], counts[1])),
                _frame(c.sample_angles_id, pack(counts[2], counts[3]))]

    def heartbeat_frame(self, state: CardState) -> can.Message:
        return _frame(self.config.heartbeat_id, bytes([CardState(state)]))

    def fault_frame(self, code: int, register: int = 1, counter: int = 0, info: int = 0) -> can.Message:
        if not (0 <= code <= 0xFFFF and 0 <= register <= 0xFF and 0 <= info <= 0xFFFFFFFF):
            raise CardProtocolError(f"fault frame: code {code}, register {register} or info {info} out of range")
        order = self.config.byte_order
        data = code.to_bytes(2, order) + bytes([register, counter & 0xFF]) + info.to_bytes(4, order)
        return _frame(self.config.fault_id, data)


class CardDecoder(_Decoder):
    """What the card accepts: commands (with sequence checks), NMT requests, SYNC."""

    def __init__(self, config: CardProtocolConfig | None = None) -> None:
        super().__init__(config or CardProtocolConfig())
        c = self.config
        self._expected_dlc = {c.command_id: 6, c.nmt_id: 2}
        if c.sync_id is not None:
            self._expected_dlc[c.sync_id] = 0
        self._last_seq: int | None = None
        self.lost_commands = 0

    def resync(self) -> None:
        """Forget the last sequence number: the next command is accepted whatever its number."""
        self._last_seq = None

    def _decode(self, arbitration_id: int, data: bytes) -> Any:
        c = self.config
        if arbitration_id == c.sync_id:
            return SyncTick()
        if arbitration_id == c.nmt_id:
            try:
                command = NmtCommand(data[0])
            except ValueError:
                return BAD_VALUE
            if data[1] not in (0, c.node_id):
                return WRONG_NODE
            if command in (NmtCommand.ENABLE, NmtCommand.RESET):
                self.resync()   # a (re)started PC may number its commands from anywhere
            return NmtRequest(command, data[1])
        dac_x = int.from_bytes(data[0:2], c.byte_order, signed=True)
        dac_y = int.from_bytes(data[2:4], c.byte_order, signed=True)
        seq, flags = data[4], data[5]
        if flags & ~COMMAND_FLAG_BITS or max(abs(dac_x), abs(dac_y)) > c.dac_code_limit:
            return BAD_VALUE
        gap = 0
        if self._last_seq is not None:
            delta = _counter_delta(seq, self._last_seq)
            reason = _classify_step(delta, c.max_sequence_gap)
            if reason is not None:
                if reason != DUPLICATE:
                    self._last_seq = seq    # re-sync: one rejected command, not all that follow
                return reason
            gap = delta - 1
        self._last_seq = seq
        self.lost_commands += gap
        return DacCommand(dac_x, dac_y, seq, CommandFlags(flags), gap)


# ----------------------------------------------------------------------------
# PC side.

class PcEncoder:
    """Frames the PC sends: commands (numbered automatically), NMT requests, SYNC."""

    def __init__(self, config: CardProtocolConfig | None = None) -> None:
        self.config = config or CardProtocolConfig()
        self.next_seq = 0

    def command_frame(self, dac_x: int, dac_y: int, output_enable: bool = True) -> can.Message:
        limit = self.config.dac_code_limit
        for name, code in (("dac_x", dac_x), ("dac_y", dac_y)):
            if isinstance(code, bool) or not isinstance(code, int) or abs(code) > limit:
                raise CardProtocolError(f"command {name}: expected an integer in [-{limit}, {limit}], got {code!r}")
        order = self.config.byte_order
        flags = CommandFlags.OUTPUT_ENABLE if output_enable else CommandFlags(0)
        data = (dac_x.to_bytes(2, order, signed=True) + dac_y.to_bytes(2, order, signed=True)
                + bytes([self.next_seq, int(flags)]))
        self.next_seq = (self.next_seq + 1) & 0xFF
        return _frame(self.config.command_id, data)

    def nmt_frame(self, command: NmtCommand, node_id: int | None = None) -> can.Message:
        node = self.config.node_id if node_id is None else node_id
        return _frame(self.config.nmt_id, bytes([NmtCommand(command), node]))

    def sync_frame(self) -> can.Message:
        if self.config.sync_id is None:
            raise CardProtocolError("sync frame: this card is configured without SYNC (sync_id: null)")
        return _frame(self.config.sync_id, b"")


class PcDecoder(_Decoder):
    """What the PC accepts: assembled samples, heartbeats and fault reports."""

    def __init__(self, config: CardProtocolConfig | None = None) -> None:
        super().__init__(config or CardProtocolConfig())
        c = self.config
        self._expected_dlc = {c.sample_xy_id: c.sample_dlc, c.sample_angles_id: c.sample_dlc,
                              c.heartbeat_id: 1, c.fault_id: 8}
        self.assembler = SampleAssembler(c)

    @property
    def lost_samples(self) -> int:
        return self.assembler.lost_samples

    def _decode(self, arbitration_id: int, data: bytes) -> Any:
        c = self.config
        if arbitration_id == c.heartbeat_id:
            try:
                return Heartbeat(CardState(data[0]))
            except ValueError:
                return BAD_VALUE
        if arbitration_id == c.fault_id:
            return FaultReport(code=int.from_bytes(data[0:2], c.byte_order), register=data[2], counter=data[3],
                               info=int.from_bytes(data[4:8], c.byte_order))
        return self.assembler.add(arbitration_id == c.sample_angles_id, data)


class SampleAssembler:
    """Pairs the two halves of a sample, checks them, unwraps the counts.

    `add` returns an EncoderSample, None (half a sample, waiting for the other) or a
    rejection reason. The halves may arrive in either order; each carries the
    sample counter and status, which must agree.

    Counter policy (uint8, wraps every 256 samples = 0.512 s): one ahead is normal;
    2..max_sample_gap+1 ahead is accepted and the lost samples counted; the same
    counter is a duplicate; behind or further ahead is rejected and becomes the new
    reference (re-sync), so a card restart costs one sample, not all.
    """

    def __init__(self, config: CardProtocolConfig) -> None:
        self.config = config
        self.lost_samples = 0
        self._pending: tuple[bool, bytes] | None = None   # (is angles half, data)
        self._last_counter: int | None = None
        self._last_wire: list[int] | None = None
        self._counts: list[int] | None = None

    def add(self, is_angles: bool, data: bytes) -> EncoderSample | str | None:
        if data[-1] & ~SAMPLE_STATUS_BITS:
            return BAD_VALUE
        if self._pending is None:
            self._pending = (is_angles, data)
            return None
        pending_is_angles, pending = self._pending
        if pending_is_angles == is_angles:
            self._pending = (is_angles, data)     # the other half of the pending sample was lost
            return INCOMPLETE_SAMPLE
        if pending[-2] != data[-2]:
            # Halves of two different samples: the older one lost its partner. Keep the newer half
            # pending, or one stray frame would put every later pair a sample apart for good.
            self._pending = (is_angles, data)
            return INCOMPLETE_SAMPLE
        self._pending = None
        if pending[-1] != data[-1]:
            return INCONSISTENT_SAMPLE
        xy, angles = (data, pending) if pending_is_angles else (pending, data)
        return self._complete(data[-2], data[-1], self._unpack(xy) + self._unpack(angles))

    def _unpack(self, data: bytes) -> list[int]:
        n, order = self.config.count_bytes, self.config.byte_order
        return [int.from_bytes(data[0:n], order), int.from_bytes(data[n:2 * n], order)]

    def _complete(self, counter: int, status: int, wire: list[int]) -> EncoderSample | str:
        c = self.config
        mod, half = c.count_modulus, c.count_modulus // 2
        if self._last_counter is None:
            # First sample: the wire value is the low bits of a signed count near zero.
            self._counts = [w - mod if w >= half else w for w in wire]
            self._last_wire, self._last_counter = wire, counter
            return EncoderSample(counter, *self._counts, SampleStatus(status))  # type: ignore[call-arg, arg-type]  # 4 counts
        assert self._last_wire is not None and self._counts is not None  # set with _last_counter
        delta = _counter_delta(counter, self._last_counter)
        reason = _classify_step(delta, c.max_sample_gap)
        steps = [((w - last + half) % mod) - half for w, last in zip(wire, self._last_wire, strict=True)]
        if reason is None:
            limits = (c.max_cart_count_step,) * 2 + (c.max_angle_count_step,) * 2
            if any(abs(s) > limit * delta for s, limit in zip(steps, limits, strict=True)):
                reason = COUNT_JUMP
        if reason == DUPLICATE:
            return reason
        self._counts = [total + s for total, s in zip(self._counts, steps, strict=True)]
        self._last_wire, self._last_counter = wire, counter
        if reason is not None:
            return reason       # rejected, but now the reference (re-sync)
        self.lost_samples += delta - 1
        return EncoderSample(counter, *self._counts, SampleStatus(status), gap=delta - 1)  # type: ignore[call-arg, arg-type, misc]  # 4 counts
