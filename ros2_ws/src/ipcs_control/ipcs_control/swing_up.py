"""Swing-up from the rest on the joint's stop, eq. (21).

F = a sin(Theta) for t <= t_push after arming, -a sin(Theta) after, per axis, with Theta the
angle that axis drives (theta for X, phi for Y) and a = V / sin(Theta_rest) Ka: V volts' worth
of force at the rest angle (6 V at 18 deg), each axis with its own servo gain Ka.

The sign of Theta in eq. (21) is not the sign of eq. (13). The paper writes the gravity torque
(20a) as -k1 g cos(phi) sin(theta), negative for a positive angle, while in eq. (13)'s convention
(theta > 0 with the head toward +x) gravity drives theta positive. In eq. (13)'s convention the
first push is therefore AWAY from the head ("away_from_head", the default): the rod is pressed
against its stop and cannot rotate, the cart gains speed away from the head; the reversed push
then brakes the cart, which rotates the rod up, and the rod arrives near upright with the cart
almost at rest (measured in docs/control.md). "toward_head" reads eq. (21) in eq. (13)'s signs:
it lifts the rod at once but hands it to the next law with the cart running at over 1 m/s.
"""

from __future__ import annotations

import math

from ipcs_model.params import AXES, RigParams


class SwingUp:
    """Eq. (21) per axis, plus one guard the paper's table did not need to state.

    The first push ends early when the cart would need the rest of the table to brake (v^2 / 2a,
    with a the push's own deceleration, friction ignored, so it is conservative), keeping
    `travel_margin_m` from the end. Call `restart()` when the swing-up begins.

    Parameters
    ----------
    params : RigParams
        The rig.
    voltage_v : float
        Push amplitude at the reference angle, in V (converted with each axis's servo gain).
    reference_angle_deg : float or None
        Angle at which the push is `voltage_v`, in degrees; None for the stop angle.
    push_duration_s : float
        Length of the first push after arming, in s.
    first_push : str
        "away_from_head" (default) or "toward_head" (see the module docstring).
    travel_margin_m : float
        Table to keep free at the end of the rail, in m.

    Raises
    ------
    ValueError
        On an out-of-range argument.
    """

    def __init__(self, params: RigParams, voltage_v: float = 6.0, reference_angle_deg: float | None = None,
                 push_duration_s: float = 0.5, first_push: str = "away_from_head",
                 travel_margin_m: float = 0.01) -> None:
        reference = params.pendulum.stop_angle_deg if reference_angle_deg is None else reference_angle_deg
        if not 0.0 < reference < 90.0:
            raise ValueError(f"swing-up: reference angle must be in (0, 90) deg, got {reference}")
        for name, value in (("voltage", voltage_v), ("push duration", push_duration_s)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"swing-up: {name} must be finite and > 0, got {value}")
        if first_push not in ("away_from_head", "toward_head"):
            raise ValueError(f"swing-up: first_push must be 'away_from_head' or 'toward_head', got {first_push!r}")
        half_travel = 0.5 * params.hardware.table_travel_m
        if not (math.isfinite(travel_margin_m) and 0.0 <= travel_margin_m < half_travel):
            raise ValueError(f"swing-up: travel margin must be in [0, {half_travel}) m, got {travel_margin_m}")
        self.gain = tuple(voltage_v / math.sin(math.radians(reference)) * params.cart[a].servo_gain_n_per_v
                          for a in AXES)
        self.mass = tuple(params.k0(a) for a in AXES)
        self.push_duration_s = push_duration_s
        self.first_sign = -1.0 if first_push == "away_from_head" else 1.0
        self.end = half_travel - travel_margin_m
        self.restart()

    def restart(self) -> None:
        """Forget which axes have started braking (call when a swing-up begins)."""
        self.braking = [False, False]

    def force(self, axis_index: int, angle_rad: float, time_since_arm_s: float,
              position_m: float = 0.0, velocity_m_s: float = 0.0) -> float:
        """The eq. (21) force for one axis at this sample.

        Parameters
        ----------
        axis_index : int
            0 for X, 1 for Y.
        angle_rad : float
            The angle this axis drives (theta for X, phi for Y), in rad.
        time_since_arm_s : float
            Time since the controller was armed, in s.
        position_m, velocity_m_s : float
            The cart's position (m) and velocity (m/s), for the braking guard.

        Returns
        -------
        float
            Force, in N.
        """
        push = self.gain[axis_index] * math.sin(angle_rad)
        first = self.first_sign * push
        if not self.braking[axis_index]:
            if time_since_arm_s > self.push_duration_s:
                self.braking[axis_index] = True
            elif first != 0.0 and velocity_m_s * first > 0.0:
                room = self.end - math.copysign(1.0, velocity_m_s) * position_m
                if velocity_m_s * velocity_m_s * self.mass[axis_index] >= 2.0 * abs(push) * room:
                    self.braking[axis_index] = True
        return -first if self.braking[axis_index] else first
