"""Balancing recordings from a second simulator of the rig, structurally different from ipcs_sim.plant.

It shares no integrator, friction or measurement code with the suite's plant (it reads only the
numbers of a `RigParams`):

* dynamics: the Euler-Lagrange equations of the X-Y cart with the universal-joint rod, written out
  here from T and V (docs/model.md's Lagrangian) and solved by a Cholesky factorisation per evaluation;
* integrator: classical RK4, ``SUBSTEPS`` steps per 2 ms sample, every zero-order-hold switch (the command,
  and its fractional input delay) on a substep boundary;
* cart friction: Karnopp stick/slip with the zero crossings of each cart's velocity *located* inside
  the RK4 step (bisection on the step length), a stuck cart held by a constraint (its row removed
  from the equations) until the force it needs exceeds the stiction of that direction;
* joint friction: Coulomb as ``tanh(rate / 1e-3 rad/s)`` plus viscous (no stiction, no sticking);
* the drive, its offset, dead zone and gain, the cable spring, cogging, backlash and the encoders
  (quantised by rounding, encoder offsets added) are all done here;
* balancers: a per-axis discrete LQR designed here from its own linearisation with its own
  alpha-beta estimator, or the suite's own HybridController fed by its StateEstimator;
* excitation: smoothed random steps of the cart setpoint (cosine blends between random points held
  1-3 s), not the suite's multisine.

`record(truth, nominal, seed, kind)` returns the model check's `Recording` (kind "lqr", "hybrid" or
"cart_only": the rod resting on its stops, the Figure 4 velocity loop of the suite driving the carts).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from ipcs_identification.model_check.data import Recording
from ipcs_model.params import RigParams

SUBSTEPS = 1                    # RK4 steps per 2 ms sample (a falling rod keeps its energy to 2e-10 over 1 s)
JOINT_TANH_RATE = 1e-3          # rad/s
EVENT_ITERATIONS = 30
MAX_EVENTS_PER_STEP = 20        # stick/slip switches located inside one substep before the rest is taken whole
BALANCING_S = 30.0
REFERENCE_M = 0.035


def _cholesky_solve(a: list[list[float]], b: list[float]) -> list[float]:
    """Solve a x = b for a symmetric positive definite `a` by its Cholesky factor (plain loops: the hot path).

    The sums run left to right from zero, so the result is the same to the last bit for every size.
    """
    n = len(b)
    if n == 4:
        return _cholesky_solve_4(a, b)
    low = [[0.0] * n for _ in range(n)]
    for i in range(n):
        row_i = low[i]
        for j in range(i + 1):
            row_j = low[j]
            acc = 0.0
            for k in range(j):
                acc += row_i[k] * row_j[k]
            s = a[i][j] - acc
            row_i[j] = math.sqrt(s) if i == j else s / row_j[j]
    z = [0.0] * n
    for i in range(n):
        row_i = low[i]
        acc = 0.0
        for k in range(i):
            acc += row_i[k] * z[k]
        z[i] = (b[i] - acc) / row_i[i]
    x = [0.0] * n
    for i in reversed(range(n)):
        acc = 0.0
        for k in range(i + 1, n):
            acc += low[k][i] * x[k]
        x[i] = (z[i] - acc) / low[i][i]
    return x


def _cholesky_solve_4(a: list[list[float]], b: list[float]) -> list[float]:
    """`_cholesky_solve` written out for 4 x 4 (both carts sliding), the same operations in the same order."""
    a0, a1, a2, a3 = a
    l00 = math.sqrt(a0[0])
    l10 = a1[0] / l00
    l11 = math.sqrt(a1[1] - l10 * l10)
    l20 = a2[0] / l00
    l21 = (a2[1] - l20 * l10) / l11
    l22 = math.sqrt(a2[2] - (l20 * l20 + l21 * l21))
    l30 = a3[0] / l00
    l31 = (a3[1] - l30 * l10) / l11
    l32 = (a3[2] - (l30 * l20 + l31 * l21)) / l22
    l33 = math.sqrt(a3[3] - (l30 * l30 + l31 * l31 + l32 * l32))
    z0 = b[0] / l00
    z1 = (b[1] - l10 * z0) / l11
    z2 = (b[2] - (l20 * z0 + l21 * z1)) / l22
    z3 = (b[3] - (l30 * z0 + l31 * z1 + l32 * z2)) / l33
    x3 = z3 / l33
    x2 = (z2 - l32 * x3) / l22
    x1 = (z1 - (l21 * x2 + l31 * x3)) / l11
    x0 = (z0 - (l10 * x1 + l20 * x2 + l30 * x3)) / l00
    return [x0, x1, x2, x3]


class SecondRig:
    """The rig: state [x, y, theta, phi, xd, yd, thetad, phid]; each cart sliding (+1 / -1) or stuck (0).

    Parameters
    ----------
    params : RigParams
        The true rig (its numbers only).
    rod_on_stops : bool
        The rod rests against both stops and moves with the carts (cart-only data).
    """

    def __init__(self, params: RigParams, rod_on_stops: bool = False) -> None:
        self.p = params
        self.k0 = (params.k0("x"), params.k0("y"))
        self.k1, self.k2, self.g = params.k1, params.k2, params.gravity_m_s2
        self.branches = [{1: params.cart[a].friction.positive, -1: params.cart[a].friction.negative} for a in "xy"]
        r = params.pendulum.joint_radius_m
        self.joint_viscous = [params.pendulum.joint_viscous_kg_per_s[a] * r * r for a in ("theta", "phi")]
        self.joint_coulomb = [params.pendulum.joint_coulomb_n[a] * r for a in ("theta", "phi")]
        imp = params.imperfections
        self.axis_imp = (imp.x, imp.y)
        self.gain = [params.cart[a].servo_gain_n_per_v * i.servo_gain_ratio for a, i in zip("xy", self.axis_imp)]
        self.delay_s = imp.input_delay_s
        self.encoder_offset = (imp.encoder_offset_rad.get("theta", 0.0), imp.encoder_offset_rad.get("phi", 0.0))
        self.rod_on_stops = rod_on_stops
        stop = math.radians(params.pendulum.stop_angle_deg)
        self.s = [0.0, 0.0, stop if rod_on_stops else 0.0, stop if rod_on_stops else 0.0, 0.0, 0.0, 0.0, 0.0]
        self.mode = [0, 0]
        self.drive_n = [0.0, 0.0]
        self.side = [0, 0]         # the side the drive last pushed, for backlash
        hw = params.hardware
        self.cart_step = hw.ball_screw_pitch_m / hw.cart_counts_per_rev
        self.angle_step = 2.0 * math.pi / hw.angle_counts_per_rev
        self.volt_step = hw.dac_range_v / (2 ** (hw.dac_bits - 1) - 1)
        self.code_max = 2 ** (hw.dac_bits - 1) - 1
        self.dt = params.sample_time_s
        self.previous_volts = (0.0, 0.0)

    # ------------------------------------------------------------------ forces

    def dac(self, volts: float) -> float:
        """The DAC's output for a commanded voltage (16-bit, rounded half away from zero, saturated)."""
        code = min(self.code_max, math.floor(abs(volts) / self.volt_step + 0.5))
        return math.copysign(code * self.volt_step, volts) if code else 0.0

    def drive_force(self, i: int, dac_volts: float) -> float:
        """The servo's force for a DAC voltage: offset, then the dead zone, then the gain."""
        imp = self.axis_imp[i]
        v = dac_volts + imp.dac_offset_v
        v = math.copysign(max(abs(v) - imp.dac_deadzone_v, 0.0), v)
        return self.gain[i] * v

    def _position_force(self, i: int, pos: float) -> float:
        imp = self.axis_imp[i]
        f = -imp.cable_spring_n_per_m * pos
        if imp.cogging_amplitude_n:
            f -= imp.cogging_amplitude_n * math.sin(2.0 * math.pi * pos / imp.cogging_period_m)
        return f

    def _sliding_friction(self, i: int, direction: int, v: float) -> float:
        b = self.branches[i][direction]
        speed = abs(v)
        return direction * (b.coulomb_n + (b.stiction_n - b.coulomb_n) * math.exp(-speed / b.stribeck_velocity_m_s)) \
            + b.viscous_n_s_per_m * v

    # ------------------------------------------------------------------ equations of motion

    def _terms(self, s: list[float]) -> tuple[list[list[float]], list[float]]:
        """M(q) and the right-hand side Q - h(q, qd) - dV/dq without the carts' friction."""
        _, _, th, ph, _, _, wt, wp = s
        ct, st, cp, sp = math.cos(th), math.sin(th), math.cos(ph), math.sin(ph)
        k1, k2 = self.k1, self.k2
        m = [[self.k0[0], 0.0, k1 * ct * cp, -k1 * st * sp],
             [0.0, self.k0[1], 0.0, k1 * cp],
             [k1 * ct * cp, 0.0, k2 * cp * cp, 0.0],
             [-k1 * st * sp, k1 * cp, 0.0, k2]]
        fx = self.drive_n[0] + self._position_force(0, s[0])
        fy = self.drive_n[1] + self._position_force(1, s[1])
        tau_t = self.joint_viscous[0] * wt + self.joint_coulomb[0] * math.tanh(wt / JOINT_TANH_RATE)
        tau_p = self.joint_viscous[1] * wp + self.joint_coulomb[1] * math.tanh(wp / JOINT_TANH_RATE)
        rhs = [fx + k1 * (st * cp * wt * wt + 2.0 * ct * sp * wt * wp + st * cp * wp * wp),
               fy + k1 * sp * wp * wp,
               -tau_t + 2.0 * k2 * sp * cp * wt * wp + k1 * self.g * st * cp,
               -tau_p - k2 * sp * cp * wt * wt + k1 * self.g * ct * sp]
        return m, rhs

    def _accelerations(self, s: list[float]) -> tuple[list[float], list[float]]:
        """qdd, and the friction each stuck cart needs to stay stuck (0 for a sliding cart)."""
        m, rhs = self._terms(s)
        for i in range(2):
            if self.mode[i]:
                rhs[i] -= self._sliding_friction(i, self.mode[i], s[4 + i])
        free = [j for j in range(4) if not (j < 2 and self.mode[j] == 0)]
        if self.rod_on_stops:      # the rod is carried rigidly: the stops take its rows
            free = [j for j in free if j < 2]
        sub = _cholesky_solve([[m[a][b] for b in free] for a in free], [rhs[a] for a in free])
        qdd = [0.0] * 4
        for j, value in zip(free, sub):
            qdd[j] = value
        needed = [0.0, 0.0]
        for i in range(2):
            if self.mode[i] == 0:
                needed[i] = rhs[i] - sum(m[i][j] * qdd[j] for j in range(4))
        return qdd, needed

    def _derivative(self, s: list[float]) -> list[float]:
        if self.mode[0] and self.mode[1] and not self.rod_on_stops:
            return self._sliding_derivative(s)
        qdd, _ = self._accelerations(s)
        return [s[4], s[5], s[6], s[7], *qdd]

    def _sliding_derivative(self, s: list[float]) -> list[float]:
        """`_derivative` with both carts sliding and the rod free (most substeps): `_terms`, the sliding
        friction and the 4 x 4 solve inlined, the same operations in the same order (bit-for-bit the same)."""
        x, y, th, ph, vx, vy, wt, wp = s
        ct, st, cp, sp = math.cos(th), math.sin(th), math.cos(ph), math.sin(ph)
        k1, k2, g = self.k1, self.k2, self.g
        m02, m03, m13 = k1 * ct * cp, -k1 * st * sp, k1 * cp
        m = [[self.k0[0], 0.0, m02, m03], [0.0, self.k0[1], 0.0, m13], [m02, 0.0, k2 * cp * cp, 0.0],
             [m03, m13, 0.0, k2]]
        imp_x, imp_y = self.axis_imp
        fx = -imp_x.cable_spring_n_per_m * x
        if imp_x.cogging_amplitude_n:
            fx -= imp_x.cogging_amplitude_n * math.sin(2.0 * math.pi * x / imp_x.cogging_period_m)
        fy = -imp_y.cable_spring_n_per_m * y
        if imp_y.cogging_amplitude_n:
            fy -= imp_y.cogging_amplitude_n * math.sin(2.0 * math.pi * y / imp_y.cogging_period_m)
        fx = self.drive_n[0] + fx
        fy = self.drive_n[1] + fy
        jv, jc = self.joint_viscous, self.joint_coulomb
        tau_t = jv[0] * wt + jc[0] * math.tanh(wt / JOINT_TANH_RATE)
        tau_p = jv[1] * wp + jc[1] * math.tanh(wp / JOINT_TANH_RATE)
        dx, dy = self.mode
        bx, by = self.branches[0][dx], self.branches[1][dy]
        rx = fx + k1 * (st * cp * wt * wt + 2.0 * ct * sp * wt * wp + st * cp * wp * wp)
        rx -= dx * (bx.coulomb_n + (bx.stiction_n - bx.coulomb_n) * math.exp(-abs(vx) / bx.stribeck_velocity_m_s)) \
            + bx.viscous_n_s_per_m * vx
        ry = fy + k1 * sp * wp * wp
        ry -= dy * (by.coulomb_n + (by.stiction_n - by.coulomb_n) * math.exp(-abs(vy) / by.stribeck_velocity_m_s)) \
            + by.viscous_n_s_per_m * vy
        rhs = [rx, ry, -tau_t + 2.0 * k2 * sp * cp * wt * wp + k1 * g * st * cp,
               -tau_p - k2 * sp * cp * wt * wt + k1 * g * ct * sp]
        return [vx, vy, wt, wp, *_cholesky_solve_4(m, rhs)]

    def _rk4(self, s: list[float], h: float) -> list[float]:
        k1 = self._derivative(s)
        k2 = self._derivative([a + 0.5 * h * b for a, b in zip(s, k1)])
        k3 = self._derivative([a + 0.5 * h * b for a, b in zip(s, k2)])
        k4 = self._derivative([a + h * b for a, b in zip(s, k3)])
        out = [a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(s, k1, k2, k3, k4)]
        for i in range(2):
            if self.mode[i] == 0:
                out[4 + i] = 0.0
        return out

    def _update_stuck(self) -> None:
        """A stuck cart breaks away when the friction it needs exceeds that direction's stiction."""
        if not any(m == 0 for m in self.mode):
            return
        _, needed = self._accelerations(self.s)
        for i in range(2):
            if self.mode[i] == 0 and needed[i] != 0.0:
                direction = 1 if needed[i] > 0 else -1
                if abs(needed[i]) > self.branches[i][direction].stiction_n:
                    self.mode[i] = direction

    def _advance(self, h: float) -> None:
        """RK4 over h, locating each sliding cart's velocity zero and deciding stick or slip there."""
        remaining, events = h, 0
        while remaining > 1e-12:
            events += 1
            self._update_stuck()
            trial = self._rk4(self.s, remaining)
            crossing = [i for i in range(2) if self.mode[i] and trial[4 + i] * self.mode[i] <= 0.0]
            if not crossing or events > MAX_EVENTS_PER_STEP:
                self.s, remaining = trial, 0.0
                continue
            lo, hi = 0.0, remaining
            for _ in range(EVENT_ITERATIONS):
                mid = 0.5 * (lo + hi)
                part = self._rk4(self.s, mid)
                if any(part[4 + i] * self.mode[i] <= 0.0 for i in crossing):
                    hi = mid
                else:
                    lo = mid
            self.s = self._rk4(self.s, hi)
            remaining -= hi
            for i in crossing:
                if self.s[4 + i] * self.mode[i] <= 0.0:
                    self.s[4 + i] = 0.0
                    self.mode[i] = 0          # stuck; _update_stuck decides whether it slips on

    # ------------------------------------------------------------------ the sample loop

    def _set_drive(self, volts: tuple[float, float]) -> None:
        for i in range(2):
            self.drive_n[i] = self.drive_force(i, volts[i])
            if self.drive_n[i]:
                self.side[i] = 1 if self.drive_n[i] > 0 else -1

    def _run(self, seconds: float) -> None:
        n = max(1, math.ceil(SUBSTEPS * seconds / self.dt - 1e-9))
        for _ in range(n):
            self._advance(seconds / n)

    def step(self, dac_volts: tuple[float, float]) -> None:
        """Hold the DAC voltages for one sample (acting `input_delay_s` late)."""
        whole, fraction = divmod(self.delay_s / self.dt, 1.0)
        if whole >= 1:
            raise ValueError("second plant: input delays of a sample or more are not simulated")
        if fraction > 1e-9:
            self._set_drive(self.previous_volts)
            self._run(fraction * self.dt)
            self._set_drive(dac_volts)
            self._run((1.0 - fraction) * self.dt)
        else:
            self._set_drive(dac_volts)
            self._run(self.dt)
        self.previous_volts = dac_volts

    def measure(self) -> tuple[float, float, float, float]:
        """The encoders: motor-side cart positions (half the backlash ahead on the driven side) and angles."""
        def rounded(value: float, step: float) -> float:
            return math.floor(value / step + 0.5) * step
        x = [self.s[i] + 0.5 * self.axis_imp[i].backlash_m * self.side[i] for i in range(2)]
        return (rounded(x[0], self.cart_step), rounded(x[1], self.cart_step),
                rounded(self.s[2] + self.encoder_offset[0], self.angle_step),
                rounded(self.s[3] + self.encoder_offset[1], self.angle_step))


