"""Equation error of the shared rig model on measured data, valid in closed loop.

The rig is unstable, so the model is never simulated open loop against the data.  Instead
every term of M(q) qdd + h(q, qd) = Q is evaluated on the measured trajectory and the two
sides are compared after the same smoothing kernel K has been applied to both:

    measured side   (K * qdd)(t) = (K'' * q)(t)          exact for a kernel that vanishes
                                                           smoothly at its ends
    model side      A(t) (K * Q)(t) + (K * b)(t)          A = M^-1, b = -M^-1 h, from
                                                           ipcs_model.dynamics at each sample

Commands are zero-order held, so K * F integrates the kernel over each hold interval (this also
gives fractional input delays exactly).  Friction, joint torques and the bias terms are functions
of the measured state, sampled.  A stuck cart (counts standing still) gets the static friction
that holds it.  The residual e = K''*q - model is in m/s^2 and rad/s^2; `force_scale` turns it
into the equivalent force on each coordinate (N for the carts, N m for the angles).

The carts are smoothed with a short kernel (their measurements are fine, their dynamics fast) and
compared as accelerations.  The angles are smoothed with a longer one (0.05 deg counts make their
second derivative noisy) and compared in force form: the angle rows of M e = M qdd + h - Q, the
unexplained joint torque, which holds no cart force, so that the carts' friction errors (the timing
of reversals the quantised positions cannot resolve) do not leak into them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.polynomial import Polynomial
from scipy.signal import savgol_filter

from ipcs_model import actuator, dynamics, friction, sensors
from ipcs_model.params import ANGLES, AXES, RigParams

from .data import Recording

CART_CHANNELS = ("x", "y")
ALL_CHANNELS = ("x", "y", "theta", "phi")
CART_HALF_WIDTH_S = 0.05
ANGLE_HALF_WIDTH_S = 0.12
KERNEL_POWER = 4
# Rates used inside the friction laws: quadratic Savitzky-Golay fits over a few samples.  The
# carts' rate must be short (5 samples): their velocity kinks at every stick, slip and reversal,
# and a longer fit smears the friction's sign changes.  The joints' rate only feeds the small
# joint friction, so it can average the coarse angle quantisation longer.
CART_RATE_WINDOW = 5
ANGLE_RATE_WINDOW = 15
# Below this speed a cart whose counts also stand still is taken to be stuck.
STUCK_SPEED_M_S = 1e-4
# Longest input delay any candidate may try (the output samples leave room for it).
MAX_DELAY_S = 0.03


class Kernel:
    """K(s) = c (1 - (s/H)^2)^p on |s| < H, unit area, sampled at the recording's rate.

    Parameters
    ----------
    dt : float
        Sample interval, in s.
    half_width_s : float
        H, in s.
    power : int
        p.

    Attributes
    ----------
    k : numpy.ndarray
        Weights of K for sampled signals (2 n + 1).
    k2 : numpy.ndarray
        Weights of K'' (discrete moments made exact).
    n : int
        Half-width in samples.
    h : float
        H, in s.
    """

    def __init__(self, dt: float, half_width_s: float, power: int = KERNEL_POWER):
        self.dt, self.h = dt, half_width_s
        self.n = int(math.ceil(half_width_s / dt))
        shape = Polynomial([1.0, 0.0, -1.0]) ** power          # in x = s / H
        shape = shape / (shape.integ()(1.0) - shape.integ()(-1.0))
        s = np.arange(-self.n, self.n + 1) * dt
        x = np.clip(s / half_width_s, -1.0, 1.0)
        inside = np.abs(s) < half_width_s
        self.k = shape(x) / half_width_s * inside * dt           # weights for sampled signals
        k2 = shape.deriv(2)(x) / half_width_s ** 3 * inside * dt
        # Sampling leaves sum(k2) slightly off zero, which would turn a constant position into a
        # fake acceleration (a fake spring).  Make the discrete moments exact: K'' * 1 = 0, K'' * t^2/2 = 1.
        k2 = k2 - k2.sum() * self.k / self.k.sum()
        self.k2 = k2 / np.sum(k2 * s * s / 2.0)
        self._cum = shape.integ(lbnd=-1.0)

    def cumulative(self, s: np.ndarray) -> np.ndarray:
        """Integral of K from -H to s.

        Parameters
        ----------
        s : numpy.ndarray
            Times relative to the kernel's centre, in s.

        Returns
        -------
        numpy.ndarray
            Values in [0, 1].
        """
        return self._cum(np.clip(s / self.h, -1.0, 1.0))

    def held_weights(self, delay_s: float) -> tuple[np.ndarray, int]:
        """Weights of the kernel over zero-order-held samples, for a given input delay.

        (K * F)(t_j) = sum_m w_m u[j - m] for F holding u[k] over [t_k + delay, t_k + dt + delay).

        Parameters
        ----------
        delay_s : float
            Input delay, in s.

        Returns
        -------
        w : numpy.ndarray
            w_m for m = m0, m0 + 1, ...
        m0 : int
            The first lag.
        """
        dt = self.dt
        m0 = int(math.floor((delay_s - self.h) / dt))
        m = np.arange(m0, int(math.ceil((self.h + delay_s) / dt)) + 2)
        return self.cumulative(m * dt - delay_s) - self.cumulative((m - 1) * dt - delay_s), m0


def direction_from_counts(angle_rad: np.ndarray, step_rad: float) -> np.ndarray:
    """The direction a quantised angle moves at each sample, from the count changes around it.

    Between two count changes the angle stays on one count.  If both changes go the same way the
    joint moved that way throughout; if they go opposite ways it turned inside the count, entering
    and leaving through the same edge, which for a locally parabolic path is a turn at the middle of
    the stay: the sign is the first change's before the middle and the second's after it (0 on the
    middle sample).  Before the first change and after the last, the one known change's direction.

    Parameters
    ----------
    angle_rad : numpy.ndarray
        Measured angle (n,), in rad, in steps of `step_rad`.
    step_rad : float
        One encoder count, in rad.

    Returns
    -------
    numpy.ndarray
        (n,): +1 or -1, 0 on the middle sample of a turn; all 0 if the counts never change.
    """
    counts = np.rint(np.asarray(angle_rad, float) / step_rad)
    n = len(counts)
    change = np.diff(counts)
    at = np.flatnonzero(change)               # a count change between samples at[i] and at[i] + 1
    if at.size == 0:
        return np.zeros(n)
    way = np.sign(change[at])
    k = np.arange(n)
    before = np.searchsorted(at, k, side="left") - 1      # the last change before sample k (at < k)
    after = before + 1                                    # the next one (at >= k)
    has_before, has_after = before >= 0, after < at.size
    last = np.clip(before, 0, at.size - 1)
    following = np.clip(after, 0, at.size - 1)
    came = np.where(has_before, way[last], way[following])
    goes = np.where(has_after, way[following], way[last])
    # the stay on one count runs from at[before] + 1/2 to at[after] + 1/2 samples
    middle = 0.5 * (np.where(has_before, at[last], -1) + np.where(has_after, at[following], n) + 1)
    turned = np.where(k < middle, came, np.where(k > middle, goes, 0.0))
    return np.where(came == goes, came, turned)


def cart_spring_forces(params: RigParams, axis: str, position: np.ndarray) -> np.ndarray:
    """Cable spring and cogging on one cart: -k x - A sin(2 pi x / P), as ipcs_sim.plant applies them.

    Parameters
    ----------
    params : RigParams
        The rig.
    axis : str
        "x" or "y".
    position : numpy.ndarray
        Cart positions, in m.

    Returns
    -------
    numpy.ndarray
        Forces, in N.
    """
    imp = getattr(params.imperfections, axis)
    force = -imp.cable_spring_n_per_m * position
    if imp.cogging_amplitude_n:
        force = force - imp.cogging_amplitude_n * np.sin(2.0 * np.pi * position / imp.cogging_period_m)
    return force


def drive_side(params: RigParams, axis: str, volts: np.ndarray) -> np.ndarray:
    """Sign of the drive force each command makes, held through zero (the side the backlash takes up).

    `params` and `axis` as in `cart_spring_forces`.

    Parameters
    ----------
    volts : numpy.ndarray
        DAC commands, in V.

    Returns
    -------
    numpy.ndarray
        +1, -1, or 0 before the first non-zero drive.
    """
    imp = getattr(params.imperfections, axis)
    sign = np.sign(driver_volts(imp, volts))
    idx = np.where(sign != 0, np.arange(len(sign)), 0)
    np.maximum.accumulate(idx, out=idx)
    return np.where(sign[idx] != 0, sign[idx], 0.0)


def driver_volts(imp, u: np.ndarray) -> np.ndarray:
    """ipcs_model.actuator.driver_input_volts_array of DAC commands `u` (V), `u` itself when `imp` is neutral."""
    if imp.dac_offset_v == 0.0 and imp.dac_deadzone_v == 0.0:
        return u
    return actuator.driver_input_volts_array(imp, u)


# Extra samples a window keeps on each side of its output samples (see `EquationError.window`), beyond the
# widest kernel and twice the longest delay: the rate fits' and the stuck test's edges stay outside it.
WINDOW_MARGIN_SAMPLES = 2 * ANGLE_RATE_WINDOW + 8
# offset_derivative_terms evaluates every OFFSET_STRIDE samples: a window starts on a multiple of it.
OFFSET_STRIDE = 4


@dataclass(frozen=True)
class RecordingWindow(Recording):
    """Consecutive samples of a longer recording, with the whole recording's sample interval.

    Attributes
    ----------
    sample_interval_s : float
        The whole recording's `dt` (the window's own mean interval differs from it in round-off).
    first : int
        Index of the window's first sample in the whole recording.
    whole : Recording or None
        The whole recording (for what depends on the samples before the window).
    """

    sample_interval_s: float = 0.0
    first: int = 0
    whole: Recording | None = None

    @property
    def dt(self) -> float:
        """The whole recording's sample interval, in s."""
        return self.sample_interval_s


