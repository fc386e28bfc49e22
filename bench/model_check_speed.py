"""How long the model check takes: 60 s and 10 min of 500 Hz closed-loop data, end to end.

    /tmp/trial/venv/bin/python bench/model_check_speed.py [--durations 60 600] [--keep DIR]

Each recording is a balancing run of the simulated rig (multisine cart setpoint, LQR balancer of
ipcs_identification.model_check.simulated_recordings) with a 40 mV DAC offset hidden on Y, written as CSV.  The time is
the whole command, `model_check REC.csv --out DIR`, in one process: reading the CSV, the residuals,
every candidate fitted, the held-out choice, the report and its plots (the simulation itself is not
timed; Python's start-up and imports are, after the first recording has loaded them).  Wall and CPU
time are both printed: on a shared machine the wall time includes waiting for the CPU.
The budget is 20 s of wall time for 60 s of data; the exit code is 1 if it is exceeded.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "ros2_ws" / "src"
for package in ("ipcs_model", "ipcs_sim"):
    sys.path.insert(0, str(SRC / package))

from ipcs_identification.model_check import data, simulated_recordings  # noqa: E402
from ipcs_identification.model_check.cli import main  # noqa: E402
from ipcs_model.params import load_rig_params  # noqa: E402

BUDGET_S = {60.0: 20.0}


def make_csv(seconds: float, path: Path) -> None:
    nominal = load_rig_params()
    truth = nominal.with_changes(imperfections=replace(
        nominal.imperfections, y=replace(nominal.imperfections.y, dac_offset_v=0.04)))
    data.write_csv(simulated_recordings.balancing_recording(truth, nominal, seconds, 3), path)


def main_bench() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[60.0, 600.0])
    ap.add_argument("--keep", help="keep the recordings and reports in this directory")
    args = ap.parse_args()
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="model_check_speed_"))
    work.mkdir(parents=True, exist_ok=True)
    over = False
    for seconds in args.durations:
        csv = work / f"balancing_{seconds:g}s.csv"
        t0 = time.perf_counter()
        make_csv(seconds, csv)
        sim_s = time.perf_counter() - t0
        out = work / f"report_{seconds:g}s"
        t0, c0 = time.perf_counter(), time.process_time()
        rc = main([str(csv), "--out", str(out), "--quiet"])
        took, cpu = time.perf_counter() - t0, time.process_time() - c0
        verdict = json.loads((out / "report.json").read_text())
        budget = BUDGET_S.get(seconds)
        over |= budget is not None and took > budget
        print(f"{seconds:6g} s of data ({int(seconds * 500)} samples): model check {took:6.1f} s wall, "
              f"{cpu:6.1f} s CPU "
              f"(exit {rc}, cause {verdict['cause']}/{verdict['axis']})"
              + (f", budget {budget:g} s" if budget else "") + f"   [simulating it took {sim_s:.1f} s]")
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main_bench())
