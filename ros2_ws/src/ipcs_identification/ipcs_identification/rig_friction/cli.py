"""`identify_fit DATA [DATA ...]`: fit Section 3's friction parameters to existing recordings.

Exit 0 with the parameter file and report written; 2 with one `identify_fit: error: ...` line on
bad input (unreadable data, no steady state, a ramp that never breaks away, a rod that never
settles, a base file that does not validate); 1 with one line on an internal error.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from typing import NoReturn

from ipcs_model.params import RigParamsError, default_params_path, load_rig_params

from ..model_check.data import ModelCheckInputError, load_recording, validate
from .fit import IdentificationInputError, identify
from .output import write_report

PROGRAM = "identify_fit"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        print(f"{PROGRAM}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def main(argv: list[str] | None = None) -> int:
    """Run `identify_fit`: load the recordings, fit them, write the parameter file and report.

    Parameters
    ----------
    argv : list of str, optional
        The arguments without the program name (default: `sys.argv[1:]`).

    Returns
    -------
    int
        0 on success, 2 on bad input (one `identify_fit: error:` line on stderr), 1 on an internal error.
    """
    parser = _Parser(prog=PROGRAM, description="Fit eqs. (5)-(8) to recordings of the identification sequence "
                     "(CSV t,x,y,theta,phi,u_x,u_y or rosbag2 with /ipcs/state and /ipcs/command).")
    parser.add_argument("data", nargs="+", help="recordings: the cart session and the joint session, any order")
    parser.add_argument("--params", help="base rig parameter file (default: the paper's)")
    parser.add_argument("--out", default="identification", help="output directory (default ./identification)")
    parser.add_argument("--breakaway-counts", type=int, default=2, help="breakaway threshold (default 2 counts)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an internal error")
    args = parser.parse_args(argv)
    try:
        if args.breakaway_counts < 1:
            raise IdentificationInputError(f"--breakaway-counts {args.breakaway_counts}: must be >= 1")
        base = args.params or str(default_params_path())
        params = load_rig_params(base)
        recordings = [validate(load_recording(path)) for path in args.data]
        result = identify(recordings, params, args.breakaway_counts)
        data = write_report(result, base, args.out, figures=not args.no_figures)
    except (IdentificationInputError, ModelCheckInputError, RigParamsError) as exc:
        print(f"{PROGRAM}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    except Exception as exc:  # an internal error: one line unless --debug
        if args.debug:
            traceback.print_exc()
        print(f"{PROGRAM}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    for name, b in data["branches"].items():
        print(f"{name}: Tc {b['coulomb_n']['value']:.4g} N, Ts {b['stiction_n']['value']:.4g} N, "
              f"v_s {b['stribeck_velocity_m_s']['value'] * 1e3:.3g} mm/s, "
              f"Td {b['viscous_n_s_per_m']['value']:.4g} N s/m",
              file=sys.stderr)
    for angle, j in data["joints"].items():
        print(f"{angle}: jc {j['joint_coulomb_n']['value']:.4g} N, jd {j['joint_viscous_kg_per_s']['value']:.4g} kg/s",
              file=sys.stderr)
    print(f"{PROGRAM}: wrote {args.out}/identified_params.yaml and {args.out}/report.md", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
