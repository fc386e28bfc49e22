"""`experiments`: the paper's experiments on the simulated rig, with a markdown report beside the paper's numbers.

Usage:
  experiments [NAME ...] [--out DIR] [--realtime-s S] [--list]

NAME is any of `experiments --list` (default: all, in that order). Each experiment runs on one
backend: "full stack" (rig, driver and controller as separate processes over DDS and CAN, recorded
to a rosbag2 and read back) or "in process" (ipcs_sim.simulate: the same plant, estimator and
controller library without ROS, for the sweeps). The report says which produced each number.
Progress goes to stderr; the exit code is 0 when every check passed, 1 when a check failed, 2 on
bad arguments, 3 when a run could not be made or its trace does not cover what an experiment measures.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from . import registry
from .results import Stopwatch

PROGRAM = "experiments"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("names", nargs="*", metavar="NAME")
    parser.add_argument("--out", type=Path, default=Path("results/experiments"), help="output directory")
    parser.add_argument("--realtime-s", type=float, default=60.0, help="length of the real-time run (s)")
    parser.add_argument("--list", action="store_true", help="list the experiments and exit")
    return parser


def _argument_error(args: argparse.Namespace, extra: list[str]) -> str | None:
    """What is wrong with the arguments, as the one line the CLI prints; None when nothing is."""
    unknown = extra[:extra.index("--ros-args")] if "--ros-args" in extra else extra
    if unknown:
        return f"unrecognized argument '{unknown[0]}'"
    if args.list:
        return None
    unknown = [n for n in args.names if n not in registry.EXPERIMENT_NAMES]
    if unknown:
        return f"unknown experiment '{unknown[0]}' (known: {', '.join(registry.EXPERIMENT_NAMES)})"
    if not (math.isfinite(args.realtime_s) and 1.0 <= args.realtime_s <= 3600.0):
        return f"--realtime-s {args.realtime_s:g}: must be in [1, 3600]"
    if (args.out / "report.md").exists() or any(args.out.glob("*/rosbag2")):
        return f"'{args.out}' holds an earlier report or bags; choose another --out"
    return None


def main(argv: list[str] | None = None) -> int:
    """Run the named experiments (all by default) and write DIR/report.md.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: sys.argv[1:]; anything from --ros-args on is ROS's).

    Returns
    -------
    int
        0 all checks passed, 1 a check failed, 2 bad arguments, 3 a run could not be made.
    """
    args, extra = _parser().parse_known_args(sys.argv[1:] if argv is None else argv)
    error = _argument_error(args, extra)
    if error:
        print(f"{PROGRAM}: error: {error}", file=sys.stderr)
        return 2
    if args.list:
        for name, experiment in registry.experiments().items():
            print(f"{name:10s} {experiment.description}")
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    say = Stopwatch()
    results = []
    from .fullstack import FullStackError
    from .metrics import TraceCoverageError
    from .report import write_report
    for name in args.names or registry.EXPERIMENT_NAMES:
        experiment = registry.get(name)
        options = {keyword: getattr(args, option) for option, keyword in experiment.cli_options.items()}
        say(f"{name}: start")
        try:
            result = experiment(args.out, say=say, **options)
        except (FullStackError, TraceCoverageError) as exc:
            print(f"{PROGRAM}: error: {name}: {exc}", file=sys.stderr)
            return 3
        results.append(result)
        say(f"{name}: done in {result.wall_time_s:.1f} s, " + ("all checks passed" if result.passed else
            "FAILED: " + "; ".join(c.description for c in result.checks if not c.passed)))
    path = write_report(results, args.out / "report.md", "The paper's experiments on the simulated rig",
                        wall_time_s=time.monotonic() - say.start)
    say(f"report: {path}")
    return 0 if all(r.passed for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
