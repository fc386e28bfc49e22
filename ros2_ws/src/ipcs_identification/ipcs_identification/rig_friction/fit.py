"""Fits of Section 3 on any recording: the phases are found in the data, not told.

* Friction-velocity map (eqs. (4)-(6)): runs of steady cart motion give (v_ss, f) points;
  eq. (5) is fitted above the Stribeck region, eq. (6) below it (iterated: the region's limit is
  `STRIBECK_LIMIT_VS` Stribeck velocities).
* Breakaway: a slow monotone voltage ramp with the cart at rest, ended by a move of 2 counts.
* Joint friction (eq. (8)): a free oscillation of an angle with the carts still. Between two
  turning points the energy lost equals jd r^2 int(rate^2) + r jc int(|rate|) (minus the
  work the cart did on the rod), which is linear in both parameters.

Every problem with the data raises `IdentificationInputError` with a one-line reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_filter

from ipcs_model.params import ANGLES, AXES, RigParams

from ..model_check.data import Recording

BLOCK_S = 0.05                 # steady-state blocks
MIN_STEADY_BLOCKS = 4          # a run of at least this many blocks (its ends are dropped)
STEADY_TOLERANCE = 0.05        # relative change of block velocity allowed inside a run
MIN_MAP_POINTS = 5
ROD_STILL_RAD = math.radians(0.2)   # map points only where the rod does not move (on its stops or removed)
STRIBECK_LIMIT_VS = 3.0        # eq. (5) above this many v_s (with the Stribeck tail taken off)
MIN_RAMP_S = 1.0               # a breakaway ramp lasts at least this long at rest (a map step is shorter)
MAX_RAMP_V_PER_S = 1.0         # slower than this is a ramp
MIN_OSCILLATION_DEG = 1.0      # joint analysis: turning points at least this far out
MIN_HALF_CYCLES = 6
CART_STILL_M = 1e-4            # joint analysis: carts within this during a half cycle
DIRECTION_NAMES = {1: "+", -1: "-"}


class IdentificationInputError(ValueError):
    """Data the identification cannot fit; the message says why."""


@dataclass(frozen=True)
class Estimate:
    """A fitted value with its 95 % interval."""

    value: float
    low: float
    high: float

    @classmethod
    def from_sigma(cls, value: float, sigma: float) -> Estimate:
        """The estimate `value` +- 1.96 `sigma` (a normal 95 % interval).

        Parameters
        ----------
        value : float
            The fitted value, in its parameter's unit.
        sigma : float
            Its standard deviation, in the same unit.

        Returns
        -------
        Estimate
        """
        return cls(float(value), float(value - 1.96 * sigma), float(value + 1.96 * sigma))


@dataclass
class BranchFit:
    """Eqs. (5)-(6) fitted for one axis and direction of motion.

    Forces are magnitudes in that direction (N), speeds are magnitudes (m/s).

    Attributes
    ----------
    axis : str
        "x" or "y".
    sign : int
        +1 or -1: the direction of motion.
    coulomb_n, viscous_n_s_per_m : Estimate
        T_c (N) and T_d (N s/m) of eq. (5), from the points above `line_limit_m_s`.
    stribeck_velocity_m_s : Estimate
        v_s of eq. (6), m/s.
    stiction_n : Estimate
        T_s, N: the mean of the breakaway forces.
    line_limit_m_s : float
        `STRIBECK_LIMIT_VS` v_s: eq. (5) was fitted above this speed.
    points_v, points_f : numpy.ndarray
        The steady-state points used (|v| in m/s ascending, force in N).
    line_residual_rms_n : float
        Residual of the eq. (5) line, N.
    stribeck_residual_rms : float
        Weighted residual of the log-linear eq. (6) fit (dimensionless, log of the force ratio).
    breakaways_n : list of float
        Every breakaway force found for this branch, N.
    """

    axis: str
    sign: int
    coulomb_n: Estimate
    viscous_n_s_per_m: Estimate
    stribeck_velocity_m_s: Estimate
    stiction_n: Estimate
    line_limit_m_s: float
    points_v: np.ndarray
    points_f: np.ndarray
    line_residual_rms_n: float
    stribeck_residual_rms: float
    breakaways_n: list[float]

    @property
    def name(self) -> str:
        """The branch as "x+", "x-", "y+" or "y-"."""
        return f"{self.axis}{DIRECTION_NAMES[self.sign]}"


@dataclass
class JointFit:
    """Eq. (8) fitted for one joint from free oscillations.

    Attributes
    ----------
    angle : str
        "theta" or "phi".
    coulomb_n : Estimate
        jc, N (Coulomb torque divided by the joint radius).
    viscous_kg_per_s : Estimate
        jd, kg/s (viscous coefficient divided by the joint radius squared).
    half_cycles : int
        Number of half cycles in the fit.
    amplitudes_deg : numpy.ndarray
        Starting amplitude of each half cycle used, deg.
    residual_rms_j : float
        RMS residual of the energy balance, J.
    stop_band_counts : float
        The angle r jc / (k1 g) at which Coulomb friction holds the rod, in encoder counts.
    """

    angle: str
    coulomb_n: Estimate            # jc
    viscous_kg_per_s: Estimate     # jd
    half_cycles: int
    amplitudes_deg: np.ndarray
    residual_rms_j: float
    stop_band_counts: float        # r jc / (k1 g) as an angle, in encoder counts (the paper: 1 count)


@dataclass
class Identification:
    """Everything `identify` found.

    Attributes
    ----------
    branches : dict
        (axis, sign) -> `BranchFit`.
    joints : dict
        angle name -> `JointFit`.
    sources : list of str
        The recordings fitted.
    """

    branches: dict[tuple[str, int], BranchFit] = field(default_factory=dict)
    joints: dict[str, JointFit] = field(default_factory=dict)
    sources: list[str] = field(default_factory=list)


# ---------------------------------------------------------------- friction-velocity map

def steady_points(rec: Recording, params: RigParams, axis: str) -> tuple[np.ndarray, np.ndarray]:
    """(v_ss, f) of every run of steady motion: eq. (4)'s force set against the velocity set.

    Parameters
    ----------
    rec : Recording
        Any recording; only its steady runs of cart motion are used.
    params : RigParams
        Servo gain (volts -> N), the encoder count, and the moved mass k0 (to remove a residual
        acceleration from the force).
    axis : str
        "x" or "y".

    Returns
    -------
    v : numpy.ndarray
        Mean velocity of each steady run, m/s (signed).
    f : numpy.ndarray
        Mean servo force of each run (outliers beyond 3 median deviations dropped), less k0 times
        the run's fitted acceleration, N. Both are empty when no run is steady for
        `MIN_STEADY_BLOCKS` blocks of `BLOCK_S` s or the rod moves during it.
    """
    dt = rec.dt
    n = max(2, int(round(BLOCK_S / dt)))
    x = rec.position(axis)
    force = rec.volts(axis) * params.cart[axis].servo_gain_n_per_v
    count = params.hardware.ball_screw_pitch_m / params.hardware.cart_counts_per_rev
    blocks = (len(x) - 1) // n
    if blocks < MIN_STEADY_BLOCKS:
        return np.zeros(0), np.zeros(0)
    starts = np.arange(blocks) * n
    v = (x[starts + n] - x[starts]) / (n * dt)
    f = np.array([force[s:s + n].mean() for s in starts])
    floor = 5.0 * count / (n * dt)
    out_v, out_f = [], []
    b = 0
    while b < blocks:
        e = b
        while (e + 1 < blocks and abs(v[b]) > floor and np.sign(v[e + 1]) == np.sign(v[b])
               and abs(v[e + 1] - v[e]) <= max(STEADY_TOLERANCE * abs(v[e]), 2.0 * count / (n * dt))):
            e += 1
        if e - b + 1 >= MIN_STEADY_BLOCKS and abs(v[b]) > floor:
            # blocks are not aligned with the steps: the leading 40 % may hold the step's transient
            # and the last one the start of the next step
            first, last = b + max(1, int(0.4 * (e - b + 1))), e - 1
            seg = slice(starts[first], starts[last] + n + 1)
            # eq. (3) is the cart alone: the rod must lie still on its stops (or be removed)
            rod_still = (not rec.has_angles
                         or max(np.ptp(rec.angle("theta")[seg]), np.ptp(rec.angle("phi")[seg])) <= ROD_STILL_RAD)
            if last - first >= 1 and rod_still:
                span = (last - first + 1) * n * dt
                v_ss = (x[starts[last] + n] - x[starts[first]]) / span
                acceleration = float(np.polyfit(np.arange(first, last + 1) * n * dt, v[first:last + 1], 1)[0])
                kept = f[first:last + 1]
                median = float(np.median(kept))
                spread = 3.0 * float(np.median(np.abs(kept - median))) + 0.05 * abs(median)
                out_v.append(v_ss)
                out_f.append(float(kept[np.abs(kept - median) <= spread].mean()) - params.k0(axis) * acceleration)
        b = e + 1
    return np.array(out_v), np.array(out_f)


def _line_fit(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Least squares f = c0 + c1 v: (coefficients, their standard deviations, residual RMS)."""
    a = np.column_stack([np.ones_like(v), v])
    coef, *_ = np.linalg.lstsq(a, f, rcond=None)
    resid = f - a @ coef
    dof = max(len(v) - 2, 1)
    s2 = float(resid @ resid) / dof
    cov = s2 * np.linalg.inv(a.T @ a)
    return coef, np.sqrt(np.diag(cov)), math.sqrt(s2)


