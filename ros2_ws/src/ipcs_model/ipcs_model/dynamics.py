"""Eq. (1) re-derived: the rigid-body dynamics of the X-Y cart with a universal-joint pendulum.

Generalised coordinates q = [x, y, theta, phi]; the rod direction is
u = (sin(theta) cos(phi), sin(phi), cos(theta) cos(phi)).  Euler-Lagrange with

    T = 1/2 k0x xd^2 + 1/2 k0y yd^2 + k1 (xd ud_x + yd ud_y) + 1/2 k2 (cos^2(phi) thetad^2 + phid^2)
    V = -k0x gx x - k0y gy y - k1 (g . u)          (g = (0, 0, -g) on a level table)

gives M(q) qdd = P(q, qd) with the generalised forces Q = [Fx - fx, Fy - fy, -tau_theta, -tau_phi]
inside P (docs/model.md has the derivation and the comparison with the printed eq. (1)).

The hot path (`free_accelerations`) takes plain floats: for one state, closed-form elimination
down to a symmetric 2x2 beats numpy.linalg.solve on the 4x4 (timings: docs/model.md, section 1).
`params` is always the rig's `RigParams`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .params import RigParams


@dataclass(frozen=True)
class LumpedMasses:
    """The four inertia constants of eq. (1).

    Attributes
    ----------
    k0x, k0y : float
        Mass moved by each axis's motor, m0 + m1 + m2, in kg.
    k1 : float
        First moment of the pendulum about the joint, in kg m.
    k2 : float
        Moment of inertia of the pendulum about the joint, in kg m^2.
    """

    k0x: float
    k0y: float
    k1: float
    k2: float

    @classmethod
    def of(cls, params: RigParams) -> LumpedMasses:
        """The constants of a rig.

        Returns
        -------
        LumpedMasses
            k0 per axis, k1 and k2 of `params`.
        """
        return cls(params.k0("x"), params.k0("y"), params.k1, params.k2)


def level_gravity(params: RigParams) -> tuple[float, float, float]:
    """Gravity on a level table.

    Returns
    -------
    tuple of float
        (0, 0, -g), in m/s^2.
    """
    return (0.0, 0.0, -params.gravity_m_s2)


def inclined_gravity(g: float, incline_x_rad: float = 0.0, incline_y_rad: float = 0.0) -> tuple[float, float, float]:
    """Gravity in table coordinates when the table is tilted.

    incline_x_rad > 0 raises the +x end of the X rail (gravity then pulls toward -x), and likewise
    for y.  The direction is parametrised like the rod, so it is a unit vector for any pair of
    angles; incline_x_rad = pi turns the table upside down (a hanging pendulum, used in tests).

    Parameters
    ----------
    g : float
        Magnitude, in m/s^2.
    incline_x_rad, incline_y_rad : float
        Tilt of the X and Y rails, in rad.

    Returns
    -------
    tuple of float
        (gx, gy, gz), in m/s^2.

    Raises
    ------
    ValueError
        If an angle is not finite.
    """
    for name, value in (("incline_x_rad", incline_x_rad), ("incline_y_rad", incline_y_rad)):
        if not math.isfinite(value):
            raise ValueError(f"inclination: {name} must be finite, got {value}")
    cy = math.cos(incline_y_rad)
    return (-g * math.sin(incline_x_rad) * cy, -g * math.sin(incline_y_rad), -g * math.cos(incline_x_rad) * cy)


def _state(state8: Sequence[float]) -> list[float]:
    s = [float(v) for v in np.asarray(state8, dtype=float).reshape(-1)]
    if len(s) != 8:
        raise ValueError(f"dynamics: expected a state of 8 values [x, y, theta, phi, rates], got {len(s)}")
    if not all(math.isfinite(v) for v in s):
        raise ValueError(f"dynamics: state must be finite, got {s}")
    return s


def _pair(name: str, value: Sequence[float]) -> tuple[float, float]:
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (2,) or not np.all(np.isfinite(v)):
        raise ValueError(f"dynamics: {name} must be 2 finite numbers, got {value!r}")
    return float(v[0]), float(v[1])


def mass_matrix(params: RigParams, q: Sequence[float]) -> np.ndarray:
    """M(q), symmetric positive definite for |phi| < 90 deg.

    Parameters
    ----------
    q : Sequence[float]
        [x, y, theta, phi] (only the angles matter), in m and rad.

    Returns
    -------
    numpy.ndarray
        4x4, in kg, kg m and kg m^2.
    """
    m = LumpedMasses.of(params)
    return mass_matrix_of(m, float(q[2]), float(q[3]))


def mass_matrix_of(m: LumpedMasses, theta: float, phi: float) -> np.ndarray:
    """M(q) from the lumped constants and the two angles.

    Parameters
    ----------
    m : LumpedMasses
        The inertia constants.
    theta, phi : float
        Pendulum angles, in rad.

    Returns
    -------
    numpy.ndarray
        4x4, in kg, kg m and kg m^2.
    """
    m02, m03, m13, m22 = _coupling(m, math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi))
    return np.array([[m.k0x, 0.0, m02, m03],
                     [0.0, m.k0y, 0.0, m13],
                     [m02, 0.0, m22, 0.0],
                     [m03, m13, 0.0, m.k2]])


def _coupling(m: LumpedMasses, st, ct, sp, cp):
    """The angle-dependent entries M[0,2], M[0,3], M[1,3], M[2,2] from the sines and cosines (floats or arrays)."""
    return m.k1 * ct * cp, -m.k1 * st * sp, m.k1 * cp, m.k2 * cp * cp


def mass_matrices_of(m: LumpedMasses, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """`mass_matrix_of` at many angle pairs at once.

    Parameters
    ----------
    m : LumpedMasses
        The inertia constants.
    theta, phi : numpy.ndarray
        Pendulum angles (n,), in rad.

    Returns
    -------
    numpy.ndarray
        (n, 4, 4), in kg, kg m and kg m^2.
    """
    theta, phi = np.asarray(theta, dtype=float), np.asarray(phi, dtype=float)
    m02, m03, m13, m22 = _coupling(m, np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi))
    out = np.zeros((len(theta), 4, 4))
    out[:, 0, 0], out[:, 1, 1], out[:, 3, 3] = m.k0x, m.k0y, m.k2
    out[:, 0, 2] = out[:, 2, 0] = m02
    out[:, 0, 3] = out[:, 3, 0] = m03
    out[:, 1, 3] = out[:, 3, 1] = m13
    out[:, 2, 2] = m22
    return out


def bias_terms(params: RigParams, state8: Sequence[float], gravity_xyz: Sequence[float] | None = None) -> np.ndarray:
    """h(q, qd): Coriolis, centrifugal and gravity terms, so that M qdd + h = Q.

    Parameters
    ----------
    state8 : Sequence[float]
        [x, y, theta, phi, x_dot, y_dot, theta_dot, phi_dot], in m, rad, m/s, rad/s.
    gravity_xyz : Sequence[float] or None
        Gravity in table coordinates, in m/s^2; None for a level table.

    Returns
    -------
    numpy.ndarray
        h, 4 values, in N (carts) and N m (angles).

    Raises
    ------
    ValueError
        If the state is not 8 finite values.
    """
    s = _state(state8)
    g = level_gravity(params) if gravity_xyz is None else tuple(float(v) for v in gravity_xyz)
    p = rhs_terms(LumpedMasses.of(params), s, 0.0, 0.0, 0.0, 0.0, g)
    return -np.array(p)


def rhs_terms(m: LumpedMasses, s: Sequence[float], qx: float, qy: float, qtheta: float, qphi: float,
              gravity_xyz: Sequence[float]) -> tuple[float, float, float, float]:
    """P = Q - h: the right-hand side of M qdd = P for generalised forces (qx, qy, qtheta, qphi).

    Parameters
    ----------
    m : LumpedMasses
        The inertia constants.
    s : Sequence[float]
        State [x, y, theta, phi, rates] as plain floats (m, rad, m/s, rad/s); not checked.
    qx, qy : float
        Generalised forces on the carts, in N.
    qtheta, qphi : float
        Generalised torques on the angles, in N m.
    gravity_xyz : Sequence[float]
        Gravity in table coordinates, in m/s^2.

    Returns
    -------
    tuple of float
        (px, py, ptheta, pphi), in N and N m.
    """
    return _rhs(m, math.sin(s[2]), math.cos(s[2]), math.sin(s[3]), math.cos(s[3]), s[6], s[7],
                qx, qy, qtheta, qphi, gravity_xyz)


def _rhs(m: LumpedMasses, st, ct, sp, cp, td, pd, qx, qy, qtheta, qphi, gravity_xyz):
    """`rhs_terms` from the angles' sines and cosines and the angle rates (floats or arrays)."""
    gx, gy, gz = gravity_xyz
    k1, k2 = m.k1, m.k2
    px = qx + m.k0x * gx + k1 * (st * cp * (td * td + pd * pd) + 2.0 * ct * sp * td * pd)
    py = qy + m.k0y * gy + k1 * sp * pd * pd
    pt = qtheta + 2.0 * k2 * cp * sp * td * pd + k1 * cp * (gx * ct - gz * st)
    pp = qphi - k2 * sp * cp * td * td + k1 * (-gx * st * sp + gy * cp - gz * ct * sp)
    return px, py, pt, pp


