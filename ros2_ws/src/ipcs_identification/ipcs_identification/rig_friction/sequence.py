"""The identification sequence: what to command, sample by sample, from the measured positions.

Two sessions, because the rod must be in two configurations:

* `CartSession` (rod resting on its stops): Figure 4's velocity loop through a step sequence of
  speeds, each axis at once, each speed in both directions; then the open-loop breakaway ramps
  (both axes at once, one direction after the other).
* `JointSession` (pendulum hanging): per angle, the carts pump the rod up to about 16 deg, then
  hold still while it oscillates freely (Figure 6), then damp it again.

A session sees only what the card measures (positions and angles in SI, quantised) and returns the
volts for the sample; it never reads the plant. The same objects run in the lockstep simulation
(`simulated.run_session`) and behind the driver (`ipcs_experiments.identification`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ipcs_model.params import AXES, RigParams

# 2^-14 V per sample at 500 Hz (0.0305 V/s): see docs/identification.md for why not 2^-14 V/s.
PAPER_RAMP_V_PER_SAMPLE = 2.0 ** -14


@dataclass(frozen=True)
class CartPlan:
    """Settings of the cart session (SI units, volts at the driver input)."""

    speeds_m_s: dict = field(default_factory=lambda: {
        "x": (0.00025, 0.0005, 0.00075, 0.001, 0.00125, 0.0015, 0.002, 0.0025, 0.003, 0.004, 0.005, 0.0065, 0.008,
              0.01, 0.013, 0.017, 0.022, 0.028, 0.035),
        "y": (0.001, 0.0015, 0.002, 0.003, 0.004, 0.005, 0.006, 0.008, 0.01, 0.012, 0.015, 0.02, 0.025, 0.032,
              0.04, 0.05, 0.06)})
    step_s: float = 0.3                     # each speed (plus step_distance_m / speed, up to max_step_s)
    step_distance_m: float = 0.0003
    max_step_s: float = 1.0
    first_step_extra_s: float = 1.5         # the first speed of a sweep also has to break the cart away
    loop_bandwidth_rad_s: float = 80.0      # velocity loop: Kv = k0 * bandwidth
    integral_rad_s: float = 20.0            # integral of the velocity error (0: the paper's pure P loop)
    velocity_window_samples: int = 5        # the loop's velocity: position difference over this window
    ramp_v_per_sample: float = PAPER_RAMP_V_PER_SAMPLE
    ramp_start_fraction: float = 0.6        # of the lowest steady friction of the map (0: from 0 V)
    ramp_max_v: float = 1.5                 # a ramp that reaches this without moving has failed
    breakaway_counts: int = 2               # the paper's threshold
    rest_s: float = 0.5                     # between phases, output 0

    def ramp_v_per_s(self, sample_rate_hz: float) -> float:
        """The breakaway ramp's slope, V/s, at a sample rate of `sample_rate_hz` Hz."""
        return self.ramp_v_per_sample * sample_rate_hz


@dataclass(frozen=True)
class JointPlan:
    """Settings of the joint session."""

    release_deg: float = 16.0               # pump up to this amplitude, then let go
    decay_s: float = 10.0                   # free oscillation recorded per release
    low_release_deg: float = 5.0            # a second release, damped down to this: Coulomb dominates there

    pump_amplitude_m: float = 0.02          # cart excursion while pumping
    hold_bandwidth_rad_s: float = 40.0      # carts' position hold (PD) while the rod swings
    damp_to_deg: float = 1.0
    max_pump_s: float = 30.0
    max_damp_s: float = 10.0
    rest_s: float = 0.5


class _Timer:
    def __init__(self) -> None:
        self.k = 0

    def tick(self) -> int:
        self.k += 1
        return self.k - 1


