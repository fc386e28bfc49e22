"""`ros2 run ipcs_identification model_check DATA [--params YAML] [--out DIR]`: the model check command.

Also `python -m ipcs_identification.model_check`.

Exit codes: 0 done (whatever the verdict), 2 bad input (one line on stderr), 1 an internal error
(one line; --debug shows the traceback).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ipcs_model.params import RigParamsError, load_rig_params

from .data import ModelCheckInputError, looks_like_friction_data

DEFAULT_OUT = "model_check_report"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="model_check",
        description="Compare the rig model with a recording: where it disagrees, the physical cause, "
                    "the fitted extension and what it gains on held-out data.")
    p.add_argument("data", nargs="+", help="recording: CSV (t,x,y,theta,phi,u_x,u_y; theta/phi optional) or a "
                                           "rosbag2 (directory or its .db3/.mcap); with --friction-map: force and "
                                           "velocity data (files or a directory)")
    p.add_argument("--params", help="rig parameter YAML of the model to check (default: the paper's values)")
    p.add_argument("--out", default=DEFAULT_OUT, help=f"output directory (default: ./{DEFAULT_OUT})")
    p.add_argument("--friction-map", action="store_true",
                   help="friction-map mode: fit Coulomb + viscous and Tustin maps to force/velocity data")
    p.add_argument("--mass", type=float, default=0.0,
                   help="friction-map mode, generic t,v,force CSV: moving mass (kg) whose inertia is removed")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.add_argument("--debug", action="store_true", help="show the traceback of an internal error")
    return p


def run(args: argparse.Namespace) -> int:
    """Run the check (or the friction map) the parsed arguments ask for and write the report.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 done.

    Raises
    ------
    ModelCheckInputError, RigParamsError
        On bad input (`main` turns these into exit code 2).
    """
    started = time.monotonic()

    def progress(msg: str) -> None:
        if not args.quiet:
            print(f"[model_check {time.monotonic() - started:5.1f} s] {msg}", file=sys.stderr, flush=True)

    out = Path(args.out)
    if args.friction_map or looks_like_friction_data(args.data):
        from .check_report import write_friction_report
        from .friction_map import analyse_friction_map, load_friction_data

        samples = load_friction_data(args.data, args.mass)
        progress(f"friction-map mode on {samples.source}: {len(samples.t)} samples")
        result = analyse_friction_map(samples)
        d = write_friction_report(result, out)
        g = d["gain"]
        progress(f"Coulomb + viscous {g['before']:.3g} N -> with Stribeck {g['after']:.3g} N "
                 f"(cross-validated RMS, reduction {100 * g['reduction']:.1f} %); report in {out}/")
        return 0
    if len(args.data) != 1:
        raise ModelCheckInputError(f"expected one recording, got {len(args.data)}: {' '.join(args.data)}")
    from .analysis import check, check_usable
    from .check_report import write_report
    from .data import load_recording

    params = load_rig_params(args.params)
    rec = load_recording(args.data[0])       # bad input fails here, before any progress line
    check_usable(rec, params)
    progress(f"read {args.data[0]}: {rec.n} samples, {rec.duration_s:.1f} s, "
             f"{'carts and pendulum' if rec.has_angles else 'cart only'}")
    result = check(rec, params, progress)
    progress("writing the report")
    d = write_report(result, out, args.data[0])
    if d["cause"] == "none":
        progress(f"verdict: none (no extension improves the held-out data significantly); report in {out}/")
    else:
        g = d["gain"]
        params_txt = ", ".join(f"{k}={v:.4g}" for k, v in d["parameters"].items())
        progress(f"verdict: {d['cause']} on {d['axis']} ({params_txt}); held-out residual "
                 f"{g['before']:.3g} -> {g['after']:.3g} ({100 * g['reduction']:.0f} % less); report in {out}/")
    return 0


def main(argv: list[str] | None = None) -> int:
    """The `model_check` command.

    Parameters
    ----------
    argv : list of str or None
        Arguments; None for sys.argv.

    Returns
    -------
    int
        Exit code: 0 done, 2 bad input, 1 internal error, 130 interrupted.
    """
    args = _parser().parse_args(argv)
    try:
        return run(args)
    except (ModelCheckInputError, RigParamsError) as exc:
        print(f"model_check: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("model_check: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not bad input: one line, the traceback on request
        if args.debug:
            raise
        print(f"model_check: internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