def unforced_rhs_of_states(m: LumpedMasses, states: np.ndarray, gravity_xyz: Sequence[float]) -> np.ndarray:
    """`rhs_terms` with no generalised forces (P = -h) at many states at once.

    Parameters
    ----------
    m : LumpedMasses
        The inertia constants.
    states : numpy.ndarray
        (n, 8) states [x, y, theta, phi, rates], in m, rad, m/s, rad/s.
    gravity_xyz : Sequence[float]
        Gravity in table coordinates, in m/s^2.

    Returns
    -------
    numpy.ndarray
        (n, 4): (px, py, ptheta, pphi), in N and N m.
    """
    theta, phi = states[:, 2], states[:, 3]
    return np.column_stack(_rhs(m, np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi), states[:, 6],
                                states[:, 7], 0.0, 0.0, 0.0, 0.0, tuple(gravity_xyz)))


def free_accelerations(m: LumpedMasses, s: Sequence[float], qx: float, qy: float, qtheta: float, qphi: float,
                       gravity_xyz: Sequence[float]) -> tuple[float, float, float, float]:
    """Accelerations qdd solving M qdd = `rhs_terms` (same arguments), for plain floats.

    The angle rows are eliminated, leaving a symmetric 2x2 in (xdd, ydd).

    Returns
    -------
    tuple of float
        [xdd, ydd, thetadd, phidd], in m/s^2 and rad/s^2.
    """
    st, ct, sp, cp = math.sin(s[2]), math.cos(s[2]), math.sin(s[3]), math.cos(s[3])
    px, py, pt, pp = _rhs(m, st, ct, sp, cp, s[6], s[7], qx, qy, qtheta, qphi, gravity_xyz)   # = rhs_terms
    k0x, k0y, k1, k2 = m.k0x, m.k0y, m.k1, m.k2
    k1s = k1 * k1
    stsp = st * sp
    a = k0x * k2 - k1s * (ct * ct + stsp * stsp)
    b = k1s * stsp * cp
    d = k0y * k2 - k1s * cp * cp
    r1 = k2 * px - k1 * ct * pt / cp + k1 * stsp * pp
    r2 = k2 * py - k1 * cp * pp
    det = a * d - b * b
    xdd = (d * r1 - b * r2) / det
    ydd = (a * r2 - b * r1) / det
    tdd = (pt - k1 * ct * cp * xdd) / (k2 * cp * cp)
    pdd = (pp + k1 * stsp * xdd - k1 * cp * ydd) / k2
    return xdd, ydd, tdd, pdd


