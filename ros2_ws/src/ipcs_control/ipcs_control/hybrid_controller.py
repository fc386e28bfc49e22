"""The hybrid controller: per-axis law selection, compensation, and the step interface.

Per axis the law follows that axis's angle Theta (theta for X, phi for Y):

    OFF --arm--> SWING_UP       if |Theta| > fl_max  (hybrid strategies; H-inf only: FAULT)
                 FEEDBACK_LIN.  if hinf_enter <= |Theta| <= fl_max
                 HINF           if |Theta| < hinf_enter
    SWING_UP -> FEEDBACK_LIN.   when |Theta| <= fl_max; FAULT after timeout_s
    FEEDBACK_LIN. -> HINF       when |Theta| < hinf_enter (bumpless: the H-inf state is moved so
                                that its force continues the FL force)
    HINF -> FEEDBACK_LIN.       when |Theta| > hinf_exit (hysteresis band hinf_enter..hinf_exit)
    any -> FAULT                when |Theta| > fault_deg outside the swing-up, or a non-finite
                                input; a fault on one axis stops both and latches until arm()/reset()

Without hybrid switching ("hinf_only") the H-inf law runs on every |Theta| up to fault_deg.
Force = law + Tustin compensation (FL and H-inf) + DOB compensation and dither (H-inf), saturated
at the DAC's range; the H-inf state follows the force its law actually got (anti-windup).
docs/control.md gives the reasons for each choice.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from enum import IntEnum
from math import isfinite
from time import perf_counter
from typing import Any

import numpy as np

from ipcs_model.params import AXES, RigParams

from .catch_lp import CatchPlanner, CatchSettings
from .catch_mpc import BackgroundSolver, CatchMPC, InlineSolver
from .design import controller_config, design_hinf, nominal_damping, validate_against_rig
from .dob import DisturbanceObserver
from .feedback_linearization import FeedbackLinearization
from .friction_compensation import FrictionCompensator, TustinTerms
from .handover import cost_to_go_start
from .lsdp import DiscreteController, observer_anti_windup_gain, position_per_angle_at_dc
from .strategies import Strategy, get_strategy
from .swing_up import SwingUp


class Law(IntEnum):
    """Values as ipcs_msgs/ControllerStatus LAW_*."""

    OFF = 0
    SWING_UP = 1
    FEEDBACK_LINEARIZATION = 2
    HINF = 3
    FAULT = 4


class StepRecord:
    """What the last step did, per axis [x, y]; forces in N.

    The step stores plain pairs of floats; each force attribute builds its array when read, so a
    step that nobody inspects pays for none (the step's budget is 50 us, docs/control.md section 7).

    Attributes
    ----------
    law : tuple of Law
        The law each axis ran.
    friction_comp : numpy.ndarray
        Tustin term added, in N.
    dob : numpy.ndarray
        DOB term added, in N.
    disturbance_estimate : numpy.ndarray
        The DOB's d (always estimated), in N.
    hinf_force : numpy.ndarray
        H-inf law output (0 if inactive), in N.
    compute_time_s : float
        Wall time of the step, in s.
    dither : numpy.ndarray
        Dither added to the H-inf command (0 outside its angle band), in N.
    """

    __slots__ = ("law", "pairs", "compute_time_s")

    def __init__(self, law: tuple[Law, Law] = (Law.OFF, Law.OFF),
                 friction_comp: Sequence[float] = (0.0, 0.0), dob: Sequence[float] = (0.0, 0.0),
                 disturbance_estimate: Sequence[float] = (0.0, 0.0), hinf_force: Sequence[float] = (0.0, 0.0),
                 compute_time_s: float = 0.0, dither: Sequence[float] = (0.0, 0.0)) -> None:
        self.law = law
        # friction_comp, dob, disturbance_estimate, hinf_force, dither: pairs of floats, as given.
        self.pairs = (friction_comp, dob, disturbance_estimate, hinf_force, dither)
        self.compute_time_s = compute_time_s

    friction_comp = property(lambda self: np.array(self.pairs[0], dtype=float), doc="Tustin term added, in N.")
    dob = property(lambda self: np.array(self.pairs[1], dtype=float), doc="DOB term added, in N.")
    disturbance_estimate = property(lambda self: np.array(self.pairs[2], dtype=float),
                                    doc="The DOB's d (always estimated), in N.")
    hinf_force = property(lambda self: np.array(self.pairs[3], dtype=float),
                          doc="H-inf law output (0 if inactive), in N.")
    dither = property(lambda self: np.array(self.pairs[4], dtype=float), doc="Dither added to the H-inf command, in N.")


class HybridController:
    """step(t, state8, setpoint_xy) -> forces (2,) in N.

    Parameters
    ----------
    params : RigParams
        The rig.
    config : Mapping or None
        Partial controller configuration over `DEFAULT_CONFIG` (validated by `controller_config`).
    strategy : str
        A name of `STRATEGIES`.
    auto_arm : bool
        The first step arms the controller (convenient for simulation). A node that owns arming passes
        False and calls arm(t); until then every step outputs zero (law OFF).
    background_catch : bool
        With `catch.law: mpc`, solve the catch's plans on a worker thread (a node against the wall clock)
        instead of at once (simulation, lockstep: the same result every run). See `ipcs_control.catch_mpc`.

    Raises
    ------
    ControllerConfigError
        On a bad configuration (the message names the key).
    ValueError
        On an unknown strategy or a design that cannot be solved.
    """

    def __init__(self, params: RigParams, config: Mapping[str, Any] | None = None, strategy: str = "hybrid",
                 auto_arm: bool = True, background_catch: bool = False) -> None:
        self.params = params
        self.config = cfg = controller_config(config)
        validate_against_rig(cfg, params)
        self.auto_arm = auto_arm
        started = perf_counter()
        self.designs = tuple(design_hinf(params, axis, cfg) for axis in AXES)
        self.design_time_s = perf_counter() - started
        damping = tuple(nominal_damping(params, a, cfg) for a in AXES)   # (DOB's Td, H-inf plant's Td)
        anti_windup = cfg["hinf"]["anti_windup"] == "observer"
        self.hinf = tuple(DiscreteController(d.discrete, observer_anti_windup_gain(d.discrete) if anti_windup
                                             else None) for d in self.designs)
        sw = cfg["switching"]
        self._starts = (None if sw["hinf_start"] == "least_norm" else
                        tuple(cost_to_go_start(params, a, d.discrete, cfg["timing"]["command_delay_samples"],
                                               sw["start_cost"], td[1])
                              for a, d, td in zip(AXES, self.designs, damping)))
        fl = cfg["feedback_linearization"]
        self.feedback_linearization = FeedbackLinearization(
            params, [fl["k_angle"][a] for a in AXES], [fl["k_rate"][a] for a in AXES])
        su = cfg["swing_up"]
        self.swing_up = SwingUp(params, su["voltage_v"], su["reference_angle_deg"], su["push_duration_s"],
                                su["first_push"], su["travel_margin_m"])
        self.dobs = tuple(DisturbanceObserver(params.cart[a].servo_gain_n_per_v, params.k0(a),
                                              td[0], cfg["dob"]["cutoff_hz"],
                                              params.sample_time_s, cfg["timing"]["command_delay_samples"])
                          for a, td in zip(AXES, damping))
        # The friction the carts are expected to feel (all of eq. (2), whatever the strategy compensates):
        # an axis under FL needs the other axis's net force.
        self._friction_model = tuple(FrictionCompensator(params, a, TustinTerms(),
                                                         cfg["friction_compensation"]["zero_band_counts_per_sample"])
                                     for a in AXES)
        dither = cfg["dither"]
        self._dither_amplitude = tuple(dither["amplitude_n"][a] for a in AXES)
        self._dither_rad_s = 2.0 * math.pi * dither["frequency_hz"]
        self._dither_max_angle = math.radians(dither["max_angle_deg"])
        self._dob_from_position = cfg["dob"]["velocity"] == "position_difference"
        self._sample_rate = params.hardware.sample_rate_hz
        self.force_limit = tuple(params.hardware.dac_range_v * params.cart[a].servo_gain_n_per_v for a in AXES)
        self._enter, self._exit = math.radians(sw["hinf_enter_deg"]), math.radians(sw["hinf_exit_deg"])
        self._fl_max, self._fault = math.radians(sw["fl_max_deg"]), math.radians(sw["fault_deg"])
        self._timeout = su["timeout_s"]
        self._reference_rate = cfg["hinf"]["setpoint_rate_m_s"]
        # Upright trim (docs/control.md): d trim / dt = (r - x) / (c tau), c the cart offset per rad of angle
        # offset at DC, so the trim settles at the angle offset with time constant tau.
        trim_s = cfg["hinf"]["angle_trim_s"]
        self._trim_gain = tuple(0.0 if trim_s == 0.0 else 1.0 / (position_per_angle_at_dc(d.discrete) * trim_s)
                                for d in self.designs)
        self._trim_limit = math.radians(cfg["hinf"]["angle_trim_limit_deg"])
        catch = cfg["catch"]
        self.catches: tuple[CatchMPC, ...] | None = None
        if catch["law"] == "mpc":
            settings = CatchSettings.from_config(catch)
            planners = tuple(CatchPlanner(params, a, settings, cfg["timing"]["command_delay_samples"], limit,
                                          warm_up=background_catch)
                             for a, limit in zip(AXES, self.force_limit))
            solver = BackgroundSolver if background_catch else InlineSolver
            self.catches = tuple(CatchMPC(p, params.sample_time_s, solver(p)) for p in planners)
        self.set_strategy(strategy)
        self.reset()

    # ------------------------------------------------------------------ commands
    def set_strategy(self, name: str) -> None:
        """Switch the strategy by name; safe between any two steps (the next step applies it).

        Parameters
        ----------
        name : str
            A name of `STRATEGIES`.

        Raises
        ------
        ValueError
            On an unknown name.
        """
        chosen: Strategy = get_strategy(name)
        band = self.config["friction_compensation"]["zero_band_counts_per_sample"]
        self._tustin = (None if chosen.tustin is None else
                        tuple(FrictionCompensator(self.params, a, chosen.tustin, band) for a in AXES))
        self.strategy = chosen

    def reset(self) -> None:
        """Disarm and forget all controller state."""
        self.armed = False
        self.t_arm = 0.0
        self.laws = [Law.OFF, Law.OFF]
        self._fresh = True
        self._entering = [False, False]
        self._handing_over = [False, False]
        self._handover_force = [0.0, 0.0]
        self._reference = [0.0, 0.0]
        self.angle_trim = [0.0, 0.0]      # rad, the angle each axis's H-inf law holds the rod at
        self._sent = deque([(0.0, 0.0)] * self.config["timing"]["command_delay_samples"])
        self._t_last: float | None = None
        self._position_before: list[float | None] = [None, None]
        for k in self.hinf:
            k.reset()
        for d in self.dobs:
            d.reset()
        for c in self.catches or ():
            c.stop()
        self.swing_up.restart()
        self.last = StepRecord()

    def set_setpoint_rate(self, rate_m_s: float) -> None:
        """Change the largest rate at which the H-infinity reference follows a setpoint step (m/s, >= 0)."""
        if not (math.isfinite(rate_m_s) and rate_m_s >= 0.0):
            raise ValueError(f"setpoint rate must be finite and >= 0, got {rate_m_s}")
        self._reference_rate = float(rate_m_s)

    def arm(self, t: float) -> None:
        """Start, or restart after a fault: laws are chosen afresh and the swing-up clock starts at t.

        Parameters
        ----------
        t : float
            Time, in s, on the clock that `step` is given.
        """
        self.reset()
        self.armed = True
        self.t_arm = float(t)

    def close(self) -> None:
        """Let the MPC catch's worker threads end (a controller against the wall clock has them)."""
        for c in self.catches or ():
            close = getattr(c.solver, "close", None)
            if close is not None:
                close()

    def disarm(self) -> None:
        """Stop: every step outputs zero (law OFF) until `arm`."""
        self.armed = False
        self.laws = [Law.OFF, Law.OFF]

    @property
    def last_info(self) -> dict[str, float]:
        """The last step as flat numbers (ipcs_sim.simulate records this per sample)."""
        r = self.last
        tustin, dob, disturbance, hinf, _ = r.pairs
        return {"law_x": float(r.law[0]), "law_y": float(r.law[1]),
                "friction_comp_x": float(tustin[0]), "friction_comp_y": float(tustin[1]),
                "dob_x": float(dob[0]), "dob_y": float(dob[1]),
                "disturbance_x": float(disturbance[0]), "disturbance_y": float(disturbance[1]),
                "hinf_force_x": float(hinf[0]), "hinf_force_y": float(hinf[1]),
                "compute_time_s": r.compute_time_s}

    # ------------------------------------------------------------------ the step
    def step(self, t: float, state8: Sequence[float], setpoint_xy: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
        """One control step: choose the laws, compute and saturate the forces.

        Parameters
        ----------
        t : float
            Time of the sample, in s.
        state8 : Sequence[float]
            [x, y, theta, phi, x_dot, y_dot, theta_dot, phi_dot], in m, rad, m/s, rad/s.
        setpoint_xy : Sequence[float]
            Cart setpoint (x_d, y_d), in m.

        Returns
        -------
        numpy.ndarray
            Forces (Fx, Fy), in N, within the DAC's range; zeros when disarmed or faulted.
            `last` holds the step's record.

        Raises
        ------
        ValueError
            If the state is not 8 values or the setpoint not 2 (non-finite values fault instead).
        """
        started = perf_counter()
        s = list(map(float, state8))
        if len(s) != 8:
            raise ValueError(f"controller: expected a state of 8 values [x, y, theta, phi, rates], got {len(s)}")
        setpoint = list(map(float, setpoint_xy))
        if len(setpoint) != 2:
            raise ValueError(f"controller: expected a setpoint (x_d, y_d), got {len(setpoint)} values")
        if not self.armed and self.auto_arm:
            self.arm(t)
        if not self.armed:
            return self._idle(Law.OFF, started)
        if all(map(isfinite, s)) and all(map(isfinite, setpoint)):
            self._select_laws(t, s)
        else:
            self.laws = [Law.FAULT, Law.FAULT]
        laws = self.laws
        if laws[0] is Law.FAULT:
            return self._idle(Law.FAULT, started)
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._t_last = t

        dob_out = (self.dobs[0].compensation(), self.dobs[1].compensation())
        use_dob = self.strategy.dob
        entering = self._entering
        catches = self.catches
        forces = [0.0, 0.0]
        law_force = [0.0, 0.0]
        hinf_force = [0.0, 0.0]
        errors: list[tuple[float, float] | None] = [None, None]
        tustin = [0.0, 0.0]
        dob_applied = [0.0, 0.0]
        dither = [0.0, 0.0]
        done = [False, False]       # an axis balancing under H-inf is computed and updated in one go
        for i in (0, 1):
            law = laws[i]
            if law is Law.HINF and not entering[i]:
                forces[i], tustin[i], dob_applied[i], hinf_force[i], dither[i] = self._balance(
                    i, t, s, setpoint[i], dt, dob_out[i])
                done[i] = True
                continue
            if law is Law.HINF:
                errors[i] = self._hinf_error(i, s, setpoint[i], dt)
                if use_dob:
                    dob_applied[i] = dob_out[i]
            elif law is Law.SWING_UP:
                law_force[i] = self.swing_up.force(i, s[2 + i], t - self.t_arm, s[i], s[4 + i])
            elif law is Law.FEEDBACK_LINEARIZATION and catches is not None and catches[i].active:
                planned = catches[i].force(self._axis_state(s, i), [sent[i] for sent in self._sent])
                if catches[i].gave_up:
                    catches[i].stop()   # no plan fits: FL takes the catch
                elif planned is not None:
                    law_force[i] = planned
            if self._tustin is not None and law is not Law.SWING_UP:
                tustin[i] = self._tustin[i](s[4 + i])
        if not (done[0] and done[1]):
            self._finish(s, laws, forces, law_force, hinf_force, errors, tustin, dob_applied, dither, done)
        if self._sent:
            self._sent.popleft()
            self._sent.append((forces[0], forces[1]))
        self.last = StepRecord((laws[0], laws[1]), tustin, dob_applied, (-dob_out[0], -dob_out[1]), hinf_force,
                               perf_counter() - started, dither)
        return np.array(forces)

    def _balance(self, i: int, t: float, s: list[float], setpoint: float, dt: float,
                 dob_out: float) -> tuple[float, float, float, float, float]:
        """One axis balancing under H-inf, start to end; (force, Tustin, DOB, H-inf, dither) in N."""
        error = self._hinf_error(i, s, setpoint, dt)
        if self._trim_gain[i]:
            trim = self.angle_trim[i] + self._trim_gain[i] * error[0] * dt
            self.angle_trim[i] = max(-self._trim_limit, min(self._trim_limit, trim))
        controller = self.hinf[i]
        hinf = controller.output(error)
        dither = 0.0
        if self._dither_amplitude[i] and abs(s[2 + i]) < self._dither_max_angle:
            dither = self._dither_amplitude[i] * math.sin(self._dither_rad_s * (t - self.t_arm))
        dob = dob_out if self.strategy.dob else 0.0
        tustin = 0.0 if self._tustin is None else self._tustin[i](s[4 + i])
        total = self._clip(i, hinf + tustin + dob + dither)
        # The force the H-inf law got once the DAC clipped the sum (anti-windup).
        controller.advance(error, total - tustin - dob - dither, hinf)
        self._update_dob(i, s, total - tustin)
        return total, tustin, dob, hinf, dither

    def _finish(self, s: list[float], laws: list[Law], forces: list[float], law_force: list[float],
                hinf_force: list[float], errors: list[tuple[float, float] | None], tustin: list[float],
                dob_applied: list[float], dither: list[float], done: list[bool]) -> None:
        """The axes not balancing: the catch's handover, FL with the other axis's net force, the updates."""
        entering = self._entering
        if self.catches is None:
            mpc = (False, False)
        else:
            # A catch with no plan for this block (its first) holds FL's force of the block's first sample.
            mpc = tuple(self._handing_over[i] or (c.active and c.has_force) for i, c in enumerate(self.catches))
            for i in (0, 1):
                if entering[i] and mpc[i]:
                    # Bumpless from the catch: the H-inf output continues the catch's planned force.
                    self._start_hinf(i, s, errors[i], self._handover_force[i] - dob_applied[i])  # type: ignore[arg-type]  # entering: H-inf set it
                    law_force[i] = hinf_force[i] = self._handover_force[i] - dob_applied[i]
                    self._handing_over[i] = False
        fl = ((laws[0] is Law.FEEDBACK_LINEARIZATION or entering[0]) and not mpc[0],
              (laws[1] is Law.FEEDBACK_LINEARIZATION or entering[1]) and not mpc[1])
        if fl[0] or fl[1]:
            # An axis not under FL moves the rod with its net force: its command less the friction.
            net = [0.0, 0.0]
            for i in (0, 1):
                if not fl[i]:
                    command = forces[i] if done[i] else self._clip(
                        i, law_force[i] + tustin[i] + dob_applied[i] + dither[i])
                    net[i] = command - self._friction_model[i](s[4 + i])
            fl_forces = self.feedback_linearization.forces(s, fl, (net[0], net[1]))
            for i in (0, 1):
                if not fl[i]:
                    continue
                law_force[i] = fl_forces[i]
                if entering[i]:
                    # Bumpless: the H-inf output (with the DOB term it brings in) continues this step's FL force.
                    law_force[i] -= dob_applied[i]
                    self._start_hinf(i, s, errors[i], law_force[i])  # type: ignore[arg-type]  # entering: H-inf set it
                    hinf_force[i] = law_force[i]
                elif self.catches is not None and self.catches[i].active:
                    self.catches[i].hold(law_force[i], self._axis_state(s, i), [sent[i] for sent in self._sent])
        for i in (0, 1):
            if done[i]:
                continue
            total = forces[i] = self._clip(i, law_force[i] + tustin[i] + dob_applied[i] + dither[i])
            if laws[i] is Law.HINF:
                self.hinf[i].advance(errors[i], total - tustin[i] - dob_applied[i] - dither[i])
            self._update_dob(i, s, total - tustin[i])

    def _hinf_error(self, i: int, s: list[float], setpoint: float, dt: float) -> tuple[float, float]:
        """The H-inf law's inputs [x_e, Theta_e]: the rate-limited reference less x, the upright trim less Theta."""
        return (self._reference_for(i, s[i], setpoint, dt) - s[i], self.angle_trim[i] - s[2 + i])

    def _clip(self, i: int, force: float) -> float:
        """The force within the DAC's range of axis i."""
        limit = self.force_limit[i]
        if -limit <= force <= limit:
            return force
        return limit if force > limit else -limit

    def _update_dob(self, i: int, s: list[float], force: float) -> None:
        """Feed the DOB of axis i the nominal plant's input (everything but the Tustin term, docs/control.md)."""
        velocity = s[4 + i]
        if self._dob_from_position:
            before = self._position_before[i]
            velocity = 0.0 if before is None else (s[i] - before) * self._sample_rate
            self._position_before[i] = s[i]
        self.dobs[i].update(force, velocity)

    def _start_hinf(self, i: int, s: list[float], error: tuple[float, float], force: float) -> None:
        """Set the H-inf state so that its output continues `force` (bumpless transfer)."""
        if self._starts is None:
            self.hinf[i].match_output(error, force)
        else:
            plant = (s[i] - self._reference[i], s[4 + i], s[2 + i] - self.angle_trim[i], s[6 + i])
            pending = [sent[i] for sent in self._sent]
            self.hinf[i].x = self._starts[i].state(plant, pending, error, force)

    def _catching(self, i: int) -> bool:
        return self.catches is not None and self.catches[i].active

    @staticmethod
    def _axis_state(s: list[float], i: int) -> tuple[float, float, float, float]:
        """[x, v, Theta, Theta_dot] of one axis (eq. (13)'s state)."""
        return (s[i], s[4 + i], s[2 + i], s[6 + i])

    def _idle(self, law: Law, started: float) -> np.ndarray:
        self.laws = [law, law]
        self.last = StepRecord((law, law), compute_time_s=perf_counter() - started)
        return np.zeros(2)

    def _reference_for(self, i: int, position: float, setpoint: float, dt: float) -> float:
        """The H-inf position reference, rate-limited.

        It starts where the cart enters the H-inf region and moves to the setpoint at most at
        setpoint_rate_m_s, so a position step is not a force step.
        """
        r = position if self._entering[i] else self._reference[i]
        step = self._reference_rate * dt
        r = min(setpoint, r + step) if setpoint > r else max(setpoint, r - step)
        self._reference[i] = r
        return r

    def _select_laws(self, t: float, s: list[float]) -> None:
        hybrid = self.strategy.hybrid
        entering = [False, False]
        for i in (0, 1):
            angle = abs(s[2 + i])
            law = self.laws[i]
            if self._fresh:
                if not hybrid:
                    law = Law.FAULT if angle > self._fault else Law.HINF
                elif angle > self._fl_max:
                    law = Law.SWING_UP
                elif angle >= self._enter:
                    law = Law.FEEDBACK_LINEARIZATION
                else:
                    law = Law.HINF   # from rest: the H-inf state starts at zero
            elif law is Law.SWING_UP:
                if not hybrid:
                    law = Law.FEEDBACK_LINEARIZATION   # leaves at once below (H-inf or FAULT)
                elif angle <= self._fl_max:
                    law = Law.FEEDBACK_LINEARIZATION
                elif t - self.t_arm > self._timeout:
                    law = Law.FAULT
            if law is Law.FEEDBACK_LINEARIZATION:
                if self.catches is not None and hybrid and self._fresh:
                    self.catches[i].start()   # a release or an H-inf exit: the constraint-aware catch
                catching = self._catching(i)
                if angle > self._fault:
                    law = Law.FAULT
                elif not hybrid or (not catching and angle < self._enter):
                    law = Law.HINF
                    entering[i] = True
                elif catching and self.catches[i].settled(self._axis_state(s, i), self._enter):  # type: ignore[index]  # catching
                    law = Law.HINF
                    entering[i] = True
                    self._handing_over[i] = True
                    self._handover_force[i] = self.catches[i].last_force   # type: ignore[index]  # catching
                    self.catches[i].stop()   # type: ignore[index]  # catching
            elif law is Law.HINF and not entering[i]:
                if angle > self._fault:
                    law = Law.FAULT
                elif hybrid and angle > self._exit:
                    law = Law.FEEDBACK_LINEARIZATION
                    if self.catches is not None:
                        self.catches[i].start()
            self.laws[i] = law
        self._fresh = False
        self._entering = entering
        if Law.FAULT in self.laws:
            self.laws = [Law.FAULT, Law.FAULT]
