"""Feedback linearization of the pendulum angles, eqs. (11)-(12), on the re-derived model.

Eq. (11) inverts the angle rows of the printed eq. (1); the printed constants have typos, so the
law here inverts ipcs_model.dynamics instead. The model's accelerations are affine in the net cart
forces u = F - f:  Theta_dd = a0 + A u. For each axis under this law the angle is required to
follow  Theta_dd = -k_rate Theta_dot - k_angle Theta  (eq. (12)); an axis under another law keeps
its own force. The result is the net force; friction compensation is added elsewhere.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ipcs_model.dynamics import LumpedMasses, angle_force_response, level_gravity
from ipcs_model.friction import joint_friction_torque
from ipcs_model.params import RigParams


class FeedbackLinearization:
    """The eq. (11)-(12) law for both angles, inverting `ipcs_model.dynamics`.

    Parameters
    ----------
    params : RigParams
        The rig.
    k_angle, k_rate : Sequence[float]
        Eq. (12) gains per axis (X, Y), in 1/s^2 and 1/s; all > 0.

    Raises
    ------
    ValueError
        If a gain pair is not two positive numbers.
    """

    def __init__(self, params: RigParams, k_angle: Sequence[float], k_rate: Sequence[float]) -> None:
        for name, gains in (("k_angle", k_angle), ("k_rate", k_rate)):
            if len(gains) != 2 or not all(math.isfinite(g) and g > 0.0 for g in gains):
                raise ValueError(f"feedback linearization: {name} must be two positive numbers, got {gains!r}")
        self.params = params
        self.masses = LumpedMasses.of(params)
        self.gravity = level_gravity(params)
        self.k_angle = (float(k_angle[0]), float(k_angle[1]))
        self.k_rate = (float(k_rate[0]), float(k_rate[1]))

    def angle_response(self, state8: Sequence[float], joint_torque: tuple[float, float]):
        """(a0, A) with Theta_dd = a0 + A (F - f): the model is exactly affine in the net forces.

        Parameters
        ----------
        state8 : Sequence[float]
            [x, y, theta, phi, x_dot, y_dot, theta_dot, phi_dot], in m, rad, m/s, rad/s.
        joint_torque : tuple of float
            Joint friction torques (theta, phi), in N m.

        Returns
        -------
        a0 : tuple of float
            Angle accelerations at zero net force, in rad/s^2.
        A : tuple of tuple of float
            ((dthetadd/dux, dthetadd/duy), (dphidd/dux, dphidd/duy)), in rad/s^2 per N.
        """
        return angle_force_response(self.masses, state8, -joint_torque[0], -joint_torque[1], self.gravity)

    def joint_torque(self, state8: Sequence[float]) -> tuple[float, float]:
        """Eq. (8) joint friction at the measured rates, the tau of eq. (11).

        Parameters
        ----------
        state8 : Sequence[float]
            [x, y, theta, phi, x_dot, y_dot, theta_dot, phi_dot], in m, rad, m/s, rad/s.

        Returns
        -------
        tuple of float
            (tau_theta, tau_phi), in N m.
        """
        return (joint_friction_torque(self.params, "theta", state8[6]),
                joint_friction_torque(self.params, "phi", state8[7]))

    def forces(self, state8: Sequence[float], active: tuple[bool, bool],
               other_forces: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float]:
        """Net forces for the axes in `active`; inactive axes pass their `other_forces` through.

        Parameters
        ----------
        state8 : Sequence[float]
            [x, y, theta, phi, x_dot, y_dot, theta_dot, phi_dot], in m, rad, m/s, rad/s.
        active : tuple of bool
            Which axes (X, Y) run this law.
        other_forces : tuple of float
            Net forces of the inactive axes, in N.

        Returns
        -------
        tuple of float
            Net cart forces F - f, in N (friction compensation is added elsewhere).
        """
        s = state8
        (a_t, a_p), ((att, atp), (apt, app)) = self.angle_response(s, self.joint_torque(s))
        want_t = -self.k_rate[0] * s[6] - self.k_angle[0] * s[2] - a_t
        want_p = -self.k_rate[1] * s[7] - self.k_angle[1] * s[3] - a_p
        ux, uy = other_forces
        if active[0] and active[1]:
            det = att * app - atp * apt
            return (app * want_t - atp * want_p) / det, (att * want_p - apt * want_t) / det
        if active[0]:
            return (want_t - atp * uy) / att, uy
        if active[1]:
            return ux, (want_p - apt * ux) / app
        return ux, uy
