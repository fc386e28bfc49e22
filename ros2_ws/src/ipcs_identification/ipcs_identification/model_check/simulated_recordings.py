"""Recordings that excite the rig enough for a model check, made with the lockstep simulator.

* `balancing_scenario`: the pendulum balanced while the cart setpoint follows a multisine
  (several incommensurate sines per axis, a few centimetres), so every term of the model moves.
* `friction_experiment`: the paper's Figure 4, a velocity loop on each cart with the pendulum
  resting on its stops, stepping through speeds in both directions (cart-only data).
* `plant_effect`: a rig with one hidden effect of a random, realistic size, for the tests.

`recording_from_sim` turns a `SimResult` into the model check's `Recording` (the counts the
card read, in SI, and the volts it held), i.e. exactly what the CSV or a bag would carry.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.linalg import solve_discrete_are
from scipy.signal import cont2discrete

from ipcs_model import friction, linear, sensors
from ipcs_model.params import ANGLES, AXES, RigParams
from ipcs_sim.scenario import Scenario
from ipcs_sim.simulate import simulate

from .data import Recording

SETPOINT_STEP_S = 0.02


def multisine_setpoints(seconds: float, seed: int, amplitude_m: float = 0.03,
                        band_hz: tuple[float, float] = (0.1, 1.2), sines: int = 5):
    """A piecewise-constant schedule [(t, (x, y)), ...] of a random-phase multisine per axis.

    Parameters
    ----------
    seconds : float
        Length, in s.
    seed : int
        Random seed of the frequencies and phases.
    amplitude_m : float
        Peak setpoint, in m.
    band_hz : tuple of float
        Frequency band of the sines, in Hz.
    sines : int
        Sines per axis.

    Returns
    -------
    tuple
        ((t_s, (x_m, y_m)), ...), one entry every SETPOINT_STEP_S.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, SETPOINT_STEP_S)
    xy = []
    for _ in AXES:
        f = rng.uniform(*band_hz, sines)
        phase = rng.uniform(0.0, 2.0 * math.pi, sines)
        wave = np.sum(np.sin(2.0 * math.pi * f[:, None] * t[None, :] + phase[:, None]), axis=0)
        xy.append(amplitude_m * wave / np.max(np.abs(wave)))
    return tuple((float(ti), (float(a), float(b))) for ti, a, b in zip(t, *xy))


def balancing_scenario(params: RigParams, seconds: float, seed: int, amplitude_m: float = 0.03) -> Scenario:
    """The pendulum balanced while the cart setpoint follows a multisine.

    Parameters
    ----------
    params : RigParams
        The rig.
    seconds : float
        Length, in s.
    seed : int
        Random seed (setpoints and the small initial angles).
    amplitude_m : float
        Peak setpoint, in m.

    Returns
    -------
    Scenario
        The run to simulate.
    """
    rng = np.random.default_rng(seed + 1)
    start = (0.0, 0.0, *rng.uniform(-0.01, 0.01, 2), 0.0, 0.0, 0.0, 0.0)
    return Scenario(params=params, initial_state=start, setpoints=multisine_setpoints(seconds, seed, amplitude_m),
                    name="balancing-multisine")


class LqrBalancer:
    """A plain discrete LQR per axis on the linear model of eq. (13), with Tustin friction compensation.

    An excitation controller independent of the suite's hybrid controller.

    Parameters
    ----------
    params : RigParams
        The rig.
    q_diag : tuple of float
        State weights on [x, v, Theta, Theta_dot].
    r : float
        Force weight.
    """

    def __init__(self, params: RigParams, q_diag=(3000.0, 1.0, 50.0, 1.0), r: float = 0.05):
        dt = params.sample_time_s
        self.params = params
        self.gains = {}
        for axis in AXES:
            lm = linear.linear_axis_model(params, axis)
            ad, bd, *_ = cont2discrete((lm.A, lm.B, lm.C, np.zeros((2, 1))), dt)
            p = solve_discrete_are(ad, bd, np.diag(q_diag), np.array([[r]]))
            self.gains[axis] = np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)[0]
        self.band = 2.0 * sensors.cart_metres_per_count(params) / dt

    def _compensation(self, axis: str, v: float) -> float:
        f = friction.cart_friction(self.params, axis, v)
        return f * min(1.0, abs(v) / self.band)

    def step(self, t, state, setpoint):
        """Forces (Fx, Fy) in N for the estimate `state` (ipcs_sim.simulate.Controller's step)."""
        out = []
        for i, axis in enumerate(AXES):
            err = np.array([state[i] - setpoint[i], state[4 + i], state[2 + i], state[6 + i]])
            out.append(-float(self.gains[axis] @ err) + self._compensation(axis, state[4 + i]))
        return out


