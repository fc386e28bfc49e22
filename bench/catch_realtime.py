"""Benchmark (not a test): the MPC catch (catch.law: mpc) against the wall clock, plans on a worker thread.

The recorded full stack in real time (separate processes, the CAN hub), balancing, then a battery impact 2.2
times the paper's on X (ipcs_experiments.definitions.strong_impact; in lockstep the test
tests/integration/test_catch_on_stack.py). Per run: whether the rod came back (the cart never within 4 mm of
the end stops, the rod within 1 deg over the last second), the peak angle, the cart's travel, the plans solved
and how many came back later than their 10 ms block (the previous plan went on), and the controller's worst
p99 step and callback time of a diagnostics period. With --compare the default FL catch runs too.

    python bench/catch_realtime.py [--runs 3] [--compare] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from ipcs_experiments import definitions as sc
from ipcs_experiments.fullstack import FullStackError, run_fullstack
from ipcs_experiments.metrics import LAW_FAULT
from ipcs_model.params import load_rig_params

ON_TABLE_M = 0.5 * load_rig_params().hardware.table_travel_m - 0.004


def one_run(catch_law: str, out_dir: Path, block_samples: int | None = None) -> dict:
    experiment = sc.strong_impact(catch_law, mode="realtime")
    if block_samples is not None:
        experiment = replace(experiment, controller_config={"catch": {"law": catch_law,
                                                                      "block_samples": block_samples}})
    try:
        run = run_fullstack(experiment, out_dir)
    except FullStackError as exc:       # e.g. the driver's soft limit tripped and the run ended early
        return {"catch_law": catch_law, "recovered": False, "error": str(exc), "peak_deg": math.nan,
                "travel_mm": math.nan, "last_second_max_deg": math.nan, "recorded_percent": math.nan,
                "plans": 0, "late_plans": 0, "worst_solve_ms": None, "solve_p50_ms_per_period": [],
                "worst_compute_p99_us": None, "worst_callback_p99_us": None}
    trace = run.trace
    last = trace.t >= trace.t[-1] - 1.0
    travel_m = float(np.max(np.abs(trace.true_state[:, 0])))
    last_deg = float(np.degrees(np.max(np.abs(trace.true_state[last, 2]))))
    history = run.diagnostics_history("controller")
    final = history[-1] if history else {}

    def worst(key: str) -> float | None:
        values = [float(d[key]) for d in history if key in d]
        return max(values) if values else None

    faulted = np.flatnonzero(trace.laws[:, 0] == LAW_FAULT)
    before = slice(None) if not faulted.size else slice(0, faulted[0])
    return {"catch_law": catch_law, "recovered": bool(travel_m < ON_TABLE_M and last_deg < 1.0),
            "fault_at_s": None if not faulted.size else round(float(trace.t[faulted[0]]), 3),
            "travel_before_fault_mm": round(1e3 * float(np.max(np.abs(trace.true_state[before, 0]))), 1),
            "peak_deg": round(float(np.degrees(np.max(np.abs(trace.true_state[:, 2])))), 2),
            "travel_mm": round(1e3 * travel_m, 1), "last_second_max_deg": round(last_deg, 3),
            "recorded_percent": round(100.0 * trace.completeness(), 2),
            "plans": int(final.get("catch_plans_x", 0)), "late_plans": int(final.get("catch_late_plans_x", 0)),
            "worst_solve_ms": worst("catch_solve_max_ms_x"),
            "solve_p50_ms_per_period": [float(d["catch_solve_p50_ms_x"]) for d in history
                                        if "catch_solve_p50_ms_x" in d],
            "worst_compute_p99_us": worst("compute_time_p99_us"),
            "worst_callback_p99_us": worst("callback_time_p99_us")}


def run(runs: int = 3, block_samples: int | None = None, compare: bool = False) -> dict:
    """`runs` real-time runs of the MPC catch (and with `compare` one of the FL catch); the figures."""
    results = []
    with tempfile.TemporaryDirectory(prefix="ipcs-bench-catch-") as out:
        laws = ["mpc"] * runs + (["feedback_linearization"] if compare else [])
        for k, law in enumerate(laws):
            r = one_run(law, Path(out) / f"run{k}", block_samples if law == "mpc" else None)
            results.append(r)
            print(f"{law:24s} recovered={r['recovered']!s:5s} peak={r['peak_deg']:6.2f} deg "
                  f"travel={r['travel_mm']:6.1f} mm (before a fault {r.get('travel_before_fault_mm')}, fault at "
                  f"{r.get('fault_at_s')} s) plans={r['plans']:4d} late={r['late_plans']:3d} "
                  f"solve p50 per period={r.get('solve_p50_ms_per_period')} ms, longest={r.get('worst_solve_ms')} ms "
                  f"compute p99 (worst 1 s)={r['worst_compute_p99_us']} us "
                  f"callback p99={r['worst_callback_p99_us']} us" + (f" ({r['error']})" if "error" in r else ""),
                  flush=True)
    mpc = [r for r in results if r["catch_law"] == "mpc"]
    late = sum(r["late_plans"] for r in mpc)
    plans = sum(r["plans"] for r in mpc)
    summary = {"benchmark": "catch_realtime", "block_samples": block_samples or 5, "runs": results,
               "recovered": sum(r["recovered"] for r in mpc), "mpc_runs": len(mpc), "plans": plans,
               "late_plans": late}
    print(f"MPC catch in real time: {summary['recovered']}/{len(mpc)} recovered, {late} late at a block's start "
          f"for {plans} plans solved")
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--compare", action="store_true", help="also run the default FL catch once")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--block-samples", type=int, default=None, help="the MPC catch's block (default: 5)")
    args = parser.parse_args()
    summary = run(args.runs, args.block_samples, args.compare)
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2))
    return 0

if __name__ == "__main__":
    sys.exit(main())
