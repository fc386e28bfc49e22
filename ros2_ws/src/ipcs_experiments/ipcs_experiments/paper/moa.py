"""3. The maximum operation angle (MOA) of the hybrid controller and of the H-inf law alone, in process."""

from __future__ import annotations

import math
import time
from pathlib import Path

from .. import definitions as sc
from ..backends import IN_PROCESS
from ..results import ExperimentResult, Row, quiet
from ..searches import parallel_map, recovers, scan_largest

DESCRIPTION = "3. maximum operation angle, hybrid and H-inf alone (in process)"
STRATEGIES = (("hybrid", "hybrid controller"), ("hinf_only", "H-inf control alone"))


def _search(strategy: str, axis: str, step: float, resolution: float,
            duration: float) -> tuple[float, list[tuple[float, bool]]]:
    return scan_largest(lambda angle: recovers(sc.operation_angle(axis, angle, strategy, duration)),
                        step, math.degrees(sc.STOP_RAD), resolution)


def _text(angle: float) -> str:
    return "none" if angle <= 0.0 else f"{angle:.2f}"


def run(out_dir: Path, backend: str = IN_PROCESS, say=quiet, step_deg: float = 1.0, resolution_deg: float = 0.25,
        duration_s: float = 5.0) -> ExperimentResult:
    """The paper's MOA procedure per strategy and axis: up in steps to the first failure, then the edge.

    Parameters
    ----------
    out_dir, backend, say
        As for every experiment (ipcs_experiments.paper). Backend: only backends.IN_PROCESS (dozens of runs).
    step_deg, resolution_deg : float
        The scan's step and the edge's resolution (deg).
    duration_s : float
        The length of each release (s).

    Returns
    -------
    ExperimentResult
        data: moa_deg ((strategy, axis) -> deg), tried ((strategy, axis) -> [(deg, recovered)]).
    """
    if backend != IN_PROCESS:
        raise ValueError("moa: the search runs in process only (dozens of runs)")
    started = time.monotonic()
    jobs = [(s, a) for s, _label in STRATEGIES for a in ("x", "y")]
    say(f"moa: {len(jobs)} searches (up in {step_deg:g} deg steps to the first failure, then to "
        f"{resolution_deg:g} deg), in process")
    n = len(jobs)
    found = parallel_map(_search, [s for s, _ in jobs], [a for _, a in jobs], [step_deg] * n, [resolution_deg] * n,
                         [duration_s] * n)
    result = ExperimentResult("moa", "3. Maximum operation angle (MOA)", "in process (ipcs_sim.simulate)")
    values = {job: angle for job, (angle, _tried) in zip(jobs, found)}
    result.data["tried"] = {job: tried for job, (_angle, tried) in zip(jobs, found)}
    result.data["moa_deg"] = values
    for strategy, label in STRATEGIES:
        paper = sc.PAPER.moa_deg[strategy]
        result.rows.append(Row(f"MOA, {label} (X / Y)",
                               f"{_text(values[(strategy, 'x')])} / {_text(values[(strategy, 'y')])} deg",
                               f"{paper[0]:g} / {paper[1]:g} deg"))
    for axis in ("x", "y"):
        result.check(f"hybrid MOA larger than H-inf alone on {axis.upper()}",
                     values[("hybrid", axis)] > values[("hinf_only", axis)],
                     f"{_text(values[('hybrid', axis)])} vs {_text(values[('hinf_only', axis)])} deg")
    result.notes.append(
        f"Procedure: the rod is pushed slowly to the angle on one axis (the other upright) and let go there at rest, "
        f"the cart at rest, as the controller takes over; recovered means both angles within the H-inf region "
        f"over the last 1.5 s of {duration_s:g} s and no fault. As in the paper the angle goes up ({step_deg:g} deg "
        f"steps) until the controller first fails, then the edge is found to {resolution_deg:g} deg; the MOA is the "
        "largest angle below the first failure that recovered.")
    result.notes.append("The controller's switching thresholds shape these numbers: H-inf alone faults above "
                        "switching.fault_deg by design; the hybrid controller hands angles above fl_max_deg to "
                        "the swing-up law.")
    tried = [f"{s}/{a}: " + ", ".join(f"{v:.2f}{'+' if ok else '-'}" for v, ok in result.data["tried"][(s, a)])
             for s, a in jobs]
    result.notes.append("Angles tried (+ recovered, - not): " + "; ".join(tried) + ".")
    result.wall_time_s = time.monotonic() - started
    return result
