"""A constraint-aware catch: a shrinking-horizon linear MPC that respects the DAC and the table.

When an axis leaves the H-inf region (released from rest, or pushed out of it), the rod has to be
brought back upright with |F| <= 10 V x Ka and the cart on the table. Per axis, the linear programme of
`catch_lp` chooses one force per block of `block_samples` samples that brings the rod to rest at the
catch's end time with the least max |x|. It is solved again at every block from the measured state over
the horizon left (shrinking horizon); when the rod is back in the H-inf region and nearly at rest the
H-inf law takes over (bumpless, as from FL).

A plan is asked for one block ahead: at the start of block b the planner gets the state predicted at the
start of block b + 1 (the pending commands and block b's force applied), and that plan runs from block b + 1.
So a solve has a whole block (10 ms) to finish, off the control thread (`BackgroundSolver`, the node in real
time) or at once (`InlineSolver`, simulation and lockstep, where the result is the same every run). A plan
that is not back in time is a late plan: the previous one goes on, shifted by a block. The first block of a
catch has no plan: the controller's FL force of its first sample is held over the block.

As elsewhere in the library, `params` is the rig's `RigParams` and `axis` is "x" or "y".
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from .catch_lp import CatchPlanner


class InlineSolver:
    """Solves a plan request at once: the result is ready when `request` returns (simulation, lockstep)."""

    def __init__(self, planner: CatchPlanner) -> None:
        self.planner = planner
        self._result: np.ndarray | None = None

    def request(self, state: Sequence[float], pending: Sequence[float], blocks: int) -> None:
        """Plan from `state` with `pending` forces still to reach the cart, over `blocks` blocks."""
        self._result = self.planner.plan(state, pending, blocks)

    def ready(self) -> bool:
        """Whether the last request's plan is back."""
        return True

    def result(self) -> np.ndarray | None:
        """The last request's plan (None: no plan fits)."""
        return self._result


def _normal_scheduling() -> None:
    """The worker runs at normal priority, whatever the thread that starts it (the node's is SCHED_FIFO)."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass


class BackgroundSolver:
    """Solves plan requests on a worker thread (HiGHS releases the GIL while it solves).

    One request at a time per axis: the planner's HiGHS model is not shared between threads.
    """

    def __init__(self, planner: CatchPlanner) -> None:
        self.planner = planner
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="catch-lp", initializer=_normal_scheduling)
        self._future: Future | None = None

    def request(self, state: Sequence[float], pending: Sequence[float], blocks: int) -> None:
        """Start planning; `ready` tells when the plan is back."""
        self._future = self._pool.submit(self.planner.plan, list(state), list(pending), blocks)

    def ready(self) -> bool:
        """Whether the last request's plan is back."""
        return self._future is None or self._future.done()

    def result(self) -> np.ndarray | None:
        """The last request's plan (None: no plan fits)."""
        return None if self._future is None else self._future.result()

    def close(self) -> None:
        """Let the worker end (after the solve it may be in)."""
        self._pool.shutdown(wait=False, cancel_futures=True)


class CatchMPC:
    """The catch of one axis: a plan per block, asked for one block ahead; this sample's force.

    Parameters
    ----------
    planner : CatchPlanner
        The axis's LP.
    sample_time_s : float
        The control period.
    solver : InlineSolver or BackgroundSolver, optional
        Where the plans are solved; inline by default.
    """

    def __init__(self, planner: CatchPlanner, sample_time_s: float,
                 solver: InlineSolver | BackgroundSolver | None = None) -> None:
        self.planner = planner
        self.sample_time_s = sample_time_s
        self.solver = solver if solver is not None else InlineSolver(planner)
        self.active = False
        self.gave_up = False
        self.late_plans = 0
        self.last_force = 0.0
        self.has_force = False      # whether this sample's force is the catch's (planned, or held)
        self._reset()

    def _reset(self) -> None:
        self._sample = 0
        self._forces: np.ndarray | None = None
        self._plan_block = 0             # the block the plan's first force is for
        self._asked_for: int | None = None   # the block the plan being solved is for
        self._block_force: float | None = None

    def start(self) -> None:
        """Begin a catch: the horizon starts now."""
        self.active = True
        self.gave_up = False
        self._reset()

    def stop(self) -> None:
        """End the catch (handed over, or given up)."""
        self.active = False
        self.has_force = False
        self._forces = None

    def force(self, state: Sequence[float], pending: Sequence[float]) -> float | None:
        """The planned force for this sample, or None when this block has no plan (the caller holds its own).

        At a block's start it takes the plan asked for this block if it is back, and asks for the next
        block's. `gave_up` is set when a plan comes back empty (no force sequence within the limits
        brings the rod to rest): the caller then ends the catch.

        Parameters
        ----------
        state : sequence of float
            [x, v, Theta, Theta_dot] of the axis now.
        pending : sequence of float
            Forces sent but not yet applied by the card (oldest first).

        Returns
        -------
        float or None
            Force in N (the law's share, before friction compensation), or None (see `hold`).
        """
        block_samples = self.planner.settings.block_samples
        if self._sample % block_samples == 0:
            block = self._sample // block_samples
            self._take_plan()
            if self.gave_up:
                self.has_force = False
                return None
            self._block_force = self._planned(block)
            if self._block_force is not None:
                self._ask(block, state, pending)
        self._sample += 1
        self.has_force = self._block_force is not None
        if self.has_force:
            self.last_force = self._block_force      # type: ignore[assignment]  # not None here
        return self._block_force

    def hold(self, force: float, state: Sequence[float], pending: Sequence[float]) -> None:
        """Hold `force` (the caller's, at the first sample of a block with no plan) over the block.

        Parameters
        ----------
        force : float
            The law's force this sample (N).
        state, pending : sequence of float
            As for `force`, at this sample.
        """
        self._block_force = self.last_force = force
        block_samples = self.planner.settings.block_samples
        if (self._sample - 1) % block_samples == 0:
            self._ask((self._sample - 1) // block_samples, state, pending)

    def _take_plan(self) -> None:
        if self._asked_for is None:
            return
        if not self.solver.ready():
            self.late_plans += 1
            return
        plan = self.solver.result()
        if plan is None:
            self.gave_up = True
        else:
            self._forces, self._plan_block = plan, self._asked_for
        self._asked_for = None

    def _planned(self, block: int) -> float | None:
        if self._forces is None:
            return None
        index = block - self._plan_block
        return float(self._forces[index]) if 0 <= index < len(self._forces) else None

    def _ask(self, block: int, state: Sequence[float], pending: Sequence[float]) -> None:
        """Ask for the plan of block + 1, from the state predicted there (this block's force held)."""
        if self._asked_for is not None or self._block_force is None:
            return                               # one request at a time: the late one is still being solved
        ahead = list(pending) + [self._block_force] * self.planner.settings.block_samples
        blocks_left = max(1, self.planner.max_blocks - (block + 1))    # overtime: a one-block plan to rest
        self.solver.request(state, ahead, blocks_left)
        self._asked_for = block + 1

    def settled(self, state: Sequence[float], enter_rad: float) -> bool:
        """Whether the H-inf law can take over: the rod in the H-inf region, slow, the cart nearly stopped."""
        s = self.planner.settings
        return (abs(state[2]) < enter_rad and abs(state[3]) < math.radians(s.handover_rate_deg_s)
                and abs(state[1]) < s.handover_speed_m_s)
