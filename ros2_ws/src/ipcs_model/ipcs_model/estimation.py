"""Alpha-beta filters: encoder counts -> the full state [x, y, theta, phi, rates] (SI).

Each channel runs  predict x- = x + T v,  r = z - x-,  x = x- + alpha r,  v = v + (beta/T) r.
Its error dynamics have the characteristic polynomial z^2 - (2 - alpha - beta) z + (1 - alpha).

Choice of alpha and beta (all four channels alike):
  * critically damped: a double real pole r = exp(-w T), so alpha = 1 - r^2, beta = (1 - r)^2
    (the rate never changes sign after a count step; Benedict-Bordner's beta = alpha^2/(2 - alpha)
    gives complex poles here and rings);
  * bandwidth w from the loop: near continuous time the rate estimate is the true rate through
    w^2/(s + w)^2, whose phase lag at the closed loop's ~20 rad/s must stay within 10 deg,
    so w = 20 / tan(5 deg) = 228.6 rad/s.  At T = 2 ms: alpha = 0.5992, beta = 0.1347.
  (Position follows through (2ws + w^2)/(s + w)^2, a negligible lag at 20 rad/s.)

Measured step, ramp, noise and frequency responses of the default gains: docs/model.md, section 4.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .params import RigParams
from .sensors import resolutions

CLOSED_LOOP_BANDWIDTH_RAD_S = 20.0
RATE_PHASE_LAG_DEG = 10.0


def bandwidth_for_rate_lag(closed_loop_rad_s: float = CLOSED_LOOP_BANDWIDTH_RAD_S,
                           lag_deg: float = RATE_PHASE_LAG_DEG) -> float:
    """The filter bandwidth whose rate estimate lags `lag_deg` at `closed_loop_rad_s`.

    Parameters
    ----------
    closed_loop_rad_s : float
        Closed-loop frequency, in rad/s.
    lag_deg : float
        Allowed rate phase lag there, in degrees.

    Returns
    -------
    float
        Bandwidth, in rad/s.
    """
    return closed_loop_rad_s / math.tan(math.radians(lag_deg) / 2.0)


def critically_damped_gains(bandwidth_rad_s: float, dt: float) -> tuple[float, float]:
    """(alpha, beta) with a double pole at exp(-bandwidth dt).

    Parameters
    ----------
    bandwidth_rad_s : float
        Filter bandwidth, in rad/s.
    dt : float
        Sample time, in s.

    Returns
    -------
    tuple of float
        (alpha, beta).

    Raises
    ------
    ValueError
        Unless both are finite and > 0.
    """
    if not (bandwidth_rad_s > 0 and dt > 0 and math.isfinite(bandwidth_rad_s * dt)):
        raise ValueError(f"alpha-beta gains: bandwidth and dt must be finite and > 0, got {bandwidth_rad_s}, {dt}")
    r = math.exp(-bandwidth_rad_s * dt)
    return 1.0 - r * r, (1.0 - r) ** 2


def noise_gains(alpha: float, beta: float, dt: float) -> tuple[float, float]:
    """Steady-state (position std, rate std) per unit std of white measurement noise.

    Parameters
    ----------
    alpha, beta : float
        Filter gains.
    dt : float
        Sample time, in s.

    Returns
    -------
    tuple of float
        (position std ratio, rate std ratio in 1/s).
    """
    d = alpha * (4.0 - 2.0 * alpha - beta)
    return (math.sqrt((2 * alpha ** 2 + 2 * beta - 3 * alpha * beta) / d),
            math.sqrt(2 * beta ** 2 / d) / dt)


class AlphaBetaFilter:
    """One channel of the alpha-beta filter.

    Before the first measurement (or `reset`) it knows nothing: the first `update` takes the
    measurement as the position and zero as the rate.

    Parameters
    ----------
    dt : float
        Sample time, in s.
    alpha, beta : float
        Gains; the Jury conditions 0 < alpha < 2, 0 < beta < 4 - 2 alpha must hold.

    Raises
    ------
    ValueError
        On a bad `dt` or unstable gains.
    """

    def __init__(self, dt: float, alpha: float, beta: float) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"alpha-beta filter: dt must be finite and > 0, got {dt}")
        # Stability of z^2 - (2 - alpha - beta) z + (1 - alpha): the Jury conditions.
        if not (0 < alpha < 2 and 0 < beta < 4 - 2 * alpha):
            raise ValueError(f"alpha-beta filter: need 0 < alpha < 2 and 0 < beta < 4 - 2 alpha, "
                             f"got alpha={alpha}, beta={beta}")
        self.dt, self.alpha, self.beta = float(dt), float(alpha), float(beta)
        self.position = 0.0
        self.rate = 0.0
        self.initialised = False

    def reset(self, position: float, rate: float = 0.0) -> None:
        """Start over at a known position and rate.

        Parameters
        ----------
        position : float
            In the channel's unit (m or rad).
        rate : float
            In that unit per second.
        """
        self.position, self.rate, self.initialised = float(position), float(rate), True

    def update(self, measurement: float, steps: int = 1) -> tuple[float, float]:
        """Fold in a measurement taken `steps` samples after the previous one.

        Parameters
        ----------
        measurement : float
            In the channel's unit (m or rad).
        steps : int
            Samples since the previous measurement (> 1 after lost samples).

        Returns
        -------
        tuple of float
            (position, rate) estimates.
        """
        if not self.initialised:
            self.reset(measurement)
            return self.position, self.rate
        predicted = self.position + steps * self.dt * self.rate
        residual = measurement - predicted
        self.position = predicted + self.alpha * residual
        self.rate += self.beta / self.dt * residual
        return self.position, self.rate


class StateEstimator:
    """Encoder counts (x, y, theta, phi) -> state [x, y, theta, phi, x_dot, y_dot, theta_dot, phi_dot].

    Parameters
    ----------
    params : RigParams
        The rig.
    alpha, beta : float or None
        Gains of all four filters; None for the critically damped default at `bandwidth_for_rate_lag()`;
        alpha alone gives the critically damped beta for it.

    Raises
    ------
    ValueError
        On gains that are out of range.
    """

    def __init__(self, params: RigParams, alpha: float | None = None, beta: float | None = None) -> None:
        dt = params.sample_time_s
        default_alpha, default_beta = critically_damped_gains(bandwidth_for_rate_lag(), dt)
        if alpha is not None and beta is None:
            if not 0 < alpha < 1:
                raise ValueError(f"state estimator: a critically damped beta needs 0 < alpha < 1, got {alpha}")
            beta = (1.0 - math.sqrt(1.0 - alpha)) ** 2   # double pole at sqrt(1 - alpha)
        alpha = default_alpha if alpha is None else alpha
        beta = default_beta if beta is None else beta
        # Only the scale from sensors: the counts here are unwrapped Python ints, not int32.
        self.metres_or_rad_per_count = np.array(resolutions(params))
        self.filters = [AlphaBetaFilter(dt, alpha, beta) for _ in range(4)]

    @property
    def alpha(self) -> float:
        """The filters' alpha gain."""
        return self.filters[0].alpha

    @property
    def beta(self) -> float:
        """The filters' beta gain."""
        return self.filters[0].beta

    def counts_to_si(self, counts4: Sequence[int]) -> np.ndarray:
        """Four unwrapped counts -> [m, m, rad, rad]: `sensors.counts_to_si` without its int32 wrap.

        Raises
        ------
        ValueError
            Unless there are four counts.
        """
        counts = np.asarray(counts4, dtype=float)
        if counts.shape != (4,):
            raise ValueError(f"state estimator: expected 4 encoder counts, got shape {counts.shape}")
        return counts * self.metres_or_rad_per_count

    def reset(self, counts4: Sequence[int]) -> np.ndarray:
        """Start over at four counts, at rest; the new `state`, as `update` returns it."""
        for f, z in zip(self.filters, self.counts_to_si(counts4), strict=True):
            f.reset(z)
        return self.state

    def update(self, counts4: Sequence[int], steps: int = 1) -> np.ndarray:
        """Fold in one sample; `steps` > 1 when samples were lost in between.

        Parameters
        ----------
        counts4 : Sequence[int]
            Four counts.
        steps : int
            Samples since the previous one.

        Returns
        -------
        numpy.ndarray
            The state, 8 values in m, rad, m/s, rad/s.
        """
        for f, z in zip(self.filters, self.counts_to_si(counts4), strict=True):
            f.update(z, steps)
        return self.state

    @property
    def state(self) -> np.ndarray:
        """The estimated state [x, y, theta, phi, rates], in m, rad, m/s, rad/s."""
        return np.array([f.position for f in self.filters] + [f.rate for f in self.filters])