def angle_force_response(m: LumpedMasses, s: Sequence[float], qtheta: float, qphi: float,
                         gravity_xyz: Sequence[float]) -> tuple[tuple[float, float], tuple[tuple[float, float],
                                                                                      tuple[float, float]]]:
    """The angle accelerations as an affine function of the net cart forces, in one evaluation.

    `free_accelerations` is exactly affine in (qx, qy); this returns its angle rows at zero net force
    and their derivatives (the feedback-linearization law solves them for the forces).

    Parameters
    ----------
    m, s, qtheta, qphi, gravity_xyz
        As for `free_accelerations` (the masses, the state, the torques on the angles, gravity).

    Returns
    -------
    a0 : tuple of float
        (thetadd, phidd) at qx = qy = 0, in rad/s^2.
    A : tuple of tuple of float
        ((dthetadd/dqx, dthetadd/dqy), (dphidd/dqx, dphidd/dqy)), in rad/s^2 per N.
    """
    _, _, t0, p0 = free_accelerations(m, s, 0.0, 0.0, qtheta, qphi, gravity_xyz)
    # A net force on the carts enters only the (xdd, ydd) rows of the elimination in free_accelerations,
    # each scaled by k2: the columns are k2 times the inverse of its symmetric 2x2 [[a, b], [b, d]].
    st, ct, sp, cp = math.sin(s[2]), math.cos(s[2]), math.sin(s[3]), math.cos(s[3])
    k1, k2, stsp = m.k1, m.k2, st * sp
    a, b, d = m.k0x * k2 - k1 * k1 * (ct * ct + stsp * stsp), k1 * k1 * stsp * cp, m.k0y * k2 - k1 * k1 * cp * cp
    scale = k2 / (a * d - b * b)
    xdd_x, ydd_x, xdd_y, ydd_y = d * scale, -b * scale, -b * scale, a * scale   # per unit qx, per unit qy
    theta_row, theta_mass = k1 * ct * cp, k2 * cp * cp
    return ((t0, p0), ((-theta_row * xdd_x / theta_mass, -theta_row * xdd_y / theta_mass),
                       ((k1 * stsp * xdd_x - k1 * cp * ydd_x) / k2, (k1 * stsp * xdd_y - k1 * cp * ydd_y) / k2)))


