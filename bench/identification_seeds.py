"""Issue 13's acceptance run: the full ROS identification experiment for several seeds (not part of `make test`).

    python bench/identification_seeds.py [--seeds 1 2 3] [--out results/bench/identification]

For each seed: a perturbed friction file (ipcs_identification.rig_friction.simulated.perturbed_friction: every
Tc, Ts, v_s, Td per axis and direction and j_c, j_d moved by 20-50 %), the experiment of
ipcs_experiments.identification on the full stack in lockstep with that file as the rig's, and the relative error
of every fitted parameter against the file. Prints one JSON line per seed (worst error apart from v_s, worst
v_s error, the parameters outside 10 % (v_s 25 %), and how many the paper's values would miss) and writes them
to OUT/seeds.json. Exit code 1 if any seed misses a bound. `make test` runs seed 1
(tests/integration/test_identification.py); the same sequence code runs seeds 1-3 in process in
ros2_ws/src/ipcs_identification/test/test_rig_friction_recovery.py.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ipcs_experiments.identification import run_identification
from ipcs_identification.rig_friction.simulated import perturbed_friction, relative_errors
from ipcs_model.params import dump_rig_params, load_rig_params

VS_BOUND, OTHER_BOUND = 0.25, 0.10


def bound_of(key: str) -> float:
    return VS_BOUND if "stribeck" in key else OTHER_BOUND


def run_seed(seed: int, out: Path) -> dict:
    """Identify the rig of `seed` on the full stack; the errors against its friction file."""
    out.mkdir(parents=True, exist_ok=True)
    true = perturbed_friction(load_rig_params(), seed)
    dump_rig_params(true, out / "true_rig.yaml")
    start = time.monotonic()
    run_identification(out / "run", rig_params_file=str(out / "true_rig.yaml"), seed=seed, say=lambda _m: None)
    wall_s = time.monotonic() - start
    errors = relative_errors(load_rig_params(out / "run" / "identified_params.yaml"), true)
    paper = relative_errors(load_rig_params(), true)
    return {"seed": seed, "wall_s": round(wall_s, 1),
            "max_abs_error": round(max(abs(e) for k, e in errors.items() if "stribeck" not in k), 4),
            "max_abs_error_stribeck_velocity": round(max(abs(e) for k, e in errors.items() if "stribeck" in k), 4),
            "misses": {k: round(e, 4) for k, e in errors.items() if abs(e) > bound_of(k)},
            "paper_values_miss": sum(abs(e) > bound_of(k) for k, e in paper.items()), "parameters": len(errors)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--out", type=Path, default=Path("results/bench/identification"))
    args = parser.parse_args(argv)
    rows = []
    for seed in args.seeds:
        rows.append(run_seed(seed, args.out / f"seed{seed}"))
        print(json.dumps(rows[-1]), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "seeds.json").write_text(json.dumps(rows, indent=2) + "\n")
    return 1 if any(r["misses"] for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
