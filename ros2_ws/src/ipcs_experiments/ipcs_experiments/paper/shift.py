"""5. The 75 mm rapid shift backward and forward: the non-minimum phase undershoot (Figure 14)."""

from __future__ import annotations

from pathlib import Path

from .. import definitions as sc
from .. import metrics as m
from ..backends import FULL_STACK, single_run
from ..results import ExperimentResult, Row, check_balanced_at_end, fmt, quiet

DESCRIPTION = f"5. {sc.PAPER.shift_mm:g} mm rapid shift backward and forward, non-minimum phase (full stack, lockstep)"


def run(out_dir: Path, backend: str = FULL_STACK, say=quiet, first_s: float = sc.PAPER.shift_undershoot_times_s[0],
        back_s: float = sc.PAPER.shift_undershoot_times_s[1], duration_s: float = 15.0) -> ExperimentResult:
    """Both setpoints -75 mm at `first_s` and back at `back_s`; the cart's first move against each step.

    Parameters
    ----------
    out_dir, backend, say
        As for every experiment (ipcs_experiments.paper).
    first_s, back_s, duration_s : float
        The two setpoint changes and the run's length (s).

    Returns
    -------
    ExperimentResult
        data: undershoots (metrics.Undershoot per axis and step), balance (the last 2 s).
    """
    from ..plots import axis_figure

    paper = sc.PAPER
    one = single_run("shift", f"5. {paper.shift_mm:g} mm rapid shift backward and forward: non-minimum phase",
                     sc.shift(first_s, back_s, duration_s), backend, out_dir, say)
    result, trace, enter = one.result, one.trace, one.hinf_enter_deg
    steps = m.setpoint_undershoots(trace)
    for u in steps:
        seen_at = paper.shift_undershoot_times_s[0 if u.time_s < back_s - 0.1 else 1]
        result.rows.append(Row(f"setpoint {u.setpoint_step_mm:+.0f} mm at {u.time_s:.2f} s on {u.axis.upper()} (cart "
                               f"{u.step_mm:+.1f} mm from where it was): move against it",
                               f"{fmt(u.undershoot_mm, 2)} mm, peak {fmt(u.undershoot_time_s, unit='s')} after "
                               f"(cart moved {fmt(u.pre_step_ptp_mm, 2)} mm p-p before)",
                               f"undershoot at {seen_at:g} s (Figure 14)"))
        result.rows.append(Row(f"step at {u.time_s:.2f} s on {u.axis.upper()}: mean error over the last 1 s",
                               f"{fmt(u.final_error_mm, 1)} mm", "-"))
    for u in (u for u in steps if u.time_s < back_s - 0.1):
        result.check(f"{u.axis.upper()}: the cart first moves against the {u.setpoint_step_mm:+.0f} mm step "
                     "(undershoot opposite in sign to the shift, larger than its motion before the step and than "
                     "one count)",
                     u.undershoot_mm > max(u.pre_step_ptp_mm, sc.MM_PER_COUNT) and u.undershoot_time_s < 0.75,
                     f"{u.undershoot_mm:.3f} mm at {u.undershoot_time_s:.2f} s")
    final = check_balanced_at_end(result, trace, duration_s, enter)
    result.data.update(undershoots=steps, balance=final)
    result.notes.append(f"Both axes shift together, -{paper.shift_mm:g} mm at {first_s:g} s and back at {back_s:g} s, "
                        "as in Figure 14. The controller moves its position reference toward a new setpoint at "
                        "hinf.setpoint_rate_m_s, so the shift is a ramp of the reference, not a step of the force. "
                        "Undershoot: the largest move against the step within 1 s; the return step starts from "
                        "wherever the cart is, so its undershoot is hidden when the cart is still moving toward it.")
    result.figures.append(axis_figure(trace, out_dir / "fig14_shift.png",
                                      f"Figure 14: {paper.shift_mm:g} mm shift (non-minimum phase)"))
    return one.finish()
