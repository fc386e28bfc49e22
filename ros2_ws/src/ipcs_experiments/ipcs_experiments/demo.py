"""`demo` (`make demo`): the headline scenario on the simulated rig, the three nodes as separate processes.

Swing-up from the 18 deg stops, balance, two 9 V battery impacts, the 75 mm shift and back, in
lockstep over DDS and CAN, recorded to a rosbag2. Writes DIR/report.md (the measured numbers beside
the paper's), the PNG figures (Figures 10, 13, 14 and the whole run) and DIR/rosbag2. Progress
lines go to stderr. Exit code 0 when the run was made and the report written (the report says
which checks failed), 2 on bad arguments, 3 when the run could not be made.

Usage: demo [--out DIR] [--impulse NS]
  --out      default results/demo; an earlier demo there is replaced
  --impulse  the battery's impulse at the head (N s); default: a 45 g 9 V battery at 0.9 m/s,
             0.0405 N s (docs/experiments.md gives the reasons)
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import time
from pathlib import Path

PROGRAM = "demo"
DEMO_OUTPUTS = ("report.md", "rosbag2", "logs", "params", "run.json")


def clear_previous(out: Path) -> None:
    """Remove an earlier demo's outputs (only what a demo writes; anything else stops us)."""
    if not out.exists():
        return
    if not out.is_dir():
        raise ValueError(f"'{out}' exists and is not a directory")
    entries = list(out.iterdir())
    foreign = [e.name for e in entries if e.name not in DEMO_OUTPUTS and e.suffix != ".png"]
    if foreign:
        raise ValueError(f"'{out}' holds files a demo did not write ({foreign[0]}); choose another --out")
    for entry in entries:
        if entry.is_dir():
            shutil.rmtree(entry)
        else:
            entry.unlink()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("results/demo"), help="output directory")
    parser.add_argument("--impulse", type=float, default=None, help="battery impulse at the head (N s)")
    args, extra = parser.parse_known_args(sys.argv[1:] if argv is None else argv)
    unknown = (extra[:extra.index("--ros-args")] if "--ros-args" in extra else extra)
    if unknown:
        print(f"{PROGRAM}: error: unrecognized argument '{unknown[0]}'", file=sys.stderr)
        return 2
    from .definitions import BATTERY_IMPULSE_NS
    impulse = BATTERY_IMPULSE_NS if args.impulse is None else args.impulse
    if not (math.isfinite(impulse) and 0.0 <= impulse <= 1.0):
        print(f"{PROGRAM}: error: --impulse {impulse:g}: must be in [0, 1] N s", file=sys.stderr)
        return 2
    try:
        clear_previous(args.out)
    except ValueError as exc:
        print(f"{PROGRAM}: error: {exc}", file=sys.stderr)
        return 2
    from .fullstack import FullStackError
    from .paper import headline
    from .report import write_report
    from .results import Stopwatch

    say = Stopwatch()
    say("demo: swing-up, balance, two battery impacts, 75 mm shift, on rig + driver + controller (lockstep)")
    try:
        result = headline.run(args.out, say=say, impulse_ns=impulse)
    except FullStackError as exc:
        print(f"{PROGRAM}: error: {exc}", file=sys.stderr)
        return 3
    wall = time.monotonic() - say.start
    path = write_report([result], args.out / "report.md", "Demo: the headline scenario on the simulated rig",
                        wall_time_s=wall)
    for row in result.rows:
        say(f"  {row.quantity}: {row.measured}   [paper: {row.paper}]")
    failed = [c for c in result.checks if not c.passed and c.required]
    say(f"demo: {len(result.checks) - len(failed)}/{len(result.checks)} checks passed"
        + ("" if not failed else "; FAILED: " + "; ".join(c.description for c in failed)))
    say(f"demo: wrote {path}, {len(result.figures)} figures and {result.bag}; wall time {wall:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