class VelocityLoop:
    """Figure 4: a velocity loop per axis, F = Kv (v_cmd - v) (Kv = k0 / time constant).

    The nominal eq. (7) friction at v_cmd is the feed-forward, and a clamped integral term makes
    slow commands still break the cart away when the real stiction is higher than the nominal.

    Parameters
    ----------
    params : RigParams
        The rig.
    schedule : Iterable
        ((t_s, (vx_m_s, vy_m_s)), ...), the commanded velocities.
    time_constant_s : float
        Closed-loop time constant, in s.
    integral_time_s : float
        Integral time, in s.
    """

    def __init__(self, params: RigParams, schedule, time_constant_s: float = 0.05, integral_time_s: float = 0.3):
        self.params, self.schedule = params, tuple(schedule)
        self._times = [s[0] for s in self.schedule]
        self.kv = [params.k0(a) / time_constant_s for a in AXES]
        self.integral_time_s = integral_time_s
        self.limit = [3.0 * max(b.stiction_n for b in (params.cart[a].friction.positive,
                                                        params.cart[a].friction.negative)) for a in AXES]
        self._integral = [0.0, 0.0]
        self._dt = params.sample_time_s

    def command(self, t: float) -> tuple[float, float]:
        """The commanded velocities at time t.

        Parameters
        ----------
        t : float
            Time, in s.

        Returns
        -------
        tuple of float
            (vx, vy), in m/s.
        """
        i = max(int(np.searchsorted(self._times, t, side="right")) - 1, 0)
        return self.schedule[i][1]

    def step(self, t, state, setpoint):
        """Forces (Fx, Fy) in N for the estimate `state`; the schedule sets the speeds, not `setpoint`."""
        v_cmd = self.command(t)
        out = []
        for i, a in enumerate(AXES):
            error = v_cmd[i] - state[4 + i]
            self._integral[i] = float(np.clip(self._integral[i] + self.kv[i] * error * self._dt / self.integral_time_s,
                                              -self.limit[i], self.limit[i]))
            out.append(self.kv[i] * error + self._integral[i] + friction.cart_friction(self.params, a, v_cmd[i]))
        return out


