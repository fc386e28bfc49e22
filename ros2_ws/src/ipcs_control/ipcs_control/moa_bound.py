"""What physics allows a recovery to need: a lower bound on cart travel, and the angle it caps (MOA bound).

On the sampled linear model of one axis (eq. (13), zero-order hold at the card's sample time, the
card's command delay), a rod let go at angle Theta0 with rate Theta_dot0, cart at rest at the centre,
is brought back to rest upright (v = Theta = Theta_dot = 0) within `horizon_s` by some force sequence
with |F_k| <= F_max. The least max_k |x_k| over all such sequences is a linear programme; any
controller on the same model and limits travels at least that far (|x| is constrained every
`check_every_samples` samples, which only lowers the bound, by well under 1 % at 10 ms). The MOA bound is the largest
Theta0 whose least travel fits the table (bisection on the angle, one LP each).

With `cart_friction=True` the forces are the net forces on the cart, F = F_dac - Td v - Tc sgn(v) (eq. (2)'s
viscous and Coulomb terms; the Stribeck bump, which only adds friction near rest, left out): accelerating,
the friction eats part of the DAC's force, braking, it adds to it. The sign of v is not known to a linear
programme, so the Coulomb term is relaxed to any value in [-Tc, Tc]: |F_k + Td v_k| <= F_max + Tc, and F_k
itself is free (checked every `check_every_samples`). Every force sequence the drive can make satisfies
this, so it is still a lower bound on travel; with the paper's small Coulomb levels it is a tight one.
(Before 2026-12-17 this used F_max - Tc and |F_k| <= F_max, which forbade the friction's help in braking:
not a lower bound, and 5 mm too high at 10.5 deg on X.)

As elsewhere in the library, `params` is the rig's `RigParams` and `axis` is "x" or "y".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from ipcs_model.linear import linear_axis_model
from ipcs_model.params import RigParams

FREE_FORCE_BOX = 20.0      # x (F_max + Tc): the numerical box on the free net force (cart_friction)


@dataclass(frozen=True)
class TravelBound:
    """The least max |x| (m) over force sequences that recover; None where no sequence recovers."""

    angle_deg: float
    rate_deg_s: float
    travel_m: float | None
    forces_n: tuple[float, ...] = ()      # the sequence that achieves it, one per sample (sent order)


def _sampled_responses(params: RigParams, axis: str, steps: int, delay_samples: int):
    m = linear_axis_model(params, axis)
    ad, bd, _, _, _ = signal.cont2discrete((m.A, m.B, m.C, np.zeros((2, 1))), params.sample_time_s, method="zoh")
    free = np.empty((steps + 1, 4, 4))
    free[0] = np.eye(4)
    for k in range(steps):
        free[k + 1] = ad @ free[k]
    # forced[k] = d state_k / d F_j for the command F_j sent at sample j, acting from sample j + delay.
    impulse = np.empty((steps + 1, 4))
    impulse[0] = 0.0
    for k in range(1, steps + 1):
        impulse[k] = free[k - 1] @ bd[:, 0]
    forced = np.zeros((steps + 1, 4, steps))
    for j in range(steps - delay_samples):
        start = j + delay_samples
        forced[start + 1:, :, j] = impulse[1:steps + 1 - start]
    return free, forced


def least_travel(params: RigParams, axis: str, angle_deg: float, rate_deg_s: float = 0.0,
                 horizon_s: float = 3.0, delay_samples: int = 1, travel_limit_m: float | None = None,
                 check_every_samples: int = 5, cart_friction: bool = False) -> TravelBound:
    """The least cart travel that brings the rod back, on the sampled linear model.

    Parameters
    ----------
    params : RigParams
        The rig (force limit = DAC range x servo gain of the axis).
    axis : str
        "x" or "y".
    angle_deg : float
        The rod's angle when let go.
    rate_deg_s : float
        Its rate then; negative with a positive angle is inward (toward upright).
    horizon_s : float
        Time allowed to be back at rest upright.
    delay_samples : int
        The card's command delay.
    travel_limit_m : float, optional
        Also require |x| <= this (the answer is then a feasibility check: None if it cannot).
    check_every_samples : int
        |x| is bounded at every this many samples (1: every sample; more: a smaller, faster LP).
    cart_friction : bool
        The DAC also supplies the carts' viscous and Coulomb friction (module docstring).

    Returns
    -------
    TravelBound
        travel_m None if no force sequence within the limits recovers.
    """
    steps = int(round(horizon_s * params.hardware.sample_rate_hz))
    free, forced = _sampled_responses(params, axis, steps, delay_samples)
    x0 = np.array([0.0, 0.0, math.radians(angle_deg), math.radians(rate_deg_s)])
    drift = free @ x0                                     # (steps + 1, 4)
    limit = params.hardware.dac_range_v * params.cart[axis].servo_gain_n_per_v
    n = steps                                             # variables: F_0 .. F_{n-1}, s
    cost = np.zeros(n + 1)
    cost[-1] = 1.0
    rows = np.arange(check_every_samples, steps + 1, check_every_samples)
    pos = forced[rows, 0, :]
    ones = np.ones((rows.size, 1))
    a_ub = np.vstack([np.hstack([pos, -ones]), np.hstack([-pos, -ones])])
    b_ub = np.concatenate([-drift[rows, 0], drift[rows, 0]])
    force_bounds = (-limit, limit)
    if cart_friction:
        friction = params.cart[axis].friction
        viscous = params.nominal_viscous(axis)
        room = limit + max(friction.positive.coulomb_n, friction.negative.coulomb_n)
        # The net force is bounded by the DAC row below; HiGHS wants finite bounds, so a box far outside
        # it (checked inactive after the solve: then it is the unboxed programme's optimum, an LP is convex).
        force_bounds = (-FREE_FORCE_BOX * room, FREE_FORCE_BOX * room)
        sent = np.arange(0, steps - delay_samples, check_every_samples)
        # F_j acts while the cart moves at v_{j + delay}: the DAC gives F_j + Td v_{j + delay}.
        dac = np.eye(n)[sent] + viscous * forced[sent + delay_samples, 1, :]
        v0 = drift[sent + delay_samples, 1]
        column = np.zeros((sent.size, 1))
        a_ub = np.vstack([a_ub, np.hstack([dac, column]), np.hstack([-dac, column])])
        b_ub = np.concatenate([b_ub, room - viscous * v0, room + viscous * v0])
    a_eq = np.hstack([forced[-1, 1:, :], np.zeros((3, 1))])
    b_eq = -drift[-1, 1:]
    # The last delay_samples commands act after the horizon: held at 0.
    bounds = [force_bounds] * (n - delay_samples) + [(0.0, 0.0)] * delay_samples + [(0.0, travel_limit_m)]
    result = optimize.linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if result.status != 0:
        return TravelBound(float(angle_deg), float(rate_deg_s), None)
    if cart_friction and np.max(np.abs(result.x[:-1])) >= 0.999 * force_bounds[1]:
        raise ArithmeticError(f"least_travel: the net force reached the {force_bounds[1]:g} N box "
                              "(widen FREE_FORCE_BOX)")
    return TravelBound(float(angle_deg), float(rate_deg_s), float(result.x[-1]), tuple(float(v) for v in result.x[:-1]))


def moa_bound_deg(params: RigParams, axis: str, rate_deg_s: float = 0.0, travel_limit_m: float | None = None,
                  resolution_deg: float = 0.05, horizon_s: float = 3.0, delay_samples: int = 1,
                  cart_friction: bool = False) -> float:
    """The largest release angle from which some force sequence recovers within the table.

    Parameters
    ----------
    rate_deg_s : float
        The release rate, signed against the angle: negative = inward.
    travel_limit_m : float, optional
        The allowed |x| (default: half the table's travel).
    resolution_deg : float
        Bisection resolution.
    horizon_s, delay_samples, cart_friction
        As in least_travel.

    Returns
    -------
    float
        The MOA bound in degrees (a feasible angle, within resolution_deg of the first infeasible one).
    """
    limit = 0.5 * params.hardware.table_travel_m if travel_limit_m is None else travel_limit_m

    def fits(angle: float) -> bool:
        return least_travel(params, axis, angle, rate_deg_s, horizon_s, delay_samples, limit,
                            cart_friction=cart_friction).travel_m is not None

    low, high = 0.0, 5.0
    while fits(high):
        low, high = high, 2.0 * high
        if high > 90.0:
            return 90.0
    while high - low > resolution_deg:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if fits(mid) else (low, mid)
    return low
