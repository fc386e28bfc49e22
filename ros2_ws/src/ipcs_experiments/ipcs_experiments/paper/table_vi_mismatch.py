"""2c. Table VI with statistics and friction mismatch (issue 12).

The seven Table VI strategies against a plant whose carts' eq. (2) friction (Coulomb, stiction and
viscous forces; the Stribeck velocity kept) is the paper's times 0.7, 1.0 and 1.3, while every
compensator keeps the paper's (nominal) values. Five starts per row (1 deg / -0.7 deg at rest at the
centre, each moved by its seed as in `balance.start`), 30 s each; RMS and max of the encoder readings
over the last 20 s. Writes results/experiments/table_vi_mismatch.json (keys in docs/experiments.md).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .. import definitions as sc
from ..backends import IN_PROCESS, run_in_process
from ..results import ExperimentResult, Row, quiet
from ..searches import parallel_map
from .balance import start

DESCRIPTION = "2c. Table VI, 7 strategies x plant friction 0.7/1.0/1.3 x 5 starts, 30 s, RMS and max (in process)"
FRICTION_SCALES = (0.7, 1.0, 1.3)
SEEDS = (0, 1, 2, 3, 4)
DURATION_S = 30.0
WINDOW_S = 20.0
FULL = "hinf_dob_tustin"


def scaled_friction(scale: float):
    """The paper's rig with the carts' eq. (2) forces times `scale` (the Stribeck velocity unchanged).

    Parameters
    ----------
    scale : float
        Factor on Coulomb, stiction and viscous terms of both carts, both directions (> 0).

    Returns
    -------
    RigParams
        The changed copy (the joint friction is the paper's).
    """
    from ipcs_model.params import load_rig_params

    if not (math.isfinite(scale) and scale > 0.0):
        raise ValueError(f"friction scale must be finite and > 0, got {scale}")
    params = load_rig_params()

    def branch(b):
        return replace(b, coulomb_n=scale * b.coulomb_n, stiction_n=scale * b.stiction_n,
                       viscous_n_s_per_m=scale * b.viscous_n_s_per_m)

    cart = {axis: replace(c, friction=replace(c.friction, positive=branch(c.friction.positive),
                                              negative=branch(c.friction.negative)))
            for axis, c in params.cart.items()}
    return params.with_changes(cart=cart)


def one_run(strategy: str, scale: float, seed: int, duration_s: float = DURATION_S,
            window_s: float = WINDOW_S) -> dict:
    """One strategy, one plant friction, one start: RMS and max over the window, and the first fault.

    Parameters
    ----------
    strategy : str
        A Table VI strategy.
    scale : float
        The plant's cart friction factor.
    seed : int
        Moves the start (`balance.start`).
    duration_s, window_s : float
        Run length and the final window measured (s).

    Returns
    -------
    dict
        rms and max of |x_e|, |y_e| (mm) and |theta|, |phi| (deg) as the encoders report them,
        fault_s (None: no fault).
    """
    experiment = sc.Experiment(f"table_vi_{strategy}_f{scale:g}_s{seed}", f"Table VI, {strategy}", duration_s,
                               initial_state=start(seed), strategy=strategy, plant_params=scaled_friction(scale),
                               plant_label=f"cart friction x{scale:g}", seed=seed)
    trace = run_in_process(experiment)
    late = trace.t >= trace.t[-1] - window_s + 1e-9
    out: dict = {}
    for axis, angle in (("x", "theta"), ("y", "phi")):
        error = 1e3 * trace.position_error(axis)[late]
        rod = np.degrees(trace.angle(axis)[late])
        out[f"{axis}_rms_mm"] = float(np.sqrt(np.nanmean(error ** 2)))
        out[f"{axis}_max_mm"] = float(np.nanmax(np.abs(error)))
        out[f"{angle}_rms_deg"] = float(np.sqrt(np.nanmean(rod ** 2)))
        out[f"{angle}_max_deg"] = float(np.nanmax(np.abs(rod)))
    fault = np.flatnonzero(np.any(trace.laws == 4, axis=1))
    out["fault_s"] = None if not fault.size else float(trace.t[fault[0]])
    return out


def _row_statistics(runs: list[dict]) -> dict:
    """Over the starts of one row: mean RMS, spread (min-max) of the RMS, largest max."""
    stats: dict = {}
    for key in ("x", "y", "theta", "phi"):
        unit = "mm" if key in ("x", "y") else "deg"
        rms = [r[f"{key}_rms_{unit}"] for r in runs]
        stats[f"{key}_rms_{unit}"] = float(np.mean(rms))
        stats[f"{key}_rms_range_{unit}"] = [float(min(rms)), float(max(rms))]
        stats[f"{key}_max_{unit}"] = float(max(r[f"{key}_max_{unit}"] for r in runs))
    stats["faults"] = sum(r["fault_s"] is not None for r in runs)
    return stats


def full_is_best(rows: dict) -> dict:
    """Where the paper's ordering holds for one plant: full compensation's mean RMS against every other row.

    Parameters
    ----------
    rows : dict
        strategy -> `_row_statistics` of one friction scale.

    Returns
    -------
    dict
        per quantity (x_rms_mm, y_rms_mm, theta_rms_deg, phi_rms_deg): the best strategy and whether it is
        full compensation; "position" and "all": full compensation best in x and y / in all four.
    """
    verdict: dict = {}
    for key in ("x_rms_mm", "y_rms_mm", "theta_rms_deg", "phi_rms_deg"):
        best = min(rows, key=lambda name: rows[name][key])
        verdict[key] = {"best": best, "full_is_best": best == FULL}
    verdict["position"] = verdict["x_rms_mm"]["full_is_best"] and verdict["y_rms_mm"]["full_is_best"]
    verdict["all"] = verdict["position"] and verdict["theta_rms_deg"]["full_is_best"] and \
        verdict["phi_rms_deg"]["full_is_best"]
    return verdict


def run(out_dir: Path, backend: str = IN_PROCESS, say=quiet, scales=FRICTION_SCALES, seeds=SEEDS,
        duration_s: float = DURATION_S, window_s: float = WINDOW_S, strategies=None) -> ExperimentResult:
    """Every Table VI strategy on every plant friction and start; writes `out_dir/table_vi_mismatch.json`.

    Parameters
    ----------
    out_dir, backend, say
        As for every experiment (ipcs_experiments.paper); only IN_PROCESS (105 runs of 30 s).
    scales, seeds : sequence
        Plant friction factors and start seeds.
    duration_s, window_s : float
        Run length and the final window measured (s).
    strategies : sequence of str, optional
        A subset of the Table VI strategies (default: all seven).

    Returns
    -------
    ExperimentResult
        data: the content of table_vi_mismatch.json.
    """
    from ipcs_control.strategies import TABLE_VI

    if backend != IN_PROCESS:
        raise ValueError(f"backend {backend!r}: table_vi_mismatch runs in process only")
    if not 0.0 < window_s <= duration_s:
        raise ValueError(f"window {window_s} s must be in (0, duration {duration_s} s]")
    names = tuple(TABLE_VI if strategies is None else strategies)
    started = time.monotonic()
    jobs = [(n, s, seed) for s in scales for n in names for seed in seeds]
    say(f"table_vi_mismatch: {len(jobs)} runs of {duration_s:g} s in process")
    runs = parallel_map(one_run, *zip(*jobs), [duration_s] * len(jobs), [window_s] * len(jobs))
    by_key = dict(zip(jobs, runs))
    data: dict = {"duration_s": duration_s, "window_s": window_s, "seeds": list(seeds),
                  "friction_scales": list(scales), "strategies": list(names), "rows": {}, "ordering": {},
                  "runs": []}
    result = ExperimentResult("table_vi_mismatch", "2c. Table VI with statistics and friction mismatch",
                              "in process (ipcs_sim.simulate)")
    paper = sc.PAPER.table_vi
    for scale in scales:
        rows = {n: _row_statistics([by_key[(n, scale, seed)] for seed in seeds]) for n in names}
        data["rows"][f"{scale:g}"] = rows
        header = ["strategy", "RMS x/y (mm)", "max x/y (mm)", "RMS theta/phi (deg)", "max theta/phi (deg)",
                  "faults", "paper max x/y (mm), theta/phi (deg)"]
        table = []
        for n in names:
            r = rows[n]
            table.append([f"{paper[n].label}, friction x{scale:g}", f"{r['x_rms_mm']:.2f} / {r['y_rms_mm']:.2f}",
                          f"{r['x_max_mm']:.2f} / {r['y_max_mm']:.2f}",
                          f"{r['theta_rms_deg']:.3f} / {r['phi_rms_deg']:.3f}",
                          f"{r['theta_max_deg']:.3f} / {r['phi_max_deg']:.3f}", f"{r['faults']} of {len(seeds)}",
                          f"{paper[n].x_mm:g} / {paper[n].y_mm:g}, {paper[n].theta_deg:g} / {paper[n].phi_deg:g}"])
        result.tables.append((header, table))
        if FULL in rows and len(names) > 1:
            order = full_is_best(rows)
            data["ordering"][f"{scale:g}"] = order
            bests = ", ".join(f"{k} {order[k]['best']}" for k in ("x_rms_mm", "y_rms_mm", "theta_rms_deg",
                                                                   "phi_rms_deg"))
            result.rows.append(Row(f"friction x{scale:g}: smallest mean RMS per quantity", bests,
                                   "full compensation best (Table VI)"))
            result.check(f"friction x{scale:g}: full compensation has the smallest RMS position errors",
                         order["position"], bests, required=False)
        result.check(f"friction x{scale:g}: no strategy faults", all(rows[n]["faults"] == 0 for n in names))
    for (n, scale, seed), r in by_key.items():
        data["runs"].append({"strategy": n, "friction_scale": scale, "seed": seed, **r})
    result.notes.append(f"Plant: the carts' eq. (2) forces times {', '.join(f'{s:g}' for s in scales)}; the "
                        "compensators (Tustin, DOB, FL) keep the paper's values. Starts 1 / -0.7 deg at rest at the "
                        f"centre moved by the seeds {', '.join(map(str, seeds))}; RMS and max over the last "
                        f"{window_s:g} s of {duration_s:g} s, as the encoders report them. RMS: mean over the "
                        "starts; max: the largest over the starts.")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "table_vi_mismatch.json").write_text(json.dumps(data, indent=1) + "\n")
    result.data = data
    result.wall_time_s = time.monotonic() - started
    return result