def accelerations(params: RigParams, state8: Sequence[float], force_xy: Sequence[float],
                  friction_xy: Sequence[float] = (0.0, 0.0), joint_torque_theta_phi: Sequence[float] = (0.0, 0.0),
                  gravity_xyz: Sequence[float] | None = None) -> np.ndarray:
    """Accelerations qdd for drive forces F, cart friction f and joint friction torques tau.

    Parameters
    ----------
    state8 : Sequence[float]
        [x, y, theta, phi, x_dot, y_dot, theta_dot, phi_dot], in m, rad, m/s, rad/s.
    force_xy : Sequence[float]
        Drive forces (Fx, Fy), in N.
    friction_xy : Sequence[float]
        Cart friction (fx, fy), in N; F - f acts on the carts.
    joint_torque_theta_phi : Sequence[float]
        Joint friction torques, in N m, acting as -tau on the angles (opposing their rates, as eq. (13) has it).
    gravity_xyz : Sequence[float] or None
        Gravity in table coordinates, in m/s^2; None for a level table.

    Returns
    -------
    numpy.ndarray
        [xdd, ydd, thetadd, phidd], in m/s^2 and rad/s^2.

    Raises
    ------
    ValueError
        On a malformed or non-finite input, or at the singular pose |phi| = 90 deg.
    """
    s = _state(state8)
    fx, fy = _pair("force_xy", force_xy)
    rx, ry = _pair("friction_xy", friction_xy)
    tt, tp = _pair("joint_torque_theta_phi", joint_torque_theta_phi)
    if abs(math.cos(s[3])) < 1e-9:
        raise ValueError(f"dynamics: phi = {s[3]} rad is the universal joint's singular pose (|phi| = 90 deg)")
    g = level_gravity(params) if gravity_xyz is None else tuple(float(v) for v in gravity_xyz)
    return np.array(free_accelerations(LumpedMasses.of(params), s, fx - rx, fy - ry, -tt, -tp, g))


def energy(params: RigParams, state8: Sequence[float], gravity_xyz: Sequence[float] | None = None) -> float:
    """T + V (V = 0 with the carts at the origin and the rod horizontal).

    The arguments are those of `bias_terms`.

    Returns
    -------
    float
        The energy, in J.

    Raises
    ------
    ValueError
        If the state is not 8 finite values.
    """
    s = _state(state8)
    m = LumpedMasses.of(params)
    gx, gy, gz = level_gravity(params) if gravity_xyz is None else tuple(float(v) for v in gravity_xyz)
    x, y, th, ph, xd, yd, td, pd = s
    st, ct, sp, cp = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    ud_x = ct * cp * td - st * sp * pd
    ud_y = cp * pd
    kinetic = (0.5 * m.k0x * xd * xd + 0.5 * m.k0y * yd * yd + m.k1 * (xd * ud_x + yd * ud_y)
               + 0.5 * m.k2 * (cp * cp * td * td + pd * pd))
    potential = -m.k0x * gx * x - m.k0y * gy * y - m.k1 * (gx * st * cp + gy * sp + gz * ct * cp)
    return kinetic + potential