def fit_branch(axis: str, sign: int, v: np.ndarray, f: np.ndarray, stiction: Estimate, breakaways: list[float],
               vs_guess: float) -> BranchFit:
    """Eq. (5) above the Stribeck region, eq. (6) below it, for one axis and direction.

    The line of eq. (5) is fitted to the points above `STRIBECK_LIMIT_VS` v_s (at least the 3
    fastest), less the Stribeck tail still present there; v_s then comes from a weighted
    log-linear fit of eq. (6) to the points below. The two are iterated (up to 12 times) until
    v_s changes by less than 1e-4 of itself.

    Parameters
    ----------
    axis : str
        "x" or "y".
    sign : int
        +1 or -1: the direction to fit; points of the other sign are ignored.
    v, f : numpy.ndarray
        Steady-state points of both directions (m/s, N), as from `steady_points`.
    stiction : Estimate
        T_s, N: the breakaway level the Stribeck term falls from.
    breakaways : list of float
        The breakaway forces behind `stiction`, N (kept in the result).
    vs_guess : float
        Starting Stribeck velocity, m/s.

    Returns
    -------
    BranchFit

    Raises
    ------
    IdentificationInputError
        Fewer than `MIN_MAP_POINTS` points in this direction, a breakaway level not above the
        fitted Coulomb level, fewer than 2 points in the Stribeck region, or a friction that does
        not fall with speed there.
    """
    name = f"{axis}{DIRECTION_NAMES[sign]}"
    mask = np.sign(v) == sign
    va, fa = np.abs(v[mask]), sign * f[mask]
    if len(va) < MIN_MAP_POINTS:
        raise IdentificationInputError(
            f"{name}: only {len(va)} steady-state point(s) in the friction-velocity map (need {MIN_MAP_POINTS}): "
            "no steady state reached in the velocity-loop steps")
    order = np.argsort(va)
    va, fa = va[order], fa[order]
    vs = vs_guess
    tail = np.zeros_like(va)
    for _ in range(12):
        limit = STRIBECK_LIMIT_VS * vs
        high = va > limit
        if high.sum() < 3:
            high = np.zeros_like(va, bool)
            high[-3:] = True
        # eq. (5) on the points above the region, less what is left of the Stribeck term there
        # (5 % of it at 3 v_s) at the current estimate
        coef, sigma, line_rms = _line_fit(va[high], fa[high] - tail[high])
        tc, td = coef
        level = stiction.value - tc
        if level <= 0:
            raise IdentificationInputError(
                f"{name}: breakaway level {stiction.value:.4g} N is not above the fitted Coulomb level {tc:.4g} N")
        ratio = (fa - tc - td * va) / level
        low = (~high) & (ratio > 0.02) & (ratio <= 1.0)
        if low.sum() < 2:
            raise IdentificationInputError(
                f"{name}: fewer than 2 steady-state points in the Stribeck region below {limit * 1e3:.3g} mm/s "
                f"(slowest steady speed {va[0] * 1e3:.3g} mm/s)")
        y = np.log(ratio[low])
        w = ratio[low] ** 2
        slope = float(np.sum(w * va[low] * y) / np.sum(w * va[low] ** 2))
        if slope >= 0:
            raise IdentificationInputError(f"{name}: the friction does not fall with speed below "
                                           f"{limit * 1e3:.3g} mm/s: no Stribeck effect to fit")
        new_vs = -1.0 / slope
        converged = abs(new_vs - vs) < 1e-4 * vs
        tail = level * np.exp(-va / new_vs)
        vs = new_vs
        if converged:
            break
    resid = y - slope * va[low]
    dof = max(int(low.sum()) - 1, 1)
    s2 = float(np.sum(w * resid ** 2) / dof)
    slope_sigma = math.sqrt(s2 / float(np.sum(w * va[low] ** 2)))
    vs_sigma = slope_sigma / slope ** 2
    return BranchFit(axis, sign, Estimate.from_sigma(tc, sigma[0]), Estimate.from_sigma(td, sigma[1]),
                     Estimate.from_sigma(vs, vs_sigma), stiction, STRIBECK_LIMIT_VS * vs, va, fa, line_rms,
                     math.sqrt(s2), breakaways)


