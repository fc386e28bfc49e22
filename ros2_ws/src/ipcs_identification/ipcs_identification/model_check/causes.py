"""Candidate physical causes: each one a parametrised extension of the shared rig model.

Every extension is a change to `RigParams` (its friction, masses, joint constants or its
`imperfections`), so a fitted extension is directly a parameter file the simulator accepts.
Fitting uses the equation error of `residuals.EquationError`: an extension changes the
model side by a known response to its parameters (exactly linear for forces on the carts and
joints, linearised for encoder offsets, a 1-D search for the nonlinear parameter of delays, dead
zones, Stribeck velocities, cogging periods and backlash).  Parameters are fitted on the training
samples only, on the channels of the cause's own axis.  The returned residual is that of the
extended model: computed from the same responses where they are exact (tests check it against a
fresh evaluation of the written parameters), re-evaluated otherwise.

Every `fit_<cause>(f, axis)` takes the recording's `Fitter` (training samples and weights) and the axis
("x" or "y", or the angle "theta"/"phi" for the angle causes), and returns a `Candidate`: the fitted
extension, its parameters and its residual.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import lsq_linear, minimize_scalar
from scipy.sparse import csr_matrix

from ipcs_model.params import ANGLES, AXES, RigParams, TustinBranch

from .residuals import MAX_DELAY_S, EquationError, driver_volts

CART_CAUSES = ("stribeck", "coulomb_asymmetry", "viscous", "dac_offset", "dac_deadzone", "servo_gain",
               "cart_mass", "cable_spring", "cogging", "backlash")
ANGLE_CAUSES = ("encoder_offset", "joint_friction")
GLOBAL_CAUSES = ("input_delay",)
CAUSES = GLOBAL_CAUSES + ANGLE_CAUSES + CART_CAUSES
# The parameter each cause is judged by (its size and its report line).
MAIN_PARAMETER = {
    "input_delay": "delay_s", "encoder_offset": None, "stribeck": "stribeck_level_n",
    "coulomb_asymmetry": None, "viscous": "td_n_s_per_m", "dac_offset": "offset_v", "dac_deadzone": "width_v",
    "servo_gain": "gain_ratio", "cart_mass": "mass_kg", "cable_spring": "k_n_per_m", "cogging": "amplitude_n",
    "joint_friction": "jc_n", "backlash": "width_m"}

# Search ranges for the nonlinear parameters (physically plausible, wide).
DEADZONE_MAX_V = 1.0
STRIBECK_VELOCITY_RANGE_M_S = (5e-5, 0.05)
COGGING_PERIOD_RANGE_M = (0.001, 0.025)
COGGING_SEARCH_STRIDE = 3
COGGING_GRID_CHUNK = 64          # trial periods per sparse product of the grid search
BACKLASH_MAX_M = 5e-4
ENCODER_STEP_RAD = 1e-3
# Searches over a nonlinear parameter of a cart cause look at the cart channels only.
CART_GROUP = ("cart",)
CART_COLS = [0, 1]


@dataclass
class Candidate:
    """One fitted extension.

    Attributes
    ----------
    cause : str
        Its name (one of CAUSES).
    axis : str or None
        "x", "y", "theta", "phi", "both", or None.
    values : dict of str to float
        The fitted values, named with their units.
    n_params : int
        Parameters fitted (for the score's penalty).
    params : RigParams
        The extended model.
    residual : numpy.ndarray
        Residual of the extended model, (n_out, channels).
    channels : tuple of str
        The channels the cause acts on (its gain metric).
    ee : EquationError or None
        The analysis of the corrected measurements, when the measured side changes (backlash).
    score, held_cost, own_reduction, block_wins : float
        Held-out figures filled in by `analysis.check` (NaN before).
    """

    cause: str
    axis: str | None
    values: dict[str, float]
    n_params: int
    params: RigParams
    residual: np.ndarray                      # residual of the extended model, (n_out, channels)
    channels: tuple[str, ...]                 # the channels the cause acts on (its gain metric)
    ee: EquationError | None = field(default=None, repr=False)   # when the measured side changes (backlash)
    score: float = float("nan")
    held_cost: float = float("nan")
    own_reduction: float = float("nan")
    block_wins: float = float("nan")
    own_drop_n: float = float("nan")          # held-out RMS on its channels, nominal minus extended (N, N m)
    resolution_n: float = 0.0                 # one DAC step's force on its cart channels (N)
    # name -> {"low", "high", "nominal", "excludes_nominal"}: filled for the candidates judged (analysis)
    intervals: dict[str, dict[str, float]] = field(default_factory=dict)
    moved: bool | None = None                 # a judged parameter's interval excludes its nominal value

    @property
    def label(self) -> str:
        """The cause with its axis, e.g. "stribeck/x"."""
        return self.cause if self.axis in (None, "both") else f"{self.cause}/{self.axis}"


class Fitter:
    """Weighted least squares on the training samples of one EquationError.

    Parameters
    ----------
    ee : EquationError
        The analysis of the recording.
    train : numpy.ndarray
        Training mask over the output samples.
    weights : numpy.ndarray
        (n_out, channels), the inverse variance of each residual sample.
    cols : list of int or None
        The channels fitted (default all).
    """

    def __init__(self, ee: EquationError, train: np.ndarray, weights: np.ndarray, cols=None):
        """Keep the training rows and the square roots of their weights."""
        self.ee, self.train, self.w = ee, train, np.sqrt(weights[train])
        self.weights, self.cols = weights, cols
        self.r0 = ee.baseline

    def on(self, cols) -> Fitter:
        """The same fitter restricted to some channels.

        Parameters
        ----------
        cols : Iterable of int
            Channel indices.

        Returns
        -------
        Fitter
            The restricted fitter.
        """
        return Fitter(self.ee, self.train, self.weights, list(cols))

    def on_axis(self, axis: str) -> tuple[Fitter, EquationError, RigParams]:
        """The start of every one-axis fit: this fitter on `subsystem(ee, axis)`, its analysis and model.

        Parameters
        ----------
        axis : str
            "x" or "y".

        Returns
        -------
        tuple of (Fitter, EquationError, RigParams)
            The restricted fitter, its EquationError and the parameters under test.
        """
        f = self.on(subsystem(self.ee, axis))
        return f, f.ee, f.ee.params

    def _rows(self, r: np.ndarray, cols=None) -> np.ndarray:
        cols = self.cols if cols is None else cols
        if cols is None:
            return (r[self.train] * self.w).ravel()
        return (r[self.train][:, cols] * self.w[:, cols]).ravel()

    def cost(self, r: np.ndarray, cols=None) -> float:
        """Weighted training cost, optionally on some channels only (the others left out).

        Parameters
        ----------
        r : numpy.ndarray
            Residual (n_out, channels).
        cols : list of int or None
            Channels; None for the fitter's own.

        Returns
        -------
        float
            Sum of weighted squares.
        """
        return float(np.sum(self._rows(r, cols) ** 2))

    def linear(self, r: np.ndarray, regressors: list[np.ndarray], lower=None, upper=None, cols=None) -> np.ndarray:
        """Coefficients c minimising |r - sum c_i g_i| on the training samples, within bounds.

        Parameters
        ----------
        r : numpy.ndarray
            Residual (n_out, channels).
        regressors : list of numpy.ndarray
            Responses g_i, each shaped like `r`.
        lower, upper : array_like or None
            Bounds per coefficient; None for unbounded.
        cols : list of int or None
            Channels; None for the fitter's own.

        Returns
        -------
        numpy.ndarray
            The coefficients.
        """
        a = np.column_stack([self._rows(g, cols) for g in regressors])
        b = self._rows(r, cols)
        lo = np.full(len(regressors), -np.inf) if lower is None else np.asarray(lower, float)
        hi = np.full(len(regressors), np.inf) if upper is None else np.asarray(upper, float)
        scale = np.linalg.norm(a, axis=0)
        scale[scale == 0] = 1.0
        c = np.linalg.lstsq(a / scale, b, rcond=None)[0] / scale
        if np.all((c >= lo) & (c <= hi)):
            return c
        if len(c) == 1:        # a convex 1-D quadratic: the bound nearest the optimum
            return np.clip(c, lo, hi)
        return lsq_linear(a / scale, b, bounds=(lo * scale, hi * scale)).x / scale

    def scalar(self, objective: Callable[[float], float], lo: float, hi: float, grid: int = 24,
               log: bool = False, grid_objective: Callable[[np.ndarray], np.ndarray] | None = None) -> float:
        """Minimise a 1-D training cost: coarse grid, then a bounded refinement around the best point.

        Parameters
        ----------
        objective : Callable[[float], float]
            The cost of a parameter value.
        lo, hi : float
            Search interval.
        grid : int
            Points of the coarse grid.
        log : bool
            Geometric instead of linear grid.
        grid_objective : Callable[[numpy.ndarray], numpy.ndarray] or None
            The same cost at many values at once (for the coarse grid), if the objective has one.

        Returns
        -------
        float
            The best parameter value.
        """
        points = np.geomspace(lo, hi, grid) if log else np.linspace(lo, hi, grid)
        costs = list(grid_objective(points)) if grid_objective else [objective(p) for p in points]
        i = int(np.argmin(costs))
        a, b = points[max(i - 1, 0)], points[min(i + 1, grid - 1)]
        if a == b:
            return float(points[i])
        res = minimize_scalar(objective, bounds=(a, b), method="bounded", options={"xatol": (b - a) * 1e-3})
        return float(res.x) if res.fun <= costs[i] else float(points[i])


def subsystem(ee: EquationError, axis: str) -> list[int]:
    """The channels of one axis's decoupled subsystem of eq. (13): its cart and the angle it drives.

    A cause on one axis is fitted on these only: the other axis's residual is not white noise, and
    the tiny cross-coupling would let its structured errors steer the fit.

    Parameters
    ----------
    ee : EquationError
        The analysis.
    axis : str
        "x" or "y".

    Returns
    -------
    list of int
        Channel indices (the cart only for a cart-only recording).
    """
    i = AXES.index(axis)
    return [i, 2 + i] if ee.rec.has_angles else [i]


def _with_imperfection(params: RigParams, axis: str, **changes) -> RigParams:
    imp = params.imperfections
    return params.with_changes(imperfections=replace(imp, **{axis: replace(getattr(imp, axis), **changes)}))


def _with_branches(params: RigParams, axis: str, positive: TustinBranch, negative: TustinBranch) -> RigParams:
    cart = dict(params.cart)
    cart[axis] = replace(cart[axis], friction=replace(cart[axis].friction, positive=positive, negative=negative))
    return params.with_changes(cart=cart)


def _cart_force(ee: EquationError, axis: str, values: np.ndarray) -> np.ndarray:
    """Sampled generalised forces (channels, n) with `values` on one cart."""
    out = np.zeros((len(ee.channels), ee.rec.n))
    out[AXES.index(axis)] = values
    return out


def _held_force(axis: str, values: np.ndarray) -> np.ndarray:
    out = np.zeros((2, len(values)))
    out[AXES.index(axis)] = values
    return out


def _candidate(cause, axis, values, n, params, ee, channels, residual=None, own_ee=None) -> Candidate:
    source = own_ee or ee
    r = source.residual(params) if residual is None else residual
    return Candidate(cause, axis, values, n, params, r, channels, own_ee)


# ---------------------------------------------------------------------------- global

def fit_input_delay(f: Fitter, near: float | None = None) -> Candidate:
    """Fit one input delay of both drives (1-D search up to MAX_DELAY_S).

    Parameters
    ----------
    f : Fitter
        The recording's fitter (training samples and weights).
    near : float or None
        If given (s), search only [0, 2 near + 1 ms] on a coarser grid (the intervals' per-block
        refits).
    """
    ee, p = f.ee, f.ee.params
    drive = np.vstack([ee.drive_force_samples(p, a) for a in AXES])
    at_zero = ee.response(held=drive, groups=CART_GROUP)

    def residual(d):       # the search looks at the carts only: they carry nearly all the information
        return f.r0 - (ee.response(held=drive, delay_s=d, groups=CART_GROUP) - at_zero)

    top, grid = (MAX_DELAY_S, 31) if near is None else (min(MAX_DELAY_S, 2.0 * near + 1e-3), 9)
    d = f.scalar(lambda d: f.cost(residual(d), CART_COLS), 0.0, top, grid=grid)
    params = p.with_changes(imperfections=replace(p.imperfections, input_delay_s=d))
    return _candidate("input_delay", "both", {"delay_s": d}, 1, params, ee, ("x", "y"))


# ---------------------------------------------------------------------------- angles

def fit_encoder_offsets(f: Fitter) -> list[Candidate]:
    """Fit the zero offsets of the angle encoders, each alone and both together.

    Parameters
    ----------
    f : Fitter
        The recording's fitter (training samples and weights).

    Returns
    -------
    list of Candidate
        One candidate per angle and one for both.
    """
    ee, p = f.ee, f.ee.params
    regs = {}
    for angle in ANGLES:
        shifted = ee.offset_derivative_terms(angle, ENCODER_STEP_RAD)
        regs[angle] = (f.r0 - ee.residual(p, mass_terms=shifted)) / ENCODER_STEP_RAD
    out = []
    for which in (("theta",), ("phi",), ANGLES):
        cols = sorted(c for a in which for c in subsystem(ee, AXES[ANGLES.index(a)]))
        c = f.linear(f.r0, [regs[a] for a in which], cols=cols)
        offsets = {"theta": 0.0, "phi": 0.0} | dict(zip(which, map(float, c)))
        params = p.with_changes(imperfections=replace(p.imperfections, encoder_offset_rad=offsets))
        axis = which[0] if len(which) == 1 else "both"
        # First order in the offset (a degree changes sin by 1e-4 relative): no new pass over the data.
        residual = f.r0 - sum(ci * regs[a] for ci, a in zip(c, which))
        out.append(_candidate("encoder_offset", axis, {"theta_offset_rad": offsets["theta"],
                                                       "phi_offset_rad": offsets["phi"]},
                              len(which), params, ee, which, residual=residual))
    return out


def fit_joint_friction(f: Fitter, angle: str) -> Candidate:
    """Fit eq. (8)'s joint Coulomb level jc; jd stays nominal.

    In balancing the joint rates are a tenth of a count per sample, so the viscous torque is a few
    per cent of the Coulomb one, and with the rate estimated from 0.05 deg counts the two regressors
    are nearly collinear: a joint fit of both trades one for the other.  (The angle rows of the
    residual hold no cart force, so the fit sees the joint alone.)

    Parameters
    ----------
    f : Fitter
        The recording's fitter (training samples and weights).
    angle : str
        "theta" or "phi".
    """
    f, ee, p = f.on_axis(AXES[ANGLES.index(angle)])
    pend = p.pendulum
    col = 2 + ANGLES.index(angle)
    s = np.zeros((len(ee.channels), ee.rec.n))
    s[col] = pend.joint_radius_m * ee.joint_sign(angle)
    g = ee.response(sampled=s)     # the model has -tau: more Coulomb torque takes g away from it
    jc0 = pend.joint_coulomb_n[angle]
    # residual(jc) = r0 + (jc - jc0) g
    jc = float(f.linear(f.r0 - jc0 * g, [-g], lower=[0.0])[0])
    params = p.with_changes(pendulum=replace(pend, joint_coulomb_n={**pend.joint_coulomb_n, angle: jc}))
    return _candidate("joint_friction", angle, {"jc_n": jc, "jd_kg_per_s": pend.joint_viscous_kg_per_s[angle]}, 1,
                      params, ee, (angle,), residual=f.r0 + (jc - jc0) * g)


# ---------------------------------------------------------------------------- carts

def _friction_response(ee: EquationError, axis: str, values: np.ndarray, groups=None) -> np.ndarray:
    """Response to extra friction `values` (N, signed like eq. (7)) on a sliding cart."""
    return -ee.response(sampled=_cart_force(ee, axis, values), groups=groups)


def fit_stribeck(f: Fitter, axis: str, velocity_m_s: float | None = None) -> Candidate:
    """Fit a Stribeck level and velocity of one cart (both directions alike).

    Parameters
    ----------
    velocity_m_s : float or None
        If given, keep the Stribeck velocity there and fit the level only.
    """
    f, ee, p = f.on_axis(axis)
    fr = p.cart[axis].friction
    speed = np.abs(ee.velocity(axis))
    alpha = ee.positive_fraction(axis)          # the direction, as the model splits it
    sign = 2.0 * alpha - 1.0
    pos, neg = fr.positive, fr.negative
    nominal = (alpha * (pos.stiction_n - pos.coulomb_n) * np.exp(-speed / pos.stribeck_velocity_m_s)
               - (1.0 - alpha) * (neg.stiction_n - neg.coulomb_n) * np.exp(-speed / neg.stribeck_velocity_m_s))
    r_without = f.r0 - _friction_response(ee, axis, -nominal)   # residual of the model without its Stribeck term

    def fit(vs, groups=None):
        g = _friction_response(ee, axis, sign * np.exp(-speed / vs), groups)
        level = f.linear(r_without, [g], lower=[0.0], cols=[AXES.index(axis)] if groups else None)[0]
        return level, r_without - level * g

    vs = velocity_m_s or f.scalar(lambda s: f.cost(fit(s, CART_GROUP)[1], [AXES.index(axis)]),
                                  *STRIBECK_VELOCITY_RANGE_M_S, grid=24, log=True)
    level, residual = fit(vs)
    level = float(level)
    params = _with_branches(p, axis, replace(pos, stiction_n=pos.coulomb_n + level, stribeck_velocity_m_s=vs),
                            replace(neg, stiction_n=neg.coulomb_n + level, stribeck_velocity_m_s=vs))
    values = {"stribeck_level_n": level, "stribeck_velocity_m_s": vs,
              "ts_pos_n": pos.coulomb_n + level, "ts_neg_n": neg.coulomb_n + level}
    return _candidate("stribeck", axis, values, 2, params, ee, (axis,), residual=residual)


def fit_coulomb(f: Fitter, axis: str) -> Candidate:
    """Fit the two directions' Coulomb levels of one cart (an asymmetry)."""
    f, ee, p = f.on_axis(axis)
    alpha = ee.positive_fraction(axis)
    g_pos = _friction_response(ee, axis, alpha)
    g_neg = _friction_response(ee, axis, -(1.0 - alpha))
    pos, neg = p.cart[axis].friction.positive, p.cart[axis].friction.negative
    d_pos, d_neg = f.linear(f.r0, [g_pos, g_neg], lower=[-pos.coulomb_n, -neg.coulomb_n])
    tc_pos, tc_neg = pos.coulomb_n + float(d_pos), neg.coulomb_n + float(d_neg)
    # The Stribeck hump keeps its height: the whole curve of each direction shifts.
    params = _with_branches(p, axis, replace(pos, coulomb_n=tc_pos, stiction_n=pos.stiction_n + float(d_pos)),
                            replace(neg, coulomb_n=tc_neg, stiction_n=neg.stiction_n + float(d_neg)))
    residual = f.r0 - d_pos * g_pos - d_neg * g_neg
    return _candidate("coulomb_asymmetry", axis, {"tc_pos_n": tc_pos, "tc_neg_n": tc_neg}, 2, params, ee, (axis,),
                      residual=residual)


def fit_viscous(f: Fitter, axis: str) -> Candidate:
    """Fit both directions' viscous coefficients scaled by one factor.

    Their ratio is kept (a change of lubricant or temperature thickens both); reported as their mean,
    like the DOB's nominal Td.
    """
    f, ee, p = f.on_axis(axis)
    speed, alpha = np.abs(ee.velocity(axis)), ee.positive_fraction(axis)
    pos, neg = p.cart[axis].friction.positive, p.cart[axis].friction.negative
    g = _friction_response(ee, axis, (alpha * pos.viscous_n_s_per_m - (1.0 - alpha) * neg.viscous_n_s_per_m) * speed)
    # residual(scale) = r0 - (scale - 1) g
    scale = 1.0 + float(f.linear(f.r0, [g], lower=[-1.0])[0])
    params = _with_branches(p, axis, replace(pos, viscous_n_s_per_m=scale * pos.viscous_n_s_per_m),
                            replace(neg, viscous_n_s_per_m=scale * neg.viscous_n_s_per_m))
    return _candidate("viscous", axis, {"td_n_s_per_m": scale * p.nominal_viscous(axis), "scale": scale}, 1,
                      params, ee, (axis,), residual=f.r0 - (scale - 1.0) * g)


def fit_dac_offset(f: Fitter, axis: str) -> Candidate:
    """Fit a constant offset of one axis's DAC output, in V."""
    f, ee, p = f.on_axis(axis)
    imp = getattr(p.imperfections, axis)
    gain = p.cart[axis].servo_gain_n_per_v * imp.servo_gain_ratio
    g = ee.response(held=_held_force(axis, np.full(ee.rec.n, gain)), delay_s=p.imperfections.input_delay_s)
    offset = float(f.linear(f.r0, [g])[0])
    params = _with_imperfection(p, axis, dac_offset_v=imp.dac_offset_v + offset)
    exact = None if imp.dac_deadzone_v else f.r0 - offset * g     # without a dead zone an offset is linear
    return _candidate("dac_offset", axis, {"offset_v": imp.dac_offset_v + offset}, 1, params, ee, (axis,),
                      residual=exact)


def fit_dac_deadzone(f: Fitter, axis: str, near: float | None = None) -> Candidate:
    """Fit the dead zone of one axis's servo driver, in V (1-D search).

    Parameters
    ----------
    near : float or None
        If given (V), search only [0, 2 near + 10 mV] on a coarser grid (the intervals' per-block
        refits).
    """
    f, ee, p = f.on_axis(axis)
    imp = getattr(p.imperfections, axis)
    gain = p.cart[axis].servo_gain_n_per_v * imp.servo_gain_ratio
    u = ee.rec.volts(axis) + imp.dac_offset_v
    nominal = driver_volts(imp, ee.rec.volts(axis))
    delay = p.imperfections.input_delay_s

    def residual(width, groups=CART_GROUP):
        with_zone = np.sign(u) * np.maximum(np.abs(u) - width, 0.0)
        return f.r0 - ee.response(held=_held_force(axis, gain * (with_zone - nominal)), delay_s=delay,
                                  groups=groups)

    top, grid = (DEADZONE_MAX_V, 41) if near is None else (min(DEADZONE_MAX_V, 2.0 * near + 0.01), 11)
    width = f.scalar(lambda w: f.cost(residual(w), [AXES.index(axis)]), 0.0, top, grid=grid)
    params = _with_imperfection(p, axis, dac_deadzone_v=width)
    return _candidate("dac_deadzone", axis, {"width_v": width}, 1, params, ee, (axis,),
                      residual=residual(width, None))


def fit_servo_gain(f: Fitter, axis: str) -> Candidate:
    """Fit the ratio of one axis's true servo gain to the nominal one."""
    f, ee, p = f.on_axis(axis)
    drive = ee.drive_force_samples(p, axis)
    g = ee.response(held=_held_force(axis, drive), delay_s=p.imperfections.input_delay_s)
    ratio0 = getattr(p.imperfections, axis).servo_gain_ratio
    # residual(ratio) = r0 - (ratio/ratio0 - 1) g
    scale = float(f.linear(f.r0, [g], lower=[-0.9])[0])
    ratio = float(np.clip(ratio0 * (1.0 + scale), 0.1, 10.0))
    params = _with_imperfection(p, axis, servo_gain_ratio=ratio)
    return _candidate("servo_gain", axis, {"gain_ratio": ratio}, 1, params, ee, (axis,),
                      residual=f.r0 - (ratio / ratio0 - 1.0) * g)


def fit_cart_mass(f: Fitter, axis: str) -> Candidate:
    """Fit extra mass on one cart, in kg."""
    f, ee, p = f.on_axis(axis)
    i = AXES.index(axis)
    a_out = ee.mass_terms[0][ee.out]
    # True masses M + dm e e^T: the nominal model misses -dm M^-1 e xdd, so r = r0 + dm g.
    g = a_out[:, :, i] * ee.measured[:, [i]]
    if ee.rec.has_angles:
        g[:, 2:] = 0.0          # the angle rows (force form) do not contain the cart's mass
    m0 = p.cart[axis].mass_kg
    dm = float(f.linear(f.r0, [-g], lower=[-0.9 * m0])[0])
    cart = dict(p.cart)
    cart[axis] = replace(cart[axis], mass_kg=m0 + dm)
    params = p.with_changes(cart=cart)
    return _candidate("cart_mass", axis, {"mass_kg": m0 + dm}, 1, params, ee, (axis,),
                      residual=ee.residual(params, mass_terms=ee.mass_terms_with_cart_mass(axis, dm)))


def fit_cable_spring(f: Fitter, axis: str) -> Candidate:
    """Fit a cable spring pulling one cart toward the centre, in N/m."""
    f, ee, p = f.on_axis(axis)
    x = ee.q[:, AXES.index(axis)]
    g = ee.response(sampled=_cart_force(ee, axis, -x))
    k0 = getattr(p.imperfections, axis).cable_spring_n_per_m
    dk = float(f.linear(f.r0, [g], lower=[-k0])[0])
    params = _with_imperfection(p, axis, cable_spring_n_per_m=k0 + dk)
    return _candidate("cable_spring", axis, {"k_n_per_m": k0 + dk}, 1, params, ee, (axis,), residual=f.r0 - dk * g)


def fit_cogging(f: Fitter, axis: str, period_m: float | None = None) -> Candidate:
    """Fit a position-periodic cogging force of one cart, F = -A sin(2 pi x / P + phase).

    The period comes from a search over the position-domain spectrum of the residual (one
    projection on the sine and cosine per trial period), amplitude and phase from a linear fit.
    The phase is free because a rig's magnets sit wherever they sit relative to the encoder's zero.

    Parameters
    ----------
    period_m : float or None
        If given, keep the period there and fit amplitude and phase only.
    """
    f, ee, p = f.on_axis(axis)
    i = AXES.index(axis)
    x = ee.q[:, i]
    moving = ee.moving(axis)
    # The period search uses the cart's own channel only, on every third training sample (the
    # smoothed residual is far slower than the sampling): one windowed sum per trial period.
    train = np.flatnonzero(f.train)[::COGGING_SEARCH_STRIDE]
    w = np.sqrt(f.weights[train, i])
    gain = ee.inverse_mass_out[train, i, i] * w
    target = f.r0[train, i] * w
    kernel = ee.kernels["cart"]
    # Row j of `smoothing` holds the kernel window of training sample j times its gain and the moving
    # mask, over the samples some window touches: one sparse product per trial period.
    window = (ee.out[train] - kernel.n)[:, None] + np.arange(len(kernel.k))
    touched, column = np.unique(window, return_inverse=True)
    entries = (moving[window] * kernel.k) * gain[:, None]
    smoothing = csr_matrix((entries.ravel(), column.ravel(), np.arange(0, window.size + 1, window.shape[1])),
                           shape=(len(train), len(touched)))
    x_touched = x[touched]

    def search_cost(period):
        arg = 2.0 * np.pi * x_touched / period
        g = -(smoothing @ np.column_stack([np.sin(arg), np.cos(arg)]))
        coef = np.linalg.lstsq(g, target, rcond=None)[0]
        return float(np.sum((target - g @ coef) ** 2))

    def search_costs(periods):
        """search_cost at many periods: one sparse product per chunk, the 2 x 2 normal equations per period."""
        out = []
        for chunk in np.array_split(periods, max(1, len(periods) // COGGING_GRID_CHUNK)):
            arg = 2.0 * np.pi * x_touched[:, None] / chunk[None, :]
            g = -(smoothing @ np.hstack([np.sin(arg), np.cos(arg)]))
            gs, gc = g[:, :len(chunk)], g[:, len(chunk):]
            ss, cc, sc = np.sum(gs * gs, 0), np.sum(gc * gc, 0), np.sum(gs * gc, 0)
            ts, tc = target @ gs, target @ gc
            det = ss * cc - sc * sc
            a_sin, a_cos = (cc * ts - sc * tc) / det, (ss * tc - sc * ts) / det
            residual = target[:, None] - gs * a_sin - gc * a_cos
            out.append(np.sum(residual * residual, 0))
        return np.concatenate(out)

    lo, hi = COGGING_PERIOD_RANGE_M
    travel = float(np.ptp(x))
    # The cost oscillates in the period with a spacing of about P^2 / travel: grid finer than that.
    grid = int(np.clip(4.0 * travel * (1.0 / lo - 1.0 / hi), 24, 400))
    period = period_m or f.scalar(search_cost, lo, hi, grid=grid, log=True, grid_objective=search_costs)
    arg = 2.0 * np.pi * x / period
    g_sin = ee.response(sampled=_cart_force(ee, axis, -np.sin(arg)))
    g_cos = ee.response(sampled=_cart_force(ee, axis, -np.cos(arg)))
    a_sin, a_cos = (float(v) for v in f.linear(f.r0, [g_sin, g_cos]))
    amp, phase = float(np.hypot(a_sin, a_cos)), float(np.arctan2(a_cos, a_sin))
    # The parameter file has no phase: it gets the amplitude and period (exact when the phase is 0).
    params = _with_imperfection(p, axis, cogging_amplitude_n=amp, cogging_period_m=period)
    return _candidate("cogging", axis, {"amplitude_n": amp, "period_m": period, "phase_rad": phase}, 3, params,
                      ee, (axis,), residual=f.r0 - a_sin * g_sin - a_cos * g_cos)


def fit_backlash(f: Fitter, axis: str) -> Candidate:
    """Fit the backlash between one axis's motor encoder and its cart, in m (1-D search)."""
    f, ee, p = f.on_axis(axis)
    i = AXES.index(axis)
    # The encoder reads the motor, half the play ahead of the cart on the side the drive pushes;
    # the measurement at sample k follows the command held over the sample before.
    side = np.concatenate([[0.0], ee.drive_side(p, axis)[:-1]])
    lead = np.zeros((ee.rec.n, 2))
    lead[:, i] = 0.5 * side

    def corrected(width):
        return ee.with_cart_positions(ee.q[:, :2] - width * lead)

    def cost(width):
        # Exact: the correction also moves the velocity estimate, the friction signs and the stuck
        # samples, which matter when the drive force chatters across zero.
        return f.cost(corrected(width).residual(p, groups=CART_GROUP), [i]) if width > 0 else f.cost(f.r0, [i])

    grid = np.concatenate([[0.0], BACKLASH_MAX_M * 2.0 ** -np.arange(0, 9, 1.5)[::-1]])
    costs = [cost(w) for w in grid]
    k = int(np.argmin(costs))
    width = float(grid[k])
    if k > 0:
        lo, hi = grid[k - 1], grid[min(k + 1, len(grid) - 1)]
        res = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": (hi - lo) * 0.01})
        if res.fun < costs[k]:
            width = float(res.x)
    best = corrected(width)
    params = _with_imperfection(p, axis, backlash_m=width)
    return _candidate("backlash", axis, {"width_m": width}, 1, params, ee, (axis,),
                      residual=best.residual(p), own_ee=best)


CART_FITTERS = {"stribeck": fit_stribeck, "coulomb_asymmetry": fit_coulomb, "viscous": fit_viscous,
                "dac_offset": fit_dac_offset, "dac_deadzone": fit_dac_deadzone, "servo_gain": fit_servo_gain,
                "cart_mass": fit_cart_mass, "cable_spring": fit_cable_spring, "cogging": fit_cogging,
                "backlash": fit_backlash}


def fit_candidates(f: Fitter, progress: Callable[[str], None] = lambda s: None) -> list[Candidate]:
    """Every cause on every axis it can act on.

    Parameters
    ----------
    f : Fitter
        The recording's fitter (training samples and weights).
    progress : Callable[[str], None]
        Receives the name of each cause before its fit.

    Returns
    -------
    list of Candidate
        Unscored candidates.
    """
    out = []
    progress("input_delay")
    out.append(fit_input_delay(f))
    if f.ee.rec.has_angles:
        progress("encoder_offset")
        out.extend(fit_encoder_offsets(f))
        for angle in ANGLES:
            progress(f"joint_friction/{angle}")
            out.append(fit_joint_friction(f, angle))
    for cause, fitter in CART_FITTERS.items():
        for axis in AXES:
            progress(f"{cause}/{axis}")
            out.append(fitter(f, axis))
    return out


def refit(f: Fitter, like: Candidate) -> Candidate:
    """Fit the cause of `like` again on the samples `f` selects (the intervals' per-block fits).

    A secondary nonlinear parameter (Stribeck velocity, cogging period) is kept at `like`'s value,
    a main nonlinear one (delay, dead zone) is searched near it.

    Parameters
    ----------
    f : Fitter
        The fitter whose samples and weights the fit uses (e.g. one block).
    like : Candidate
        The candidate fitted on the whole training half; gives the cause, axis and start values.

    Returns
    -------
    Candidate
        The same cause fitted on `f`'s samples.
    """
    cause, axis, values = like.cause, like.axis, like.values
    if cause == "input_delay":
        return fit_input_delay(f, near=values["delay_s"])
    if cause == "encoder_offset":
        return next(c for c in fit_encoder_offsets(f) if c.axis == axis)
    if axis is None:
        raise ValueError(f"{cause}: a per-axis cause without an axis")
    if cause == "joint_friction":
        return fit_joint_friction(f, axis)
    if cause == "stribeck":
        return fit_stribeck(f, axis, velocity_m_s=values["stribeck_velocity_m_s"])
    if cause == "cogging":
        return fit_cogging(f, axis, period_m=values["period_m"])
    if cause == "dac_deadzone":
        return fit_dac_deadzone(f, axis, near=values["width_v"])
    return CART_FITTERS[cause](f, axis)


def judged_parameters(cause: str, axis: str | None) -> tuple[str, ...]:
    """The physical parameters whose move away from nominal names the cause.

    Parameters
    ----------
    cause : str
        The candidate's cause (one of CAUSES).
    axis : str or None
        Its axis ("x", "y", "theta", "phi"), None for a cause of both axes.

    Returns
    -------
    tuple of str
        The parameter names (keys of the candidate's `values`).
    """
    if cause == "encoder_offset":
        return (f"{axis}_offset_rad",) if axis in ANGLES else ("theta_offset_rad", "phi_offset_rad")
    if cause == "coulomb_asymmetry":
        return ("tc_pos_n", "tc_neg_n")
    main = MAIN_PARAMETER[cause]
    if main is None:
        raise ValueError(f"{cause}: no main parameter")
    return (main,)


def nominal_values(cause: str, axis: str | None, params: RigParams) -> dict[str, float]:
    """The value each judged parameter has in `params` (the model being checked).

    Parameters
    ----------
    cause : str
        The candidate's cause (one of CAUSES).
    axis : str or None
        Its axis, None for a cause of both axes.
    params : RigParams
        The model the candidate extends.

    Returns
    -------
    dict
        Parameter name -> its nominal value, for the names of `judged_parameters`.
    """
    imp = params.imperfections
    if cause == "input_delay":
        return {"delay_s": imp.input_delay_s}
    if cause == "encoder_offset":
        return {f"{a}_offset_rad": imp.encoder_offset_rad.get(a, 0.0) for a in ANGLES}
    if axis is None:
        raise ValueError(f"{cause}: a per-axis cause without an axis")
    if cause == "joint_friction":
        return {"jc_n": params.pendulum.joint_coulomb_n[axis]}
    fr = params.cart[axis].friction
    ax = getattr(imp, axis)
    return {"stribeck": lambda: {"stribeck_level_n": 0.5 * (fr.positive.stiction_n - fr.positive.coulomb_n
                                                              + fr.negative.stiction_n - fr.negative.coulomb_n)},
            "coulomb_asymmetry": lambda: {"tc_pos_n": fr.positive.coulomb_n, "tc_neg_n": fr.negative.coulomb_n},
            "viscous": lambda: {"td_n_s_per_m": params.nominal_viscous(axis)},
            "dac_offset": lambda: {"offset_v": ax.dac_offset_v},
            "dac_deadzone": lambda: {"width_v": ax.dac_deadzone_v},
            "servo_gain": lambda: {"gain_ratio": ax.servo_gain_ratio},
            "cart_mass": lambda: {"mass_kg": params.cart[axis].mass_kg},
            "cable_spring": lambda: {"k_n_per_m": ax.cable_spring_n_per_m},
            "cogging": lambda: {"amplitude_n": ax.cogging_amplitude_n},
            "backlash": lambda: {"width_m": ax.backlash_m}}[cause]()