def speed_schedule(seed: int, speeds_m_s=(0.001, 0.002, 0.004, 0.008, 0.016, 0.03, 0.06), travel_m: float = 0.04,
                   ramp_m_s2: float = 0.5, min_hold_s: float = 0.6):
    """Back-and-forth runs at each speed (both directions), ramped at `ramp_m_s2`.

    Each axis runs the speeds in a different random order.

    Parameters
    ----------
    seed : int
        Random seed of each axis's order of speeds.
    speeds_m_s : tuple of float
        Speeds, in m/s.
    travel_m : float
        Travel of one run, in m.
    ramp_m_s2 : float
        Acceleration of the ramps, in m/s^2.
    min_hold_s : float
        Shortest time at one speed, in s.

    Returns
    -------
    schedule : tuple
        ((t_s, (vx_m_s, vy_m_s)), ...).
    seconds : float
        Length of the run, in s.
    """
    rng = np.random.default_rng(seed)
    profiles = []
    for _ in AXES:
        order = rng.permutation(len(speeds_m_s))
        t, pts = 0.0, []
        v_prev = 0.0
        for i in order:
            v = speeds_m_s[i]
            hold = max(min_hold_s, travel_m / v) if v * min_hold_s <= 2 * travel_m else min_hold_s
            hold = min(hold, 4.0)
            for target in (v, -v):
                # ramp from v_prev to target in SETPOINT_STEP_S steps
                n = max(1, int(math.ceil(abs(target - v_prev) / ramp_m_s2 / SETPOINT_STEP_S)))
                for k in range(1, n + 1):
                    pts.append((t, v_prev + (target - v_prev) * k / n))
                    t += SETPOINT_STEP_S
                pts.append((t, target))
                t += hold
                v_prev = target
        pts.append((t, 0.0))
        profiles.append(pts)
    seconds = max(p[-1][0] for p in profiles) + 1.0
    times = sorted({round(tp, 6) for p in profiles for tp, _ in p})

    def value(profile, t):
        ts = [tp for tp, _ in profile]
        i = max(int(np.searchsorted(ts, t + 1e-9, side="right")) - 1, 0)
        return profile[i][1]

    schedule = tuple((t, (value(profiles[0], t), value(profiles[1], t))) for t in times)
    return schedule, seconds


def friction_experiment(plant_params: RigParams, seed: int, controller_params: RigParams | None = None):
    """Cart-only run of Figure 4: the rod rests against both stops.

    Parameters
    ----------
    plant_params : RigParams
        The simulated rig.
    seed : int
        Random seed of the speed schedule.
    controller_params : RigParams or None
        What the controller knows (default: the plant's).

    Returns
    -------
    scenario : Scenario
        The run.
    controller : VelocityLoop
        Its controller.
    seconds : float
        Its length, in s.
    """
    schedule, seconds = speed_schedule(seed)
    stop = math.radians(plant_params.pendulum.stop_angle_deg)
    scenario = Scenario(params=plant_params, initial_state=(0.0, 0.0, stop, stop, 0.0, 0.0, 0.0, 0.0),
                        name="figure-4-velocity-loop")
    return scenario, VelocityLoop(controller_params or plant_params, schedule), seconds


def recording_from_sim(result, params: RigParams, cart_only: bool = False, source: str = "simulation") -> Recording:
    """The measured side of a run: counts in SI and the held DAC volts.

    Parameters
    ----------
    result : SimResult
        The simulation.
    params : RigParams
        The rig.
    cart_only : bool
        Leave the angles out.
    source : str
        The recording's name.

    Returns
    -------
    Recording
        What a CSV or bag of the run would carry.
    """
    si = np.array([sensors.counts_to_si(params, [int(c) for c in row]) for row in result.counts])
    return Recording(t=np.asarray(result.t, float), x=si[:, 0], y=si[:, 1],
                     theta=None if cart_only else si[:, 2], phi=None if cart_only else si[:, 3],
                     u_x=result.volts[:, 0].astype(float), u_y=result.volts[:, 1].astype(float), source=source)


def balancing_recording(truth: RigParams, nominal: RigParams, seconds: float, seed: int) -> Recording:
    """A multisine-excited run of the rig `truth` balanced by an LQR designed on `nominal`, as `nominal` reads it.

    Parameters
    ----------
    truth, nominal : RigParams
        The simulated rig, and the model the balancer and the encoder conversion assume.
    seconds : float
        Length of the run, in s.
    seed : int
        Seed of the setpoints and of the simulation's noise.

    Returns
    -------
    Recording
        What a CSV or bag of the run would carry.
    """
    result = simulate(LqrBalancer(nominal), balancing_scenario(truth, seconds, seed), seconds, seed)
    return recording_from_sim(result, nominal)


# ---------------------------------------------------------------------------- hidden effects

def _imperfection(params: RigParams, axis: str, **changes) -> RigParams:
    imp = params.imperfections
    return params.with_changes(imperfections=replace(imp, **{axis: replace(getattr(imp, axis), **changes)}))


