"""What a simulation run is: the rig, where it starts, what happens to it and when, what it is asked to do."""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from ipcs_model.params import RigParams, load_rig_params

from .plant import DEFAULT_SUBSTEPS, RigPlant


def _finite_tuple(name: str, values: Sequence[float], lengths: tuple[int, ...]) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f"scenario: {name} must be a sequence of numbers, got {values!r}") from None
    if len(out) not in lengths or not all(math.isfinite(v) for v in out):
        raise ValueError(f"scenario: {name} must be {' or '.join(map(str, lengths))} finite numbers, got {values!r}")
    return out


def _event_time(time_s: float) -> float:
    if not (math.isfinite(time_s) and time_s >= 0.0):
        raise ValueError(f"scenario: event time must be finite and >= 0 s, got {time_s}")
    return float(time_s)


@dataclass(frozen=True)
class HeadImpulse:
    """A blow on the pendulum head (N s, table axes; 2 values = horizontal), like the paper's 9 V battery."""

    time_s: float
    impulse_ns: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", _event_time(self.time_s))
        object.__setattr__(self, "impulse_ns", _finite_tuple("head impulse", self.impulse_ns, (2, 3)))

    def apply(self, plant: RigPlant) -> None:
        plant.apply_head_impulse(self.impulse_ns)


@dataclass(frozen=True)
class CartForce:
    """An external force on the carts (N), held for `duration_s` (None: for the rest of the run)."""

    time_s: float
    force_n: tuple[float, float]
    duration_s: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", _event_time(self.time_s))
        object.__setattr__(self, "force_n", _finite_tuple("cart force", self.force_n, (2,)))
        if self.duration_s is not None and not (math.isfinite(self.duration_s) and self.duration_s >= 0.0):
            raise ValueError(f"scenario: cart force duration must be finite and >= 0 s, got {self.duration_s}")

    def apply(self, plant: RigPlant) -> None:
        plant.set_cart_force(self.force_n, self.duration_s)


@dataclass(frozen=True)
class Inclination:
    """The table tilts (rad) at this time: x > 0 raises the +x end."""

    time_s: float
    incline_x_rad: float = 0.0
    incline_y_rad: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", _event_time(self.time_s))
        _finite_tuple("inclination", (self.incline_x_rad, self.incline_y_rad), (2,))

    def apply(self, plant: RigPlant) -> None:
        plant.set_inclination(self.incline_x_rad, self.incline_y_rad)


Event = HeadImpulse | CartForce | Inclination


@dataclass(frozen=True)
class Scenario:
    """A run: rig parameters (any RigParams: the paper's, a variant, a perturbed rig), initial true state,
    disturbance events, a piecewise-constant cart setpoint schedule [(time_s, (x_m, y_m)), ...], a constant
    table inclination, and the plant's numerical and sensor options."""

    params: RigParams = field(default_factory=load_rig_params)
    initial_state: tuple[float, ...] = (0.0,) * 8
    events: tuple[Event, ...] = ()
    setpoints: tuple[tuple[float, tuple[float, float]], ...] = ((0.0, (0.0, 0.0)),)
    incline_x_rad: float = 0.0
    incline_y_rad: float = 0.0
    substeps: int = DEFAULT_SUBSTEPS
    stop_restitution: float = 0.0
    encoder_noise_counts: float = 0.0
    name: str = ""
    if TYPE_CHECKING:  # set in __post_init__, not a dataclass field
        _setpoint_times: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.params, RigParams):
            raise ValueError(f"scenario: params must be RigParams, got {type(self.params).__name__}")
        object.__setattr__(self, "initial_state", _finite_tuple("initial state", self.initial_state, (8,)))
        for e in self.events:
            if not isinstance(e, (HeadImpulse, CartForce, Inclination)):
                raise ValueError(f"scenario: unknown event {e!r} (use HeadImpulse, CartForce or Inclination)")
        object.__setattr__(self, "events", tuple(sorted(self.events, key=lambda e: e.time_s)))
        schedule = []
        for entry in self.setpoints:
            try:
                t, xy = entry
            except (TypeError, ValueError):
                raise ValueError(f"scenario: setpoint entries are (time_s, (x_m, y_m)), got {entry!r}") from None
            schedule.append((_event_time(t), _finite_tuple("setpoint", xy, (2,))))
        if not schedule:
            raise ValueError("scenario: the setpoint schedule is empty")
        times = [t for t, _ in schedule]
        if times != sorted(times) or len(set(times)) != len(times):
            raise ValueError(f"scenario: setpoint times must be strictly increasing, got {times}")
        object.__setattr__(self, "setpoints", tuple(schedule))
        object.__setattr__(self, "_setpoint_times", tuple(times))
        _finite_tuple("inclination", (self.incline_x_rad, self.incline_y_rad), (2,))

    def setpoint_at(self, t: float) -> tuple[float, float]:
        """The cart setpoint in force at time t (the first entry's before it starts)."""
        i = bisect_right(self._setpoint_times, t) - 1
        return self.setpoints[max(i, 0)][1]

    def make_plant(self, seed: int = 0) -> RigPlant:
        plant = RigPlant(self.params, seed=seed, substeps=self.substeps, stop_restitution=self.stop_restitution,
                         encoder_noise_counts=self.encoder_noise_counts)
        plant.set_inclination(self.incline_x_rad, self.incline_y_rad)
        return plant