class CartSession:
    """Velocity-loop map, then breakaway ramps. `step(q4) -> (u_x, u_y)`; `phase` names the current one.

    Parameters
    ----------
    params : RigParams
        The rig as known before identification (masses and servo gains are used, friction is not).
    plan : CartPlan
    """

    def __init__(self, params: RigParams, plan: CartPlan | None = None) -> None:
        self.params, self.plan = params, plan or CartPlan()
        self.dt = params.sample_time_s
        self.count_m = params.hardware.ball_screw_pitch_m / params.hardware.cart_counts_per_rev
        self.gain = {a: params.cart[a].servo_gain_n_per_v for a in AXES}
        self.kv = {a: params.k0(a) * self.plan.loop_bandwidth_rad_s for a in AXES}
        self.ki = {a: self.kv[a] * self.plan.integral_rad_s for a in AXES}
        self.history: list[tuple[float, float]] = []
        self.steps = self._map_steps()
        self.k = 0
        self.phase = "settle"
        self.done = False
        self.failures: list[str] = []
        # per axis and direction: forces averaged over the second half of each map step
        self.map_forces: dict[tuple[str, int], list[float]] = {(a, s): [] for a in AXES for s in (1, -1)}
        self._phase_start = 0
        self._x_ref = {a: 0.0 for a in AXES}
        self._step_forces: dict[str, list[float]] = {a: [] for a in AXES}
        self._segment: dict[str, int] = {}
        self._ramp: dict[str, dict] = {}
        self._directions = [1, -1]

    def _map_steps(self) -> dict[str, list[tuple[int, int, float]]]:
        """Per axis: (first sample, end sample, speed in m/s) of each step of the map.

        The negative sweep comes first, then the positive one back, so that the cart ends near where it began.
        """
        plan = self.plan
        out = {}
        for a in AXES:
            segments, k = [], 0
            for sign in (-1, 1):
                for i, v in enumerate(plan.speeds_m_s[a]):
                    hold = min(plan.max_step_s, plan.step_s + plan.step_distance_m / v)
                    if i == 0:
                        hold += plan.first_step_extra_s
                    n = self._samples(hold)
                    segments.append((k, k + n, sign * v))
                    k += n
                k += self._samples(plan.rest_s)
            out[a] = segments
        return out

    def _samples(self, seconds: float) -> int:
        return max(1, int(round(seconds / self.dt)))

    def _velocity(self, i: int) -> float:
        n = min(self.plan.velocity_window_samples, len(self.history) - 1)
        if n <= 0:
            return 0.0
        return (self.history[-1][i] - self.history[-1 - n][i]) / (n * self.dt)

    def _enter(self, phase: str) -> None:
        self.phase, self._phase_start = phase, self.k

    def step(self, q4) -> tuple[float, float]:
        """One sample: the measured (x, y, theta, phi) in, the volts to hold out."""
        self.history.append((float(q4[0]), float(q4[1])))
        if len(self.history) > 64:
            del self.history[0]
        u = self._command(q4)
        self.k += 1
        return u

    def _command(self, q4) -> tuple[float, float]:
        age = self.k - self._phase_start
        if self.phase == "settle":
            if age >= self._samples(self.plan.rest_s):
                self._start_map()
            return 0.0, 0.0
        if self.phase.startswith("map"):
            return self._map(q4, age)
        if self.phase.startswith("rest"):
            if age >= self._samples(self.plan.rest_s):
                if self._directions:
                    self._start_ramp(self._directions.pop(0), q4)
                else:
                    self._enter("done")
                    self.done = True
            return 0.0, 0.0
        if self.phase.startswith("breakaway"):
            return self._breakaway(q4)
        return 0.0, 0.0

    # ---------------------------------------------------------------- map

    def _start_map(self) -> None:
        self._enter("map")
        self._segment = {a: -1 for a in AXES}

    def _map(self, q4, age: int) -> tuple[float, float]:
        out = []
        for i, a in enumerate(AXES):
            segments = self.steps[a]
            j = self._segment[a]
            while j + 1 < len(segments) and segments[j + 1][0] <= age:
                j += 1
            if j != self._segment[a]:
                self._close_step(a)
                if j == 0 or segments[j][2] * segments[j - 1][2] <= 0.0 or segments[j][0] > segments[j - 1][1]:
                    self._x_ref[a] = float(q4[i])     # a new sweep; within one the integral carries on
                self._segment[a] = j
                self._step_forces[a] = []
            start, end, v_ref = segments[j] if j >= 0 else (0, 0, 0.0)
            if j < 0 or age >= end:
                out.append(0.0)          # resting between the sweeps, or this axis is done
                continue
            self._x_ref[a] += v_ref * self.dt
            force = self.kv[a] * (v_ref - self._velocity(i)) + self.ki[a] * (self._x_ref[a] - float(q4[i]))
            if age >= (start + end) // 2:
                self._step_forces[a].append(force)
            out.append(force / self.gain[a])
        if all(age >= self.steps[a][-1][1] for a in AXES):
            for a in AXES:
                self._close_step(a)
            self._enter("rest after map")
        return out[0], out[1]

    def _close_step(self, a: str) -> None:
        j = self._segment.get(a, -1)
        if j >= 0 and self._step_forces[a]:
            v_ref = self.steps[a][j][2]
            sign = 1 if v_ref > 0 else -1
            self.map_forces[(a, sign)].append(sign * sum(self._step_forces[a]) / len(self._step_forces[a]))
        self._step_forces[a] = []

    # ---------------------------------------------------------------- breakaway

    def ramp_start_v(self, axis: str, sign: int) -> float:
        """The voltage a breakaway ramp starts from.

        Parameters
        ----------
        axis : str
            "x" or "y".
        sign : int
            +1 or -1: the ramp's direction.

        Returns
        -------
        float
            `ramp_start_fraction` of the lowest positive force the map measured in that direction,
            in V (the magnitude); 0 V without such a force or with a fraction of 0.
        """
        forces = [f for f in self.map_forces[(axis, sign)] if f > 0.0]
        if not forces or self.plan.ramp_start_fraction <= 0.0:
            return 0.0
        return self.plan.ramp_start_fraction * min(forces) / self.gain[axis]

    def _start_ramp(self, sign: int, q4) -> None:
        self._enter(f"breakaway {'+' if sign > 0 else '-'}")
        self._ramp = {a: {"sign": sign, "rest": float(q4[i]), "v": self.ramp_start_v(a, sign), "active": True}
                      for i, a in enumerate(AXES)}

    def _breakaway(self, q4) -> tuple[float, float]:
        out = []
        for i, a in enumerate(AXES):
            r = self._ramp[a]
            if r["active"]:
                moved = abs(float(q4[i]) - r["rest"]) >= (self.plan.breakaway_counts - 0.5) * self.count_m
                if moved:
                    r["active"] = False
                elif r["v"] >= self.plan.ramp_max_v:
                    r["active"] = False
                    self.failures.append(f"{a}{'+' if r['sign'] > 0 else '-'}: no breakaway up to "
                                         f"{self.plan.ramp_max_v:g} V")
                else:
                    r["v"] += self.plan.ramp_v_per_sample
            out.append(r["sign"] * r["v"] if r["active"] else 0.0)
        if not any(r["active"] for r in self._ramp.values()):
            self._enter(f"rest after {self.phase}")
        return out[0], out[1]


