"""3b. The maximum operation angle against what physics allows, from rest and pushed inward (issue 12).

Per axis and initial inward rate: the MOA bound of ipcs_control.moa_bound (the largest release angle from
which any force sequence within the DAC range recovers on the table, on the sampled linear model), beside
the simulated MOA of the hybrid controller and of H-inf alone (in process, ipcs_sim.simulate with the card's
one-sample delay). Written to results/experiments/moa_bound.json (keys in docs/experiments.md).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ..backends import IN_PROCESS
from ..results import ExperimentResult, Row, quiet

DESCRIPTION = "3b. MOA bound on the linear model (LP) and MOA against inward rate (in process)"
RATES_DEG_S = (0.0, -10.0, -20.0)      # inward: against the angle's sign
STRATEGIES = ("hybrid", "hinf_only")
# Simulated MOA columns: key -> (strategy, controller configuration); the MPC catch is issue 12's
# constraint-aware catch (catch.law: mpc, docs/control.md section 5b).
# `hybrid_hinf_below_9`: the H-inf region widened from the paper's 3 deg to 9 deg (exit 9.5), FL between 9 and
# 12 deg: the switching split as a configuration choice, measured against the paper's.
VARIANTS = {"hybrid": ("hybrid", None), "hinf_only": ("hinf_only", None),
            "hybrid_mpc_catch": ("hybrid", {"catch": {"law": "mpc"}}),
            "hybrid_hinf_below_9": ("hybrid", {"switching": {"hinf_enter_deg": 9.0, "hinf_exit_deg": 9.5}})}
DURATION_S = 5.0


def recovers(strategy: str, axis: str, angle_deg: float, rate_deg_s: float, duration_s: float = DURATION_S,
             config: dict | None = None) -> bool:
    """Let go at `angle_deg` with `rate_deg_s` on one axis, cart at rest at the centre: no fault, the carts
    never on the end stops, both angles inside the default H-inf region (3 deg) over the last 1.5 s, whatever
    region `config` gives the controller.

    Parameters
    ----------
    strategy, axis : str
        The controller's strategy; "x" or "y".
    angle_deg, rate_deg_s : float
        The release.
    duration_s : float
        The run's length.
    config : dict, optional
        Controller configuration over the defaults.

    Returns
    -------
    bool
        Recovered or not.
    """
    from ipcs_card.protocol import COMMAND_DELAY_SAMPLES
    from ipcs_control.design import controller_config
    from ipcs_control.hybrid_controller import HybridController, Law
    from ipcs_model.params import load_rig_params
    from ipcs_sim.scenario import Scenario
    from ipcs_sim.simulate import simulate

    params = load_rig_params()
    controller = HybridController(params, config, strategy=strategy)
    state = [0.0] * 8
    j = 0 if axis == "x" else 1
    state[2 + j], state[6 + j] = math.radians(angle_deg), math.radians(rate_deg_s)
    r = simulate(controller, Scenario(params=params, initial_state=tuple(state)), duration_s,
                 command_delay_samples=COMMAND_DELAY_SAMPLES)
    laws = np.stack([r.info["law_x"], r.info["law_y"]], axis=1)
    on_table = np.max(np.abs(r.true_state[:, :2])) < 0.5 * params.hardware.table_travel_m - 0.004
    late = r.t >= duration_s - 1.5
    enter = math.radians(controller_config()["switching"]["hinf_enter_deg"])
    upright = np.all(np.abs(r.true_state[late][:, 2:4]) < enter)
    return bool(on_table and upright and not np.any(laws == Law.FAULT))


def simulated_moa(strategy: str, axis: str, rate_deg_s: float, low: float = 4.0, high: float = 16.0,
                  resolution_deg: float = 0.5, config: dict | None = None) -> float:
    """The largest release angle that recovers, by bisection between `low` (assumed to recover) and `high`."""
    if not recovers(strategy, axis, low, rate_deg_s, config=config):
        return 0.0
    while high - low > resolution_deg:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if recovers(strategy, axis, mid, rate_deg_s, config=config) else (low, mid)
    return low


def run(out_dir: Path, backend: str = IN_PROCESS, say=quiet, rates_deg_s=RATES_DEG_S,
        simulate_moa: bool = True) -> ExperimentResult:
    """The MOA bound per axis and inward rate, beside the simulated MOA; writes `out_dir/moa_bound.json`.

    Parameters
    ----------
    out_dir, backend, say
        As for every experiment (ipcs_experiments.paper). Backend: only backends.IN_PROCESS (bisections).
    rates_deg_s : sequence of float
        The initial rates (deg/s, negative = inward, toward upright).
    simulate_moa : bool
        Also bisect the simulated MOA of each strategy in STRATEGIES (else the bound only).

    Returns
    -------
    ExperimentResult
        data: the content of moa_bound.json (keys in docs/experiments.md).
    """
    from ipcs_control.moa_bound import least_travel, moa_bound_deg
    from ipcs_model.params import load_rig_params

    if backend != IN_PROCESS:
        raise ValueError("moa_bound: the searches run in process only")
    started = time.monotonic()
    params = load_rig_params()
    half_table = 0.5 * params.hardware.table_travel_m
    result = ExperimentResult("moa_bound", "3b. MOA against physics and against inward rate",
                              "linear programme on the sampled linear model; in process (ipcs_sim.simulate)")
    rows = []
    for axis in ("x", "y"):
        for rate in rates_deg_s:
            say(f"moa_bound: {axis} {rate:g} deg/s")
            entry = {"axis": axis, "rate_deg_s": rate, "bound_deg": moa_bound_deg(params, axis, rate)}
            if simulate_moa:
                for key, (strategy, config) in VARIANTS.items():
                    entry[f"moa_{key}_deg"] = simulated_moa(strategy, axis, rate, config=config)
            rows.append(entry)
    travel = {axis: {f"{a:g}": least_travel(params, axis, a).travel_m for a in (10.0, 12.0, 14.0)}
              for axis in ("x", "y")}
    say("moa_bound: least travel with the carts' friction (single-sample LPs)")
    with_friction = {axis: {f"{a:g}": least_travel(params, axis, a, horizon_s=1.5, check_every_samples=1,
                                                   cart_friction=True).travel_m for a in (10.0, 10.5)}
                     for axis in ("x", "y")}
    data = {"half_table_m": half_table, "rows": rows, "least_travel_from_rest_m": travel,
            "least_travel_with_cart_friction_m": with_friction,
            "simulation": {"duration_s": DURATION_S, "resolution_deg": 0.5, "card_delay_samples": 1}}
    result.data = data
    for entry in rows:
        sim = (f", hybrid {entry['moa_hybrid_deg']:.2f}, H-inf alone {entry['moa_hinf_only_deg']:.2f}, "
               f"hybrid with the MPC catch {entry['moa_hybrid_mpc_catch_deg']:.2f}, hybrid with H-inf below 9 deg "
               f"{entry['moa_hybrid_hinf_below_9_deg']:.2f}" if simulate_moa else "")
        result.rows.append(Row(f"MOA bound {entry['axis'].upper()}, inward {0.0 - entry['rate_deg_s']:g} deg/s",
                               f"{entry['bound_deg']:.2f} deg{sim}", "14 / 13 deg (MOA)"))
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "moa_bound.json").write_text(json.dumps(data, indent=2) + "\n")
    result.wall_time_s = time.monotonic() - started
    return result
