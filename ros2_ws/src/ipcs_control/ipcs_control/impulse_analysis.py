"""How much table a head impulse costs under the H-inf law, on the linear model (eq. (13)).

A horizontal impulse J at the head (height l1) sets the cart and the rod moving at once:
M [v, Theta_dot] = [J, J l1] with M the mass matrix of eq. (1) at upright. The linear plant in
closed loop with the designed controller (its reduced continuous form, in error form) then moves
the cart by an amount proportional to J, so one run gives the cart excursion per N s and, with
the table's half travel, the largest impulse the law can absorb without reaching the table's end.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import linalg

from ipcs_model.linear import linear_axis_model
from ipcs_model.params import RigParams

from .design import design_hinf


@dataclass(frozen=True)
class ImpulseResponse:
    """The linear closed loop's peak response to a unit head impulse on `axis` ("x" or "y"), per N s.

    Attributes
    ----------
    excursion_m_per_ns : float
        Largest |cart position|, in m per N s.
    force_n_per_ns : float
        Largest |force|, in N per N s.
    angle_rad_per_ns : float
        Largest |angle|, in rad per N s.
    """

    axis: str
    excursion_m_per_ns: float     # the cart's largest |position| per N s of head impulse
    force_n_per_ns: float         # the largest |force| per N s
    angle_rad_per_ns: float       # the largest |angle| per N s

    def admissible_impulse_ns(self, half_travel_m: float) -> float:
        """The impulse whose linear response just reaches half_travel_m.

        Parameters
        ----------
        half_travel_m : float
            Travel available from the centre, in m.

        Returns
        -------
        float
            The impulse, in N s.
        """
        return half_travel_m / self.excursion_m_per_ns


def head_impulse_response(params: RigParams, axis: str, config: Mapping[str, Any] | None = None,
                          seconds: float = 10.0, dt: float = 1e-3) -> ImpulseResponse:
    """Simulate the linear closed loop after a unit horizontal impulse at the head.

    `params`, `axis` and `config` are those of `design.design_hinf`, whose controller this simulates.

    Parameters
    ----------
    seconds : float
        Length of the run, in s.
    dt : float
        Time step of the exact discretisation, in s.

    Returns
    -------
    ImpulseResponse
        Peaks per N s of impulse.
    """
    m = linear_axis_model(params, axis)
    k0, k1, k2 = params.k0(axis), params.k1, params.k2
    rates = np.linalg.solve([[k0, k1], [k1, k2]], [1.0, params.pendulum.head_length_m])
    k = design_hinf(params, axis, config).reduced
    # u = K e with e = -y: the controller's state equation is xk' = Ak xk - Bk C x.
    closed = np.block([[m.A - m.B @ k.D @ m.C, m.B @ k.C], [-k.B @ m.C, k.A]])
    step = linalg.expm(closed * dt)
    z = np.concatenate([[0.0, rates[0], 0.0, rates[1]], np.zeros(k.order)])
    excursion = force = angle = 0.0
    for _ in range(int(round(seconds / dt))):
        x = z[:4]
        u = float(k.C[0] @ z[4:] - k.D[0] @ (m.C @ x))
        excursion, force, angle = max(excursion, abs(x[0])), max(force, abs(u)), max(angle, abs(x[2]))
        z = step @ z
    return ImpulseResponse(axis, float(excursion), float(force), float(angle))