# ---------------------------------------------------------------- breakaway

def breakaway_events(rec: Recording, params: RigParams, axis: str, threshold_counts: int = 2,
                     ) -> tuple[dict[int, list[tuple[float, float]]], list[str]]:
    """Breakaway forces found in the data, per direction, and ramps that never broke away.

    A ramp is a run of samples where the command keeps one sign, its magnitude does not fall (by
    more than half a DAC code) and rises no faster than `MAX_RAMP_V_PER_S`, lasting at least
    `MIN_RAMP_S` with the cart within `threshold_counts` of where it began. It breaks away when
    the cart has moved `threshold_counts` in the ramp's direction within the 5 samples after it.

    Parameters
    ----------
    rec : Recording
        Any recording (command in volts, position in m).
    params : RigParams
        Servo gain (volts -> N), encoder count and DAC resolution.
    axis : str
        "x" or "y".
    threshold_counts : int
        Breakaway threshold, encoder counts (the paper: 2).

    Returns
    -------
    events : dict
        sign (+1, -1) -> list of (force_n, resolution_n): the force midway between the last
        command read at rest and the command at the move, and half that interval plus half a DAC
        code, both N.
    failures : list of str
        One line for each ramp whose command fell below half its last level within 5 samples
        with the cart still not moved.
    """
    count = params.hardware.ball_screw_pitch_m / params.hardware.cart_counts_per_rev
    gain = params.cart[axis].servo_gain_n_per_v
    counts = np.round(rec.position(axis) / count).astype(np.int64)
    u = rec.volts(axis)
    dt = rec.dt
    code = 2.0 * params.hardware.dac_range_v / 2 ** params.hardware.dac_bits
    events: dict[int, list[tuple[float, float]]] = {1: [], -1: []}
    failures: list[str] = []
    n = len(u)
    k = 1
    while k < n:
        # a ramp: |u| non-decreasing, one sign, slow, with the cart at rest where it began
        if u[k] == 0.0:
            k += 1
            continue
        start = k
        sign = 1 if u[k] > 0 else -1
        rest = counts[start]
        while (k + 1 < n and np.sign(u[k + 1]) == sign and abs(u[k + 1]) >= abs(u[k]) - 0.5 * code
               and abs(u[k + 1]) - abs(u[k]) <= MAX_RAMP_V_PER_S * dt + 1.5 * code
               and abs(counts[k + 1] - rest) < threshold_counts):
            k += 1
        end = k                      # last sample of the ramp
        duration = (end - start) * dt
        rise = abs(u[end]) - abs(u[start])
        if duration >= MIN_RAMP_S and rise > 4 * code and rise / duration <= MAX_RAMP_V_PER_S:
            after = counts[end + 1:end + 6]
            moved = np.flatnonzero(sign * (after - rest) >= threshold_counts)
            if moved.size:
                # last sample read at rest, and the command held just before the move was seen
                at_rest = np.flatnonzero(counts[start:end + 1] == rest)
                j = start + int(at_rest[-1]) if at_rest.size else end
                f_low, f_high = abs(u[j]) * gain, abs(u[end]) * gain
                events[sign].append((0.5 * (f_low + f_high), 0.5 * (f_high - f_low) + 0.5 * code * gain))
            elif end + 1 < n and abs(u[min(end + 5, n - 1)]) < 0.5 * abs(u[end]) and \
                    np.all(np.abs(counts[end:end + 6] - rest) < threshold_counts):
                failures.append(f"{axis}{DIRECTION_NAMES[sign]}: the ramp reached {abs(u[end]):.3f} V "
                                f"({abs(u[end]) * gain:.3f} N) at t = {rec.t[end]:.2f} s and the cart never broke "
                                f"away ({threshold_counts} counts)")
        k = end + 1
    return events, failures


