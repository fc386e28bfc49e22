"""2. Table VI: the steady-state errors of the seven compensation strategies, beside the paper's."""

from __future__ import annotations

import math
import time
from pathlib import Path

from .. import definitions as sc
from .. import metrics as m
from ..backends import IN_PROCESS, full_stack_notes, run_in_process, run_trace
from ..results import ExperimentResult, Row, quiet
from ..searches import parallel_map

DESCRIPTION = "2. Table VI: steady-state errors of the seven strategies (in process)"
FULL = "hinf_dob_tustin"
TUSTIN_TERMS = ("hinf_tustin_no_coulomb", "hinf_tustin_no_viscous", "hinf_tustin_no_stribeck")


def _sizes(errors: m.SteadyState) -> tuple[float, float]:
    """(x + y mm, theta + phi deg)."""
    return errors.x_mm + errors.y_mm, errors.theta_deg + errors.phi_deg


def _check_full_is_best(result: ExperimentResult, errors: dict, faults: dict) -> None:
    full = errors[FULL]
    others = [n for n in errors if n != FULL]
    position_best = all(full.x_mm <= errors[n].x_mm and full.y_mm <= errors[n].y_mm for n in others)
    angle_best = all(full.theta_deg <= errors[n].theta_deg + sc.DEG_PER_COUNT
                     and full.phi_deg <= errors[n].phi_deg + sc.DEG_PER_COUNT for n in others)
    result.check("full compensation (H-inf + DOB + Tustin) best: the smallest |x_e|max and |y_e|max of the seven, "
                 f"and angles within one encoder count ({sc.DEG_PER_COUNT:.2f} deg) of the smallest",
                 position_best and angle_best and faults[FULL] is None,
                 f"full: {full.theta_deg:.2f}/{full.phi_deg:.2f} deg, {full.x_mm:.2f}/{full.y_mm:.2f} mm")


def _check_the_papers_discussion(result: ExperimentResult, errors: dict) -> None:
    size = {name: _sizes(e) for name, e in errors.items()}
    coulomb = size["hinf_tustin_no_coulomb"]
    coulomb_most = all(coulomb[0] > size[n][0] and coulomb[1] >= size[n][1] for n in TUSTIN_TERMS[1:])
    result.check("Coulomb the most important Tustin term: dropping it costs more (x + y, theta + phi) than dropping "
                 "the viscous or the Stribeck term", coulomb_most,
                 "x+y mm, theta+phi deg: " + ", ".join(f"{n.removeprefix('hinf_tustin_')} {size[n][0]:.2f}, "
                                                        f"{size[n][1]:.2f}" for n in TUSTIN_TERMS))
    result.check("(the paper's discussion) Tustin compensation matters more than the DOB: H-inf + Tustin has "
                 "smaller position errors than H-inf + DOB", size["hinf_tustin"][0] < size["hinf_dob"][0],
                 f"{size['hinf_tustin'][0]:.2f} vs {size['hinf_dob'][0]:.2f} mm", required=False)
    improvement = size["hinf"][0] / size[FULL][0] if size[FULL][0] > 0 else math.inf
    result.rows.append(Row("improvement of the position error, H-inf alone / full compensation",
                           f"{improvement:.1f} x", f"more than {sc.PAPER.compensation_improvement_min:g} x"))


def run(out_dir: Path, backend: str = IN_PROCESS, say=quiet, settle_s: float = 8.0,
        window_s: float = 10.0) -> ExperimentResult:
    """Each strategy balances from 1 deg off upright; the errors are the largest after `settle_s`.

    Parameters
    ----------
    out_dir, backend, say
        As for every experiment (ipcs_experiments.paper). In process the strategies run two at a time;
        on the full stack one after the other.
    settle_s, window_s : float
        How long each strategy settles, and the window the errors are measured over (s).

    Returns
    -------
    ExperimentResult
        data: errors (strategy -> metrics.SteadyState), faults (strategy -> first fault time or None).
    """
    from ipcs_control.strategies import TABLE_VI

    from ..plots import axis_figure, table_vi_figure

    started = time.monotonic()
    paper = sc.PAPER.table_vi
    experiments = [sc.steady_state(name, settle_s, window_s) for name in TABLE_VI]
    say(f"table_vi: {len(experiments)} strategies, {settle_s + window_s:g} s each, {backend}")
    if backend == IN_PROCESS:
        traces = parallel_map(run_in_process, experiments)
        runs = [None] * len(traces)
    else:
        traces, runs = zip(*(run_trace(e, backend, out_dir, say) for e in experiments))
    result = ExperimentResult("table_vi", "2. Table VI: steady-state errors of the seven compensation strategies",
                              traces[0].backend)
    errors = {name: m.steady_state_errors(trace, settle_s) for name, trace in zip(TABLE_VI, traces)}
    faults = {name: m.first_fault_time(trace) for name, trace in zip(TABLE_VI, traces)}
    result.data.update(errors=errors, faults=faults)
    header = ["strategy", "theta/phi measured (deg)", "theta/phi paper (deg)", "x/y measured (mm)", "x/y paper (mm)"]
    rows = []
    for name in TABLE_VI:
        e, p = errors[name], paper[name]
        rows.append([p.label + ("" if faults[name] is None else f" (FAULT at {faults[name]:.2f} s)"),
                     f"{e.theta_deg:.2f} / {e.phi_deg:.2f}", f"{p.theta_deg:g} / {p.phi_deg:g}",
                     f"{e.x_mm:.2f} / {e.y_mm:.2f}", f"{p.x_mm:g} / {p.y_mm:g}"])
    result.tables.append((header, rows))
    _check_full_is_best(result, errors, faults)
    _check_the_papers_discussion(result, errors)
    result.notes.append(f"Each strategy starts 1 deg off upright on both axes, balances for {settle_s:g} s, and the "
                        f"errors are the largest over the next {window_s:g} s, as the encoders report them "
                        f"({sc.DEG_PER_COUNT:.2f} deg and {1e3 * sc.MM_PER_COUNT:.2f} um per count); the reference "
                        "is upright and the setpoint (0, 0).")
    result.figures.append(table_vi_figure(
        [(paper[n].label, (errors[n].theta_deg, errors[n].phi_deg, errors[n].x_mm, errors[n].y_mm), paper[n].errors)
         for n in TABLE_VI], out_dir / "table_vi.png"))
    for name, number, title in ((FULL, 11, "Figure 11: H-inf with friction compensation and DOB"),
                                ("hinf", 12, "Figure 12: H-inf without friction compensation and DOB")):
        result.figures.append(axis_figure(traces[TABLE_VI.index(name)], out_dir / f"fig{number}_{name}.png", title,
                                          start=settle_s))
    for stack_run, trace in zip(runs, traces):
        full_stack_notes(result, stack_run, trace)
    result.traces = dict(zip(TABLE_VI, traces))
    result.wall_time_s = time.monotonic() - started
    return result