class JointSession:
    """Per angle: pump the hanging rod up with its cart, hold the carts while it decays, damp it.

    Parameters
    ----------
    params : RigParams
        The rig as known before identification (k1, k2, masses, servo gains).
    plan : JointPlan
    angles : sequence of str
        Which angles to test, in order ("theta" is driven by the X cart, "phi" by Y).
    """

    def __init__(self, params: RigParams, plan: JointPlan | None = None, angles=("theta", "phi")) -> None:
        self.params, self.plan = params, plan or JointPlan()
        self.dt = params.sample_time_s
        self.gain = {a: params.cart[a].servo_gain_n_per_v for a in AXES}
        w = self.plan.hold_bandwidth_rad_s
        self.kp = {a: params.k0(a) * w * w for a in AXES}
        self.kd = {a: params.k0(a) * 2.0 * 0.8 * w for a in AXES}
        self.todo = list(angles)
        self.k = 0
        self.phase = "settle"
        self.done = False
        self.failures: list[str] = []
        self._phase_start = 0
        self._home: tuple[float, float] | None = None
        self._hist: list[tuple[float, ...]] = []    # measured (x, y, theta, phi) of the last samples
        self._angle = ""
        self._amplitude_cache: dict[tuple[int, float], tuple[int, float]] = {}

    def _samples(self, seconds: float) -> int:
        return max(1, int(round(seconds / self.dt)))

    def _enter(self, phase: str) -> None:
        self.phase, self._phase_start = phase, self.k

    def _rate(self, j: int, n: int = 5) -> float:
        n = min(n, len(self._hist) - 1)
        return 0.0 if n <= 0 else (self._hist[-1][j] - self._hist[-1 - n][j]) / (n * self.dt)

    def _amplitude(self, j: int, seconds: float = 1.0) -> float:
        """Largest |angle| over the last `seconds` (1 s: more than half a period), refreshed every 10 samples."""
        key = (j, seconds)
        cached = self._amplitude_cache.get(key)
        if cached is None or self.k - cached[0] >= 10:
            window = self._hist[-self._samples(seconds):]
            cached = (self.k, max(abs(h[j]) for h in window))
            self._amplitude_cache[key] = cached
        return cached[1]

    def step(self, q4) -> tuple[float, float]:
        """One sample: the measured (x, y, theta, phi) in, the volts to hold out."""
        q = tuple(float(v) for v in q4)
        if self._home is None:
            self._home = (q[0], q[1])
        self._hist.append(q)
        if len(self._hist) > 1000:
            del self._hist[0]
        u = self._command(q)
        self.k += 1
        return u

    def _follow_rate(self, j: int, target_rad: float) -> float:
        """Cart offset in phase with the rod's rate, saturating at a quarter of the target's peak rate."""
        omega = math.sqrt(self.params.k1 * self.params.gravity_m_s2 / self.params.k2)
        gain = 4.0 * self.plan.pump_amplitude_m / (omega * target_rad)
        return max(-self.plan.pump_amplitude_m, min(self.plan.pump_amplitude_m, gain * self._rate(j, 20)))

    def _hold(self, q, offsets=(0.0, 0.0)) -> list[float]:
        assert self._home is not None, "step() sets the home position before it commands"
        out = []
        for i, a in enumerate(AXES):
            force = self.kp[a] * (self._home[i] + offsets[i] - q[i]) - self.kd[a] * self._rate(i)
            out.append(force / self.gain[a])
        return out

    def _command(self, q) -> tuple[float, float]:
        age = self.k - self._phase_start
        p = self.plan
        if self.phase == "settle" or self.phase.startswith("rest"):
            if age >= self._samples(p.rest_s):
                if self.todo:
                    self._angle = self.todo.pop(0)
                    self._enter(f"pump {self._angle}")
                else:
                    self._enter("done")
                    self.done = True
            u = self._hold(q)
            return u[0], u[1]
        j = 2 + ("theta", "phi").index(self._angle) if self._angle else 2
        i = j - 2
        offsets = [0.0, 0.0]
        target = math.radians(p.release_deg)
        if self.phase.startswith("pump"):
            # The cart follows the rod's rate (clipped): its acceleration opposes the rate, so it
            # feeds energy in at every instant; a short push starts the swing from rest.
            amplitude = self._amplitude(j)
            taper = min(1.0, max(0.25, 2.0 * (target - amplitude) / target))
            if age < self._samples(0.15):
                offsets[i] = p.pump_amplitude_m
            else:
                offsets[i] = self._follow_rate(j, target) * taper
            if amplitude >= target:
                self._enter(f"decay {self._angle}")
            elif age >= self._samples(p.max_pump_s):
                self.failures.append(f"{self._angle}: the pump did not reach {p.release_deg:g} deg")
                self._enter(f"decay {self._angle}")
        elif self.phase.startswith("decay"):
            if age >= self._samples(p.decay_s):
                self._enter(f"damp {self._angle}" if self.phase.startswith("decay low") else f"lower {self._angle}")
        elif self.phase.startswith("lower") or self.phase.startswith("damp"):
            amplitude = self._amplitude(j)
            offsets[i] = -self._follow_rate(j, max(amplitude, math.radians(2.0)))
            lowering = self.phase.startswith("lower")
            goal = math.radians(p.low_release_deg if lowering else p.damp_to_deg)
            if self._amplitude(j, 0.2) <= goal or age >= self._samples(p.max_damp_s):
                self._enter(f"decay low {self._angle}" if lowering else f"rest after {self._angle}")
        u = self._hold(q, offsets)
        return u[0], u[1]
