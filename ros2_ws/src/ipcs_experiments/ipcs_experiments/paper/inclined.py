"""7. The X axis inclined 10 deg, tracking 0.1 mm position steps (the paper's slot experiment)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import definitions as sc
from .. import metrics as m
from ..backends import FULL_STACK, single_run
from ..results import ExperimentResult, Row, fmt, quiet

DESCRIPTION = (f"7. X inclined {sc.PAPER.inclination_deg:g} deg, {sc.PAPER.tracking_step_mm:g} mm position steps "
               "(full stack, lockstep)")


def run(out_dir: Path, backend: str = FULL_STACK, say=quiet, steps: int = 5, hold_s: float = 1.5,
        settle_s: float = 3.0) -> ExperimentResult:
    """Balance on the incline, then step the X setpoint by 0.1 mm `steps` times.

    Parameters
    ----------
    out_dir, backend, say
        As for every experiment (ipcs_experiments.paper).
    steps : int
        How many 0.1 mm steps.
    hold_s, settle_s : float
        How long each level is held, and the settling before the first (s).

    Returns
    -------
    ExperimentResult
        data: balance (from 1 s on), levels (metrics.StepLevel), steady, mean_error_mm.
    """
    from ..plots import axis_figure

    paper = sc.PAPER
    what = f"X inclined {paper.inclination_deg:g} deg, {paper.tracking_step_mm:g} mm position steps"
    one = single_run("inclined", f"7. X axis inclined {paper.inclination_deg:g} deg, tracking "
                     f"{paper.tracking_step_mm:g} mm position steps", sc.inclined_tracking(steps, hold_s, settle_s),
                     backend, out_dir, say)
    result, trace, enter = one.result, one.trace, one.hinf_enter_deg
    held = m.balance(trace, 1.0, enter)
    levels = m.tracking_levels(trace, "x")
    stepping = [lv for lv in levels if lv.start_s >= settle_s - 1e-9]
    steady = m.steady_state_errors(trace, settle_s)
    mean_error = float(np.mean([lv.error_mm for lv in stepping])) if stepping else math.nan
    result.data.update(balance=held, levels=levels, steady=steady, mean_error_mm=mean_error)
    result.tables.append((["setpoint x_d (mm)", "mean x over the second half of the step (mm)", "error (mm)"],
                          [[f"{lv.setpoint_mm:.2f}", f"{lv.mean_mm:.3f}", f"{lv.error_mm:+.3f}"] for lv in levels]))
    result.rows += [
        Row("largest |theta| (from the vertical), |phi| during the run",
            f"{fmt(held.max_angle_deg)} deg", f"stable, ball kept in the {paper.slot_width_mm:g} mm slot (film)"),
        Row("|x_e|max while stepping (limit cycle)", f"{fmt(steady.x_mm)} mm",
            f"{paper.tracking_step_mm:g} mm steps tracked (film)"),
        Row(f"mean tracking error over the {paper.tracking_step_mm:g} mm steps", f"{fmt(mean_error, 3)} mm", "-"),
    ]
    result.check(f"balanced on the {paper.inclination_deg:g} deg incline (|angle| < {enter:g} deg from the vertical "
                 "from 1 s on, no fault)", held.balanced, f"max {fmt(held.max_angle_deg)} deg")
    resolved = bool(stepping) and all(abs(lv.error_mm) < 0.5 * paper.tracking_step_mm for lv in stepping)
    result.check(f"each {paper.tracking_step_mm:g} mm level held on average to better than half a step", resolved,
                 f"errors {', '.join(f'{lv.error_mm:+.3f}' for lv in stepping)} mm", required=False)
    result.notes.append(f"The table is tilted {paper.inclination_deg:g} deg about y (the +x end raised). The angle "
                        "encoders are referenced to the vertical, which is that far off the table's normal: the "
                        "simulated theta encoder carries the offset, so theta = 0 is the balance point. Gravity "
                        f"pulls the X stage downhill with a constant k0x g sin({paper.inclination_deg:g} deg) that "
                        "the DOB has to take up.")
    result.figures.append(axis_figure(trace, out_dir / "inclined.png", what, start=settle_s - 1.0))
    return one.finish()
