"""Benchmark (not a test) of one HybridController.step: hybrid law + Tustin + DOB, pure Python.

It records the estimated states of a closed-loop run (swing-up from the 18 deg rest on X at the
centre, then balancing) with ipcs_sim.simulate, then times `step` on a fresh controller fed the same states
(the controller is deterministic, so it takes the same laws). Prints p50/p99/max in us, overall
and per law. Target: p99 <= 50 us. Beside them, "host reference": a fixed pure-Python loop of about
the step's median, timed after every step, whose spread is the machine's alone.

With --catch-release DEG it also times the MPC catch (catch.law: mpc; ipcs_control.catch_mpc) apart:
releases at rest at DEG on X, the LP solve per block (it runs once every block_samples, not every step) and
the steps between solves.

    python bench/control_step.py [--seconds 20] [--strategy hybrid] [--repeat 3] [--catch-release 9.0]
"""

from __future__ import annotations

import argparse
import gc
import math
import sys
import time
from pathlib import Path

import numpy as np

SRC = Path(__file__).resolve().parent.parent / "ros2_ws" / "src"
for package in ("ipcs_model", "ipcs_control", "ipcs_sim"):
    sys.path.insert(0, str(SRC / package))

from ipcs_control.hybrid_controller import HybridController, Law  # noqa: E402
from ipcs_model.params import load_rig_params  # noqa: E402
from ipcs_sim.scenario import Scenario  # noqa: E402
from ipcs_sim.simulate import simulate  # noqa: E402


def _group(law_xy) -> str:
    """The costliest law any axis ran: FL evaluates the nonlinear model."""
    for law in (Law.FEEDBACK_LINEARIZATION, Law.SWING_UP, Law.HINF, Law.FAULT, Law.OFF):
        if law in law_xy:
            return law.name
    return "?"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--strategy", default="hybrid")
    parser.add_argument("--repeat", type=int, default=3, help="timed passes over the recorded states")
    parser.add_argument("--catch-release", type=float, default=None, metavar="DEG",
                        help="also time the MPC catch from a release at rest at DEG on X")
    args = parser.parse_args()
    params = load_rig_params()
    start = (0.0, 0.0, math.radians(18.0), 0.0, 0.0, 0.0, 0.0, 0.0)     # swing-up from the centre
    run = simulate(HybridController(params, strategy=args.strategy), Scenario(params=params, initial_state=start),
                   args.seconds)
    states = [tuple(float(v) for v in row) for row in run.estimated_state]
    times = [float(t) for t in run.t]
    setpoints = [run.scenario.setpoint_at(t) for t in times]

    controller = HybridController(params, strategy=args.strategy)
    print(f"H-inf design at start-up: {controller.design_time_s * 1e3:.1f} ms for both axes")
    clock = time.perf_counter
    reference_loop = _reference_loop(controller, times, states, setpoints)
    samples, reference, laws = [], [], []
    gc.disable()
    try:
        for _ in range(args.repeat):
            controller.reset()
            for t, s, sp in zip(times, states, setpoints):
                t0 = clock()
                controller.step(t, s, sp)
                samples.append(clock() - t0)
                laws.append(_group(controller.last.law))
                t0 = clock()                     # the host reference, in the same moments as the steps
                _busy_loop(reference_loop)
                reference.append(clock() - t0)
    finally:
        gc.enable()
    us = np.array(samples) * 1e6
    laws = np.array(laws)

    def line(name: str, x: np.ndarray) -> str:
        return (f"{name:<24} n={len(x):6d}  p50={np.percentile(x, 50):6.1f}  p99={np.percentile(x, 99):6.1f}  "
                f"max={x.max():7.1f} us")

    print(f"strategy {args.strategy}, {args.seconds} s closed loop, {args.repeat} passes")
    print(line("all steps", us))
    for name in ("FEEDBACK_LINEARIZATION", "SWING_UP", "HINF", "FAULT", "OFF"):
        mask = laws == name
        if mask.any():
            print(line(f"  {name.lower()}", us[mask]))
    print(line("host reference", np.array(reference) * 1e6))
    if args.catch_release is not None:
        _time_the_mpc_catch(params, args.catch_release, args.repeat, line)
    return 0


def _busy_loop(iterations: int) -> float:
    total = 0.0
    for k in range(iterations):
        total += k * 0.5
    return total


def _reference_loop(controller: HybridController, times, states, setpoints) -> int:
    """Iterations of `_busy_loop` that take about as long as the median step.

    Sized in one pass that times a step and a 100-iteration loop in turn, so that both see the same
    moments of the host. The loop does the same work every time, so the spread of its times is the
    host's (scheduling, steal time, caches), not the code's: timed after every step, its p99 beside
    the step's says how much of the step's tail the machine puts there.
    """
    clock = time.perf_counter
    controller.reset()
    steps, loops = [], []
    for t, s, sp in zip(times, states, setpoints):
        t0 = clock()
        controller.step(t, s, sp)
        t1 = clock()
        _busy_loop(100)
        steps.append(t1 - t0)
        loops.append(clock() - t1)
    return max(1, round(100 * float(np.median(steps)) / float(np.median(loops))))


def _time_the_mpc_catch(params, angle_deg: float, repeat: int, line) -> None:
    """Step times of the MPC catch from a release at rest: the steps that solve the LP, and the others."""
    from ipcs_card.protocol import COMMAND_DELAY_SAMPLES

    config = {"catch": {"law": "mpc"}}
    start = (0.0, 0.0, math.radians(angle_deg), 0.0, 0.0, 0.0, 0.0, 0.0)
    run = simulate(HybridController(params, config), Scenario(params=params, initial_state=start), 1.0,
                   command_delay_samples=COMMAND_DELAY_SAMPLES)
    states = [tuple(float(v) for v in row) for row in run.estimated_state]
    controller = HybridController(params, config)
    solving, between = [], []
    clock = time.perf_counter
    gc.disable()
    try:
        for _ in range(repeat):
            controller.reset()
            for t, s in zip(run.t, states):
                solves = controller.catches[0].planner.solves
                t0 = clock()
                controller.step(float(t), s)
                elapsed = clock() - t0
                if controller.catches[0].planner.solves > solves:
                    solving.append(elapsed)
                elif controller.last.law[0] == Law.FEEDBACK_LINEARIZATION:
                    between.append(elapsed)
    finally:
        gc.enable()
    print(f"MPC catch, release at rest at {angle_deg:g} deg on X, {repeat} passes")
    if solving:
        print(line("  steps that solve the LP", np.array(solving) * 1e6))
    if between:
        print(line("  catch steps between", np.array(between) * 1e6))


if __name__ == "__main__":
    sys.exit(main())