# ---------------------------------------------------------------- joint friction

def _turning_points(t: np.ndarray, q: np.ndarray, rate: np.ndarray, half: int) -> list[tuple[int, float, float]]:
    """(sample, time in s, angle in rad) of each turning point of `q`, from a parabola over +-`half` samples."""
    idx = np.flatnonzero(np.sign(rate[1:]) != np.sign(rate[:-1]))
    out = []
    last = -10 * half
    for i in idx:
        if i - last < half:
            continue
        lo, hi = max(0, int(i) - half), min(len(q), int(i) + half + 1)
        c = np.polyfit(t[lo:hi] - t[i], q[lo:hi], 2)
        if c[0] == 0:
            continue
        tp = -c[1] / (2 * c[0])
        if abs(tp) > (hi - lo) * (t[1] - t[0]):
            continue
        out.append((int(i), float(t[i] + tp), float(np.polyval(c, tp))))
        last = i
    return out


def joint_decay(rec: Recording, params: RigParams, angle: str) -> JointFit | None:
    """Eq. (8) from a free oscillation of `angle` with the carts still; None if there is none.

    Between consecutive turning points (opposite signs, both beyond `MIN_OSCILLATION_DEG`, both
    carts within `CART_STILL_M`) the potential energy lost, plus the work the cart did on the
    rod, is set equal to c int(rate^2) + tau (|a0| + |a1|); c and tau are fitted by least
    squares over every run of at least 3 such half cycles (each run's first one dropped).

    Parameters
    ----------
    rec : Recording
        Any recording; a cart-only one gives None.
    params : RigParams
        k1, gravity, the joint radius r and the angle encoder resolution.
    angle : str
        "theta" (with the X cart) or "phi" (with the Y cart).

    Returns
    -------
    JointFit or None
        jc = tau / r (N) and jd = c / r^2 (kg/s); None with fewer than 3 turning points, none
        beyond `MIN_OSCILLATION_DEG`, or fewer than `MIN_HALF_CYCLES` usable half cycles.

    Raises
    ------
    IdentificationInputError
        The amplitude falls by less than 4 encoder counts over the usable half cycles, or the
        fitted viscous or Coulomb term is not positive.
    """
    if not rec.has_angles:
        return None
    q = np.array(rec.angle(angle), float)
    if abs(np.median(q)) > math.pi / 2:          # a hanging rod read by an encoder zeroed upright
        q = q - math.copysign(math.pi, np.median(q))
    axis = AXES[ANGLES.index(angle)]
    x = rec.position(axis)
    dt = rec.dt
    win = 2 * int(round(0.02 / dt)) + 1
    rate = savgol_filter(q, win, 3, deriv=1, delta=dt)
    acc = savgol_filter(q, win, 3, deriv=2, delta=dt)
    xdot = savgol_filter(x, 2 * int(round(0.05 / dt)) + 1, 2, deriv=1, delta=dt)
    points = _turning_points(rec.t, q, rate, int(round(0.05 / dt)))
    min_amp = math.radians(MIN_OSCILLATION_DEG)
    if len(points) < 3 or max(abs(p[2]) for p in points) < min_amp:
        return None
    k1g = params.k1 * params.gravity_m_s2
    rows = []
    for (i0, _t0, a0), (i1, _t1, a1) in zip(points[:-1], points[1:]):
        seg = slice(i0, i1 + 1)
        other = rec.position(AXES[1 - AXES.index(axis)])
        ok = (np.sign(a0) != np.sign(a1) and min(abs(a0), abs(a1)) > min_amp
              and np.ptp(x[seg]) < CART_STILL_M and np.ptp(other[seg]) < CART_STILL_M)
        rows.append((ok, abs(a0), abs(a1), seg))
    # every run of at least 3 usable half cycles in a row (a release; its first one may still be settling)
    runs, run = [], []
    for row in rows + [(False, 0.0, 0.0, None)]:
        if row[0]:
            run.append(row)
            continue
        if len(run) >= 3:
            runs.append(run[1:])
        run = []
    best = [row for r in runs for row in r]
    if len(best) < MIN_HALF_CYCLES:
        return None
    decrease = sum(r[0][1] - r[-1][2] for r in runs)
    if decrease < 4 * math.radians(360.0 / params.hardware.angle_counts_per_rev):
        raise IdentificationInputError(
            f"{angle}: the rod never settles: free oscillation from {math.degrees(runs[0][0][1]):.2f} deg to "
            f"{math.degrees(runs[-1][-1][2]):.2f} deg over {len(best)} half cycles, no decay to fit")
    a_rows, b_rows = [], []
    for _, a0, a1, seg in best:
        s2 = float(np.trapezoid(rate[seg] ** 2, dx=dt))
        s1 = a0 + a1
        lost = k1g * (math.cos(a1) - math.cos(a0))
        qs = q[seg]
        # the work the cart does on the rod, -k1 int(cos q x'' q'), integrated by parts (q' = 0 at both ends)
        cart_work = params.k1 * float(np.trapezoid(xdot[seg] * (acc[seg] * np.cos(qs) - rate[seg] ** 2 * np.sin(qs)),
                                                   dx=dt))
        a_rows.append((s2, s1))
        b_rows.append(lost + cart_work)
    a = np.array(a_rows)
    b = np.array(b_rows)
    coef, *_ = np.linalg.lstsq(a, b, rcond=None)
    resid = b - a @ coef
    s2 = float(resid @ resid) / max(len(b) - 2, 1)
    sigma = np.sqrt(np.diag(s2 * np.linalg.inv(a.T @ a)))
    c, tau = coef
    if c <= 0 or tau <= 0:
        raise IdentificationInputError(
            f"{angle}: the decay does not fit eq. (8) (viscous {c:.3g} N m s/rad, Coulomb {tau:.3g} N m): "
            "the rod never settles the way joint friction makes it")
    r = params.pendulum.joint_radius_m
    amplitudes = np.degrees([row[1] for row in best])
    stop = math.asin(min(1.0, tau / k1g)) / math.radians(360.0 / params.hardware.angle_counts_per_rev)
    return JointFit(angle, Estimate.from_sigma(tau / r, sigma[1] / r),
                    Estimate.from_sigma(c / r ** 2, sigma[0] / r ** 2), len(best), amplitudes, math.sqrt(s2), stop)


