"""2b. Balancing within Table VI (issue 12), in process and on the full stack (lockstep).

The default strategy with the paper's friction, 30 s from theta = 1 deg, phi = -0.7 deg (each seed moves
the start by up to +-0.5 mm per cart and +-0.05 deg per angle), maxima of the true state over the last
20 s, against Table VI's 1.4 mm and 0.1 deg. Writes results/experiments/balance.json (docs/experiments.md).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ..backends import FULL_STACK, IN_PROCESS
from ..results import ExperimentResult, Row, quiet

DESCRIPTION = "2b. balancing 30 s from 1 / -0.7 deg, 3 seeds, in process and full stack (lockstep)"
SEEDS = (0, 1, 2)
DURATION_S = 30.0
WINDOW_S = 20.0
POSITION_LIMIT_MM, ANGLE_LIMIT_DEG = 1.4, 0.1


def start(seed: int) -> tuple[float, ...]:
    """1 deg / -0.7 deg at rest at the centre, moved a little by the seed (as ipcs_control's test_balance.py)."""
    jitter = np.random.default_rng(seed).uniform(-1.0, 1.0, 4)
    return (5e-4 * jitter[0], 5e-4 * jitter[1], math.radians(1.0) + math.radians(0.05) * jitter[2],
            math.radians(-0.7) + math.radians(0.05) * jitter[3], 0.0, 0.0, 0.0, 0.0)


def extremes(t: np.ndarray, true_state: np.ndarray) -> dict:
    """Max |x|, |y| (mm) and |theta|, |phi| (deg) over the last WINDOW_S, and the share of samples there."""
    late = t >= t[-1] - WINDOW_S + 1e-9
    window = true_state[late]
    finite = np.all(np.isfinite(window[:, :4]), axis=1)
    position = 1e3 * np.nanmax(np.abs(window[:, :2]), axis=0)
    angle = np.degrees(np.nanmax(np.abs(window[:, 2:4]), axis=0))
    return {"x_mm": float(position[0]), "y_mm": float(position[1]), "theta_deg": float(angle[0]),
            "phi_deg": float(angle[1]), "samples_in_window": int(finite.sum()),
            "within_table_vi": bool(np.all(position <= POSITION_LIMIT_MM) and np.all(angle <= ANGLE_LIMIT_DEG))}


def in_process(seed: int) -> dict:
    from ipcs_card.protocol import COMMAND_DELAY_SAMPLES
    from ipcs_control.hybrid_controller import HybridController
    from ipcs_model.params import load_rig_params
    from ipcs_sim.scenario import Scenario
    from ipcs_sim.simulate import simulate

    params = load_rig_params()
    r = simulate(HybridController(params), Scenario(params=params, initial_state=start(seed)), DURATION_S,
                 command_delay_samples=COMMAND_DELAY_SAMPLES)
    return extremes(r.t, r.true_state)


def full_stack(seed: int, out_dir: Path, say) -> dict:
    from ..definitions import Experiment
    from ..fullstack import run_fullstack

    experiment = Experiment(f"balance_seed{seed}", "balance 30 s from 1 / -0.7 deg", DURATION_S,
                            initial_state=start(seed), seed=seed)
    run = run_fullstack(experiment, out_dir / f"balance_seed{seed}", progress=say)
    return extremes(run.trace.t, run.trace.true_state)


def run(out_dir: Path, backend: str = FULL_STACK, say=quiet, seeds=SEEDS) -> ExperimentResult:
    """Balance 30 s from 1 / -0.7 deg per seed and write `out_dir/balance.json`.

    Parameters
    ----------
    out_dir, backend, say
        As for every experiment (ipcs_experiments.paper). backends.FULL_STACK runs each seed in process and
        on the full stack (lockstep); backends.IN_PROCESS in process only.
    seeds : sequence of int
        The seeds that move the start (see `start`).

    Returns
    -------
    ExperimentResult
        data: the content of balance.json (keys in docs/experiments.md).
    """
    if backend not in (FULL_STACK, IN_PROCESS):
        raise ValueError(f"backend {backend!r}: must be {FULL_STACK!r} or {IN_PROCESS!r}")
    fullstack = backend == FULL_STACK
    started = time.monotonic()
    result = ExperimentResult("balance", "2b. Balancing within Table VI (issue 12)",
                              "in process (ipcs_sim.simulate) and full stack, lockstep" if fullstack
                              else "in process (ipcs_sim.simulate)")
    data = {"duration_s": DURATION_S, "window_s": WINDOW_S, "limits": {"position_mm": POSITION_LIMIT_MM,
                                                                       "angle_deg": ANGLE_LIMIT_DEG},
            "in_process": {}, "full_stack": {}}
    for seed in seeds:
        say(f"balance: in process, seed {seed}")
        data["in_process"][str(seed)] = in_process(seed)
        if fullstack:
            data["full_stack"][str(seed)] = full_stack(seed, out_dir, say)
    for where in ("in_process", "full_stack"):
        for seed, e in data[where].items():
            result.rows.append(Row(f"{where.replace('_', ' ')}, seed {seed}: max x / y, theta / phi",
                                   f"{e['x_mm']:.2f} / {e['y_mm']:.2f} mm, {e['theta_deg']:.3f} / "
                                   f"{e['phi_deg']:.3f} deg", "1.4 / 1.2 mm, 0.1 / 0.1 deg"))
            result.check(f"{where} seed {seed} within 1.4 mm and 0.1 deg", e["within_table_vi"])
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "balance.json").write_text(json.dumps(data, indent=2) + "\n")
    result.data = data
    result.wall_time_s = time.monotonic() - started
    return result
