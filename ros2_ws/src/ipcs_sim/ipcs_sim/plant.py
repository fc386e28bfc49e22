"""The simulated rig: DAC codes in, encoder counts out, one 500 Hz sample per `step`.

Between samples the DAC output is held (zero-order hold) and the model of ipcs_model.dynamics is
integrated with classical RK4 on `substeps` equal steps.  Dry friction is not smoothed: each
coordinate with dry friction (the two carts, the two joint axes) is either *held* (stuck: rate 0,
the friction force is whatever holding takes, as long as it stays within the breakaway level) or
*sliding* in a known direction (the friction follows eq. (7) / eq. (8) for that direction).
Sliding -> held happens where the rate reaches zero, located inside the step; held -> sliding
when the holding force would exceed the breakaway level.  The rod's mechanical stops are
one-sided holds reached through an impact (restitution `stop_restitution`, default 0: the rod
lands and stays).  The table's ends are stiff spring-dampers.  docs/model.md has the reasons and
the step-halving numbers.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from ipcs_model.actuator import code_to_volts, dac_code_limits, driver_input_volts
from ipcs_model.dynamics import (
    LumpedMasses,
    free_accelerations,
    head_jacobian,
    held_accelerations,
    inclined_gravity,
    mass_matrix_of,
)
from ipcs_model.friction import joint_coulomb_torque, joint_viscous_coefficient
from ipcs_model.params import AXES, RigParams
from ipcs_model.sensors import quantise, resolutions

DEFAULT_SUBSTEPS = 1
# Table end stops: a stiff rubber-like bumper (k in N/m, damping ratio on the axis's whole mass).
EDGE_STIFFNESS_N_PER_M = 5.0e4
EDGE_DAMPING_RATIO = 0.7
# Below this impact speed a partially elastic stop catches the rod instead of bouncing it (no Zeno chatter).
STOP_CATCH_RATE_RAD_S = 0.02
_MAX_PIECES_PER_SUBSTEP = 40
_MAX_STRIBECK_REFINEMENT = 16
_INF = math.inf
_HALF_INT32 = 1 << 31


class RigPlant:
    """The rig as the I/O card sees it.  State order [x, y, theta, phi, x_dot, y_dot, theta_dot, phi_dot]."""

    def __init__(self, params: RigParams, seed: int = 0, substeps: int = DEFAULT_SUBSTEPS,
                 stop_restitution: float = 0.0, encoder_noise_counts: float = 0.0) -> None:
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"plant: substeps must be an integer >= 1, got {substeps!r}")
        if not 0.0 <= stop_restitution < 1.0:
            raise ValueError(f"plant: stop_restitution must be in [0, 1), got {stop_restitution}")
        if not (math.isfinite(encoder_noise_counts) and encoder_noise_counts >= 0.0):
            raise ValueError(f"plant: encoder_noise_counts must be finite and >= 0, got {encoder_noise_counts}")
        self.params = params
        self.substeps = substeps
        self.stop_restitution = float(stop_restitution)
        self.encoder_noise_counts = float(encoder_noise_counts)
        self._rng = np.random.default_rng(seed)
        self._masses = LumpedMasses.of(params)
        self._dt = params.sample_time_s
        self._code_limits = dac_code_limits(params)
        self._stop = math.radians(params.pendulum.stop_angle_deg)
        self._half_travel = 0.5 * params.hardware.table_travel_m
        self._resolution = resolutions(params)
        self._volts_per_code = params.hardware.dac_range_v / self._code_limits[1]
        imp = params.imperfections
        self._axis_imp = tuple(getattr(imp, a) for a in AXES)
        self._half_backlash = tuple(0.5 * i.backlash_m for i in self._axis_imp)
        self._drive_gain = tuple(params.cart[a].servo_gain_n_per_v * getattr(imp, a).servo_gain_ratio for a in AXES)
        # Tustin constants per axis and direction: (Tc, Ts, vs, Td).
        self._tustin = tuple({+1: self._branch(params.cart[a].friction.positive),
                              -1: self._branch(params.cart[a].friction.negative)} for a in AXES)
        self._joint_viscous = tuple(joint_viscous_coefficient(params, a) for a in ("theta", "phi"))
        self._joint_coulomb = tuple(joint_coulomb_torque(params, a) for a in ("theta", "phi"))
        self._dry = [any(self._tustin[i][d][1] > 0.0 for d in (1, -1)) for i in range(2)] + \
                    [c > 0.0 for c in self._joint_coulomb]
        self._edge_damping = tuple(2.0 * EDGE_DAMPING_RATIO * math.sqrt(EDGE_STIFFNESS_N_PER_M * params.k0(a))
                                   for a in AXES)
        self._springs = any(i.cable_spring_n_per_m > 0 or i.cogging_amplitude_n > 0 for i in self._axis_imp)
        delay_samples = imp.input_delay_s / self._dt
        self._delay_whole = int(math.floor(delay_samples + 1e-9))
        self._delay_fraction = max(0.0, delay_samples - self._delay_whole)
        if self._delay_fraction < 1e-9:
            self._delay_fraction = 0.0
        self._encoder_offset = (0.0, 0.0, imp.encoder_offset_rad["theta"], imp.encoder_offset_rad["phi"])
        self._gravity = inclined_gravity(params.gravity_m_s2)
        self._build_mode_tables()
        self.reset()

    @staticmethod
    def _branch(b) -> tuple[float, float, float, float]:
        return (b.coulomb_n, b.stiction_n, b.stribeck_velocity_m_s, b.viscous_n_s_per_m)

    # ------------------------------------------------------------------ public API

    def reset(self, state8: Sequence[float] | None = None) -> tuple[int, ...]:
        """Start at `state8` (default: at rest, upright, centred) at t = 0; returns the counts there."""
        s = [0.0] * 8 if state8 is None else [float(v) for v in np.asarray(state8, dtype=float).reshape(-1)]
        if len(s) != 8 or not all(math.isfinite(v) for v in s):
            raise ValueError(f"plant: reset needs 8 finite values [x, y, theta, phi, rates], got {state8!r}")
        for i, name in ((0, "x"), (1, "y")):
            if abs(s[i]) > self._half_travel:
                raise ValueError(f"plant: initial {name} = {s[i]} m is off the table (+-{self._half_travel} m)")
        self._at_stop = [0, 0, 0, 0]
        for i, name in ((2, "theta"), (3, "phi")):
            excess = abs(s[i]) - self._stop
            if excess > 1e-9:
                raise ValueError(f"plant: initial {name} = {math.degrees(s[i]):.3f} deg is beyond the "
                                 f"{self.params.pendulum.stop_angle_deg} deg mechanical stop")
            if excess > -1e-12:
                s[i] = math.copysign(self._stop, s[i])
                if s[i] * s[i + 4] > 0.0:
                    raise ValueError(f"plant: initial {name} rate points into the mechanical stop")
                if s[i + 4] == 0.0:  # resting on the stop (a rate away from it just leaves)
                    self._at_stop[i] = 1 if s[i] > 0 else -1
        self._s: list[float] | tuple[float, ...] = s
        self._held = [False] * 4
        self._sign = [1, 1, 1, 1]
        for i in range(4):
            rate = s[i + 4]
            if rate == 0.0 and (self._dry[i] or self._at_stop[i]):
                self._held[i] = True
            elif rate < 0.0:
                self._sign[i] = -1
        self._step_count = 0
        self._sub_time = 0.0
        self._delay_line = deque([(0.0, 0.0)] * (self._delay_whole + 2), maxlen=self._delay_whole + 2)
        self._drive = [0.0, 0.0]
        self._backlash_side = [0, 0]
        self._disturbance = [0.0, 0.0]
        self._disturbance_until = _INF
        self.last_volts = (0.0, 0.0)
        self._update_applied()
        self._refresh_modes()
        self._counts = self._measure()
        return self._counts

    @property
    def state(self) -> np.ndarray:
        """The true state [x, y, theta, phi, rates] (a copy)."""
        return np.array(self._s)

    @property
    def time(self) -> float:
        return self._step_count * self._dt

    @property
    def counts(self) -> tuple[int, ...]:
        """The encoder counts read at the latest sample."""
        return self._counts

    @property
    def held(self) -> tuple[bool, ...]:
        """Which coordinates are stuck (stiction, joint friction or resting on a stop) right now."""
        return tuple(self._held)

    @property
    def gravity_xyz(self) -> tuple[float, float, float]:
        return self._gravity

    def set_inclination(self, incline_x_rad: float = 0.0, incline_y_rad: float = 0.0) -> None:
        """Tilt the table: incline_x_rad > 0 raises the +x end (the paper's slot test uses 10 deg on X)."""
        self._gravity = inclined_gravity(self.params.gravity_m_s2, incline_x_rad, incline_y_rad)
        self._at_rest = False

    def set_cart_force(self, force_xy: Sequence[float], duration_s: float | None = None) -> None:
        """An external force on the carts (N), from now on, or for `duration_s` seconds."""
        f = [float(v) for v in force_xy]
        if len(f) != 2 or not all(math.isfinite(v) for v in f):
            raise ValueError(f"plant: cart force must be 2 finite numbers, got {force_xy!r}")
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise ValueError(f"plant: force duration must be finite and >= 0, got {duration_s}")
        self._disturbance = f
        self._disturbance_until = _INF if duration_s is None else self.time + self._sub_time + duration_s
        self._update_applied()

    def apply_head_impulse(self, impulse: Sequence[float]) -> None:
        """A blow on the pendulum head (N s), as (ix, iy) or (ix, iy, iz), e.g. the paper's 9 V battery."""
        imp = [float(v) for v in impulse]
        if len(imp) == 2:
            imp.append(0.0)
        if len(imp) != 3 or not all(math.isfinite(v) for v in imp):
            raise ValueError(f"plant: head impulse must be 2 or 3 finite numbers (N s), got {impulse!r}")
        s = self._s
        generalised = head_jacobian(self.params, s[:4]).T @ np.array(imp)
        jump = np.linalg.solve(mass_matrix_of(self._masses, s[2], s[3]), generalised)
        self._apply_rate_jump(list(jump))
        for i in (2, 3):
            s = self._s
            if self._at_stop[i]:
                if s[i + 4] * self._at_stop[i] > 0.0:
                    self._impact(i)
                elif s[i + 4] != 0.0:
                    self._at_stop[i] = 0

    def step(self, dac_codes: Sequence[int]) -> tuple[int, ...]:
        """Hold `dac_codes` (X, Y) for one sample; return the encoder counts (x, y, theta, phi) at its end."""
        try:
            code_x, code_y = dac_codes
        except (TypeError, ValueError):
            raise ValueError(f"plant: expected 2 DAC codes (X, Y), got {dac_codes!r}") from None
        lo, hi = self._code_limits
        if not (type(code_x) is int and type(code_y) is int and lo <= code_x <= hi and lo <= code_y <= hi):
            # Slow path: numpy integers are fine, anything else gets code_to_volts's message.
            volts = (code_to_volts(self.params, int(code_x) if isinstance(code_x, np.integer) else code_x),
                     code_to_volts(self.params, int(code_y) if isinstance(code_y, np.integer) else code_y))
        else:
            volts = (code_x * self._volts_per_code, code_y * self._volts_per_code)
        self.last_volts = volts
        line = self._delay_line
        line.append(volts)
        n = self._delay_whole
        current = line[-1 - n]
        if self._delay_fraction == 0.0:
            self._set_drive(current)
            self._run(self._dt, self.substeps)
        else:
            previous = line[-2 - n]
            first = self._delay_fraction * self._dt
            self._set_drive(previous)
            self._run(first, max(1, math.ceil(self.substeps * self._delay_fraction)))
            self._set_drive(current)
            self._run(self._dt - first, max(1, math.ceil(self.substeps * (1.0 - self._delay_fraction))))
        self._step_count += 1
        self._sub_time = 0.0
        self._counts = self._measure()
        return self._counts

    # ------------------------------------------------------------------ inputs and measurement

    def _set_drive(self, volts: tuple[float, float]) -> None:
        for i in range(2):
            force = self._drive_gain[i] * driver_input_volts(self._axis_imp[i], volts[i])
            self._drive[i] = force
            if force > 0.0:
                self._backlash_side[i] = 1
            elif force < 0.0:
                self._backlash_side[i] = -1
        self._update_applied()

    def _update_applied(self) -> None:
        applied = (self._drive[0] + self._disturbance[0], self._drive[1] + self._disturbance[1])
        if applied != getattr(self, "_applied", None):
            self._applied = applied
            self._at_rest = False

    def _measure(self) -> tuple[int, ...]:
        s = self._s
        off = self._encoder_offset
        # The encoder sits on the motor, which leads the cart by half the backlash in the drive's direction.
        values = (s[0] + self._half_backlash[0] * self._backlash_side[0],
                  s[1] + self._half_backlash[1] * self._backlash_side[1], s[2] + off[2], s[3] + off[3])
        counts = []
        for v, per_count in zip(values, self._resolution):
            n = v / per_count
            n = int(n + 0.5) if n >= 0.0 else -int(0.5 - n)  # nearest, half away from zero (as sensors.quantise)
            counts.append(n if -_HALF_INT32 <= n < _HALF_INT32 else quantise(v, per_count))
        if self.encoder_noise_counts > 0.0:
            noise = self._rng.normal(0.0, self.encoder_noise_counts, 4)
            counts = [c + int(round(e)) for c, e in zip(counts, noise)]
        return tuple(counts)

    # ------------------------------------------------------------------ forces

    def _build_mode_tables(self) -> None:
        """Per-stage constants of each coordinate for each (held, direction) mode.

        Cart axis: Q = F + c0 - td v - c1 exp(-max(s v, 0) / vs) (+ springs, bumpers), as
        (c0, c1, 1/vs, td, s, has dry friction); joint: Q = c - cv rate, as (c, cv).
        """
        self._cart_modes = []
        for i in range(2):
            table = {(True, 1): (0.0, 0.0, 0.0, 0.0, 1.0, False), (True, -1): (0.0, 0.0, 0.0, 0.0, 1.0, False)}
            for s in (1, -1):
                tc, ts, vs, td = self._tustin[i][s]
                table[(False, s)] = ((-s * tc, s * (ts - tc), 1.0 / vs, td, float(s), True) if self._dry[i]
                                     else (0.0, 0.0, 0.0, td, 1.0, False))
            self._cart_modes.append(table)
        self._joint_modes = []
        for j in range(2):
            c, cv = self._joint_coulomb[j], self._joint_viscous[j]
            self._joint_modes.append({(True, 1): (0.0, 0.0), (True, -1): (0.0, 0.0),
                                      (False, 1): (-c, cv), (False, -1): (c, cv)})

    def _refresh_modes(self) -> None:
        held, sign = self._held, self._sign
        self._mode = (self._cart_modes[0][(held[0], sign[0])] + self._cart_modes[1][(held[1], sign[1])]
                      + self._joint_modes[0][(held[2], sign[2])] + self._joint_modes[1][(held[3], sign[3])])
        self._any_held = held[0] or held[1] or held[2] or held[3]
        self._at_rest = False

    def _cart_extra(self, i: int, pos: float, vel: float) -> float:
        """Cable spring, cogging and the table's bumpers on cart axis i."""
        force = 0.0
        if self._springs:
            imp = self._axis_imp[i]
            force -= imp.cable_spring_n_per_m * pos
            if imp.cogging_amplitude_n:
                force -= imp.cogging_amplitude_n * math.sin(2.0 * math.pi * pos / imp.cogging_period_m)
        half = self._half_travel
        if pos > half:  # the bumper pushes, never pulls
            force += min(0.0, -EDGE_STIFFNESS_N_PER_M * (pos - half) - self._edge_damping[i] * vel)
        elif pos < -half:
            force += max(0.0, -EDGE_STIFFNESS_N_PER_M * (pos + half) - self._edge_damping[i] * vel)
        return force

    def _generalised_forces(self, s: Sequence[float]) -> tuple[float, float, float, float]:
        """Applied generalised forces for the current held/sliding modes (no holding forces)."""
        x0, x1, xiv, xtd, xs, xdry, y0, y1, yiv, ytd, ys, ydry, tc, tv, pc, pv = self._mode
        fx, fy = self._applied
        vx, vy = s[4], s[5]
        qx = fx + x0 - xtd * vx
        if xdry:
            speed = xs * vx
            qx -= x1 * (math.exp(-speed * xiv) if speed > 0.0 else 1.0)
        qy = fy + y0 - ytd * vy
        if ydry:
            speed = ys * vy
            qy -= y1 * (math.exp(-speed * yiv) if speed > 0.0 else 1.0)
        x, y, half = s[0], s[1], self._half_travel
        if self._springs or x > half or x < -half:
            qx += self._cart_extra(0, x, vx)
        if self._springs or y > half or y < -half:
            qy += self._cart_extra(1, y, vy)
        return qx, qy, tc - tv * s[6], pc - pv * s[7]

    def _hold_bounds(self, i: int) -> tuple[float, float]:
        """The range of holding force the coordinate's friction (and stop) can supply."""
        if i < 2:
            return -self._tustin[i][1][1], self._tustin[i][-1][1]
        c = self._joint_coulomb[i - 2]
        stop = self._at_stop[i]
        return (-_INF if stop > 0 else -c), (_INF if stop < 0 else c)

    def _accelerations(self, s: Sequence[float], settle: bool = False) -> Sequence[float]:
        if not self._any_held:
            qx, qy, qt, qp = self._generalised_forces(s)
            return free_accelerations(self._masses, s, qx, qy, qt, qp, self._gravity)
        held = self._held
        while True:
            qx, qy, qt, qp = self._generalised_forces(s)
            qdd, lam = held_accelerations(self._masses, s, qx, qy, qt, qp, self._gravity, held)
            if not settle:
                return qdd
            worst, worst_excess, worst_sign = -1, 0.0, 0
            for i in range(4):
                if held[i]:
                    lo, hi = self._hold_bounds(i)
                    if lam[i] < lo and lo - lam[i] > worst_excess:
                        worst, worst_excess, worst_sign = i, lo - lam[i], 1
                    elif lam[i] > hi and lam[i] - hi > worst_excess:
                        worst, worst_excess, worst_sign = i, lam[i] - hi, -1
            if worst < 0:
                return qdd
            held[worst] = False
            self._sign[worst] = worst_sign
            if self._at_stop[worst] and worst_sign != self._at_stop[worst]:
                self._at_stop[worst] = 0
            self._refresh_modes()
            if not self._any_held:
                return self._accelerations(s)

    # ------------------------------------------------------------------ integration

    def _rk4(self, s0: Sequence[float], a1: Sequence[float], h: float) -> tuple[float, ...]:
        acc = self._accelerations
        hh = 0.5 * h
        x, y, t, p, vx, vy, vt, vp = s0
        v2x, v2y, v2t, v2p = vx + hh * a1[0], vy + hh * a1[1], vt + hh * a1[2], vp + hh * a1[3]
        a2 = acc((x + hh * vx, y + hh * vy, t + hh * vt, p + hh * vp, v2x, v2y, v2t, v2p))
        v3x, v3y, v3t, v3p = vx + hh * a2[0], vy + hh * a2[1], vt + hh * a2[2], vp + hh * a2[3]
        a3 = acc((x + hh * v2x, y + hh * v2y, t + hh * v2t, p + hh * v2p, v3x, v3y, v3t, v3p))
        v4x, v4y, v4t, v4p = vx + h * a3[0], vy + h * a3[1], vt + h * a3[2], vp + h * a3[3]
        a4 = acc((x + h * v3x, y + h * v3y, t + h * v3t, p + h * v3p, v4x, v4y, v4t, v4p))
        h6 = h / 6.0
        return (x + h6 * (vx + 2.0 * (v2x + v3x) + v4x), y + h6 * (vy + 2.0 * (v2y + v3y) + v4y),
                t + h6 * (vt + 2.0 * (v2t + v3t) + v4t), p + h6 * (vp + 2.0 * (v2p + v3p) + v4p),
                vx + h6 * (a1[0] + 2.0 * (a2[0] + a3[0]) + a4[0]), vy + h6 * (a1[1] + 2.0 * (a2[1] + a3[1]) + a4[1]),
                vt + h6 * (a1[2] + 2.0 * (a2[2] + a3[2]) + a4[2]), vp + h6 * (a1[3] + 2.0 * (a2[3] + a3[3]) + a4[3]))

    def _run(self, duration: float, substeps: int) -> None:
        h = duration / substeps
        for _ in range(substeps):
            self._advance(h)
            self._sub_time += h

    def _advance(self, h: float) -> None:
        """One RK4 substep of length h, cut at the events inside it (stick, stop), each located in time,
        and refined where a sliding cart is still inside its Stribeck region (see _stribeck_limit)."""
        remaining = h
        cut = False
        for _ in range(_MAX_PIECES_PER_SUBSTEP):
            if self._disturbance_until <= self.time + self._sub_time + (h - remaining) + 1e-12:
                self._disturbance, self._disturbance_until = [0.0, 0.0], _INF
                self._update_applied()
            if cut:
                self._events_at_start()
            if self._at_rest:
                return
            s0 = self._s
            a1 = self._accelerations(s0, settle=True)
            if self._held[0] and self._held[1] and self._held[2] and self._held[3]:
                self._at_rest = True  # until an input or mode changes (_refresh_modes)
                return
            piece = min(remaining, max(self._stribeck_limit(s0, a1), h / _MAX_STRIBECK_REFINEMENT))
            s1 = self._rk4(s0, a1, piece)
            event = self._first_event(s0, a1, s1, piece)
            if event is None:
                self._s = s1
                remaining -= piece
                cut = False
            else:
                fraction, kind, i = event
                part = piece * fraction
                self._s = self._rk4(s0, a1, part) if fraction < 1.0 else s1
                self._apply_event(kind, i)
                remaining -= part
                cut = True
            if remaining <= 1e-15:
                return
        self._s = self._rk4(self._s, self._accelerations(self._s, settle=True), remaining)

    def _stribeck_limit(self, s: Sequence[float], a: Sequence[float]) -> float:
        """The step that keeps a sliding cart's velocity change below vs/4 while its speed is within 5 vs:
        there the friction falls by (Ts - Tc) over a few vs, faster than one 2 ms step resolves."""
        limit = _INF
        for i in (0, 1):
            if self._held[i] or not self._dry[i]:
                continue
            vs = self._tustin[i][self._sign[i]][2]
            if s[i + 4] * self._sign[i] < 5.0 * vs and a[i] != 0.0:
                limit = min(limit, 0.25 * vs / abs(a[i]))
        return limit

    def _events_at_start(self) -> None:
        """After a cut: catch a coordinate left just past its event (a rate of the wrong sign, an angle past a stop)."""
        s = self._s
        for i in range(4):
            if self._held[i]:
                continue
            if i >= 2 and not self._at_stop[i] and abs(s[i]) > self._stop:
                self._apply_event("stop", i)
            elif self._dry[i] and s[i + 4] * self._sign[i] < 0.0:
                self._apply_event("stick", i)

    def _first_event(self, s0, a1, s1, h):
        """(fraction of h, kind, coordinate) of the earliest event in the step s0 -> s1, or None."""
        best = None
        held, sign, dry, stop = self._held, self._sign, self._dry, self._stop
        for i in range(4):
            if held[i]:
                continue
            r1 = s1[i + 4]
            if dry[i] and r1 * sign[i] < 0.0:
                f = _first_root(s0[i + 4], a1[i] * h, r1)
                if best is None or f < best[0]:
                    best = (f, "stick", i)
            if i >= 2 and (s1[i] > stop or s1[i] < -stop) and not self._at_stop[i]:
                target = math.copysign(stop, s1[i])
                f = _first_root(s0[i] - target, s0[i + 4] * h, s1[i] - target)
                if best is None or f < best[0]:
                    best = (f, "stop", i)
        return best

    def _apply_event(self, kind: str, i: int) -> None:
        s = self._mutable_state()
        if kind == "stick":
            s[i + 4] = 0.0
            self._held[i] = True
        else:
            s[i] = math.copysign(self._stop, s[i])
            self._at_stop[i] = 1 if s[i] > 0 else -1
            if s[i + 4] * self._at_stop[i] > 0.0:
                self._impact(i)
            elif s[i + 4] == 0.0:
                self._held[i] = True
            else:
                self._at_stop[i] = 0
        self._refresh_modes()

    def _impact(self, i: int) -> None:
        """The rod hits its stop on angle i: an impulse on angle i only, shared with every coordinate
        that is not itself resting on a stop (dry friction transmits no impulse)."""
        s = self._mutable_state()
        rate = s[i + 4]
        restitution = self.stop_restitution if abs(rate) > STOP_CATCH_RATE_RAD_S else 0.0
        moving = [j for j in range(4) if j == i or not (self._at_stop[j] and self._held[j])]
        m = mass_matrix_of(self._masses, s[2], s[3])[np.ix_(moving, moving)]
        unit = np.zeros(len(moving))
        unit[moving.index(i)] = 1.0
        response = np.linalg.solve(m, unit)
        impulse = -(1.0 + restitution) * rate / response[moving.index(i)]
        jump = [0.0] * 4
        for k, j in enumerate(moving):
            jump[j] = response[k] * impulse
        jump[i] = 0.0
        self._apply_rate_jump(jump)
        if restitution == 0.0:
            s[i + 4] = 0.0
            self._held[i] = True
        else:
            s[i + 4] = -restitution * rate
            self._held[i] = False
            self._sign[i] = -self._at_stop[i]
            self._at_stop[i] = 0
        self._refresh_modes()

    def _mutable_state(self) -> list[float]:
        if type(self._s) is not list:
            self._s = list(self._s)
        return self._s

    def _apply_rate_jump(self, jump: Sequence[float]) -> None:
        s = self._mutable_state()
        for j in range(4):
            if jump[j] == 0.0:
                continue
            s[j + 4] += float(jump[j])
            if s[j + 4] != 0.0:
                self._held[j] = False
                self._sign[j] = 1 if s[j + 4] > 0.0 else -1
        self._refresh_modes()


def _first_root(f0: float, d0: float, f1: float) -> float:
    """First zero in (0, 1] of the quadratic through f(0) = f0 with slope d0 and f(1) = f1 (f0, f1 of opposite
    sign or f0 = 0); falls back to the chord."""
    c = f1 - f0 - d0
    if abs(c) > 1e-14 * (abs(f0) + abs(d0) + abs(f1)):
        disc = d0 * d0 - 4.0 * c * f0
        if disc >= 0.0:
            sq = math.sqrt(disc)
            roots = [r for r in ((-d0 - sq) / (2.0 * c), (-d0 + sq) / (2.0 * c)) if 1e-12 < r <= 1.0]
            if roots:
                return min(roots)
    if f0 == f1:
        return 1.0
    chord = f0 / (f0 - f1)
    return min(1.0, max(1e-12, chord))
