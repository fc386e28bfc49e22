"""6. The 50 g head 8 cm above the joint, with the controller designed for the 250 g head at 32 cm."""

from __future__ import annotations

from pathlib import Path

from .. import definitions as sc
from .. import metrics as m
from ..backends import FULL_STACK, single_run
from ..results import ExperimentResult, Row, balance_detail, fmt, quiet

DESCRIPTION = (f"6. {sc.PAPER.light_head[0]:g} g head at {sc.PAPER.light_head[1]:g} cm with the same controller "
               "(full stack, lockstep)")


def run(out_dir: Path, backend: str = FULL_STACK, say=quiet, duration_s: float = 8.0,
        impact_s: float = 3.0) -> ExperimentResult:
    """Balance the light head from 1 deg off upright, the battery toward +x at `impact_s`.

    Parameters
    ----------
    out_dir, backend, say
        As for every experiment (ipcs_experiments.paper).
    duration_s, impact_s : float
        The run's length and the impact time (s).

    Returns
    -------
    ExperimentResult
        data: before (balance from 1 s to the impact), balance (the last 2 s), recoveries, steady.
    """
    from ..plots import axis_figure

    (mass_g, height_cm), (typical_g, typical_cm) = sc.PAPER.light_head, sc.PAPER.typical_head
    one = single_run("head_50g", f"6. {mass_g:g} g head at {height_cm:g} cm, the same controller, battery impact",
                     sc.head_50g(duration_s, impact_s), backend, out_dir, say)
    result, trace, enter = one.result, one.trace, one.hinf_enter_deg
    before = m.balance(trace, 1.0, enter, end=impact_s)
    final = m.balance(trace, duration_s - 2.0, enter)
    recoveries = m.impact_recoveries(trace, duration_s, sc.ANGLE_COUNT_RAD)
    steady = m.steady_state_errors(trace, 1.0, impact_s)
    result.data.update(before=before, balance=final, recoveries=recoveries, steady=steady)
    result.rows += [
        Row("balanced before the impact (largest |angle| 1 s .. impact)",
            f"{'yes' if before.balanced else 'no'}, {fmt(before.max_angle_deg)} deg", "stable (film)"),
        Row("steady state before the impact, theta/phi and x/y",
            f"{fmt(steady.theta_deg)}/{fmt(steady.phi_deg)} deg, {fmt(steady.x_mm)}/{fmt(steady.y_mm)} mm", "-"),
    ]
    for r in recoveries:
        result.rows.append(Row(f"impact at {r.time_s:.2f} s: peak angle, recovery",
                               f"{fmt(r.peak_angle_deg)} deg, {fmt(r.recovery_time_s, unit='s')}", "recovers (film)"))
    result.rows.append(Row("balanced at the end", f"{'yes' if final.balanced else 'no'} "
                           f"(max {fmt(final.max_angle_deg)} deg" + (f", fault at {final.fault_time_s:.2f} s)"
                                                                     if final.fault_time_s is not None else ")"),
                           "yes"))
    result.check("balanced with the same controller before the impact", before.balanced,
                 f"max {fmt(before.max_angle_deg)} deg")
    result.check("balanced after the impact, to the end", final.balanced, balance_detail(final))
    result.notes.append(f"The simulated rig has the {mass_g:g} g head {height_cm:g} cm above the joint (ipcs_model/"
                        f"config/{sc.HEAD_50G_FILE}); the controller is unchanged, designed for the paper's "
                        f"{typical_g:g} g at {typical_cm:g} cm. The run starts 1 deg off upright on both axes, the "
                        "battery hits toward +x.")
    result.figures.append(axis_figure(trace, out_dir / "head_50g.png",
                                      f"{mass_g:g} g head at {height_cm:g} cm, same controller"))
    return one.finish()
