"""Benchmark (not a test) of one HybridController.step: hybrid law + Tustin + DOB, pure Python.

It records the estimated states of a closed-loop run (swing-up from the 18 deg rest on X, then
balancing) with ipcs_sim.simulate, then times `step` on a fresh controller fed the same states
(the controller is deterministic, so it takes the same laws). Prints p50/p99/max in us, overall
and per law. Target: p99 <= 50 us.

    python bench/control_step.py [--seconds 20] [--strategy hybrid] [--repeat 3]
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
    args = parser.parse_args()
    params = load_rig_params()
    start = (0.15, 0.0, math.radians(18.0), 0.0, 0.0, 0.0, 0.0, 0.0)
    run = simulate(HybridController(params, strategy=args.strategy), Scenario(params=params, initial_state=start),
                   args.seconds)
    states = [tuple(float(v) for v in row) for row in run.estimated_state]
    times = [float(t) for t in run.t]
    setpoints = [run.scenario.setpoint_at(t) for t in times]

    samples, laws = [], []
    controller = HybridController(params, strategy=args.strategy)
    print(f"H-inf design at start-up: {controller.design_time_s * 1e3:.1f} ms for both axes")
    clock = time.perf_counter
    gc.disable()
    try:
        for _ in range(args.repeat):
            controller.reset()
            for t, s, sp in zip(times, states, setpoints):
                t0 = clock()
                controller.step(t, s, sp)
                samples.append(clock() - t0)
                laws.append(_group(controller.last.law))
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
