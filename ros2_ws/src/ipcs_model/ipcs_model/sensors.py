"""Encoder counts <-> SI: cart 1.25 um/count (pitch / counts per rev), angles 2 pi / 7200 rad/count.

Counts are int32-style signed integers: the SI -> counts direction rounds to the nearest count
(half away from zero) and wraps like a 32-bit hardware counter.  `params` is always the rig's `RigParams`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .params import RigParams

_INT32 = 1 << 32


def wrap_int32(n: int) -> int:
    """The integer `n`, two's-complement wrapped into [-2^31, 2^31 - 1]."""
    return ((int(n) + (1 << 31)) % _INT32) - (1 << 31)


def cart_metres_per_count(params: RigParams) -> float:
    """Cart encoder resolution, in m per count."""
    hw = params.hardware
    return hw.ball_screw_pitch_m / hw.cart_counts_per_rev


def angle_rad_per_count(params: RigParams) -> float:
    """Pendulum encoder resolution, in rad per count."""
    return 2.0 * math.pi / params.hardware.angle_counts_per_rev


def resolutions(params: RigParams) -> tuple[float, float, float, float]:
    """Metres or radians per count for (x, y, theta, phi).

    Returns
    -------
    tuple of float
        (m, m, rad, rad) per count.
    """
    c, a = cart_metres_per_count(params), angle_rad_per_count(params)
    return c, c, a, a


def quantise(value: float, per_count: float) -> int:
    """The nearest count (half away from zero), wrapped like an int32 counter.

    Parameters
    ----------
    value : float
        Position, in m or rad.
    per_count : float
        Resolution, in m or rad per count.

    Returns
    -------
    int
        The count.

    Raises
    ------
    ValueError
        If `value` is not finite.
    """
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"sensors: cannot convert a non-finite value {value} to counts")
    scaled = value / per_count
    return wrap_int32(int(math.floor(abs(scaled) + 0.5)) * (1 if scaled >= 0 else -1))


def _count(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ValueError(f"sensors: encoder counts must be integers, got {type(n).__name__} {n!r}")
    n = int(n)
    if not -(1 << 31) <= n < (1 << 31):
        raise ValueError(f"sensors: encoder count {n} is outside the int32 range")
    return n


# One axis at a time: `quantise` (SI -> counts) and an int32 check (counts -> SI) at the axis's resolution.
def cart_counts(params: RigParams, metres: float) -> int:
    """Cart position in m -> the nearest encoder count, as `quantise` rounds it."""
    return quantise(metres, cart_metres_per_count(params))


def cart_metres(params: RigParams, counts: int) -> float:
    """Cart encoder count -> position in m; ValueError unless `counts` is an int32 integer."""
    return _count(counts) * cart_metres_per_count(params)


def angle_counts(params: RigParams, radians: float) -> int:
    """Pendulum angle in rad -> the nearest encoder count, as `quantise` rounds it."""
    return quantise(radians, angle_rad_per_count(params))


def angle_radians(params: RigParams, counts: int) -> float:
    """Pendulum encoder count -> angle in rad; ValueError unless `counts` is an int32 integer."""
    return _count(counts) * angle_rad_per_count(params)


def counts_to_si(params: RigParams, counts4: Sequence[int]) -> np.ndarray:
    """(x, y, theta, phi) counts -> [m, m, rad, rad].

    Parameters
    ----------
    counts4 : Sequence[int]
        Four int32 counts.

    Returns
    -------
    numpy.ndarray
        The four positions.

    Raises
    ------
    ValueError
        Unless there are four int32 integers.
    """
    counts = list(counts4)
    if len(counts) != 4:
        raise ValueError(f"sensors: expected 4 encoder counts (x, y, theta, phi), got {len(counts)}")
    return np.array([_count(n) * r for n, r in zip(counts, resolutions(params))])


def si_to_counts(params: RigParams, q4: Sequence[float]) -> tuple[int, ...]:
    """[m, m, rad, rad] -> the nearest (x, y, theta, phi) counts.

    Parameters
    ----------
    q4 : Sequence[float]
        Four positions.

    Returns
    -------
    tuple of int
        Four counts.

    Raises
    ------
    ValueError
        Unless there are four finite values.
    """
    q = list(np.asarray(q4, dtype=float).reshape(-1))
    if len(q) != 4:
        raise ValueError(f"sensors: expected 4 positions (x, y, theta, phi), got {len(q)}")
    return tuple(quantise(v, r) for v, r in zip(q, resolutions(params)))