# ---------------------------------------------------------------------------- balancers

class AxisLqr:
    """A discrete LQR per axis from this module's own linearisation, with an alpha-beta estimator.

    Parameters
    ----------
    params : RigParams
        The model the balancer is designed from.
    """

    def __init__(self, params: RigParams, q_diag=(2000.0, 2.0, 80.0, 2.0), r: float = 0.08) -> None:
        dt = params.sample_time_s
        self.gains = []
        self.params = params
        for axis in "xy":
            k0, k1, k2, g = params.k0(axis), params.k1, params.k2, params.gravity_m_s2
            # k0 xdd + k1 qdd = F ;  k1 xdd + k2 qdd = k1 g q   (upright, small angles)
            det = k0 * k2 - k1 * k1
            a = np.zeros((4, 4))
            a[0, 1] = a[2, 3] = 1.0
            a[1, 2], a[3, 2] = -k1 * k1 * g / det, k0 * k1 * g / det
            b = np.array([[0.0], [k2 / det], [0.0], [-k1 / det]])
            big = expm(np.block([[a, b], [np.zeros((1, 5))]]) * dt)
            ad, bd = big[:4, :4], big[:4, 4:]
            p = solve_discrete_are(ad, bd, np.diag(q_diag), np.array([[r]]))
            self.gains.append(np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)[0])
        self.dt = dt
        self.estimate: list[float] | None = None
        self.coulomb = [0.5 * (params.cart[a].friction.positive.coulomb_n + params.cart[a].friction.negative.coulomb_n)
                        for a in "xy"]

    def _estimate(self, q: tuple[float, float, float, float]) -> list[float]:
        alpha, beta = 0.5, 0.1
        if self.estimate is None:
            self.estimate = [*q, 0.0, 0.0, 0.0, 0.0]
            return self.estimate
        e = self.estimate
        for j in range(4):
            predicted = e[j] + self.dt * e[4 + j]
            error = q[j] - predicted
            e[j] = predicted + alpha * error
            e[4 + j] += beta * error / self.dt
        return e

    def forces(self, q: tuple[float, float, float, float], setpoint: tuple[float, float]) -> list[float]:
        """Forces (Fx, Fy), in N, for the measured positions and the cart setpoint."""
        e = self._estimate(q)
        out = []
        for i in range(2):
            error = np.array([e[i] - setpoint[i], e[4 + i], e[2 + i], e[6 + i]])
            v = e[4 + i]
            # half the nominal Coulomb level, faded in above 2 mm/s, keeps the carts from sticking for long
            out.append(-float(self.gains[i] @ error) + 0.5 * self.coulomb[i] * math.tanh(v / 0.002))
        return out


