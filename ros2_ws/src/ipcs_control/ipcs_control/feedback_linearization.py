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

from ipcs_model.dynamics import LumpedMasses, free_accelerations, level_gravity
from ipcs_model.friction import joint_friction_torque
from ipcs_model.params import RigParams


class FeedbackLinearization:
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
        """(a0, A) with Theta_dd = a0 + A (F - f): three evaluations of the model (it is exactly affine)."""
        m, g = self.masses, self.gravity
        qt, qp = -joint_torque[0], -joint_torque[1]
        _, _, t0, p0 = free_accelerations(m, state8, 0.0, 0.0, qt, qp, g)
        _, _, tx, px = free_accelerations(m, state8, 1.0, 0.0, qt, qp, g)
        _, _, ty, py = free_accelerations(m, state8, 0.0, 1.0, qt, qp, g)
        return (t0, p0), ((tx - t0, ty - t0), (px - p0, py - p0))

    def joint_torque(self, state8: Sequence[float]) -> tuple[float, float]:
        """Eq. (8) joint friction at the measured rates, the tau of eq. (11)."""
        return (joint_friction_torque(self.params, "theta", state8[6]),
                joint_friction_torque(self.params, "phi", state8[7]))

    def forces(self, state8: Sequence[float], active: tuple[bool, bool],
               other_forces: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float]:
        """Net forces (N) for the axes in `active`; inactive axes pass their `other_forces` through."""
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