@dataclass
class EquationError:
    """The shared model's equation error on one recording (see the module docstring).

    Attributes
    ----------
    rec : Recording
        The recording.
    params : RigParams
        The model under test.
    cart_half_width_s, angle_half_width_s : float
        Kernel half-widths, in s.
    channels : tuple of str
        ("x", "y"), plus ("theta", "phi") when the recording has angles.
    out : numpy.ndarray
        Indices of the output samples (kernel and delay margins left out).

    Raises
    ------
    ValueError
        If the recording is shorter than the smoothing kernels.

    Notes
    -----
    The per-sample model pieces (`drive_force_samples`, `friction_samples`, `joint_torque_samples`,
    `velocity`, `moving`, `positive_fraction`, `joint_sign`) take one cart `axis` ("x" or "y") or one
    joint `angle` ("theta" or "phi"), and where they evaluate a model, that model as `params`
    (RigParams); each returns one value per recording sample, an (n,) array.
    """

    rec: Recording
    params: RigParams
    cart_half_width_s: float = CART_HALF_WIDTH_S
    angle_half_width_s: float = ANGLE_HALF_WIDTH_S
    channels: tuple = field(init=False)

    def __post_init__(self):
        """Build the kernels and choose the output samples."""
        self.channels = ALL_CHANNELS if self.rec.has_angles else CART_CHANNELS
        dt = self.rec.dt
        self.kernels = {"cart": Kernel(dt, self.cart_half_width_s)}
        if self.rec.has_angles:
            self.kernels["angle"] = Kernel(dt, self.angle_half_width_s)
        widest = max(k.n for k in self.kernels.values())
        margin_lo = widest + int(math.ceil(MAX_DELAY_S / dt)) + 2
        margin_hi = widest + 2
        if self.rec.n <= margin_lo + margin_hi + 10:
            raise ValueError("recording shorter than the smoothing kernels")
        self.out = np.arange(margin_lo, self.rec.n - margin_hi)
        # Columns of the output that each kernel produces.
        self.groups = {"cart": [0, 1]} | ({"angle": [2, 3]} if self.rec.has_angles else {})

    # ------------------------------------------------------------------ per-sample state
    @cached_property
    def q(self) -> np.ndarray:
        """Measured positions (n, channels), in m and rad."""
        cols = [self.rec.x, self.rec.y] + ([self.rec.theta, self.rec.phi] if self.rec.has_angles else [])
        return np.column_stack(cols)  # type: ignore[arg-type]  # has_angles: theta and phi are arrays

    @cached_property
    def qd(self) -> np.ndarray:
        """Rates (n, channels) from short Savitzky-Golay fits, in m/s and rad/s."""
        windows = [CART_RATE_WINDOW] * 2 + [ANGLE_RATE_WINDOW] * (self.q.shape[1] - 2)
        return np.column_stack([savgol_filter(self.q[:, i], w, 2, deriv=1, delta=self.rec.dt, mode="interp")
                                for i, w in enumerate(windows)])

    @cached_property
    def stuck(self) -> np.ndarray:
        """Carts held by stiction (n, 2), bool: counts unchanged around the sample, or no speed."""
        pos = self.q[:, :2]
        tol = 0.5 * sensors.cart_metres_per_count(self.params)
        still = np.zeros(pos.shape, bool)
        still[1:-1] = (np.abs(pos[1:-1] - pos[:-2]) < tol) & (np.abs(pos[1:-1] - pos[2:]) < tol)
        return still | (np.abs(self.qd[:, :2]) < STUCK_SPEED_M_S)

    @cached_property
    def friction_uncertainty(self) -> np.ndarray:
        """How far the smoothed cart model may be off because the sign of a cart's friction is unknown.

        (n_out, channels).  Below about one count per sample the quantised position cannot tell when
        a cart reversed, stuck or broke away, and the friction can be anything within +-Ts; every such
        sample adds its kernel weight times 2 Ts (a linear sum: the errors of one event are the same error).
        """
        quantum = sensors.cart_metres_per_count(self.params) / self.rec.dt
        out = np.zeros((len(self.out), len(self.channels)))
        a_out = self.mass_terms[0][self.out]
        for i, axis in enumerate(AXES):
            fr = self.params.cart[axis].friction
            jump = fr.positive.stiction_n + fr.negative.stiction_n
            unsure = (np.abs(self.velocity(axis)) < quantum) & self.moving(axis)
            edges = np.zeros(self.rec.n, bool)
            edges[1:] = self.stuck[1:, i] != self.stuck[:-1, i]
            unsure = (unsure | edges).astype(float) * jump
            spread = np.abs(self.smooth(unsure, "cart"))     # the angle rows hold no cart force
            out[:, :2] += np.abs(a_out[:, :2, i]) * spread[:, None]
        return out

    @cached_property
    def on_stop(self) -> np.ndarray:
        """Output samples (n_out,) whose kernel windows touch the rod at its mechanical stop.

        At (or within 0.1 deg of) the stop.  The stop's contact torque is in no model here, so these
        samples are left out of every fit and score.
        """
        if not self.rec.has_angles:
            return np.zeros(len(self.out), bool)
        limit = math.radians(self.params.pendulum.stop_angle_deg - 0.1)
        touching = np.any(np.abs(self.q[:, 2:]) >= limit, axis=1).astype(float)
        n = max(k.n for k in self.kernels.values())
        return np.convolve(touching, np.ones(2 * n + 1), mode="same")[self.out] > 0

    def with_cart_positions(self, positions: np.ndarray) -> EquationError:
        """The same analysis on corrected cart positions; the mass terms do not depend on them.

        Parameters
        ----------
        positions : numpy.ndarray
            Cart positions (n, 2), in m.

        Returns
        -------
        EquationError
            A new analysis.
        """
        other = self._sharing_kernels()
        q = self.q.copy()
        q[:, :2] = positions
        qd = self.qd.copy()       # each column's rate is its own fit: only the carts' change
        for i in range(2):
            if not np.array_equal(positions[:, i], self.q[:, i]):
                qd[:, i] = savgol_filter(positions[:, i], CART_RATE_WINDOW, 2, deriv=1, delta=self.rec.dt,
                                         mode="interp")
        other.__dict__.update(q=q, qd=qd, mass_terms=self.mass_terms)
        if self.rec.has_angles:   # read from the angle counts only, which stay as they are
            other.__dict__.update(joint_signs=self.joint_signs)
        return other

    def _sharing_kernels(self, **changes) -> EquationError:
        """A new analysis of the same kind, without cached results, sharing the (read-only) kernels.

        `changes` replace attributes set by `__post_init__` or the constructor (rec, out, ...).
        """
        other = object.__new__(EquationError)
        other.__dict__.update(rec=self.rec, params=self.params, cart_half_width_s=self.cart_half_width_s,
                              angle_half_width_s=self.angle_half_width_s, channels=self.channels,
                              kernels=self.kernels, out=self.out, groups=self.groups)
        other.__dict__.update(changes)
        return other

    def window(self, rows: np.ndarray) -> tuple[EquationError, slice]:
        """The same analysis on the samples around some output samples only (the per-block refits).

        Every per-sample term is local in time (kernels, rate fits, the stuck test, the input delay),
        so the window's residual at its output samples is the whole analysis's, at a fraction of the
        work.  The measured side, the nominal residual, the states and the mass terms are cut from this
        analysis rather than recomputed.

        Parameters
        ----------
        rows : numpy.ndarray
            Indices into the output samples (`out`) the window must hold.

        Returns
        -------
        window : EquationError
            The analysis of the window; its output samples are this one's `out[span]`.
        span : slice
            The output samples it covers (index this analysis's (n_out, ...) arrays with it).
        """
        lo_row, hi_row = int(np.min(rows)), int(np.max(rows)) + 1
        dt = self.rec.dt
        delay_s = max(MAX_DELAY_S, self.params.imperfections.input_delay_s)
        pad = max(k.n for k in self.kernels.values()) + 2 * int(math.ceil(delay_s / dt)) + WINDOW_MARGIN_SAMPLES
        first = max(0, int(self.out[lo_row]) - pad)
        first -= first % OFFSET_STRIDE
        stop = min(self.rec.n, int(self.out[hi_row - 1]) + pad + 1)
        cut = slice(first, stop)
        span = slice(lo_row, hi_row)
        rec = self.rec
        whole = rec.whole if isinstance(rec, RecordingWindow) and rec.whole is not None else rec
        offset = rec.first if isinstance(rec, RecordingWindow) else 0
        sub = RecordingWindow(rec.t[cut], rec.x[cut], rec.y[cut],
                              None if rec.theta is None else rec.theta[cut], None if rec.phi is None else rec.phi[cut],
                              rec.u_x[cut], rec.u_y[cut], rec.source, sample_interval_s=dt, first=offset + first,
                              whole=whole)
        a, b = self.mass_terms
        other = self._sharing_kernels(rec=sub, out=self.out[span] - first)
        other.__dict__.update(q=self.q[cut], qd=self.qd[cut], stuck=self.stuck[cut], mass_terms=(a[cut], b[cut]),
                              baseline=self.baseline[span], measured=self.measured[span],
                              _measured_cache={g: m[span] for g, m in self._measured_groups(self.groups).items()})
        if rec.has_angles:        # the window's directions are the whole recording's, cut like the rest
            other.__dict__.update(joint_signs=self.joint_signs[cut])
        return other, span

    def drive_side(self, params: RigParams, axis: str) -> np.ndarray:
        """`drive_side` of this analysis's samples, taken over the whole recording (it holds through zero).

        Parameters
        ----------
        params : RigParams
            The model (its DAC imperfections).
        axis : str
            "x" or "y".

        Returns
        -------
        numpy.ndarray
            (n,), +1, -1 or 0.
        """
        rec = self.rec
        if isinstance(rec, RecordingWindow) and rec.whole is not None:
            return drive_side(params, axis, rec.whole.volts(axis))[rec.first:rec.first + rec.n]
        return drive_side(params, axis, rec.volts(axis))

    def with_params(self, params: RigParams) -> EquationError:
        """The same recording against other parameters (a second check on top of a first cause).

        The per-sample mass terms are shared when the masses and geometry are the same.

        Parameters
        ----------
        params : RigParams
            The model to evaluate.

        Returns
        -------
        EquationError
            The residual of the recording against `params`.
        """
        other = EquationError(self.rec, params, self.cart_half_width_s, self.angle_half_width_s)
        shared: dict[str, object] = {"q": self.q, "qd": self.qd}
        if dynamics.LumpedMasses.of(params) == dynamics.LumpedMasses.of(self.params) and \
                params.pendulum == self.params.pendulum:
            shared["mass_terms"] = self.mass_terms
        other.__dict__.update(shared)
        return other

    def _mass_terms(self, q: np.ndarray, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """A = M^-1 and b = -M^-1 h (the free accelerations) at every sample, or at `rows` only."""
        masses = dynamics.LumpedMasses.of(self.params)
        n = self.rec.n if rows is None else len(rows)
        if not self.rec.has_angles:
            # Cart-only data: the pendulum is carried rigidly (resting on its stops), the carts move k0.
            m = dynamics.mass_matrix_of(masses, 0.0, 0.0)[:2, :2]
            return np.broadcast_to(np.linalg.inv(m), (n, 2, 2)), np.zeros((n, 2))
        states = np.concatenate([q, self.qd], axis=1)
        if rows is not None:
            states = states[rows]
        inverse = np.linalg.inv(dynamics.mass_matrices_of(masses, states[:, 2], states[:, 3]))
        rhs = dynamics.unforced_rhs_of_states(masses, states, dynamics.level_gravity(self.params))
        return inverse, np.einsum("nij,nj->ni", inverse, rhs)

    def offset_derivative_terms(self, angle: str, step: float, stride: int = 4):
        """Mass terms with the encoder of `angle` reading `step` high, to first order.

        The change is a smooth function of the state, so it is evaluated every `stride` samples and
        interpolated.

        Parameters
        ----------
        angle : str
            "theta" or "phi".
        step : float
            Offset, in rad.
        stride : int
            Evaluate every `stride` samples and interpolate.

        Returns
        -------
        tuple of numpy.ndarray
            (A, b): A = M^-1 (n, c, c) and b = -M^-1 h (n, c) at every sample.
        """
        rows = np.unique(np.concatenate([np.arange(0, self.rec.n, stride), [self.rec.n - 1]]))
        shifted = self.q.copy()
        shifted[:, 2 + ANGLES.index(angle)] -= step
        a1, b1 = self._mass_terms(shifted, rows)
        a0, b0 = self._mass_terms(self.q, rows)
        t = np.arange(self.rec.n)

        def spread(d):
            flat = d.reshape(len(rows), -1)
            return np.stack([np.interp(t, rows, flat[:, j]) for j in range(flat.shape[1])], axis=1).reshape(
                (self.rec.n,) + d.shape[1:])

        a, b = self.mass_terms
        return a + spread(a1 - a0), b + spread(b1 - b0)

    @cached_property
    def mass_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """A = M^-1 and b = -M^-1 h at every sample, for the measured state."""
        return self._mass_terms(self.q)

    def mass_terms_with_offsets(self, offsets: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """Mass terms at the true angles when the encoders read true + offset.

        Parameters
        ----------
        offsets : dict of str to float
            Encoder offset per angle, in rad.

        Returns
        -------
        tuple of numpy.ndarray
            (A, b): A = M^-1 (n, c, c) and b = -M^-1 h (n, c) at every sample.
        """
        if not self.rec.has_angles or not any(offsets.values()):
            return self.mass_terms
        key = tuple(float(offsets.get(name, 0.0)) for name in ANGLES)
        cache = self.__dict__.setdefault("_offset_cache", {})
        if key not in cache:
            q = self.q.copy()
            q[:, 2:] -= np.array(key)
            cache[key] = self._mass_terms(q)
        return cache[key]

    def mass_terms_with_cart_mass(self, axis: str, extra_kg: float) -> tuple[np.ndarray, np.ndarray]:
        """Mass terms with `extra_kg` more on one cart: M + dm e e^T, inverted by Sherman-Morrison.

        Parameters
        ----------
        axis : str
            "x" or "y".
        extra_kg : float
            Added mass, in kg.

        Returns
        -------
        tuple of numpy.ndarray
            (A, b): A = M^-1 (n, c, c) and b = -M^-1 h (n, c) at every sample.
        """
        a, b = self.mass_terms
        i = AXES.index(axis)
        col = a[:, :, i]                                   # A e
        denom = 1.0 + extra_kg * a[:, i, i]
        a_new = a - extra_kg * col[:, :, None] * a[:, i, None, :] / denom[:, None, None]
        b_new = b - extra_kg * col * (b[:, i] / denom)[:, None]
        return a_new, b_new

    # ------------------------------------------------------------------ filtering
    def smooth(self, x: np.ndarray, group: str = "cart") -> np.ndarray:
        """K * x at the output samples for sampled signals x (..., n).

        Parameters
        ----------
        x : numpy.ndarray
            Signals, samples on the last axis.
        group : str
            The kernel: "cart" or "angle".

        Returns
        -------
        numpy.ndarray
            (..., n_out).
        """
        return _correlate(x, self.kernels[group].k, self.out, self.kernels[group].n)

    def smooth_held(self, u: np.ndarray, group: str = "cart", delay_s: float = 0.0) -> np.ndarray:
        """K * F for F holding u[k] over [t_k + delay, t_k + dt + delay); u is (..., n).

        Parameters
        ----------
        u : numpy.ndarray
            Held signals, samples on the last axis.
        group : str
            The kernel: "cart" or "angle".
        delay_s : float
            Input delay, in s.

        Returns
        -------
        numpy.ndarray
            (..., n_out).
        """
        w, m0 = self.kernels[group].held_weights(delay_s)
        u = np.asarray(u, dtype=float)
        rows = u.reshape(-1, u.shape[-1])
        # (K*F)_j = sum_m w[m] u[j - m0 - m] = full convolution at j - m0
        res = np.stack([np.convolve(r, w)[self.out - m0] if r.any() else np.zeros(len(self.out)) for r in rows])
        return res.reshape(u.shape[:-1] + (len(self.out),))

    def measured_from(self, q: np.ndarray, groups=None) -> dict[str, np.ndarray]:
        """K'' * q per kernel group.

        Parameters
        ----------
        q : numpy.ndarray
            Positions (n, channels).
        groups : Iterable of str or None
            Kernel groups ("cart", "angle") to compute; None for all.

        Returns
        -------
        dict of str to numpy.ndarray
            Per group, (n_out, channels) accelerations: the carts' kernel on the cart columns, the angles'
            kernel on all columns (the angle rows need every acceleration).
        """
        out = {}
        for group, cols in self.groups.items():
            if groups is not None and group not in groups:
                continue
            k = self.kernels[group]
            take = cols if group == "cart" else list(range(q.shape[1]))
            acc = np.zeros((len(self.out), q.shape[1]))
            acc[:, take] = _correlate(q[:, take].T, k.k2, self.out, k.n).T
            out[group] = acc
        return out

    @cached_property
    def measured(self) -> np.ndarray:
        """K'' * q: the smoothed measured accelerations (n_out, channels), each column with its group's kernel."""
        m = self.measured_from(self.q)
        out = m["cart"].copy()
        if "angle" in m:
            out[:, 2:] = m["angle"][:, 2:]
        return out

    @cached_property
    def t(self) -> np.ndarray:
        """Times of the output samples, in s."""
        return self.rec.t[self.out]

    # ------------------------------------------------------------------ model pieces
    def drive_force_samples(self, params: RigParams, axis: str) -> np.ndarray:
        """The force (N) the (imperfect) drive makes of each held command, as ipcs_model.actuator has it."""
        imp = getattr(params.imperfections, axis)
        gain = params.cart[axis].servo_gain_n_per_v * imp.servo_gain_ratio
        return gain * driver_volts(imp, self.rec.volts(axis))

    def velocity(self, axis: str) -> np.ndarray:
        """One cart's rate estimate, in m/s."""
        return self.qd[:, AXES.index(axis)]

    def moving(self, axis: str) -> np.ndarray:
        """Samples at which one cart slides (not held by stiction), bool."""
        return ~self.stuck[:, AXES.index(axis)]

    def positive_fraction(self, axis: str) -> np.ndarray:
        """The part of each sample's interval during which the cart moves toward +axis.

        Over [t_k - dt/2, t_k + dt/2], with the velocity interpolated linearly between samples.  A
        reversal inside an interval then splits its friction instead of flipping it a whole sample early
        or late.  Values in [0, 1].
        """
        cache = self.__dict__.setdefault("_fraction_cache", {})
        if axis not in cache:
            v = self.velocity(axis)
            mid = np.empty(len(v) + 1)
            mid[1:-1] = 0.5 * (v[1:] + v[:-1])
            mid[0], mid[-1] = v[0], v[-1]
            cache[axis] = 0.5 * (_positive_part(mid[:-1], v) + _positive_part(v, mid[1:]))
        return cache[axis]

    def friction_samples(self, params: RigParams, axis: str) -> np.ndarray:
        """Eq. (7) at the measured speed while sliding, with the direction from `positive_fraction`.

        In N; 0 while stuck (see `stuck_friction`).
        """
        v = self.velocity(axis)
        fr = params.cart[axis].friction
        speed = np.abs(v)
        alpha = self.positive_fraction(axis)
        f = alpha * friction.tustin_friction(fr.positive, speed) - (1.0 - alpha) * friction.tustin_friction(
            fr.negative, speed)
        return np.where(self.moving(axis), f, 0.0)

    @cached_property
    def joint_signs(self) -> np.ndarray:
        """sgn(rate) of each joint (n, 2), read from its encoder counts (`direction_from_counts`).

        A stay on one count can last any time, so a recording that is a window of a longer one (it has
        `whole` and `first`) takes the directions of the whole recording's counts.
        """
        step = sensors.angle_rad_per_count(self.params)
        rec = self.rec
        whole = getattr(rec, "whole", None)
        if whole is None:
            angles, first = [self.q[:, 2 + i] for i in range(len(ANGLES))], 0
        else:
            angles = [np.asarray(whole.theta, float), np.asarray(whole.phi, float)]
            first = int(getattr(rec, "first", 0))
        return np.column_stack([direction_from_counts(a, step)[first:first + rec.n] for a in angles])

    def joint_sign(self, angle: str) -> np.ndarray:
        """sgn(rate) of one joint, in [-1, 1]: the direction of its last and next count changes.

        Not the sign of the rate estimate: below a count per rate window (most of balancing) that
        estimate is zero between count changes, while the rod keeps moving the way the counts go.
        """
        return self.joint_signs[:, ANGLES.index(angle)]

    def joint_torque_samples(self, params: RigParams, angle: str) -> np.ndarray:
        """Eq. (8) with ipcs_model.friction's constants, in N m; its sgn(rate) is `joint_sign`."""
        rate = self.qd[:, 2 + ANGLES.index(angle)]
        return (friction.joint_viscous_coefficient(params, angle) * rate
                + friction.joint_coulomb_torque(params, angle) * self.joint_sign(angle))

    def stuck_friction(self, q_samples: np.ndarray, mass_terms, with_bias: bool = True) -> np.ndarray:
        """Static friction (2, n) on stuck carts: whatever holds their acceleration at zero.

        Against the forces `q_samples` (and the bias terms, if `with_bias`).  It is linear in the forces.

        Parameters
        ----------
        q_samples : numpy.ndarray
            Generalised forces (channels, n), in N and N m.
        mass_terms : tuple of numpy.ndarray
            (A, b).
        with_bias : bool
            Include the bias terms b.

        Returns
        -------
        numpy.ndarray
            (2, n), in N; zero on moving carts.
        """
        a, b = mass_terms
        free = np.einsum("nij,jn->ni", a, q_samples) + (b if with_bias else 0.0)
        stuck = self.stuck
        out = np.zeros((self.rec.n, 2))
        one = stuck[:, 0] ^ stuck[:, 1]
        for i in range(2):
            sel = one & stuck[:, i]
            out[sel, i] = free[sel, i] / a[sel, i, i]
        both = np.flatnonzero(stuck[:, 0] & stuck[:, 1])
        if both.size:
            out[both] = np.linalg.solve(a[both][:, :2, :2], free[both, :2, None])[..., 0]
        return out.T

    def delayed(self, u: np.ndarray, delay_s: float) -> np.ndarray:
        """The mean over each sample interval of a held signal delayed by delay_s (last axis = samples).

        Parameters
        ----------
        u : numpy.ndarray
            Held signal, samples on the last axis.
        delay_s : float
            Delay, in s.

        Returns
        -------
        numpy.ndarray
            Same shape as `u`.
        """
        if delay_s <= 0.0:
            return u
        whole, frac = divmod(delay_s / self.rec.dt, 1.0)
        whole = int(whole)
        pad = np.repeat(u[..., :1], whole + 1, axis=-1)
        ext = np.concatenate([pad, u], axis=-1)
        n = u.shape[-1]
        # ext[..., j + whole + 1] = u[j]; interval k holds u[k - whole - 1] for frac dt, then u[k - whole]
        return (1.0 - frac) * ext[..., 1:n + 1] + frac * ext[..., :n]

    def force_samples(self, params: RigParams, extra: dict[str, np.ndarray] | None = None, mass_terms=None):
        """Per-sample generalised forces of the model.

        Parameters
        ----------
        params : RigParams
            The model.
        extra : dict of str to numpy.ndarray or None
            Extra forces per channel name, (n,), added to the sampled ones.
        mass_terms : tuple of numpy.ndarray or None
            (A, b) to use; None for `mass_terms`.

        Returns
        -------
        drive : numpy.ndarray
            (2, n), held, before its input delay, in N.
        static : numpy.ndarray
            (2, n) static friction of stuck carts, held, not delayed (it answers the force that arrives).
        sampled : numpy.ndarray
            (channels, n) the rest, sampled, in N and N m.
        """
        drive = np.vstack([self.drive_force_samples(params, axis) for axis in AXES])
        sampled = np.zeros((len(self.channels), self.rec.n))
        for i, axis in enumerate(AXES):
            sampled[i] = -self.friction_samples(params, axis) + cart_spring_forces(params, axis, self.q[:, i])
        if self.rec.has_angles:
            for i, angle in enumerate(ANGLES):
                sampled[2 + i] = -self.joint_torque_samples(params, angle)
        for name, values in (extra or {}).items():
            sampled[self.channels.index(name)] += values
        # The static friction of a stuck cart is split like the forces it balances: the part that
        # answers the held drive is held, the part that answers the sampled forces is sampled, so
        # that after smoothing each cancels its own cause exactly.
        terms = mass_terms or self.mass_terms
        held = np.zeros_like(sampled)
        held[:2] = self.delayed(drive, params.imperfections.input_delay_s)
        static_held = self.stuck_friction(held, terms, with_bias=False)
        sampled = sampled.copy()
        sampled[:2] -= self.stuck_friction(sampled, terms)
        return drive, static_held, sampled

    def model(self, params: RigParams | None = None, extra: dict[str, np.ndarray] | None = None,
              mass_terms=None, groups=None) -> tuple[dict[str, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """Smoothed model accelerations for `params`.

        Parameters
        ----------
        params : RigParams or None
            The model; None for the nominal one (`self.params`).
        extra : dict of str to numpy.ndarray or None
            Extra forces per channel name (see `force_samples`).
        mass_terms : tuple of numpy.ndarray or None
            (A, b) to use; None for `mass_terms`.
        groups : Iterable of str or None
            Kernel groups ("cart", "angle") to compute; None for all.

        Returns
        -------
        accelerations : dict of str to numpy.ndarray
            Per group, (n_out, channels); the angle group fills all columns.
        mass_terms : tuple of numpy.ndarray
            The (A, b) used.
        """
        params = params or self.params
        if mass_terms is None:
            mass_terms = self.mass_terms_with_offsets(dict(params.imperfections.encoder_offset_rad))
        drive, static, sampled = self.force_samples(params, extra, mass_terms)
        a, b = mass_terms
        a_out = a[self.out]
        delay = params.imperfections.input_delay_s
        out = {}
        for group, cols in self.groups.items():
            if groups is not None and group not in groups:
                continue
            rows = cols if group == "cart" else list(range(len(self.channels)))
            forces = self.smooth(sampled, group).T
            forces[:, :2] += (self.smooth_held(drive, group, delay) - self.smooth_held(static, group)).T
            acc = np.zeros((len(self.out), len(self.channels)))
            acc[:, rows] = np.einsum("nij,nj->ni", a_out[:, rows], forces) + self.smooth(b[:, rows].T, group).T
            out[group] = acc
        return out, mass_terms

    def residual(self, params: RigParams | None = None, groups=None, **kw) -> np.ndarray:
        """The equation error (n_out, channels), in accelerations (see `force_scale`).

        Cart columns: measured minus model cart accelerations.  Angle columns: the angle rows of
        M (measured - model) = M qdd_measured + h - Q, i.e. the unexplained joint torque, which holds
        no cart force (friction and drive errors of the carts do not leak into it); divided by
        `force_scale` so that every column converts to force the same way.

        Parameters
        ----------
        params : RigParams or None
            The model; None for the nominal one (`self.params`).
        groups : Iterable of str or None
            Kernel groups ("cart", "angle") to compute; None for all.
        **kw
            Passed to `model` (extra, mass_terms).

        Returns
        -------
        numpy.ndarray
            (n_out, channels), in m/s^2 and rad/s^2 (columns of groups not computed are zero).
        """
        models, mass_terms = self.model(params, groups=groups, **kw)
        measured = self._measured_groups(models)
        r = np.zeros((len(self.out), len(self.channels)))
        if "cart" in models:
            r[:, :2] = (measured["cart"] - models["cart"])[:, :2]
        if "angle" in models:
            e = measured["angle"] - models["angle"]
            m_out = self.mass_matrices_out(mass_terms)
            r[:, 2:] = np.einsum("nij,nj->ni", m_out[:, 2:, :], e) / self.force_scale[2:]
        return r

    def _measured_groups(self, groups) -> dict[str, np.ndarray]:
        """K'' * q of the given kernel groups, each computed once."""
        cache = self.__dict__.setdefault("_measured_cache", {})
        missing = [g for g in groups if g not in cache]
        if missing:
            cache.update(self.measured_from(self.q, missing))
        return cache

    def mass_matrices_out(self, mass_terms) -> np.ndarray:
        """M at the output samples (the inverse of A), cached per set of mass terms.

        Parameters
        ----------
        mass_terms : tuple of numpy.ndarray
            (A, b).

        Returns
        -------
        numpy.ndarray
            (n_out, c, c).
        """
        cache = self.__dict__.setdefault("_m_cache", {})
        key = id(mass_terms[0])
        if key not in cache:
            cache.clear()
            cache[key] = (mass_terms[0], np.linalg.inv(mass_terms[0][self.out]))
        return cache[key][1]

    @cached_property
    def baseline(self) -> np.ndarray:
        """The nominal model's residual (n_out, channels)."""
        return self.residual()

    @cached_property
    def inverse_mass_out(self) -> np.ndarray:
        """A = M^-1 at the output samples (n_out, c, c), contiguous."""
        return np.ascontiguousarray(self.mass_terms[0][self.out])

    def response(self, sampled: np.ndarray | None = None, held: np.ndarray | None = None,
                 delay_s: float = 0.0, moving_only: bool = True, groups=None) -> np.ndarray:
        """How extra generalised forces change the model side of `residual` (n_out, channels).

        Cart columns: the accelerations A K*Q; angle columns: the smoothed generalised force on the angle
        rows itself (a cart force never shows there).

        Parameters
        ----------
        sampled : numpy.ndarray or None
            Sampled extra forces (channels, n), in N and N m.
        held : numpy.ndarray or None
            Zero-order-held extra cart forces (2, n), in N.
        delay_s : float
            Input delay of the held forces, in s.
        moving_only : bool
            A cart force on a stuck cart is taken up by its static friction.
        groups : Iterable of str or None
            Kernel groups ("cart", "angle") to compute; None for all.

        Returns
        -------
        numpy.ndarray
            (n_out, channels); other groups' columns stay zero.
        """
        a_out = self.inverse_mass_out
        out = np.zeros((len(self.out), len(self.channels)))
        inputs = []
        if sampled is not None:
            for j in range(sampled.shape[0]):
                row = sampled[j]
                if row.any():
                    if moving_only and j < 2:
                        row = row * self.moving(AXES[j])
                    inputs.append((j, row, False))
        if held is not None:
            shift = int(round(delay_s / self.rec.dt))
            for j in range(held.shape[0]):
                row = held[j]
                if row.any():
                    if moving_only:   # the force arrives delay_s later: mask by the cart's state then
                        moving = self.moving(AXES[j])
                        row = row * np.concatenate([moving[shift:], np.repeat(moving[-1:], shift)])
                    inputs.append((j, row, True))
        for group, cols in self.groups.items():
            if groups is not None and group not in groups:
                continue
            for j, row, is_held in inputs:
                if group == "angle" and j < 2:
                    continue
                f = self.smooth_held(row, group, delay_s) if is_held else self.smooth(row, group)
                if group == "cart":
                    out[:, cols] += a_out[:, cols, j] * f[:, None]
                else:
                    out[:, j] += f / self.force_scale[j]
        return out

    @cached_property
    def force_scale(self) -> np.ndarray:
        """Per channel: the force (N or N m) whose acceleration at upright is one unit."""
        m = dynamics.mass_matrix_of(dynamics.LumpedMasses.of(self.params), 0.0, 0.0)
        if not self.rec.has_angles:
            m = m[:2, :2]
        return 1.0 / np.diag(np.linalg.inv(m))


def _positive_part(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Fraction of a linear segment from a to b that is > 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = np.where(a > 0, a / (a - b), -a / (b - a))     # fraction before the sign change
    both_pos, both_neg = (a > 0) & (b > 0), (a <= 0) & (b <= 0)
    frac = np.where(a > 0, cross, 1.0 - cross)
    return np.where(both_pos, 1.0, np.where(both_neg, 0.0, np.clip(frac, 0.0, 1.0)))


def _correlate(x: np.ndarray, weights: np.ndarray, out: np.ndarray, n: int) -> np.ndarray:
    """sum_i weights[i] x[..., j - n + i] at j in out (the kernels are symmetric)."""
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        return np.convolve(x, weights[::-1], mode="valid")[out - n]
    flat = x.reshape(-1, x.shape[-1])
    res = np.stack([np.convolve(r, weights[::-1], mode="valid")[out - n] if r.any() else np.zeros(len(out))
                    for r in flat])
    return res.reshape(x.shape[:-1] + (len(out),))