class SuiteHybrid:
    """The suite's own HybridController fed by its StateEstimator (counts from this plant's encoders).

    Parameters
    ----------
    params : RigParams
        The model the controller is designed from.
    """

    def __init__(self, params: RigParams) -> None:
        from ipcs_control.hybrid_controller import HybridController
        from ipcs_model.estimation import StateEstimator

        self.params = params
        self.controller = HybridController(params)
        self.estimator = StateEstimator(params)
        hw = params.hardware
        cart, angle = hw.ball_screw_pitch_m / hw.cart_counts_per_rev, 2.0 * math.pi / hw.angle_counts_per_rev
        self.steps = (cart, cart, angle, angle)
        self.started = False
        self.t = 0.0

    def forces(self, q: tuple[float, float, float, float], setpoint: tuple[float, float]) -> list[float]:
        """Forces (Fx, Fy), in N."""
        counts = tuple(round(v / step) for v, step in zip(q, self.steps))
        if not self.started:
            self.estimator.reset(counts)
            self.started = True
        state = self.estimator.update(counts)
        out = self.controller.step(self.t, state, setpoint)
        self.t += self.params.sample_time_s
        return [float(f) for f in out]


def smoothed_steps(seconds: float, seed: int, amplitude_m: float = REFERENCE_M):
    """A cart setpoint per sample: random points held 1-3 s, joined by 0.6 s cosine blends.

    Parameters
    ----------
    seconds : float
        Length, in s.
    seed : int
        Random seed.
    amplitude_m : float
        Largest setpoint, in m.

    Returns
    -------
    numpy.ndarray
        (n, 2) setpoints at 500 Hz, in m.
    """
    rng = np.random.default_rng(seed)
    dt = 0.002
    t = np.arange(0.0, seconds, dt)
    out = np.zeros((len(t), 2))
    for i in range(2):
        times, points = [0.0], [0.0]
        while times[-1] < seconds:
            times.append(times[-1] + rng.uniform(1.0, 3.0))
            points.append(rng.uniform(-amplitude_m, amplitude_m))
        k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
        since = t - np.asarray(times)[k]
        blend = 0.5 - 0.5 * np.cos(np.pi * np.clip(since / 0.6, 0.0, 1.0))
        start = np.asarray(points)[k]
        end = np.asarray(points)[k + 1]
        out[:, i] = start + (end - start) * blend
    return out