def head_jacobian(params: RigParams, q: Sequence[float]) -> np.ndarray:
    """d(head position)/dq: maps a force at the head to generalised forces (J^T F).

    Parameters
    ----------
    q : Sequence[float]
        [x, y, theta, phi], in m and rad.

    Returns
    -------
    numpy.ndarray
        3x4, in m/m and m/rad.
    """
    l1 = params.pendulum.head_length_m
    st, ct, sp, cp = math.sin(q[2]), math.cos(q[2]), math.sin(q[3]), math.cos(q[3])
    return np.array([[1.0, 0.0, l1 * ct * cp, -l1 * st * sp],
                     [0.0, 1.0, 0.0, l1 * cp],
                     [0.0, 0.0, -l1 * st * cp, -l1 * ct * sp]])


def paper_printed_accelerations(params: RigParams, state8: Sequence[float], force_xy: Sequence[float],
                                friction_xy: Sequence[float] = (0.0, 0.0),
                                joint_torque_theta_phi: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """Eq. (1) exactly as printed (c0..c6 and the barred constants), kept for comparison only.

    Parameters
    ----------
    state8 : Sequence[float]
        [x, y, theta, phi, x_dot, y_dot, theta_dot, phi_dot], in m, rad, m/s, rad/s.
    force_xy, friction_xy : Sequence[float]
        Drive forces and cart friction, in N.
    joint_torque_theta_phi : Sequence[float]
        Joint friction torques, in N m.

    Returns
    -------
    numpy.ndarray
        [xdd, ydd, thetadd, phidd], in m/s^2 and rad/s^2.
    """
    s = _state(state8)
    fx, fy = _pair("force_xy", force_xy)
    rx, ry = _pair("friction_xy", friction_xy)
    tau_t, tau_p = _pair("joint_torque_theta_phi", joint_torque_theta_phi)
    ux, uy = fx - rx, fy - ry
    k0x, k0y, k1, k2, g = params.k0("x"), params.k0("y"), params.k1, params.k2, params.gravity_m_s2
    _, _, th, ph, _, _, td, pd = s
    st, ct, sp, cp = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    dx = k0x * k2 - k1 ** 2 * ct ** 2
    dy = k0y * k2 - k1 ** 2 * cp ** 2

    c1 = k1 ** 2 * k2 * cp ** 2 * sp * sp * st          # printed "sin(phi) sin(phi) sin(theta)"
    b1 = k1 ** 2 * k2 * ct ** 2 * st * sp
    # The printed x and theta rows are the y and phi rows with the two axes swapped (but for c1 and b1).
    xdd, tdd = _printed_axis_rows(k1, k2, g, k0y, dx * dy, dy, (ct, st, td, tau_t, ux), (cp, sp, pd, tau_p, uy), c1)
    ydd, pdd = _printed_axis_rows(k1, k2, g, k0x, dx * dy, dx, (cp, sp, pd, tau_p, uy), (ct, st, td, tau_t, ux), b1)
    return np.array([xdd, ydd, tdd, pdd])


def _printed_axis_rows(k1: float, k2: float, g: float, k0_other: float, dxdy: float, d_other: float,
                       own: tuple[float, ...], other: tuple[float, ...], cross: float) -> tuple[float, float]:
    """One cart's and its angle's acceleration as eq. (1) prints them (the c terms for x, the b terms for y).

    `own` and `other` are (cos, sin, rate, joint torque, cart force) of this axis's angle and of the other's.
    """
    ca, sa, ra, ta, ua = own
    cb, sb, rb, tb, ub = other
    c0 = k2 * d_other * cb
    c2 = (k1 * d_other * ca * ta - k0_other * k1 * k2 * cb * sb * sa * tb
          + k1 * k2 * d_other * cb * (cb * sa * (ra ** 2 + rb ** 2) + 2 * ra * rb * sb * ca)
          + k0_other * k1 * k2 * cb * sb ** 2 * sa * (k1 * g * ca - k2 * ra ** 2 * cb)
          - k1 ** 3 * k2 * cb ** 2 * sb ** 2 * sa * rb ** 2
          - k1 * d_other * cb * ca * (k1 * g * sa + 2 * k2 * rb * ra * sb))
    c3 = 1.0 / (dxdy * cb - k0_other * k1 ** 2 * k2 * cb * sb ** 2 * sa ** 2)
    c4 = 1.0 / (k2 * cb)
    c5 = k1 * g * sa + 2 * k2 * rb * ra * sb
    c6 = k1 * ca
    cart = c3 * c0 * ua - c3 * cross * ub + c3 * c2
    angle = -c4 * c6 * c3 * c0 * ua + c4 * c6 * c3 * cross * ub - c4 * c6 * c3 * c2 + c4 * c5 - c4 * ta
    return cart, angle


def held_accelerations(m: LumpedMasses, s: Sequence[float], qx: float, qy: float, qtheta: float, qphi: float,
                       gravity_xyz: Sequence[float], held: Sequence[bool]) -> tuple[list[float], list[float]]:
    """Accelerations qdd with the coordinates flagged in `held` kept still, and the forces that holding them takes.

    Used for stiction, a joint stuck by its Coulomb friction and a rod resting on its stop.  The arguments
    before `held` are those of `rhs_terms`.

    Parameters
    ----------
    held : Sequence[bool]
        Per coordinate (x, y, theta, phi): held still (zero acceleration).

    Returns
    -------
    qdd : list of float
        [xdd, ydd, thetadd, phidd], in m/s^2 and rad/s^2.
    lam : list of float
        Generalised holding forces with M qdd = P + lam (N, N m), zero on the free coordinates.
    """
    st, ct, sp, cp = math.sin(s[2]), math.cos(s[2]), math.sin(s[3]), math.cos(s[3])
    p = _rhs(m, st, ct, sp, cp, s[6], s[7], qx, qy, qtheta, qphi, gravity_xyz)   # = rhs_terms
    k1, k2 = m.k1, m.k2
    mxt, mxp, myp = k1 * ct * cp, -k1 * st * sp, k1 * cp
    mm = ((m.k0x, 0.0, mxt, mxp), (0.0, m.k0y, 0.0, myp), (mxt, 0.0, k2 * cp * cp, 0.0), (mxp, myp, 0.0, k2))
    hx, hy, ht, hp = held
    if ht and hp:  # rod locked to the carts (resting on a stop): the carts' block of M is diagonal
        qdd = [0.0 if hx else p[0] / m.k0x, 0.0 if hy else p[1] / m.k0y, 0.0, 0.0]
    else:
        free = _FREE[(bool(hx), bool(hy), bool(ht), bool(hp))]
        z = _solve_spd([[mm[i][j] for j in free] for i in free], [p[i] for i in free])
        qdd = [0.0, 0.0, 0.0, 0.0]
        for idx, i in enumerate(free):
            qdd[i] = z[idx]
    lam = [0.0, 0.0, 0.0, 0.0]
    for i in range(4):
        if held[i]:
            row = mm[i]
            lam[i] = row[0] * qdd[0] + row[1] * qdd[1] + row[2] * qdd[2] + row[3] * qdd[3] - p[i]
    return qdd, lam


_FREE = {(a, b, c, d): tuple(i for i, h in enumerate((a, b, c, d)) if not h)
         for a in (False, True) for b in (False, True) for c in (False, True) for d in (False, True)}


def _solve_spd(a: list[list[float]], b: list[float]) -> list[float]:
    """Solve a small symmetric positive definite system (n <= 4) in closed form or by elimination."""
    n = len(b)
    if n == 0:
        return []
    if n == 1:
        return [b[0] / a[0][0]]
    if n == 2:
        (a00, a01), (_, a11) = a
        det = a00 * a11 - a01 * a01
        return [(a11 * b[0] - a01 * b[1]) / det, (a00 * b[1] - a01 * b[0]) / det]
    if n == 3:
        (a00, a01, a02), (_, a11, a12), (_, _, a22) = a
        c00 = a11 * a22 - a12 * a12
        c01 = a02 * a12 - a01 * a22
        c02 = a01 * a12 - a02 * a11
        c11 = a00 * a22 - a02 * a02
        c12 = a01 * a02 - a00 * a12
        c22 = a00 * a11 - a01 * a01
        det = a00 * c00 + a01 * c01 + a02 * c02
        b0, b1, b2 = b
        return [(c00 * b0 + c01 * b1 + c02 * b2) / det, (c01 * b0 + c11 * b1 + c12 * b2) / det,
                (c02 * b0 + c12 * b1 + c22 * b2) / det]
    # Gaussian elimination without pivoting is safe for a symmetric positive definite matrix.
    a = [row[:] + [b[i]] for i, row in enumerate(a)]
    for k in range(n):
        for r in range(k + 1, n):
            factor = a[r][k] / a[k][k]
            for c in range(k, n + 1):
                a[r][c] -= factor * a[k][c]
    z = [0.0] * n
    for k in range(n - 1, -1, -1):
        z[k] = (a[k][n] - sum(a[k][c] * z[c] for c in range(k + 1, n))) / a[k][k]
    return z
