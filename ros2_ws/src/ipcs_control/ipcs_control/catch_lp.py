"""The constraint-aware catch's linear programme: the least max |x| that brings the rod to rest, per axis.

On eq. (13) sampled by zero-order hold with the card's command delay, one force per block of `block_samples`
samples brings (v, Theta, Theta_dot) to zero at the catch's end with the least max |x| (and |x| <=
`travel_limit_m` when that is feasible), the commands already sent to the card included, and the DAC holding
the plan plus the Tustin term it rides on (`|F + Td v| <= force_fraction F_max - Tc` at both ends of each block).

Written sparse, the block states as variables: the dynamics rows are banded, not dense. The horizon shrinks
as the catch goes on, yet the matrix stays the same: a plan over the last n of the N blocks fixes the earlier
blocks' forces and states to zero and frees their rows, so each re-plan changes only bounds, and HiGHS starts
from the last plan's basis (warm start). Measured 2026-12-18 on a release at 9 deg on X: the first solve about
35 ms, the re-plans after it p50 about 3 ms (docs/control.md, section 5b); the dense form through scipy's
linprog took 50-100 ms for every re-plan. HiGHS comes from the `highspy` package, imported when a planner is
built, so a controller without the MPC catch does not need it.

As elsewhere in the library, `params` is the rig's `RigParams` and `axis` is "x" or "y".
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal, sparse

from ipcs_model.linear import linear_axis_model
from ipcs_model.params import RigParams

STATES = 4          # x, v, Theta, Theta_dot
WARM_UP_DEG = 9.0   # the release each sign's model is started with (warm_up)
SOLVE_TIMES_KEPT = 1000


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


class CatchPlannerError(RuntimeError):
    """The MPC catch cannot be built here (HiGHS's Python package is missing)."""


def _highs():
    try:
        import highspy
    except ImportError as exc:
        raise CatchPlannerError("catch.law mpc needs the Python package highspy (pip install highspy)") from exc
    return highspy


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
    warm_up : bool
        Keep one HiGHS model per sign of the rod's angle, each started by planning a release at rest at
        WARM_UP_DEG: the first plan of a catch then starts from a basis of the same kind (measured 2026-12-18,
        X, 5-sample blocks, an impact's catch: 195 ms cold, 16-18 ms after the warm-up). For a controller against
        the wall clock; it costs about 0.1 s at construction (91 ms measured).
    """

    def __init__(self, params: RigParams, axis: str, settings: CatchSettings, delay_samples: int,
                 force_limit_n: float, warm_up: bool = False) -> None:
        highspy = _highs()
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
        self.force_limit = settings.force_fraction * force_limit_n
        self.force_scale = force_limit_n        # the LP's forces are in units of the DAC's range (conditioning)
        friction = params.cart[axis].friction
        self.viscous = params.nominal_viscous(axis)
        self.coulomb = max(friction.positive.coulomb_n, friction.negative.coulomb_n)
        self.solves = 0
        # Each plan's wall time, the latest SOLVE_TIMES_KEPT (take_solve_times).
        self.solve_times_s: deque[float] = deque(maxlen=SOLVE_TIMES_KEPT)
        self._inf = highspy.kHighsInf
        self._optimal = highspy.HighsModelStatus.kOptimal
        lp = self._programme(highspy)
        self._all_rows = np.arange(self._rows, dtype=np.int32)
        self._all_columns = np.arange(self._columns, dtype=np.int32)
        self._models = {sign: self._solver(highspy, lp) for sign in ((1, -1) if warm_up else (1,))}
        if warm_up:
            for sign in (1, -1):
                self.plan([0.0, 0.0, sign * math.radians(WARM_UP_DEG), 0.0], [], self.max_blocks)
            self.solves = 0
            self.solve_times_s.clear()

    # Columns: the block-start states z_0 .. z_N (STATES each), the scaled forces u_0 .. u_{N-1}, then t = max |x|.
    # Rows: dynamics z_{k+1} = A z_k + B u_k (STATES per block), |x(z_{k+1})| <= t (2 per block), and the DAC's
    # |u_k + Td v / scale| at the block's start and end (2 per block).
    def _programme(self, highspy: Any) -> Any:
        """The catch's LP (a highspy HighsLp); bounds all zero, each plan sets them."""
        n = self.max_blocks
        self._u0 = STATES * (n + 1)
        self._t = self._u0 + n
        self._columns = self._t + 1
        self._travel_row = STATES * n
        self._dac_row = self._travel_row + 2 * n
        self._rows = self._dac_row + 2 * n
        rows, cols, vals = [], [], []

        def put(r: int, c: int, v: float) -> None:
            rows.append(r)
            cols.append(c)
            vals.append(v)

        for k in range(n):
            for i in range(STATES):
                r = STATES * k + i
                put(r, STATES * (k + 1) + i, 1.0)
                for j in range(STATES):
                    if self.a_block[i, j] != 0.0:
                        put(r, STATES * k + j, -self.a_block[i, j])
                put(r, self._u0 + k, -self.b_block[i] * self.force_scale)
            for sign, r in ((1.0, self._travel_row + 2 * k), (-1.0, self._travel_row + 2 * k + 1)):
                put(r, STATES * (k + 1), sign)
                put(r, self._t, -1.0)
            for end, r in ((k, self._dac_row + 2 * k), (k + 1, self._dac_row + 2 * k + 1)):
                put(r, self._u0 + k, 1.0)
                put(r, STATES * end + 1, self.viscous / self.force_scale)
        matrix = sparse.csc_matrix((vals, (rows, cols)), shape=(self._rows, self._columns))
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = self._columns, self._rows
        cost = np.zeros(self._columns)
        cost[self._t] = 1.0
        lp.col_cost_ = cost
        lp.col_lower_ = np.zeros(self._columns)
        lp.col_upper_ = np.zeros(self._columns)
        lp.row_lower_ = np.full(self._rows, -self._inf)
        lp.row_upper_ = np.full(self._rows, self._inf)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = matrix.indptr
        lp.a_matrix_.index_ = matrix.indices
        lp.a_matrix_.value_ = matrix.data
        return lp

    @staticmethod
    def _solver(highspy: Any, lp: Any) -> Any:
        """A HiGHS instance of its own holding `lp` (it keeps its own basis between plans)."""
        highs = highspy.Highs()
        highs.setOptionValue("output_flag", False)
        highs.passModel(lp)
        return highs

    def take_solve_times(self) -> list[float]:
        """The plans' wall times (s) since the last call, sorted; the worker may still add one to the old list."""
        taken, self.solve_times_s = self.solve_times_s, deque(maxlen=SOLVE_TIMES_KEPT)
        return sorted(taken)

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
        started = time.perf_counter()
        try:
            return self._plan(state, pending, blocks)
        finally:
            self.solve_times_s.append(time.perf_counter() - started)

    def _plan(self, state: Sequence[float], pending: Sequence[float], blocks: int) -> np.ndarray | None:
        n_all = self.max_blocks
        n = max(1, min(int(blocks), n_all))
        first = n_all - n                    # the plan uses the last n blocks of the model
        z0 = self.predict_start(state, pending)
        inf = self._inf
        room = (self.force_limit - self.coulomb) / self.force_scale
        row_lower = np.full(self._rows, -inf)
        row_upper = np.full(self._rows, inf)
        row_lower[STATES * first:STATES * n_all] = 0.0
        row_upper[STATES * first:STATES * n_all] = 0.0
        row_upper[self._travel_row + 2 * first:self._dac_row] = 0.0
        row_lower[self._dac_row + 2 * first:] = -room
        row_upper[self._dac_row + 2 * first:] = room
        fraction = self.force_limit / self.force_scale
        col_lower = np.zeros(self._columns)
        col_upper = np.zeros(self._columns)
        states_from = STATES * (first + 1)
        col_lower[states_from:self._u0] = -inf
        col_upper[states_from:self._u0] = inf
        col_lower[STATES * first:states_from] = col_upper[STATES * first:states_from] = z0
        col_lower[self._u0 - STATES + 1:self._u0] = col_upper[self._u0 - STATES + 1:self._u0] = 0.0   # rest
        col_lower[self._u0 + first:self._t] = -fraction
        col_upper[self._u0 + first:self._t] = fraction
        highs = self._models[-1 if z0[2] < 0.0 and -1 in self._models else 1]
        highs.changeRowsBounds(self._rows, self._all_rows, row_lower, row_upper)
        for travel in (self.settings.travel_limit_m, inf):
            col_upper[self._t] = travel
            highs.changeColsBounds(self._columns, self._all_columns, col_lower, col_upper)
            highs.run()
            self.solves += 1
            if highs.getModelStatus() == self._optimal:
                x = np.asarray(highs.getSolution().col_value)
                return self.force_scale * x[self._u0 + first:self._t]
        return None
