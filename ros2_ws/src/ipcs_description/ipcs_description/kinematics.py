"""Where the rod points, in the table frame, with the model's signs (eq. (13), ipcs_model.dynamics).

theta turns about +y (right-handed); phi is left-handed about +x: the rod direction is
u = (sin(theta) cos(phi), sin(phi), cos(theta) cos(phi)) = R_y(theta) R_x(-phi) e_z.
"""

from __future__ import annotations

import math


def rod_direction(theta_rad: float, phi_rad: float) -> tuple[float, float, float]:
    """The unit vector from the pivot to the head.

    Parameters
    ----------
    theta_rad, phi_rad : float
        The pendulum angles of /ipcs/state.

    Returns
    -------
    (x, y, z) : tuple of float
    """
    st, ct, sp, cp = math.sin(theta_rad), math.cos(theta_rad), math.sin(phi_rad), math.cos(phi_rad)
    return (st * cp, sp, ct * cp)


def rod_orientation(theta_rad: float, phi_rad: float) -> tuple[float, float, float, float]:
    """The rod's orientation R_y(theta) R_x(-phi) as a quaternion.

    Parameters
    ----------
    theta_rad, phi_rad : float

    Returns
    -------
    (x, y, z, w) : tuple of float
        The order of geometry_msgs/Quaternion's fields.
    """
    st, ct = math.sin(theta_rad / 2.0), math.cos(theta_rad / 2.0)
    sp, cp = math.sin(phi_rad / 2.0), math.cos(phi_rad / 2.0)
    return (-ct * sp, st * cp, st * sp, ct * cp)


def rotate(quaternion: tuple[float, float, float, float], vector: tuple[float, float, float]) -> tuple[float, ...]:
    """`vector` turned by a unit quaternion (x, y, z, w).

    Parameters
    ----------
    quaternion : tuple of 4 float
    vector : tuple of 3 float

    Returns
    -------
    tuple of 3 float
    """
    x, y, z, w = quaternion
    vx, vy, vz = vector
    # v + 2 w (q x v) + 2 q x (q x v)
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    ccx, ccy, ccz = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
    return (vx + 2 * (w * cx + ccx), vy + 2 * (w * cy + ccy), vz + 2 * (w * cz + ccz))
