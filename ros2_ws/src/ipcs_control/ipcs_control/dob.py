"""Disturbance observer on the cart velocity loop, eqs. (9)-(10) and Table IV.

Nominal plant Pn(s) = Ka / (M s + Td): servo voltage -> cart velocity, M = k0 (everything the
motor moves), Td the mean viscous coefficient. Q(s) is the 2nd-order Butterworth of eq. (9).
Both Q and Q/Pn (improper Pn^-1 times a 2nd-order Q is strictly proper) are discretised by
zero-order hold, which reproduces Table IV's coefficients.

Units and N of eq. (10): Q/Pn(z) maps velocity to VOLTS (its DC gain is Td/Ka), so F* is the
voltage command and N = Ka (N/V) turns the bracket into newtons. With F* in newtons the same
output is  -d = Q(z) F* - Ka (Q/Pn)(z) xdot.  The result is the estimate of an input disturbance
d in  M v' + Td v = F* + d, with the sign flipped: the force to add to the command.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy import signal


@dataclass(frozen=True)
class DiscreteFilter:
    """b[0] + b[1] z^-1 + b[2] z^-2 over 1 + a[1] z^-1 + a[2] z^-2.

    Attributes
    ----------
    b, a : tuple of float
        Numerator and denominator coefficients, three each (a[0] = 1).
    """

    b: tuple[float, ...]
    a: tuple[float, ...]


def butterworth_q(cutoff_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (9): 1 / ((s/wc)^2 + sqrt(2) s/wc + 1), as (num, den) in s.

    Parameters
    ----------
    cutoff_hz : float
        Cutoff frequency, in Hz.

    Returns
    -------
    tuple of numpy.ndarray
        (num, den) polynomial coefficients in s, highest power first.
    """
    wc = 2.0 * math.pi * cutoff_hz
    return np.array([wc * wc]), np.array([1.0, math.sqrt(2.0) * wc, wc * wc])


def zoh(num, den, dt: float) -> DiscreteFilter:
    """Zero-order-hold discretisation of a 2nd-order (num, den) in s.

    Parameters
    ----------
    num, den : array_like
        Polynomial coefficients in s.
    dt : float
        Sample time, in s.

    Returns
    -------
    DiscreteFilter
        The sampled filter, normalised so that a[0] = 1.

    Raises
    ------
    ValueError
        If the filter is not 2nd order.
    """
    b, a, _ = signal.cont2discrete((num, den), dt, method="zoh")
    b = np.ravel(b)
    if len(b) != 3 or len(a) != 3:
        raise ValueError("DOB filters must be 2nd order")
    return DiscreteFilter(tuple(float(v) for v in b), tuple(float(v) for v in a / a[0]))


class _Biquad:
    """Transposed direct form II, plain floats.

    b0 = 0 here, so the output at step k depends on inputs up to k-1 only: `output` reads it,
    `push` then feeds the input of step k.
    """

    __slots__ = ("b1", "b2", "a1", "a2", "s1", "s2")

    def __init__(self, f: DiscreteFilter) -> None:
        if f.b[0] != 0.0:
            raise ValueError("DOB filter must be strictly proper")
        _, self.b1, self.b2 = f.b
        _, self.a1, self.a2 = f.a
        self.s1 = self.s2 = 0.0

    def push(self, x: float) -> None:
        y = self.s1
        self.s1 = self.b1 * x - self.a1 * y + self.s2
        self.s2 = self.b2 * x - self.a2 * y

    def reset(self) -> None:
        self.s1 = self.s2 = 0.0


class DisturbanceObserver:
    """One axis. Per sample: `compensation()` (eq. (10), N), then `update(F*, xdot)`.

    Parameters
    ----------
    servo_gain_n_per_v : float
        Ka, in N/V.
    nominal_mass_kg : float
        Mass of the nominal plant Pn, in kg.
    nominal_viscous_n_s_per_m : float
        Damping of the nominal plant, in N s/m.
    cutoff_hz : float
        Q filter cutoff, in Hz, below Nyquist.
    dt : float
        Sample time, in s.
    command_delay_samples : int
        Samples between a command and its force (0..10).

    Raises
    ------
    ValueError
        On an out-of-range argument.
    """

    def __init__(self, servo_gain_n_per_v: float, nominal_mass_kg: float, nominal_viscous_n_s_per_m: float,
                 cutoff_hz: float, dt: float, command_delay_samples: int = 0) -> None:
        for name, value in (("servo gain", servo_gain_n_per_v), ("nominal mass", nominal_mass_kg),
                            ("cutoff", cutoff_hz), ("sample time", dt)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"DOB: {name} must be finite and > 0, got {value}")
        if not (math.isfinite(nominal_viscous_n_s_per_m) and nominal_viscous_n_s_per_m >= 0.0):
            raise ValueError(f"DOB: nominal viscous coefficient must be >= 0, got {nominal_viscous_n_s_per_m}")
        if cutoff_hz >= 0.5 / dt:
            raise ValueError(f"DOB: cutoff {cutoff_hz} Hz must be below the Nyquist frequency {0.5 / dt} Hz")
        self.servo_gain = float(servo_gain_n_per_v)
        num, den = butterworth_q(cutoff_hz)
        self.q = zoh(num, den, dt)
        # Q / Pn = Q (M s + Td) / Ka: volts per (m/s)
        self.q_over_pn = zoh(np.polymul(num, [nominal_mass_kg, nominal_viscous_n_s_per_m]) / servo_gain_n_per_v,
                             den, dt)
        if isinstance(command_delay_samples, bool) or not isinstance(command_delay_samples, int) \
                or not 0 <= command_delay_samples <= 10:
            raise ValueError(f"DOB: command delay must be an integer number of samples in 0..10, "
                             f"got {command_delay_samples!r}")
        self.command_delay_samples = command_delay_samples
        self._pending: deque[float] = deque()
        self._q = _Biquad(self.q)
        self._q_over_pn = _Biquad(self.q_over_pn)

    def compensation(self) -> float:
        """-d of eq. (10): Ka [Q(z) u* - Q/Pn(z) xdot], from the inputs of earlier samples.

        Returns
        -------
        float
            Force to add, in N.
        """
        return self.servo_gain * (self._q.s1 - self._q_over_pn.s1)

    def update(self, applied_force_n: float, velocity_m_s: float) -> None:
        """Feed this sample's force input of the nominal plant and measured velocity.

        Parameters
        ----------
        applied_force_n : float
            Force input of the nominal plant, in N.
        velocity_m_s : float
            Cart velocity, in m/s.
        """
        pending = self._pending
        pending.append(applied_force_n / self.servo_gain)
        self._q.push(pending.popleft() if len(pending) > self.command_delay_samples else 0.0)
        self._q_over_pn.push(velocity_m_s)

    def reset(self) -> None:
        """Clear the filters and the pending commands."""
        self._pending.clear()
        self._q.reset()
        self._q_over_pn.reset()