def _branches(params: RigParams, axis: str, **changes) -> RigParams:
    cart = dict(params.cart)
    fr = cart[axis].friction
    cart[axis] = replace(cart[axis], friction=replace(fr, positive=changes.get("positive", fr.positive),
                                                      negative=changes.get("negative", fr.negative)))
    return params.with_changes(cart=cart)


# The causes whose size has a sign (the others are planted with sizes >= 0).
SIGNED_CAUSES = ("encoder_offset", "coulomb_asymmetry", "viscous", "dac_offset", "servo_gain", "cart_mass")


def planted(params: RigParams, cause: str, axis: str, size: float,
            stribeck_velocity_factor: float = 2.0, cogging_period_m: float = 0.005,
            ) -> tuple[RigParams, str | None, dict[str, float]]:
    """A rig with `cause` of a given size on `axis`.

    Parameters
    ----------
    params : RigParams
        The rig.
    cause : str
        One of causes.CAUSES, or "none".
    axis : str
        "x" or "y" (for an angle cause: the axis whose angle it is on; ignored by input_delay).
    size : float
        The deviation from nominal: delay_s (s); encoder offset (rad, signed); joint Coulomb jc and
        Stribeck level as a relative increase; coulomb_asymmetry the relative increase of one branch's
        Tc (sign > 0 the positive branch); viscous, servo gain and cart mass relative (signed);
        DAC offset and dead zone (V); cable spring (N/m); cogging amplitude (N); backlash (m).
    stribeck_velocity_factor : float
        The planted Stribeck velocity over the nominal one.
    cogging_period_m : float
        The planted cogging period, in m.

    Returns
    -------
    params : RigParams
        The true rig.
    axis : str or None
        The axis the effect is on ("both" for rig-wide, the angle for angle causes, None for "none").
    values : dict of str to float
        True values of the report's parameters.

    Raises
    ------
    ValueError
        On an unknown cause.
    """
    fr = params.cart[axis].friction
    pos, neg = fr.positive, fr.negative
    angle = ANGLES[AXES.index(axis)]
    if cause == "none":
        return params, None, {}
    if cause == "input_delay":
        return params.with_changes(imperfections=replace(params.imperfections, input_delay_s=size)), "both", \
            {"delay_s": size}
    if cause == "encoder_offset":
        offsets = {"theta": 0.0, "phi": 0.0, angle: size}
        return params.with_changes(imperfections=replace(params.imperfections, encoder_offset_rad=offsets)), angle, \
            {f"{angle}_offset_rad": size}
    if cause == "joint_friction":
        pend = params.pendulum
        jc = pend.joint_coulomb_n[angle] * (1.0 + size)
        changed = replace(pend, joint_coulomb_n={**pend.joint_coulomb_n, angle: jc})
        return params.with_changes(pendulum=changed), angle, \
            {"jc_n": jc, "jd_kg_per_s": pend.joint_viscous_kg_per_s[angle]}
    if cause == "stribeck":
        level = 0.5 * ((pos.stiction_n - pos.coulomb_n) + (neg.stiction_n - neg.coulomb_n)) * (1.0 + size)
        vs = 0.5 * (pos.stribeck_velocity_m_s + neg.stribeck_velocity_m_s) * stribeck_velocity_factor
        true = _branches(params, axis,
                         positive=replace(pos, stiction_n=pos.coulomb_n + level, stribeck_velocity_m_s=vs),
                         negative=replace(neg, stiction_n=neg.coulomb_n + level, stribeck_velocity_m_s=vs))
        return true, axis, {"stribeck_level_n": level, "stribeck_velocity_m_s": vs}
    if cause == "coulomb_asymmetry":
        branch = "positive" if size > 0 else "negative"
        b = pos if size > 0 else neg
        tc = b.coulomb_n * (1.0 + abs(size))
        changed = replace(b, coulomb_n=tc, stiction_n=b.stiction_n + tc - b.coulomb_n)
        values = {"tc_pos_n": tc if size > 0 else pos.coulomb_n, "tc_neg_n": tc if size < 0 else neg.coulomb_n}
        return _branches(params, axis, **{branch: changed}), axis, values
    if cause == "viscous":
        factor = 1.0 + size
        true = _branches(params, axis, positive=replace(pos, viscous_n_s_per_m=factor * pos.viscous_n_s_per_m),
                         negative=replace(neg, viscous_n_s_per_m=factor * neg.viscous_n_s_per_m))
        return true, axis, {"td_n_s_per_m": factor * params.nominal_viscous(axis)}
    if cause == "cart_mass":
        m = params.cart[axis].mass_kg * (1.0 + size)
        cart = dict(params.cart)
        cart[axis] = replace(cart[axis], mass_kg=m)
        return params.with_changes(cart=cart), axis, {"mass_kg": m}
    if cause == "cogging":
        return _imperfection(params, axis, cogging_amplitude_n=size, cogging_period_m=cogging_period_m), axis, \
            {"amplitude_n": size, "period_m": cogging_period_m}
    imperfection = {"dac_offset": ("dac_offset_v", "offset_v", size),
                    "dac_deadzone": ("dac_deadzone_v", "width_v", size),
                    "servo_gain": ("servo_gain_ratio", "gain_ratio", 1.0 + size),
                    "cable_spring": ("cable_spring_n_per_m", "k_n_per_m", size),
                    "backlash": ("backlash_m", "width_m", size)}
    if cause not in imperfection:
        raise ValueError(f"planted: unknown cause {cause!r}")
    field_name, key, value = imperfection[cause]
    return _imperfection(params, axis, **{field_name: value}), axis, {key: value}


