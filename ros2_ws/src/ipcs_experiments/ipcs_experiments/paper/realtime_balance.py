"""8b. Balancing in real time from 1 deg off upright, and how much input delay the controller tolerates."""

from __future__ import annotations

from pathlib import Path

from .. import definitions as sc
from .. import metrics as m
from ..backends import FULL_STACK, single_run
from ..results import ExperimentResult, Row, balance_detail, fmt, quiet
from ..searches import parallel_map, recovers
from .realtime_loop import LATENCY_NOTE, add_driver_row, loop_statistics

DESCRIPTION = "8b. balancing in real time from 1 deg (full stack) + input-delay tolerance (in process)"
DELAYS_S = (0.0, 0.5e-3, 1.0e-3, 1.5e-3, 2.0e-3)


def _balances_with_delay(delay_s: float, duration_s: float) -> bool:
    experiment = sc.with_input_delay(sc.realtime(duration_s, tilt_deg=1.0), delay_s).with_changes(mode="lockstep")
    return recovers(experiment)


def run(out_dir: Path, backend: str = FULL_STACK, say=quiet, duration_s: float = 10.0,
        delays: bool = True) -> ExperimentResult:
    """Balance in real time from 1 deg off upright; in process, the same start with an input delay.

    Parameters
    ----------
    out_dir, backend, say
        As for every experiment (ipcs_experiments.paper). Backend: only backends.FULL_STACK runs in real time.
    duration_s : float
        The real-time run's length (s).
    delays : bool
        Also run the in-process input-delay grid (DELAYS_S, 8 s each).

    Returns
    -------
    ExperimentResult
        data: balance (from 2 s on), stats (metrics.LoopStatistics), delay_outcomes (delay s -> balanced).
    """
    from ..plots import axis_figure

    if backend != FULL_STACK:
        raise ValueError("realtime_balance: only the full stack runs in real time")
    one = single_run("realtime_balance", f"8b. Balancing in real time ({duration_s:g} s from 1 deg)",
                     sc.realtime(duration_s, tilt_deg=1.0), backend, out_dir, say)
    result, trace, enter = one.result, one.trace, one.hinf_enter_deg
    held = m.balance(trace, 2.0, enter)
    stats = loop_statistics(one.stack_run)
    result.data.update(balance=held, stats=stats)
    result.rows += [
        Row("largest |angle| from 2 s on", f"{fmt(held.max_angle_deg)} deg", "balanced"),
        Row("sample-to-command latency at the card p50 / p99", f"{fmt(stats.latency_p50_us, 0)} / "
            f"{fmt(stats.latency_p99_us, 0)} us", "-"),
    ]
    add_driver_row(result, one.stack_run)
    result.check(f"balanced in real time (|angle| < {enter:g} deg from 2 s on, no fault)", held.balanced,
                 balance_detail(held))
    if delays:
        say("realtime_balance: the same start in process with an input delay of " +
            ", ".join(f"{d * 1e3:g}" for d in DELAYS_S) + " ms")
        outcomes = parallel_map(_balances_with_delay, DELAYS_S, [8.0] * len(DELAYS_S))
        result.data["delay_outcomes"] = dict(zip(DELAYS_S, outcomes))
        result.rows.append(Row("in process, the same start with a plant input delay of "
                               + " / ".join(f"{d * 1e3:g}" for d in DELAYS_S) + " ms beyond the card's sample: "
                               "balanced?", " / ".join("yes" if ok else "no" for ok in outcomes),
                               "the rig's own delay is not given"))
        result.notes.append("In lockstep the answer to sample k always reaches the card before tick k + 1 and acts "
                            "from there (the card's one sample, which the controller's design knows); in real time a "
                            "command that arrives after tick k + 1 acts a sample later still. The in-process rows "
                            "add such a delay to the plant (imperfections.input_delay_s) on top of the card's "
                            "sample, to show how much of it the controller tolerates.")
    result.notes.append(LATENCY_NOTE)
    result.figures.append(axis_figure(trace, out_dir / "realtime_balance.png",
                                      f"Balancing in real time, {duration_s:g} s"))
    return one.finish()
