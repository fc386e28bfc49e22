"""The model check's long runs on both plants (not part of `make test`): detection limits and the acceptance sweep.

    python bench/model_check_sweeps.py limits [--plant suite|second] [--axis x] [--causes dac_offset ...] [--seed 4100]
    python bench/model_check_sweeps.py sweep --clean 20 [--plants suite second]
    python bench/model_check_sweeps.py sweep --causes all --seeds 3 [--plants second] [--factor 2] [--part I N]

`limits`: for each cause the size is bisected (geometrically, `--steps` times) between the bracket of
BRACKETS.  A probe is one 30 s recording (LQR balancing: the multisine setpoint on the suite's plant,
smoothed random steps on the second plant; the cart-only Figure 4 friction experiment for the
Stribeck level), checked against the nominal model; it passes when the first cause named is the
planted one on the planted axis with its main parameter's move from nominal within 25 %.  The limit
printed is the smallest passing size.  One seed per probe: reliability is then tested at twice the
limit with three seeds by `sweep`.

`sweep --clean N`: N clean 30 s recordings per plant, alternating the LQR balancer and the suite's
HybridController; each must give `none`.  `sweep --causes`: every cause on both axes and both signs
where a sign exists, at `--factor` times its detection limit (LIMITS), `--seeds` recordings each; each
must be named first with its axis and its main parameter within 25 %.  One line per recording, then
the count per plant; exit code 1 if any recording is judged wrong.  `--part I N` runs every N-th
recording from the I-th with the seeds of the whole sweep (N processes on N cores make the whole sweep).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "ros2_ws" / "src"
sys.path.insert(0, str(SRC / "ipcs_identification" / "test"))

from ipcs_identification.model_check import simulated_recordings, sweep  # noqa: E402
from ipcs_identification.model_check.analysis import check  # noqa: E402
from ipcs_identification.model_check.causes import ANGLE_CAUSES, CAUSES, judged_parameters, nominal_values  # noqa: E402
from ipcs_model.params import load_rig_params  # noqa: E402

# |size| bracket per cause, in the units of simulated_recordings.planted.
BRACKETS = {"input_delay": (1e-4, 4e-3), "encoder_offset": (2e-5, 4e-3), "joint_friction": (0.1, 8.0),
            "stribeck": (0.2, 10.0), "coulomb_asymmetry": (0.02, 1.0), "viscous": (0.01, 0.6),
            "dac_offset": (1e-3, 0.06), "dac_deadzone": (2e-3, 0.12), "servo_gain": (0.005, 0.25),
            "cart_mass": (0.01, 0.35), "cable_spring": (0.3, 40.0), "cogging": (0.01, 0.6),
            "backlash": (1e-6, 6e-5)}
CART_ONLY = ("stribeck",)
# Detection limits in 30 s on X (|size| in simulated_recordings.planted's units): the smallest size named
# right by `limits` (suite plant, X, seed 4100, 2026-12-17; docs/model_check.md section 7).  Where the
# bracket's bottom was not reached the true limit is lower (the docs' table says which).
# joint_friction: re-bisected with 4 steps (2026-12-17 17:25, seed 4100): +52 % missed, +68 % right, with
# the count-direction joint sign and with the earlier erf sign alike (the 2-step figure was +89 %).
LIMITS = {"input_delay": 1.59e-4, "encoder_offset": 1.06e-3, "joint_friction": 0.680, "stribeck": 1.414,
          "coulomb_asymmetry": 0.0532, "viscous": 0.0278, "dac_offset": 2.78e-3, "dac_deadzone": 5.57e-3,
          "servo_gain": 0.0133, "cart_mass": 0.0243, "cable_spring": 1.02, "cogging": 0.0278,
          "backlash": 2.16e-5}
TOLERANCE = 0.25


def recorder(plant: str):
    """`record(truth, nominal, seed, kind)` of the suite's plant or of the second plant."""
    if plant == "suite":
        return sweep.record
    import second_plant_recordings
    return second_plant_recordings.record


