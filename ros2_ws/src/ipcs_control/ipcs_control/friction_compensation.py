"""Tustin friction compensation, eq. (7): the force the carts' friction is expected to take away.

Eq. (2) itself lives in ipcs_model.friction.tustin_friction (the one model of the rig); this module
picks the branch by the sign of the velocity estimate and adds the result to the command.

Near zero velocity the sign of the estimate is noise, and the full compensation would flip by
2 Ts (about 1.1 N on X, 5.4 N on Y) between samples. Inside a band |v| < v_band the compensation
is ramped linearly from zero: comp = sgn(v) f(|v|) |v| / v_band. It is continuous, never
larger than the full compensation, and zero while the cart is stuck (a stuck cart reads v = 0
exactly, because the encoder does not count). v_band is a number of encoder counts per sample
(default 1 count per sample = 0.625 mm/s): a single count of jitter makes the alpha-beta rate
peak at 0.17 count/sample (docs/model.md, section 4), so it moves the compensation by at most ~17 % of the
stiction.

As elsewhere in the library, `params` is the rig's `RigParams` and `axis` is "x" or "y".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ipcs_model.friction import tustin_friction
from ipcs_model.params import AXES, RigParams, TustinBranch


@dataclass(frozen=True)
class TustinTerms:
    """Which terms of eq. (2) to compensate (the Table VI rows drop one each).

    Attributes
    ----------
    coulomb, stribeck, viscous : bool
        Compensate Tc, (Ts - Tc) exp(-v/vs) and Td v.
    """

    coulomb: bool = True
    stribeck: bool = True
    viscous: bool = True


def compensated_branch(branch: TustinBranch, terms: TustinTerms) -> TustinBranch:
    """The branch with the unwanted terms removed, so eq. (2) evaluates only the wanted ones.

    Coulomb Tc, Stribeck (Ts - Tc) exp(-v/vs) and viscous Td v, as Section 3 names them.

    Parameters
    ----------
    branch : TustinBranch
        The model's branch.
    terms : TustinTerms
        Terms to keep.

    Returns
    -------
    TustinBranch
        The reduced branch.
    """
    stribeck_amplitude = branch.stiction_n - branch.coulomb_n if terms.stribeck else 0.0
    coulomb = branch.coulomb_n if terms.coulomb else 0.0
    return replace(branch, coulomb_n=coulomb, stiction_n=coulomb + stribeck_amplitude,
                   viscous_n_s_per_m=branch.viscous_n_s_per_m if terms.viscous else 0.0)


def velocity_quantum(params: RigParams) -> float:
    """One cart encoder count per sample of the rig `params`, in m/s."""
    hw = params.hardware
    return hw.ball_screw_pitch_m / hw.cart_counts_per_rev * hw.sample_rate_hz


class FrictionCompensator:
    """Per axis: compensation(v) in N, to add to the force command.

    Parameters
    ----------
    terms : TustinTerms
        Terms to compensate.
    zero_band_counts_per_sample : float
        Half-width of the ramp around zero velocity, in encoder counts per sample.

    Raises
    ------
    ValueError
        On an unknown axis or a negative band.
    """

    def __init__(self, params: RigParams, axis: str, terms: TustinTerms = TustinTerms(),
                 zero_band_counts_per_sample: float = 1.0) -> None:
        if axis not in AXES:
            raise ValueError(f"friction compensation: axis must be one of {AXES}, got {axis!r}")
        if not (math.isfinite(zero_band_counts_per_sample) and zero_band_counts_per_sample >= 0.0):
            raise ValueError("friction compensation: zero_band_counts_per_sample must be >= 0, "
                             f"got {zero_band_counts_per_sample}")
        friction = params.cart[axis].friction
        self.axis = axis
        self.terms = terms
        self.positive = compensated_branch(friction.positive, terms)
        self.negative = compensated_branch(friction.negative, terms)
        self.band_m_s = zero_band_counts_per_sample * velocity_quantum(params)

    def __call__(self, velocity: float) -> float:
        """The compensation at this velocity estimate, ramped inside the zero band.

        Parameters
        ----------
        velocity : float
            Cart velocity estimate, in m/s.

        Returns
        -------
        float
            Force to add, in N.
        """
        if velocity > 0.0:
            force = tustin_friction(self.positive, velocity)
        elif velocity < 0.0:
            force = -tustin_friction(self.negative, velocity)
        else:
            return 0.0
        speed = abs(velocity)
        if speed < self.band_m_s:
            force *= speed / self.band_m_s
        return force
