"""In-process searches (ROS-free): does a run recover, the largest value that still does, runs side by side.

The maximum-operation-angle, impulse-tolerance and input-delay searches of the experiments are built
from these: `recovers` simulates one experiment with ipcs_sim.simulate and stops at the controller's
first fault; `scan_largest` (the paper's MOA procedure) and `bisect_largest` find an edge;
`parallel_map` spreads the runs over the machine's cores in spawned workers.
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from .definitions import DEG_PER_COUNT, Experiment
from .metrics import LAW_FAULT

SIM_WORKERS = 2                         # the machine's cores


class _Fell(Exception):
    """The controller faulted: the outcome of a search run is known, the rest need not be simulated."""


class _StopOnFault:
    def __init__(self, controller) -> None:
        self.controller = controller

    def step(self, t, state, setpoint):
        forces = self.controller.step(t, state, setpoint)
        if LAW_FAULT in (self.controller.last_info["law_x"], self.controller.last_info["law_y"]):
            raise _Fell()
        return forces


def hinf_enter_deg(experiment: Experiment) -> float:
    """The controller's H-inf region for this experiment (its switching.hinf_enter_deg, deg).

    Parameters
    ----------
    experiment : Experiment
        Whose controller configuration to read.

    Returns
    -------
    float
        The angle (deg) below which the H-inf law takes over: "balanced" means both angles below it.
    """
    from ipcs_control.design import controller_config
    return controller_config(dict(experiment.controller_config) or None)["switching"]["hinf_enter_deg"]


def recovers(experiment: Experiment) -> bool:
    """Whether the controller brings the run into the H-inf region and keeps it there, in process.

    Parameters
    ----------
    experiment : Experiment
        The run (in lockstep, with ipcs_sim.simulate).

    Returns
    -------
    bool
        True when the controller never faults and both encoder angles stay within the H-inf region
        over the last 1.5 s.
    """
    from ipcs_control.hybrid_controller import HybridController
    from ipcs_model.params import load_rig_params
    from ipcs_sim.simulate import simulate

    controller = HybridController(load_rig_params(), dict(experiment.controller_config) or None,
                                  strategy=experiment.strategy)
    try:
        result = simulate(_StopOnFault(controller), experiment.scenario(), experiment.duration_s, experiment.seed)
    except _Fell:
        return False
    window = result.t >= experiment.duration_s - 1.5
    bound = math.radians(hinf_enter_deg(experiment))
    angles = result.counts[window, 2:] * math.radians(DEG_PER_COUNT)
    return bool(np.all(np.abs(angles) < bound))


def scan_largest(predicate: Callable[[float], bool], step: float, top: float,
                 resolution: float) -> tuple[float, list[tuple[float, bool]]]:
    """The paper's MOA procedure: raise the value in `step`s up to `top` until the first failure, then
    bisect between the last success and it.

    Parameters
    ----------
    predicate : callable
        value -> whether the run recovers.
    step, top, resolution : float
        The step of the scan, its last value, and the resolution of the bisection.

    Returns
    -------
    tuple
        The largest value below the first failure that recovered (0 if even `step` failed), and every
        (value, outcome) tried, in order.
    """
    tried: list[tuple[float, bool]] = []
    good = 0.0
    angle = step
    bad = None
    while angle <= top + 1e-9:
        ok = bool(predicate(angle))
        tried.append((angle, ok))
        if not ok:
            bad = angle
            break
        good = angle
        angle = min(top, angle + step) if angle < top else top + step
    if bad is not None:
        low = good
        while bad - low > resolution + 1e-9:
            mid = 0.5 * (low + bad)
            ok = bool(predicate(mid))
            tried.append((mid, ok))
            if ok:
                low = good = mid
            else:
                bad = mid
    return good, tried


def bisect_largest(predicate: Callable[[float], bool], low: float, high: float,
                   resolution: float) -> tuple[float, list[tuple[float, bool]]]:
    """The largest value in [low, high] for which the predicate holds, assuming it holds below some
    threshold and not above.

    Parameters
    ----------
    predicate : callable
        value -> whether the run recovers.
    low, high, resolution : float
        The interval and the resolution of the bisection.

    Returns
    -------
    tuple
        The value (`high` if it holds there, `low - resolution` if it fails at `low`) and every
        (value, outcome) tried.
    """
    if not (resolution > 0 and high > low):
        raise ValueError(f"bisect_largest: need high > low and resolution > 0, got {low}, {high}, {resolution}")
    tried: list[tuple[float, bool]] = []

    def check(v: float) -> bool:
        ok = bool(predicate(v))
        tried.append((v, ok))
        return ok

    if check(high):
        return high, tried
    if not check(low):
        return low - resolution, tried
    good, bad = low, high
    while bad - good > resolution + 1e-12:
        mid = 0.5 * (good + bad)
        if check(mid):
            good = mid
        else:
            bad = mid
    return good, tried


def parallel_map(function: Callable, *iterables: Iterable, workers: int = SIM_WORKERS) -> list:
    """`map` over spawned worker processes (safe whatever this process has loaded); in this process
    when there is one job or one worker.

    Parameters
    ----------
    function : callable
        A module-level function (it is pickled to the workers).
    *iterables : iterable
        Its arguments, as for `map`.
    workers : int
        How many processes.

    Returns
    -------
    list
        The results, in the order of the arguments.
    """
    jobs = list(zip(*iterables))
    if len(jobs) <= 1 or workers <= 1:
        return [function(*job) for job in jobs]
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(function, *zip(*jobs)))