def named_right(result, cause: str, axis: str, true: dict[str, float], nominal) -> tuple[bool, str]:
    """Whether the first named cause is `cause` on `axis` with its main parameters within 25 % of the planted move.

    Parameters
    ----------
    result : CheckResult
        The check.
    cause, axis : str
        What was planted, and where (axis as the report gives it).
    true : dict
        The planted values of the report's parameters.
    nominal : RigParams
        The model checked.

    Returns
    -------
    right : bool
    found : str
        What was named, for the log.
    """
    first = result.chosen
    if first is None:
        return False, "none"
    label = f"{first.label} " + " ".join(f"{k}={v:.4g}" for k, v in first.values.items())
    if (first.cause, first.axis) != (cause, axis):
        return False, label
    base = nominal_values(cause, axis if axis in ("x", "y", "theta", "phi") else None, nominal)
    keys = [k for k in judged_parameters(cause, axis) if k in true]
    moves = {k: (true[k] - base.get(k, 0.0), first.values[k] - base.get(k, 0.0)) for k in keys}
    scale = max(abs(planted) for planted, _ in moves.values())      # a branch not planted must stay within it
    right = all(abs(fitted - planted) <= TOLERANCE * scale for planted, fitted in moves.values())
    return right, label


def probe(record, nominal, cause: str, axis: str, size: float, seed: int) -> tuple[bool, str]:
    """One recording with `cause` of `size` planted, checked.

    Parameters
    ----------
    record : callable
        The plant's recorder.
    nominal : RigParams
        The model checked (and what the balancer is designed from).
    cause, axis : str
        The cause and its axis.
    size : float
        Its size (simulated_recordings.planted).
    seed : int
        The recording's seed.

    Returns
    -------
    right : bool
    found : str
    """
    truth, where, true = simulated_recordings.planted(nominal, cause, axis, size)
    rec = record(truth, nominal, seed, "cart_only" if cause in CART_ONLY else "lqr")
    return named_right(check(rec, nominal), cause, where, true, nominal)


def bisect(record, nominal, cause: str, axis: str, seed: int, steps: int) -> float:
    """The smallest size named right, bisected geometrically in the cause's bracket.

    Parameters
    ----------
    record : callable
        The plant's recorder.
    nominal : RigParams
        The model checked.
    cause, axis : str
        The cause and its axis.
    seed : int
        The recordings' seed.
    steps : int
        Bisection steps after the top of the bracket.

    Returns
    -------
    float
        The limit (|size|); inf if the top of the bracket is missed.
    """
    lo, hi = BRACKETS[cause]
    sign = 1.0
    for step in range(steps + 1):
        size = hi if step == 0 else math.sqrt(lo * hi)
        t0 = time.perf_counter()
        right, found = probe(record, nominal, cause, axis, sign * size, seed)
        print(f"  {cause}/{axis} size {size:.4g}: {'right' if right else 'missed'} ({found}; "
              f"{time.perf_counter() - t0:.0f} s)", flush=True)
        if step == 0 and not right:
            return math.inf
        if step > 0:
            lo, hi = (lo, size) if right else (size, hi)
    return hi


def cases(causes, seeds: int, first_seed: int, factor: float):
    """(cause, axis, signed size, seed) for every cause, axis and sign.

    Parameters
    ----------
    causes : Iterable of str
        The causes.
    seeds : int
        Recordings per (cause, axis, sign).
    first_seed : int
        The first seed.
    factor : float
        Size over the detection limit.

    Returns
    -------
    list of tuple
    """
    out = []
    for cause in causes:
        axes = ("x",) if cause == "input_delay" else ("x", "y")
        signs = (1.0, -1.0) if cause in simulated_recordings.SIGNED_CAUSES else (1.0,)
        for axis in axes:
            for sign in signs:
                for _ in range(seeds):
                    out.append((cause, axis, sign * factor * LIMITS[cause], first_seed + len(out)))
    return out


