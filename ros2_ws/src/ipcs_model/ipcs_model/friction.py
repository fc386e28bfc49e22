"""Friction models: Tustin's eq. (2)/(7) on the carts, eq. (8) in the universal joint.

Eq. (8) is printed with sgn(Theta); Coulomb friction opposes the relative motion, so this module
uses sgn(Theta_dot) (docs/model.md gives the argument).

`params` is always the rig's `RigParams`, `axis` "x" or "y" and `angle` "theta" or "phi"
(any other name is a ValueError).
"""

from __future__ import annotations

import math

import numpy as np

from .params import ANGLES, AXES, RigParams, TustinBranch


def _check_axis(axis: str) -> None:
    if axis not in AXES:
        raise ValueError(f"friction: axis must be one of {AXES}, got {axis!r}")


def _check_angle(angle: str) -> None:
    if angle not in ANGLES:
        raise ValueError(f"friction: angle must be one of {ANGLES}, got {angle!r}")


def tustin_friction(branch: TustinBranch, v):
    """Eq. (2) magnitude at speed |v|: Tc + (Ts - Tc) exp(-|v|/vs) + Td |v|.

    Parameters
    ----------
    branch : TustinBranch
        One direction's coefficients.
    v : float or numpy.ndarray
        Velocity, in m/s (only its magnitude counts).

    Returns
    -------
    float or numpy.ndarray
        Friction magnitude, in N, shaped like `v`.
    """
    if isinstance(v, np.ndarray):
        speed = np.abs(v)
        return (branch.coulomb_n + (branch.stiction_n - branch.coulomb_n)
                * np.exp(-speed / branch.stribeck_velocity_m_s) + branch.viscous_n_s_per_m * speed)
    speed = abs(float(v))
    return (branch.coulomb_n + (branch.stiction_n - branch.coulomb_n)
            * math.exp(-speed / branch.stribeck_velocity_m_s) + branch.viscous_n_s_per_m * speed)


def branch_for(params: RigParams, axis: str, direction: int) -> TustinBranch:
    """The eq. (7) branch for motion toward +axis (direction > 0) or -axis (direction < 0).

    Parameters
    ----------
    direction : int
        Sign of the motion.

    Returns
    -------
    TustinBranch
        The branch.

    Raises
    ------
    ValueError
        On an unknown axis or direction 0.
    """
    _check_axis(axis)
    if direction == 0:
        raise ValueError("friction: direction must be +1 or -1, got 0")
    return params.cart[axis].friction.toward(direction)


def cart_friction(params: RigParams, axis: str, v):
    """Signed eq. (7) friction at a sliding velocity v (it opposes nothing: f enters as F - f).

    At exactly v = 0 the force is set by stiction, not by a formula: this returns 0 there.

    Parameters
    ----------
    v : float or numpy.ndarray
        Sliding velocity, in m/s.

    Returns
    -------
    float or numpy.ndarray
        Friction, in N, with the sign of `v`.

    Raises
    ------
    ValueError
        On an unknown axis.
    """
    _check_axis(axis)
    f = params.cart[axis].friction
    if isinstance(v, np.ndarray):
        return np.where(v > 0, tustin_friction(f.positive, v),
                        np.where(v < 0, -tustin_friction(f.negative, v), 0.0))
    v = float(v)
    if v > 0:
        return tustin_friction(f.positive, v)
    if v < 0:
        return -tustin_friction(f.negative, v)
    return 0.0


def stiction_level(params: RigParams, axis: str, direction: int) -> float:
    """Breakaway force (N) toward +axis or -axis, `direction` as `branch_for` takes it."""
    return branch_for(params, axis, direction).stiction_n


def joint_viscous_coefficient(params: RigParams, angle: str) -> float:
    """The joint's viscous coefficient jd r^2, in N m s/rad."""
    _check_angle(angle)
    p = params.pendulum
    return p.joint_viscous_kg_per_s[angle] * p.joint_radius_m ** 2


def joint_coulomb_torque(params: RigParams, angle: str) -> float:
    """The Coulomb torque r jc, in N m: the torque while sliding and the most the joint holds while stuck."""
    _check_angle(angle)
    p = params.pendulum
    return p.joint_radius_m * p.joint_coulomb_n[angle]


def joint_friction_torque(params: RigParams, angle: str, rate):
    """Eq. (8) torque jd r^2 rate + r jc sgn(rate), entering the angle equation as -tau.

    `rate` is the joint rate in rad/s, a float or an array; the torque, in N m, is shaped like it.
    """
    viscous, coulomb = joint_viscous_coefficient(params, angle), joint_coulomb_torque(params, angle)
    if isinstance(rate, np.ndarray):
        return viscous * rate + coulomb * np.sign(rate)
    rate = float(rate)
    return viscous * rate + (coulomb if rate > 0 else -coulomb if rate < 0 else 0.0)