def plant_effect(params: RigParams, cause: str, seed: int) -> tuple[RigParams, str | None, dict[str, float]]:
    """`planted` with the axis, the sign and a random realistic size drawn from `seed`.

    The sizes are those of docs/model_check.md section 7's table; `params`, `cause` and the returned
    (true rig, axis, true values) are as for `planted`; an unknown cause raises ValueError.
    """
    rng = np.random.default_rng(seed)
    axis = AXES[int(rng.integers(2))]
    sign = 1.0 if rng.random() < 0.5 else -1.0
    y_over_x = params.cart[axis].servo_gain_n_per_v / params.cart["x"].servo_gain_n_per_v
    draws = {"none": lambda: 0.0, "input_delay": lambda: rng.uniform(0.002, 0.010),
             "encoder_offset": lambda: sign * math.radians(rng.uniform(0.3, 1.0)),
             "joint_friction": lambda: rng.uniform(3.0, 6.0) - 1.0,
             "coulomb_asymmetry": lambda: sign * (rng.uniform(1.6, 2.5) - 1.0),
             "viscous": lambda: (rng.uniform(1.6, 2.5) if sign > 0 else rng.uniform(0.3, 0.6)) - 1.0,
             "dac_offset": lambda: sign * rng.uniform(0.03, 0.1), "dac_deadzone": lambda: rng.uniform(0.03, 0.15),
             "servo_gain": lambda: (rng.uniform(1.15, 1.35) if sign > 0 else rng.uniform(0.7, 0.87)) - 1.0,
             "cart_mass": lambda: (rng.uniform(1.2, 1.5) if sign > 0 else rng.uniform(0.7, 0.85)) - 1.0,
             "cable_spring": lambda: rng.uniform(5.0, 20.0) * params.k0(axis) / params.k0("x"),
             "backlash": lambda: rng.uniform(10e-6, 50e-6)}
    if cause == "stribeck":
        level = float(rng.uniform(3.0, 6.0))
        return planted(params, cause, axis, level - 1.0, stribeck_velocity_factor=float(rng.uniform(1.5, 3.0)))
    if cause == "cogging":
        amp = float(rng.uniform(0.1, 0.3)) * y_over_x
        return planted(params, cause, axis, amp, cogging_period_m=float(rng.uniform(0.002, 0.01)))
    if cause not in draws:
        raise ValueError(f"plant_effect: unknown cause {cause!r}")
    return planted(params, cause, axis, float(draws[cause]()))
