"""The driver's safety supervisor: what may reach the DAC, and when it must be zero.

Pure logic, driven by timestamps the caller passes in (seconds, any monotonic clock):

    UNCONFIGURED --first valid sample--> DISARMED --arm()--> ARMED --trip--> FAULT
    FAULT --arm() (checks pass)--> ARMED;  ARMED/FAULT --disarm()--> DISARMED
    any --estop()--> ESTOP (latched) --release_estop()--> DISARMED

Outside ARMED the DAC codes are (0, 0). Inside, they are the last accepted command (forces
through the nominal servo gain, or volts) clipped to +-output_limit_v and coded by
ipcs_model.actuator; the clip is symmetric, so code -32768 (refused by the card protocol)
never goes out. Trips while ARMED: no fresh command for `watchdog_s`, no sample for
`sample_timeout_s`, no card heartbeat for `heartbeat_timeout_s` or a heartbeat reporting a
card fault, a CAN error, an invalid sample, a cart past its soft limit, a pendulum angle
past the stop by more than `over_stop_tolerance_rad`, or a pendulum that fell back onto
the stop. A non-finite command is counted and zeroes the output, a stale one is counted
and ignored; neither feeds the watchdog.

The watchdog looks one sample ahead. The card latches a command frame at its next tick, one
sample period T after the sample the driver answers, so a zero decided at a sample acts at the
next one. A sample at time t therefore trips the watchdog when the NEXT sample would be past it
(t + T - last_command > watchdog_s): the zero goes out right after the last sample at or before
the deadline and is at the card's output by the first tick past the watchdog, not one sample
later. At any other input (a command, a heartbeat, a timer poll) the watchdog trips when it has
expired (t - last_command > watchdog_s), the back-stop when samples stop coming.

The soft limit only zeroes the drive, it does not brake: in torque mode the cart coasts
against its friction (m/c = 0.28 s on X, 0.24 s on Y at the paper's values): 15 / 13 mm
from 0.1 m/s, 62 / 53 mm from 0.3 m/s. The 10 mm between the default 0.15 m limit and the
table's 0.16 m half travel are used up from 0.077 / 0.083 m/s. The table's end stops or the
card's limit switches stay the last line (see ros2_ws/src/ipcs_card/docs/card_protocol.md).

The stop: the universal joint stops the rod at +-stop_angle, and swing-up starts
from rest there, so an angle AT the stop is normal and arming is allowed there.
Two separate checks follow from it:
  * beyond the stop by more than `over_stop_tolerance_rad` is impossible for a sound
    rig (a slipped encoder, a wrong zero, a broken stop) -> FAULT, and no arming;
  * per angle, once the pendulum has been clearly off the stop
    (|angle| < stop - left_stop_margin_rad), coming back to within `fall_margin_rad`
    of the stop means balance was lost -> FAULT. A pendulum that never left the stop
    (a swing-up still under way or one that did not get off) is not a fall.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from enum import Enum
from typing import Any

from ipcs_model.actuator import force_to_volts, volts_to_code
from ipcs_model.params import AXES, RigParams


class SafetyConfigError(ValueError):
    """A safety configuration that cannot protect the rig."""


class SafetyState(Enum):
    UNCONFIGURED = "unconfigured"
    DISARMED = "disarmed"
    ARMED = "armed"
    FAULT = "fault"
    ESTOP = "estop"


COMMAND_UNITS = ("N", "V")


@dataclass(frozen=True)
class SafetyConfig:
    """Limits and timeouts; the rig (servo gains, DAC, stop angle, table) comes from `params`."""

    params: RigParams
    max_output_v: float | None = None                # None: the DAC's full range
    command_units: str = "N"                         # "N": commands are forces; "V": driver voltages
    watchdog_s: float = 0.05
    sample_timeout_s: float = 0.02
    heartbeat_timeout_s: float | None = 0.35         # None: the card sends no heartbeat
    position_limit_m: tuple[float, float] = (0.15, 0.15)
    over_stop_tolerance_rad: float = math.radians(0.5)
    fall_margin_rad: float = math.radians(1.0)
    left_stop_margin_rad: float = math.radians(2.0)

    @classmethod
    def from_params(cls, params: RigParams, **changes: Any) -> SafetyConfig:
        return cls(params=params, **changes)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, params: RigParams) -> SafetyConfig:
        """The optional keys of a YAML section; `position_limit_m` is an [x, y] list."""
        data = {} if data is None else data
        if not isinstance(data, Mapping):
            raise SafetyConfigError(f"safety: expected a mapping, got {type(data).__name__}")
        allowed = [f.name for f in fields(cls) if f.name != "params"]
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            raise SafetyConfigError(f"safety key '{unknown[0]}': unknown key (expected one of {', '.join(allowed)})")
        changes = dict(data)
        if "position_limit_m" in changes:
            value = changes["position_limit_m"]
            if not isinstance(value, (list, tuple)) or len(value) != 2:
                raise SafetyConfigError(f"safety key 'position_limit_m': expected a pair [x, y], got {value!r}")
            changes["position_limit_m"] = tuple(value)
        return cls.from_params(params, **changes)

    def __post_init__(self) -> None:
        if not isinstance(self.params, RigParams):
            raise SafetyConfigError(f"safety: params must be RigParams, got {type(self.params).__name__}")

        def number(key: str, high: float = math.inf) -> None:
            value = getattr(self, key)
            values = value if isinstance(value, tuple) else (value,)
            for v in values:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                        or not 0.0 < v <= high:
                    raise SafetyConfigError(f"safety key '{key}': must be a number in (0, {high}], got {value!r}")

        if self.max_output_v is not None:
            number("max_output_v", high=self.params.hardware.dac_range_v)
        if self.command_units not in COMMAND_UNITS:
            raise SafetyConfigError(f"safety key 'command_units': must be one of {COMMAND_UNITS}, "
                                    f"got {self.command_units!r}")
        number("watchdog_s", high=1.0)
        if self.watchdog_s < 2 * self.params.sample_time_s - _TIME_TOLERANCE_S:
            # A controller answers each sample about a sample after the previous answer; with the
            # one-sample look-ahead a shorter watchdog trips at every sample.
            raise SafetyConfigError(f"safety key 'watchdog_s': must be at least two sample periods "
                                    f"({2 * self.params.sample_time_s:g} s), got {self.watchdog_s!r}")
        number("sample_timeout_s", high=1.0)
        if self.heartbeat_timeout_s is not None:
            number("heartbeat_timeout_s", high=10.0)
        number("position_limit_m", high=self.params.hardware.table_travel_m / 2)
        number("over_stop_tolerance_rad", high=math.radians(10))
        number("fall_margin_rad", high=self.stop_angle_rad)
        number("left_stop_margin_rad", high=self.stop_angle_rad)
        if self.left_stop_margin_rad <= self.fall_margin_rad:
            raise SafetyConfigError(f"safety key 'left_stop_margin_rad': must exceed fall_margin_rad "
                                    f"({self.fall_margin_rad}), got {self.left_stop_margin_rad}")

    @property
    def stop_angle_rad(self) -> float:
        return math.radians(self.params.pendulum.stop_angle_deg)

    @property
    def output_limit_v(self) -> float:
        return self.params.hardware.dac_range_v if self.max_output_v is None else self.max_output_v


# Sample times in lockstep are index * T: a tolerance keeps "the next sample is past the watchdog" exact
# (50 ms = 25 samples) against the rounding of those products.
_TIME_TOLERANCE_S = 1e-9

_COUNTERS = ("watchdog_trips", "sample_timeouts", "heartbeat_losses", "card_faults", "can_errors", "bad_samples",
             "limit_trips", "over_stop_trips", "fall_trips", "rejected_commands", "stale_commands",
             "saturated_commands", "arm_refusals", "estops", "bad_times")



def _finite_numbers(values: Sequence[float], count: int) -> list[float] | None:
    """`values` as `count` finite floats, or None if they are anything else."""
    try:
        numbers = [float(v) for v in values]
    except (TypeError, ValueError):
        return None
    return numbers if len(numbers) == count and all(math.isfinite(v) for v in numbers) else None

class SafetySupervisor:
    def __init__(self, config: SafetyConfig) -> None:
        self.config = config
        self.state = SafetyState.UNCONFIGURED
        self.reason = "no sample yet"          # why the output is zero (empty while ARMED)
        self.last_refusal = ""                 # why the last arm() failed
        self._counters = dict.fromkeys(_COUNTERS, 0)
        self._now = -math.inf
        self._last_sample_t: float | None = None
        self._last_heartbeat_t: float | None = None
        self._card_ok = True
        self._rig_state: list[float] | None = None
        self._volts = (0.0, 0.0)
        self._last_command_t = -math.inf
        self._last_seq: int | None = None
        self._left_stop = [False, False]

    @property
    def counters(self) -> dict[str, int]:
        return dict(self._counters)

    # -- inputs ------------------------------------------------------------
    def on_sample(self, t: float, state8: Sequence[float]) -> None:
        if not self._tick(t):
            return
        values = _finite_numbers(state8, 8)
        if values is None:
            self._counters["bad_samples"] += 1
            self._trip("invalid sample (not 8 finite numbers)")
            return
        self._rig_state, self._last_sample_t = values, t
        if self.state is SafetyState.UNCONFIGURED:
            self._enter(SafetyState.DISARMED, "not armed")
        if self.state is SafetyState.ARMED:
            self._check_rig()
        c = self.config
        if self.state is SafetyState.ARMED and \
                t + c.params.sample_time_s - self._last_command_t > c.watchdog_s + _TIME_TOLERANCE_S:
            # The next sample would be past the watchdog: the card's output must be zero from then on.
            self._trip(f"no command for {c.watchdog_s * 1e3:.0f} ms", "watchdog_trips")

    @property
    def last_command_t(self) -> float:
        """Supervisor time the watchdog counts from: the last command taken, or the arming (-inf before both)."""
        return self._last_command_t

    def on_command(self, t: float, forces_or_volts: Sequence[float], seq: int | None = None) -> bool:
        """Take a controller command (units: config.command_units); False if rejected."""
        if not self._tick(t):
            return False
        values = _finite_numbers(forces_or_volts, 2)
        if values is None:
            self._counters["rejected_commands"] += 1
            self._volts = (0.0, 0.0)     # never keep acting on what came before garbage
            return False
        if seq is not None and self._last_seq is not None and seq <= self._last_seq:
            self._counters["stale_commands"] += 1
            return False
        if self.config.command_units == "N":
            values = [force_to_volts(self.config.params, axis, f) for axis, f in zip(AXES, values, strict=True)]
        if any(abs(v) > self.config.output_limit_v for v in values):
            self._counters["saturated_commands"] += 1
        self._volts = (values[0], values[1])
        self._last_command_t, self._last_seq = t, seq if seq is not None else self._last_seq
        return True

    def on_heartbeat(self, t: float, card_ok: bool = True) -> None:
        """The card is alive; `card_ok` False when it reports a fault or a latched e-stop."""
        if not self._tick(t):
            return
        self._last_heartbeat_t, self._card_ok = t, bool(card_ok)
        if not card_ok:
            self._counters["card_faults"] += 1
            self._trip("card reports a fault")

    def on_card_fault(self, t: float, what: str = "") -> None:
        """A fault frame from the card; arming stays refused until a heartbeat reports it healthy."""
        if self._tick(t):
            self._counters["card_faults"] += 1
            self._card_ok = False
            self._trip(f"card fault {what}".strip())

    def on_can_error(self, t: float, what: str = "") -> None:
        if self._tick(t):
            self._counters["can_errors"] += 1
            self._trip(f"CAN error {what}".strip())

    # -- output ------------------------------------------------------------
    def dac_codes(self, t: float) -> tuple[int, int]:
        if not self._tick(t) or self.state is not SafetyState.ARMED:
            return (0, 0)
        limit = self.config.output_limit_v
        return tuple(volts_to_code(self.config.params, max(-limit, min(limit, v))) for v in self._volts)

    # -- operator ----------------------------------------------------------
    def arm(self, t: float | None = None) -> bool:
        """Go (back) to ARMED if everything is sound now; `t` defaults to the latest time seen."""
        if t is None and not math.isfinite(self._now):     # nothing seen yet: no clock either
            self.last_refusal = "no sample yet"
            self._counters["arm_refusals"] += 1
            return False
        t = self._now if t is None else t
        if not self._tick(t):
            return False
        if self.state is SafetyState.ARMED:
            return True
        self.last_refusal = self._arm_refusal(t)
        if self.last_refusal:
            self._counters["arm_refusals"] += 1
            return False
        # Start clean: zero output until the first command after arming, watchdog from now.
        self._volts, self._last_command_t, self._last_seq = (0.0, 0.0), t, None
        stop = self.config.stop_angle_rad - self.config.left_stop_margin_rad
        self._left_stop = [abs(a) < stop for a in self._rig_state[2:4]]
        self._enter(SafetyState.ARMED, "")
        return True

    def disarm(self) -> None:
        if self.state in (SafetyState.ARMED, SafetyState.FAULT):
            self._enter(SafetyState.DISARMED, "disarmed")

    def estop(self) -> None:
        self._counters["estops"] += 1
        self._enter(SafetyState.ESTOP, "e-stop latched")

    def release_estop(self) -> None:
        if self.state is SafetyState.ESTOP:
            if self._rig_state is None:
                self._enter(SafetyState.UNCONFIGURED, "no sample yet")
            else:
                self._enter(SafetyState.DISARMED, "e-stop released, not armed")

    # -- internals ---------------------------------------------------------
    def _enter(self, state: SafetyState, reason: str) -> None:
        self.state, self.reason = state, reason
        if state is not SafetyState.ARMED:
            self._volts = (0.0, 0.0)

    def _trip(self, reason: str, counter: str | None = None) -> None:
        """ARMED -> FAULT; `counter` counts trips that only exist while armed."""
        if self.state is SafetyState.ARMED:
            if counter:
                self._counters[counter] += 1
            self._enter(SafetyState.FAULT, reason)

    def _tick(self, t: Any) -> bool:
        """Advance the clock and run the timeouts; False (and a FAULT) for a time that is not a number."""
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            self._counters["bad_times"] += 1
            self._trip(f"invalid timestamp {t!r}")
            return False
        self._now = max(self._now, t)
        if self.state is SafetyState.ARMED:
            c = self.config
            if t - self._last_command_t > c.watchdog_s:
                self._trip(f"no command for {c.watchdog_s * 1e3:.0f} ms", "watchdog_trips")
            elif t - self._last_sample_t > c.sample_timeout_s:
                self._trip(f"no sample for {c.sample_timeout_s * 1e3:.0f} ms", "sample_timeouts")
            elif c.heartbeat_timeout_s is not None and t - self._last_heartbeat_t > c.heartbeat_timeout_s:
                self._trip(f"no card heartbeat for {c.heartbeat_timeout_s * 1e3:.0f} ms", "heartbeat_losses")
        return True

    def _rig_violation(self) -> tuple[str, str] | None:
        c, s = self.config, self._rig_state
        for i, axis in enumerate("xy"):
            if abs(s[i]) > c.position_limit_m[i]:
                return f"{axis} = {s[i]:+.4f} m beyond the soft limit {c.position_limit_m[i]} m", "limit_trips"
        for i, name in ((2, "theta"), (3, "phi")):
            if abs(s[i]) > c.stop_angle_rad + c.over_stop_tolerance_rad:
                return f"{name} = {math.degrees(s[i]):+.2f} deg beyond the stop", "over_stop_trips"
        return None

    def _check_rig(self) -> None:
        violation = self._rig_violation()
        if violation:
            self._trip(*violation)
            return
        c = self.config
        for i, name in ((0, "theta"), (1, "phi")):
            angle = abs(self._rig_state[2 + i])
            if angle < c.stop_angle_rad - c.left_stop_margin_rad:
                self._left_stop[i] = True
            elif self._left_stop[i] and angle > c.stop_angle_rad - c.fall_margin_rad:
                self._trip(f"pendulum fell ({name} = {math.degrees(angle):.2f} deg)", "fall_trips")
                return

    def _arm_refusal(self, t: float) -> str:
        c = self.config
        if self.state is SafetyState.ESTOP:
            return "e-stop latched (release_estop first)"
        if self._rig_state is None:
            return "no sample yet"
        if t - self._last_sample_t > c.sample_timeout_s:
            return "samples are not fresh"
        if c.heartbeat_timeout_s is not None:
            if self._last_heartbeat_t is None or t - self._last_heartbeat_t > c.heartbeat_timeout_s:
                return "no fresh card heartbeat"
        if not self._card_ok:
            return "card reports a fault"
        violation = self._rig_violation()
        return violation[0] if violation else ""
