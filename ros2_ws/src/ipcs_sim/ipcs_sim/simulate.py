"""Closed-loop runs without ROS: plant -> counts -> alpha-beta estimate -> controller -> volts -> DAC codes -> plant.

`command_delay_samples` is the card's timing: 0 applies the answer to sample k from t[k] (an ideal card),
1 from t[k+1], as the rig's card does (ipcs_card.protocol.COMMAND_DELAY_SAMPLES); the default is 0 so
that recordings for the model tools keep their codes aligned with the counts they caused.

The controller is any object with `step(t, estimated_state8, setpoint_xy) -> forces_xy (2,)`.  If after a
step it has an attribute `last_info` (a mapping of names to numbers or small arrays), those are recorded
per sample in `SimResult.info`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ipcs_model.actuator import code_to_volts, dac_code_limits, nearest_code
from ipcs_model.estimation import StateEstimator
from ipcs_model.linear import linear_axis_model
from ipcs_model.params import AXES, RigParams

from .scenario import Scenario


class Controller(Protocol):
    def step(self, t: float, estimated_state8: np.ndarray, setpoint_xy: tuple[float, float]) -> Any: ...


class ReferenceLqr:
    """u = -K (state - setpoint) per axis, K from the continuous Riccati equation of eq. (13).

    A balancer independent of ipcs_control, for exercising the plant (its tests and bench/sim_speed.py).
    """

    def __init__(self, params: RigParams) -> None:
        import scipy.linalg

        self.gains = []
        for axis in AXES:
            m = linear_axis_model(params, axis)
            p = scipy.linalg.solve_continuous_are(m.A, m.B, np.diag([1e4, 10.0, 1e3, 1.0]), np.array([[1.0]]))
            self.gains.append((m.B.T @ p).ravel())

    def step(self, t: float, state: np.ndarray, setpoint: tuple[float, float]) -> np.ndarray:
        """Forces (N) for the estimated state and the cart setpoint (m)."""
        ex = np.array([state[0] - setpoint[0], state[4], state[2], state[6]])
        ey = np.array([state[1] - setpoint[1], state[5], state[3], state[7]])
        return np.array([-self.gains[0] @ ex, -self.gains[1] @ ey])


@dataclass
class SimResult:
    """One run, sample k at t[k]: the true state and the counts read at t[k], the estimate made from
    them, the controller's forces (N), and the DAC output (V, after rounding and saturation) and codes
    held from t[k] to t[k+1] (with a command delay: the answer to an earlier sample)."""

    scenario: Scenario
    t: np.ndarray
    true_state: np.ndarray
    counts: np.ndarray
    estimated_state: np.ndarray
    forces: np.ndarray
    volts: np.ndarray
    codes: np.ndarray
    info: dict[str, np.ndarray] = field(default_factory=dict)
    final_state: np.ndarray | None = None


def _forces(raw: Any, t: float) -> tuple[float, float]:
    # The usual answers (a float64 array of 2, or 2 floats) are checked without building an array each sample.
    if type(raw) is np.ndarray:
        if raw.shape == (2,) and raw.dtype == np.float64:
            fx, fy = float(raw[0]), float(raw[1])
            if math.isfinite(fx) and math.isfinite(fy):
                return fx, fy
    elif type(raw) in (tuple, list) and len(raw) == 2 and isinstance(raw[0], float) and isinstance(raw[1], float):
        fx, fy = float(raw[0]), float(raw[1])
        if math.isfinite(fx) and math.isfinite(fy):
            return fx, fy
    try:
        f = np.asarray(raw, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"simulate: controller returned {raw!r} at t = {t:.3f} s, expected 2 forces") from None
    if f.shape != (2,) or not np.all(np.isfinite(f)):
        raise ValueError(f"simulate: controller returned {raw!r} at t = {t:.3f} s, expected 2 finite forces (N)")
    return float(f[0]), float(f[1])


def simulate(controller: Controller, scenario: Scenario, seconds: float, seed: int = 0,
             command_delay_samples: int = 0) -> SimResult:
    """Run `controller` on the simulated rig of `scenario` for `seconds`; `seed` drives any sensor noise."""
    if not (math.isfinite(seconds) and seconds > 0.0):
        raise ValueError(f"simulate: seconds must be finite and > 0, got {seconds}")
    if isinstance(command_delay_samples, bool) or not isinstance(command_delay_samples, int) \
            or command_delay_samples < 0:
        raise ValueError(f"simulate: command_delay_samples must be an integer >= 0, got {command_delay_samples!r}")
    if not callable(getattr(controller, "step", None)):
        raise ValueError(f"simulate: controller {type(controller).__name__} has no step(t, state, setpoint) method")
    params = scenario.params
    dt = params.sample_time_s
    n = int(round(seconds / dt))
    plant = scenario.make_plant(seed)
    counts = plant.reset(scenario.initial_state)
    estimator = StateEstimator(params)
    estimator.reset(counts)
    gains = (params.cart["x"].servo_gain_n_per_v, params.cart["y"].servo_gain_n_per_v)

    true_state, counts_out, estimate, forces, volts, codes = [], [], [], [], [], []
    extras: list[dict | None] = []
    events = list(scenario.events)
    next_event = 0
    volts_per_code = code_to_volts(params, 1)
    code_lo, code_hi = dac_code_limits(params)
    dac_range_v = params.hardware.dac_range_v
    pending = deque([(0, 0)] * command_delay_samples)

    for k in range(n):
        t = k * dt
        while next_event < len(events) and events[next_event].time_s <= t + 1e-9:
            events[next_event].apply(plant)
            next_event += 1
        true_state.append(plant.state)
        counts_out.append(counts)
        state_hat = estimator.update(counts)
        estimate.append(state_hat)
        fx, fy = _forces(controller.step(t, state_hat, scenario.setpoint_at(t)), t)
        pending.append((nearest_code(fx / gains[0], dac_range_v, code_lo, code_hi),
                        nearest_code(fy / gains[1], dac_range_v, code_lo, code_hi)))
        code = pending.popleft()
        forces.append((fx, fy))
        volts.append((code[0] * volts_per_code, code[1] * volts_per_code))
        codes.append(code)
        extra = getattr(controller, "last_info", None)
        extras.append(dict(extra) if extra else None)
        counts = plant.step(code)

    info = _info_columns(extras)
    return SimResult(scenario=scenario, t=np.arange(n) * dt, true_state=np.array(true_state).reshape(n, 8),
                     counts=np.array(counts_out, dtype=np.int64).reshape(n, 4),
                     estimated_state=np.array(estimate).reshape(n, 8), forces=np.array(forces).reshape(n, 2),
                     volts=np.array(volts).reshape(n, 2), codes=np.array(codes, dtype=np.int64).reshape(n, 2),
                     info={key: _as_array(values) for key, values in info.items()}, final_state=plant.state)


def _info_columns(extras: list[dict | None]) -> dict[str, list]:
    """Per-sample `last_info` mappings -> per-key lists over all samples, None where a sample lacks the key."""
    keys: dict[str, None] = {}
    for extra in extras:
        if extra:
            for key in extra:
                keys.setdefault(key, None)
    return {key: [extra.get(key) if extra else None for extra in extras] for key in keys}


def _as_array(values: list) -> np.ndarray:
    """Per-sample values -> an array, NaN where the controller did not report the key."""
    sample = next((v for v in values if v is not None), 0.0)
    shape = np.shape(sample)
    filler = np.full(shape, np.nan)
    try:
        return np.array([filler if v is None else v for v in values], dtype=float)
    except (TypeError, ValueError):
        return np.array(values, dtype=object)