def record(truth: RigParams, nominal: RigParams, seed: int, kind: str = "lqr",
           seconds: float = BALANCING_S) -> Recording:
    """One recording of the second plant as the model check reads it.

    Parameters
    ----------
    truth : RigParams
        The plant (with any planted effect).
    nominal : RigParams
        What the balancer is designed from.
    seed : int
        Seed of the excitation and of the small initial angles.
    kind : str
        "lqr" (this module's balancer), "hybrid" (the suite's HybridController) or "cart_only"
        (the rod on its stops, the suite's Figure 4 velocity loop).
    seconds : float
        Length of a balancing recording, in s.

    Returns
    -------
    Recording
        Positions as the encoders read them (SI) and the DAC volts held over each sample.
    """
    rig = SecondRig(truth, rod_on_stops=kind == "cart_only")
    if kind == "cart_only":
        from ipcs_identification.model_check.simulated_recordings import VelocityLoop, speed_schedule
        schedule, seconds = speed_schedule(seed + 17)
        loop = VelocityLoop(nominal, schedule)
        estimator = AxisLqr(nominal)
    else:
        rng = np.random.default_rng(seed + 5)
        rig.s[2], rig.s[3] = (float(v) for v in rng.uniform(-0.008, 0.008, 2))
        balancer = SuiteHybrid(nominal) if kind == "hybrid" else AxisLqr(nominal)
        reference = smoothed_steps(seconds, seed)
    n = int(round(seconds / truth.sample_time_s))
    gains = [nominal.cart[a].servo_gain_n_per_v for a in "xy"]
    rows = np.zeros((n, 4))
    volts = np.zeros((n, 2))
    for k in range(n):
        q = rig.measure()
        if kind == "cart_only":
            e = estimator._estimate(q)
            forces = loop.step(k * truth.sample_time_s, e, (0.0, 0.0))
        else:
            forces = balancer.forces(q, tuple(reference[k]))
        u = (rig.dac(forces[0] / gains[0]), rig.dac(forces[1] / gains[1]))
        rows[k], volts[k] = q, u
        rig.step(u)
    t = np.arange(n) * truth.sample_time_s
    cart_only = kind == "cart_only"
    return Recording(t=t, x=rows[:, 0], y=rows[:, 1], theta=None if cart_only else rows[:, 2],
                     phi=None if cart_only else rows[:, 3], u_x=volts[:, 0], u_y=volts[:, 1],
                     source=f"second plant {kind} seed {seed}")
