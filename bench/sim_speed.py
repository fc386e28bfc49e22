"""How fast the simulated rig runs: real-time factors of the plant alone and of simulate().

    /tmp/trial/venv/bin/python bench/sim_speed.py [--seconds 10] [--substeps N]

The plant is timed (best of 3 replays of the same DAC codes) in three runs: balancing under a
state-feedback (LQR) law designed here from the linear model, an open-loop sinusoidal drive that
keeps both carts sticking and slipping with the rod on its stop, and a rig at rest.  It also
compares the closed-form accelerations with numpy.linalg.solve on the 4x4 mass matrix.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

SRC = Path(__file__).resolve().parent.parent / "ros2_ws" / "src"
for package in ("ipcs_model", "ipcs_sim"):
    sys.path.insert(0, str(SRC / package))

from ipcs_model import dynamics  # noqa: E402
from ipcs_model.actuator import force_to_code  # noqa: E402
from ipcs_model.params import load_rig_params  # noqa: E402
from ipcs_sim.plant import DEFAULT_SUBSTEPS, RigPlant  # noqa: E402
from ipcs_sim.scenario import Scenario  # noqa: E402
from ipcs_sim.simulate import ReferenceLqr, simulate  # noqa: E402


def time_plant(params, substeps, seconds, drive, start, repeats=3):
    """Record the codes `drive` gives in one run, then replay them: best of `repeats` timed replays."""
    plant = RigPlant(params, substeps=substeps)
    plant.reset(start)
    n = int(round(seconds * params.hardware.sample_rate_hz))
    codes = []
    for k in range(n):
        codes.append(drive(k, plant))
        plant.step(codes[-1])
    best = math.inf
    for _ in range(repeats):
        plant.reset(start)
        t0 = time.perf_counter()
        for c in codes:
            plant.step(c)
        best = min(best, time.perf_counter() - t0)
    return seconds / best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--substeps", type=int, default=DEFAULT_SUBSTEPS)
    args = parser.parse_args(argv)
    params = load_rig_params()
    lqr = ReferenceLqr(params)

    def balance(k, plant):
        f = lqr.step(0.0, plant.state, (0.0, 0.0))
        return force_to_code(params, "x", f[0]), force_to_code(params, "y", f[1])

    def stick_slip(k, plant):
        v = 1.5 * math.sin(2.0 * math.pi * k / 500.0)
        return int(v / 10.0 * 32767), int(0.8 * v / 10.0 * 32767)

    tilted = [0.01, -0.02, 0.03, -0.02, 0.0, 0.0, 0.0, 0.0]
    on_stop = [0.0, 0.0, -math.radians(params.pendulum.stop_angle_deg), 0.0, 0.0, 0.0, 0.0, 0.0]
    print(f"substeps per sample: {args.substeps} (RK4 step {1e3 * params.sample_time_s / args.substeps:.3f} ms), "
          f"{args.seconds:g} s simulated per case")
    for name, drive, start in (("balancing (LQR on true state)", balance, tilted),
                               ("open-loop stick-slip, rod on stop", stick_slip, on_stop),
                               ("at rest on the stop", lambda k, p: (0, 0), on_stop)):
        factor = time_plant(params, args.substeps, args.seconds, drive, start)
        print(f"plant alone, {name}: {factor:.1f}x real time")

    scenario = Scenario(params=params, initial_state=tuple(tilted), substeps=args.substeps)
    t0 = time.perf_counter()
    simulate(lqr, scenario, args.seconds)
    print(f"simulate() with estimator, LQR and recording: {args.seconds / (time.perf_counter() - t0):.1f}x real time")

    m = dynamics.LumpedMasses.of(params)
    state = (0.01, 0.02, 0.1, -0.05, 0.1, -0.2, 0.5, 0.3)
    g = dynamics.level_gravity(params)
    reps = 20000
    t0 = time.perf_counter()
    for _ in range(reps):
        dynamics.free_accelerations(m, state, 1.0, -1.0, 0.0, 0.0, g)
    closed = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        mm = dynamics.mass_matrix_of(m, state[2], state[3])
        np.linalg.solve(mm, np.array(dynamics.rhs_terms(m, state, 1.0, -1.0, 0.0, 0.0, g)))
    with_numpy = (time.perf_counter() - t0) / reps
    print(f"one acceleration evaluation: closed form {1e6 * closed:.1f} us, numpy 4x4 solve {1e6 * with_numpy:.1f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