# ---------------------------------------------------------------- everything

def identify(recordings: list[Recording], params: RigParams, breakaway_counts: int = 2) -> Identification:
    """Fit every axis, direction and angle the recordings hold; all of them must be there.

    Parameters
    ----------
    recordings : list of Recording
        Cart session(s) and joint session(s), in any order.
    params : RigParams
        The base rig (masses, servo gains, k1, joint radius; friction only as a starting guess).
    breakaway_counts : int
        Breakaway threshold, encoder counts.

    Returns
    -------
    Identification
        Every (axis, sign) branch and every angle; for a joint, the fit with the most half cycles.

    Raises
    ------
    IdentificationInputError
        A ramp that never broke away, too few steady-state points or no breakaway ramp for a
        branch, no free oscillation for an angle, or any error of `fit_branch` and `joint_decay`.
    """
    result = Identification(sources=[r.source for r in recordings])
    for axis in AXES:
        vs_all, fs_all = [], []
        events: dict[int, list[tuple[float, float]]] = {1: [], -1: []}
        failures: list[str] = []
        for rec in recordings:
            v, f = steady_points(rec, params, axis)
            vs_all.append(v)
            fs_all.append(f)
            ev, fail = breakaway_events(rec, params, axis, breakaway_counts)
            for s in (1, -1):
                events[s].extend(ev[s])
            failures.extend(fail)
        if failures:
            raise IdentificationInputError(failures[0])
        v, f = np.concatenate(vs_all), np.concatenate(fs_all)
        for sign in (1, -1):
            name = f"{axis}{DIRECTION_NAMES[sign]}"
            steady = int(np.sum(np.sign(v) == sign))
            if steady < MIN_MAP_POINTS:
                raise IdentificationInputError(
                    f"{name}: only {steady} steady-state point(s) in the friction-velocity map (need "
                    f"{MIN_MAP_POINTS}): no steady state reached in the velocity-loop steps")
            if not events[sign]:
                raise IdentificationInputError(f"{name}: no breakaway ramp in the data (T_s cannot be identified)")
            forces = np.array([e[0] for e in events[sign]])
            resolution = max(e[1] for e in events[sign])
            spread = float(np.std(forces, ddof=1)) if len(forces) > 1 else 0.0
            stiction = Estimate.from_sigma(float(forces.mean()), max(spread, resolution / 1.96))
            branch = params.cart[axis].friction.positive if sign > 0 else params.cart[axis].friction.negative
            result.branches[(axis, sign)] = fit_branch(axis, sign, v, f, stiction, list(forces),
                                                       branch.stribeck_velocity_m_s)
    for angle in ANGLES:
        fits = [fit for fit in (joint_decay(rec, params, angle) for rec in recordings) if fit is not None]
        if not fits:
            raise IdentificationInputError(
                f"{angle}: no free oscillation of the hanging rod with the carts still (need {MIN_HALF_CYCLES} half "
                f"cycles beyond {MIN_OSCILLATION_DEG:g} deg)")
        result.joints[angle] = max(fits, key=lambda j: j.half_cycles)
    return result
