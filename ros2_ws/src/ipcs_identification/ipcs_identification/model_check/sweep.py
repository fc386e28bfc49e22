"""The long validation sweep of the model check on the suite's simulated rig (not part of `make test`).

    python -m ipcs_identification.model_check.sweep --clean 20 [--first-seed 6000]
    python -m ipcs_identification.model_check.sweep --cause dac_offset --seeds 3 [--first-seed 7000]

`--clean N`: N clean recordings, alternating 30 s of LQR balancing, the cart-only Figure 4 friction
experiment and 30 s under the suite's HybridController; each must give `none`.  `--cause C`: the cause
planted with a size and axis drawn from each seed (`simulated_recordings.plant_effect`); each must be
named with its axis.  One line per recording, then the count; exit code 1 if any recording fails.
"""

from __future__ import annotations

import argparse
import sys
import time

from ipcs_model.params import load_rig_params

from . import simulated_recordings
from .analysis import check
from .causes import CAUSES, MAIN_PARAMETER

BALANCING_S = 30.0
KINDS = ("lqr", "cart_only", "hybrid")


def record(truth, nominal, seed: int, kind: str):
    """One simulated recording of `truth` (lockstep, no ROS) as the model check reads it.

    Parameters
    ----------
    truth : the plant's parameters (with the planted effect).
    nominal : the parameters the controllers are designed from (and the check tests).
    seed : the excitation's and the noise's seed.
    kind : "lqr" or "hybrid" balancing with a multisine setpoint, or "cart_only" (friction experiment).

    Returns
    -------
    Recording
    """
    from ipcs_sim.simulate import simulate

    if kind == "cart_only":
        scenario, controller, seconds = simulated_recordings.friction_experiment(truth, seed, nominal)
    else:
        scenario, seconds = simulated_recordings.balancing_scenario(truth, BALANCING_S, seed), BALANCING_S
        if kind == "hybrid":
            from ipcs_control.hybrid_controller import HybridController
            controller = HybridController(nominal)
        else:
            controller = simulated_recordings.LqrBalancer(nominal)
    # HybridController.step is typed for a Sequence state; simulate() passes an ndarray, which it indexes alike
    result = simulate(controller, scenario, seconds, seed)  # type: ignore[arg-type]
    return simulated_recordings.recording_from_sim(result, nominal, cart_only=kind == "cart_only",
                                                   source=f"{kind} seed {seed}")


def main(argv: list[str] | None = None) -> int:
    """Run the sweep and print one line per recording and a total.

    Parameters
    ----------
    argv : list of str or None
        Command-line arguments (sys.argv[1:] if None).

    Returns
    -------
    int
        0 if every recording was judged right, 1 otherwise.
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clean", type=int, default=0, help="number of clean recordings")
    ap.add_argument("--cause", choices=CAUSES, help="a cause to plant")
    ap.add_argument("--seeds", type=int, default=3, help="recordings per planted cause")
    ap.add_argument("--first-seed", type=int, default=6000)
    args = ap.parse_args(argv)
    nominal = load_rig_params()
    ok = total = 0
    for i in range(args.clean):
        seed, kind = args.first_seed + i, KINDS[i % len(KINDS)]
        t0 = time.perf_counter()
        result = check(record(nominal, nominal, seed, kind), nominal)
        named = [c.label for c in result.named]
        total += 1
        ok += not named
        print(f"clean {kind:9s} seed {seed}: {', '.join(named) or 'none'}  ({time.perf_counter() - t0:.0f} s)",
              flush=True)
    if args.cause:
        for i in range(args.seeds):
            seed = args.first_seed + i
            truth, axis, true = simulated_recordings.plant_effect(nominal, args.cause, seed)
            kind = "cart_only" if args.cause == "stribeck" else "lqr"
            result = check(record(truth, nominal, seed, kind), nominal)
            first = result.chosen
            right = first is not None and (first.cause, first.axis) == (args.cause, axis)
            total += 1
            ok += right
            key = MAIN_PARAMETER.get(args.cause)
            value = first.values.get(key) if first is not None and key is not None else None
            found = f"{first.label} {key}={value}" if first else "none"
            print(f"{args.cause}/{axis} {true} seed {seed}: {found}", flush=True)
    print(f"{ok} of {total} right")
    return 0 if ok == total else 1


if __name__ == "__main__":
    sys.exit(main())
