"""The demo's run (`make demo`): swing-up, balance, two battery impacts, the 75 mm shift, on the full stack.

Not in the registry: `demo` runs it (Figures 10, 13 and 14 in one run).
"""

from __future__ import annotations

import time
from pathlib import Path

from .. import definitions as sc
from .. import metrics as m
from ..backends import SingleRun
from ..results import ExperimentResult, Row, check_balanced_at_end, fmt, per_axis_s, quiet


def _undershoot_checks(result: ExperimentResult, undershoots: list[m.Undershoot]) -> None:
    for u in undershoots[:2]:
        # An undershoot smaller than the cart's own motion before the step cannot be told from it.
        visible = u.pre_step_ptp_mm < 1.0
        result.check(f"{u.axis.upper()}: the cart first moves against the {u.setpoint_step_mm:+.0f} mm shift",
                     u.undershoot_mm > max(u.pre_step_ptp_mm, sc.MM_PER_COUNT),
                     f"{u.undershoot_mm:.3f} mm" + ("" if visible else f"; not assessable here: the cart moved "
                                                    f"{u.pre_step_ptp_mm:.1f} mm p-p just before (limit cycle), "
                                                    "see the shift experiment, which starts at rest"),
                     required=visible)


def _figures(result: ExperimentResult, trace: m.Trace, out_dir: Path, first_impact: float, shift_start: float) -> None:
    from ..plots import axis_figure

    windows = [("demo_all.png", "The whole run", None, None),
               ("fig10_swing_up.png", "Figure 10: swing-up and balance", None, first_impact - 0.5),
               ("fig13_impacts.png", "Figure 13: 9 V battery impacts", first_impact - 1.0, shift_start),
               ("fig14_shift.png", f"Figure 14: {sc.PAPER.shift_mm:g} mm shift", shift_start - 0.5, None)]
    for name, title, start, end in windows:
        result.figures.append(axis_figure(trace, out_dir / name, title, start=start, end=end))


def run(out_dir: Path, say=quiet, swing_s: float = 6.0, impulse_ns: float = sc.BATTERY_IMPULSE_NS) -> ExperimentResult:
    """The headline scenario on the full stack in lockstep, recorded to out_dir/rosbag2.

    Parameters
    ----------
    out_dir : Path
        Where the report's figures, the recording and the logs go.
    say : callable
        Progress lines.
    swing_s : float
        How long the swing-up phase lasts before the balance (s).
    impulse_ns : float
        The battery's impulse at the head (N s).

    Returns
    -------
    ExperimentResult
        data: swing_up, before (balance before the first impact), steady, recoveries, undershoots, balance.
    """
    from ..fullstack import run_fullstack

    paper = sc.PAPER
    experiment = sc.headline(swing_s, impulse_ns)
    started = time.monotonic()
    stack_run = run_fullstack(experiment, out_dir, progress=say, label="demo")
    trace = stack_run.trace
    say("demo: measuring and plotting")
    one = SingleRun(experiment, ExperimentResult("demo", experiment.title, trace.backend), trace, stack_run, started)
    result, enter = one.result, one.hinf_enter_deg
    up = m.swing_up(trace, band_deg=enter)
    impulses = [e for e in trace.events if e.kind == "head_impulse"]
    first_impact = impulses[0].time_s if impulses else swing_s + 1.0
    before = m.balance(trace, max(0.0, first_impact - 1.0), enter, end=first_impact)
    steady = m.steady_state_errors(trace, max(0.0, first_impact - 1.0), first_impact)
    shift_start = experiment.setpoints[1][0]
    recoveries = m.impact_recoveries(trace, shift_start, sc.ANGLE_COUNT_RAD)
    undershoots = m.setpoint_undershoots(trace)
    full = paper.table_vi["hinf_dob_tustin"]
    result.rows += [
        Row("swing-up: H-inf law takes over for good (X / Y)",
            per_axis_s(up.hinf_time_s), "Figure 10 (time not printed)"),
        Row("balance in the 1 s before the first impact: |theta|/|phi| max, |x|/|y| max",
            f"{fmt(steady.theta_deg)}/{fmt(steady.phi_deg)} deg, {fmt(steady.x_mm)}/{fmt(steady.y_mm)} mm",
            f"Table VI: {full.theta_deg:g}/{full.phi_deg:g} deg, {full.x_mm:g}/{full.y_mm:g} mm"),
    ]
    for r in recoveries:
        result.rows.append(Row(f"battery at {r.time_s:.2f} s on {r.axis.upper()}: peak |angle|, recovery time",
                               f"{fmt(r.peak_angle_deg)} deg, {fmt(r.recovery_time_s, unit='s')}",
                               "Figure 13 (not printed)"))
    for u in undershoots:
        result.rows.append(Row(f"setpoint {u.setpoint_step_mm:+.0f} mm at {u.time_s:.2f} s on {u.axis.upper()}: "
                               "move against it",
                               f"{fmt(u.undershoot_mm, 2)} mm, {fmt(u.undershoot_time_s, unit='s')} after (the cart "
                               f"moved {fmt(u.pre_step_ptp_mm, 1)} mm p-p in the 0.5 s before)",
                               "non-minimum phase (Figure 14)"))
    result.check(f"swung up: both axes in the H-inf region before the first impact (|angle| < {enter:g} deg)",
                 before.balanced, f"max {fmt(before.max_angle_deg)} deg")
    for r in recoveries:
        result.check(f"recovers from the battery at {r.time_s:.2f} s", r.recovery_time_s is not None,
                     f"peak {fmt(r.peak_angle_deg)} deg")
    _undershoot_checks(result, undershoots)
    recorded = trace.completeness()
    result.check("every sample of the run recorded (rosbag2)", recorded == 1.0, f"{100 * recorded:.2f} %")
    final = check_balanced_at_end(result, trace, experiment.duration_s, enter)
    result.data.update(swing_up=up, before=before, steady=steady, recoveries=recoveries, undershoots=undershoots,
                       balance=final)
    estimate = (f" (the estimate for a {sc.BATTERY_MASS_KG * 1e3:.0f} g battery at {sc.BATTERY_SPEED_M_S:g} m/s, "
                "no bounce)" if impulse_ns == sc.BATTERY_IMPULSE_NS else
                f" (given with --impulse; the estimate for the battery is {sc.BATTERY_IMPULSE_NS:.4f} N s)")
    first_s, second_s = paper.battery_impact_times_s
    result.notes.append(f"The battery: J = {impulse_ns:.4f} N s at the head{estimate}, toward +x then +y, "
                        f"{first_s:g} s and {second_s:g} s into the balance as in Figure 13; the shift goes "
                        f"-{paper.shift_mm:g} mm on both axes and back 5 s later. A run whose driver stays in FAULT "
                        "for 1 s ends there; the later phases then do not happen.")
    _figures(result, trace, out_dir, first_impact, shift_start)
    return one.finish()