def _limits(args) -> int:
    """`limits`: bisect each cause's limit, print the table; 0."""
    nominal = load_rig_params()
    record = recorder(args.plant)
    limits = {}
    for cause in args.causes:
        limits[cause] = bisect(record, nominal, cause, args.axis, args.seed, args.steps)
        print(f"{cause}/{args.axis}: limit {limits[cause]:.4g}", flush=True)
    print(f"| cause | axis | limit ({args.plant} plant, 30 s, seed {args.seed}) |")
    for cause, limit in limits.items():
        print(f"| {cause} | {args.axis} | {limit:.4g} |")
    return 0


def _sweep(args) -> int:
    """`sweep`: check every recording, print the counts; 0 if every one was judged right, else 1."""
    causes = list(CAUSES) if args.causes == ["all"] else args.causes
    nominal = load_rig_params()
    failures = 0
    for plant in args.plants:
        record = recorder(plant)
        ok = total = 0
        for i in range(args.clean):
            if i % args.parts != args.part:
                continue
            kind, seed = ("lqr", "hybrid")[i % 2], args.first_seed + i
            t0 = time.perf_counter()
            result = check(record(nominal, nominal, seed, kind), nominal)
            named = [c.label for c in result.named]
            total, ok = total + 1, ok + (not named)
            print(f"{plant} clean {kind} seed {seed}: {', '.join(named) or 'none'} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
        for n, (cause, axis, size, seed) in enumerate(cases(causes, args.seeds, args.first_seed + 500, args.factor)):
            if n % args.parts != args.part:
                continue
            truth, where, true = simulated_recordings.planted(nominal, cause, axis, size)
            t0 = time.perf_counter()
            rec = record(truth, nominal, seed, "cart_only" if cause in CART_ONLY else "lqr")
            right, found = named_right(check(rec, nominal), cause, where, true, nominal)
            total, ok = total + 1, ok + right
            shown = where if cause not in ANGLE_CAUSES else f"{where} ({axis})"
            print(f"{plant} {cause}/{shown} size {size:.4g} seed {seed}: {'right' if right else 'WRONG'} "
                  f"({found}; {time.perf_counter() - t0:.0f} s)", flush=True)
        print(f"{plant}: {ok} of {total} right", flush=True)
        failures += total - ok
    return 1 if failures else 0




def main(argv: list[str] | None = None) -> int:
    """Parse the command line and run `limits` or `sweep`.

    Parameters
    ----------
    argv : list of str or None
        Command-line arguments.

    Returns
    -------
    int
        The exit code.
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="mode", required=True)
    lim = sub.add_parser("limits", help="bisect the detection limits")
    lim.add_argument("--plant", choices=("suite", "second"), default="suite")
    lim.add_argument("--axis", choices=("x", "y"), default="x")
    lim.add_argument("--causes", nargs="*", choices=CAUSES, default=list(CAUSES))
    lim.add_argument("--seed", type=int, default=4100)
    lim.add_argument("--steps", type=int, default=4)
    swp = sub.add_parser("sweep", help="clean recordings and planted causes at a multiple of their limits")
    swp.add_argument("--plants", nargs="+", choices=("suite", "second"), default=["second"])
    swp.add_argument("--clean", type=int, default=0)
    swp.add_argument("--causes", nargs="*", default=[])
    swp.add_argument("--seeds", type=int, default=3)
    swp.add_argument("--first-seed", type=int, default=8000)
    swp.add_argument("--factor", type=float, default=2.0)
    swp.add_argument("--part", type=int, nargs=2, default=(0, 1), metavar=("I", "N"),
                     help="run every N-th recording from the I-th (0-based; the seeds stay those of the whole sweep)")
    args = ap.parse_args(argv)
    if args.mode == "sweep":
        args.part, args.parts = args.part
        if not 0 <= args.part < args.parts:
            ap.error("--part I N needs 0 <= I < N")
    return _limits(args) if args.mode == "limits" else _sweep(args)


if __name__ == "__main__":
    sys.exit(main())
