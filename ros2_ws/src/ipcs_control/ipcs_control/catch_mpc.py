"""A constraint-aware catch: a shrinking-horizon linear MPC that respects the DAC and the table.

When an axis leaves the H-inf region (released from rest, or pushed out of it), the rod has to be
brought back upright with |F| <= 10 V x Ka and the cart on the table. Per axis, on eq. (13) sampled by
zero-order hold with the card's command delay, a linear programme chooses a piecewise-constant force
(one value per block of `block_samples`) that brings (v, Theta, Theta_dot) to zero at the catch's end
time with the least max |x| (and |x| <= `travel_limit_m` when that is feasible), the commands already
sent to the card included. It is solved again at every block from the measured state, over the
horizon left (shrinking horizon); when the rod is back in the H-inf region and nearly at rest the
H-inf law takes over (bumpless, as from FL).

Solving is the costly part (HiGHS, a few ms for 75 blocks): it runs once per block, not per sample,
and bench/control_step.py measures it apart from the 500 Hz step.

As elsewhere in the library, `params` is the rig's `RigParams` and `axis` is "x" or "y".
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize, signal

from ipcs_model.linear import linear_axis_model
from ipcs_model.params import RigParams


@dataclass(frozen=True)
class CatchSettings:
    """The catch's configuration: the `catch` section of the controller configuration, but its `law`.

    The defaults are those of that section (`ipcs_control.design.DEFAULT_CONFIG`): build it with `from_config`.

    Attributes
    ----------
    horizon_s : float
        Time from the catch's start to its end (rest upright), in s.
    block_samples : int
        Samples per force block (the LP's resolution and the re-solve period).
    travel_limit_m : float
        |x| the plan keeps within when it can.
    force_fraction : float
        Share of the DAC's force the plan may use (the rest is left to the Tustin term).
    handover_rate_deg_s, handover_speed_m_s : float
        Below these rod rate and cart speed (and inside the H-inf region) the H-inf law takes over.
    """

    horizon_s: float
    block_samples: int
    travel_limit_m: float
    force_fraction: float
    handover_rate_deg_s: float
    handover_speed_m_s: float

    @classmethod
    def from_config(cls, catch: Mapping[str, Any]) -> CatchSettings:
        """The settings of a validated `catch` section (its `law` chooses whether the MPC catch runs at all).

        Parameters
        ----------
        catch : Mapping of str to Any
            The `catch` section of `ipcs_control.design.controller_config()`.

        Returns
        -------
        CatchSettings
            Its settings.
        """
        return cls(**{k: v for k, v in catch.items() if k != "law"})


class CatchPlanner:
    """The LP of one axis; `plan(state, pending, blocks)` returns the block forces or None.

    Parameters
    ----------
    settings : CatchSettings
        The configuration.
    delay_samples : int
        The card's command delay.
    force_limit_n : float
        The DAC's force range of this axis.
    """

    def __init__(self, params: RigParams, axis: str, settings: CatchSettings, delay_samples: int,
                 force_limit_n: float) -> None:
        m = linear_axis_model(params, axis)
        ad, bd, _, _, _ = signal.cont2discrete((m.A, m.B, m.C, np.zeros((2, 1))), params.sample_time_s,
                                               method="zoh")
        self.settings = settings
        self.delay = delay_samples
        self.a, self.b = ad, bd[:, 0]
        block = settings.block_samples
        self.a_block = np.linalg.matrix_power(ad, block)
        self.b_block = sum(np.linalg.matrix_power(ad, i) @ self.b for i in range(block))
        self.max_blocks = max(1, int(round(settings.horizon_s / (block * params.sample_time_s))))
        # powers[j] = A_block^j, forced[j] = A_block^j B_block: the response at block boundaries.
        self.powers = [np.eye(4)]
        for _ in range(self.max_blocks):
            self.powers.append(self.a_block @ self.powers[-1])
        self.forced = [p @ self.b_block for p in self.powers]
        # response[k, :, j]: block j's force on the state at the end of block k (zero for j > k); the plan over
        # n blocks uses its [:n, :, :n] corner.
        self.response = np.zeros((self.max_blocks, 4, self.max_blocks))
        for lag in range(self.max_blocks):
            k = np.arange(lag, self.max_blocks)
            self.response[k, :, k - lag] = self.forced[lag]
        self.force_limit = settings.force_fraction * force_limit_n
        self.force_scale = force_limit_n        # the LP's variables are forces / the DAC's range (conditioning)
        # The Tustin term rides on the plan's force, so the DAC must hold plan + Td v + Tc (eq. (2) without
        # the Stribeck bump, which stays within force_fraction's margin).
        friction = params.cart[axis].friction
        self.viscous = params.nominal_viscous(axis)
        self.coulomb = max(friction.positive.coulomb_n, friction.negative.coulomb_n)

    def predict_start(self, state: Sequence[float], pending: Sequence[float]) -> np.ndarray:
        """The state when the next command reaches the cart (the pending commands applied)."""
        z = np.asarray(state, dtype=float)
        for u in pending:
            z = self.a @ z + self.b * u
        return z

    def plan(self, state: Sequence[float], pending: Sequence[float], blocks: int) -> np.ndarray | None:
        """Block forces that bring the rod to rest upright within `blocks` blocks, the least max |x|.

        Parameters
        ----------
        state : sequence of float
            [x, v, Theta, Theta_dot] now (m, m/s, rad, rad/s).
        pending : sequence of float
            Forces already sent that the card applies before the next one (N, oldest first).
        blocks : int
            Blocks left until the catch's end.

        Returns
        -------
        numpy.ndarray or None
            One force per block (N), or None when no force sequence within the limits gets there.
        """
        n = max(1, min(int(blocks), self.max_blocks))
        z0 = self.predict_start(state, pending)
        drift = np.array([self.powers[k] @ z0 for k in range(1, n + 1)])     # (n, 4) at block ends
        response = self.response[:n, :, :n]
        position = response[:, 0, :]
        ones = np.ones((n, 1))
        zeros = np.zeros((n, 1))
        # The cart's velocity at the start and at the end of each block, for the DAC's share of the Tustin term.
        v_end, v_end_drift = response[:, 1, :], drift[:, 1]
        v_start = np.vstack([np.zeros((1, n)), v_end[:-1]])
        v_start_drift = np.concatenate([[z0[1]], v_end_drift[:-1]])
        eye = np.eye(n)
        scale = self.force_scale
        room = (self.force_limit - self.coulomb) / scale
        dac_rows, dac_bounds = [], []
        for v, v0 in ((v_start, v_start_drift), (v_end, v_end_drift)):
            total = eye + self.viscous * v                         # plan + Td v, linear in the forces
            dac_rows += [np.hstack([total, zeros]), np.hstack([-total, zeros])]
            dac_bounds += [room - self.viscous * v0 / scale, room + self.viscous * v0 / scale]
        a_ub = np.vstack([np.hstack([position * scale, -ones]), np.hstack([-position * scale, -ones]), *dac_rows])
        b_ub = np.concatenate([-drift[:, 0], drift[:, 0], *dac_bounds])
        # The terminal rest in (v, Theta, Theta_dot), each row normalised.
        terminal = response[-1, 1:, :] * scale
        norms = np.maximum(np.abs(terminal).max(axis=1), 1e-12)
        a_eq = np.hstack([terminal / norms[:, None], np.zeros((3, 1))])
        b_eq = -drift[-1, 1:] / norms
        cost = np.zeros(n + 1)
        cost[-1] = 1.0
        fraction = self.force_limit / scale
        for travel in (self.settings.travel_limit_m, None):
            bounds = [(-fraction, fraction)] * n + [(0.0, travel)]
            result = optimize.linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds,
                                      method="highs")
            if result.status == 0:
                return scale * np.asarray(result.x[:n])
        return None


class CatchMPC:
    """The catch of one axis: re-plans every block over the horizon left, returns this sample's force.

    Parameters
    ----------
    planner : CatchPlanner
        The axis's LP.
    sample_time_s : float
        The control period.
    """

    def __init__(self, planner: CatchPlanner, sample_time_s: float) -> None:
        self.planner = planner
        self.sample_time_s = sample_time_s
        self.active = False
        self.solves = 0
        self.last_force = 0.0
        self._forces: np.ndarray | None = None
        self._sample = 0
        self._blocks_left = 0

    def start(self) -> None:
        """Begin a catch: the horizon starts now."""
        self.active = True
        self._forces = None
        self._sample = 0
        self._blocks_left = self.planner.max_blocks

    def stop(self) -> None:
        """End the catch (handed over, or given up)."""
        self.active = False
        self._forces = None

    def force(self, state: Sequence[float], pending: Sequence[float]) -> float | None:
        """The force for this sample, re-planned at each block; None when no plan exists (give up).

        Parameters
        ----------
        state : sequence of float
            [x, v, Theta, Theta_dot] of the axis now.
        pending : sequence of float
            Forces sent but not yet applied by the card (oldest first).

        Returns
        -------
        float or None
            Force in N (the law's share, before friction compensation).
        """
        block = self.planner.settings.block_samples
        if self._sample % block == 0:
            if self._blocks_left <= 0:
                self._blocks_left = 1          # overtime: keep a one-block plan to rest
            self._forces = self.planner.plan(state, pending, self._blocks_left)
            self.solves += 1
            self._blocks_left -= 1
        if self._forces is None:
            return None
        value = float(self._forces[0])
        self._sample += 1
        self.last_force = value
        return value

    def settled(self, state: Sequence[float], enter_rad: float) -> bool:
        """Whether the H-inf law can take over: the rod in the H-inf region, slow, the cart nearly stopped."""
        s = self.planner.settings
        return (abs(state[2]) < enter_rad and abs(state[3]) < math.radians(s.handover_rate_deg_s)
                and abs(state[1]) < s.handover_speed_m_s)
