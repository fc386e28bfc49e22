"""8. The suite's own: the loop in real time from exactly upright at rest, the nodes' timing."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ipcs_control.controller_node import DIAGNOSTIC_NAME as CONTROLLER_STATUS
from ipcs_driver.driver_node import DIAGNOSTIC_NAME as DRIVER_STATUS
from ipcs_sim.rig_node import DIAGNOSTIC_NAME as RIG_STATUS

from .. import definitions as sc
from .. import metrics as m
from ..backends import FULL_STACK, single_run
from ..results import ExperimentResult, Row, fmt, quiet

DESCRIPTION = "8. real-time run from upright at rest, loop statistics (full stack, real time; --realtime-s)"
CLI_OPTIONS = {"realtime_s": "duration_s"}

LATENCY_NOTE = ("Latency is the card's view: from the rig sending a sample frame to the command frame for it "
                "arriving back (CAN hub -> driver -> DDS -> controller -> DDS -> driver -> CAN hub), cumulative "
                "over the run, from the rig's last /diagnostics. The rig's, the driver's and the controller's "
                "threads (DDS threads included) ask for SCHED_FIFO (their realtime_priority parameters); the CAN "
                "hub runs at normal priority. The machine is shared: other jobs' load shows here.")


def loop_statistics(stack_run) -> m.LoopStatistics:
    """The loop's statistics from a full-stack run's diagnostics; the controller's step p99 is its worst
    diagnostics period's.

    Parameters
    ----------
    stack_run : fullstack.FullStackRun
        The run.

    Returns
    -------
    LoopStatistics
        From the rig's, the driver's and the controller's last diagnostics.
    """
    controller = dict(stack_run.node_diagnostics(CONTROLLER_STATUS))
    p99s = [float(d["compute_time_p99_us"]) for d in stack_run.diagnostics_history(CONTROLLER_STATUS)
            if "compute_time_p99_us" in d]
    if p99s:
        controller["compute_time_p99_us"] = str(max(p99s))
    return m.loop_statistics(stack_run.node_diagnostics(RIG_STATUS), stack_run.node_diagnostics(DRIVER_STATUS),
                             controller)


def add_driver_row(result: ExperimentResult, stack_run) -> None:
    """A row with the driver's state and reason at the end of the run (none without diagnostics)."""
    driver = stack_run.node_diagnostics(DRIVER_STATUS)
    if driver:
        result.rows.append(Row("driver at the end (state: reason)",
                               f"{driver.get('state', '?')}: {driver.get('reason', '-')}", "armed"))


def run(out_dir: Path, backend: str = FULL_STACK, say=quiet, duration_s: float = 60.0) -> ExperimentResult:
    """`duration_s` in real time from exactly upright at rest (the rod stays put): the loop's figures.

    Parameters
    ----------
    out_dir, backend, say
        As for every experiment (ipcs_experiments.paper). Backend: only backends.FULL_STACK runs in real time.
    duration_s : float
        The run's length (s).

    Returns
    -------
    ExperimentResult
        data: stats (metrics.LoopStatistics), duration_s, samples (recorded), fault_time_s, trips_after_run.
    """
    if backend != FULL_STACK:
        raise ValueError("realtime: only the full stack runs in real time")
    experiment = sc.realtime(duration_s)
    one = single_run("realtime", f"8. {duration_s:g} s in real time: loop statistics", experiment, backend, out_dir,
                     say)
    result, trace, stack_run = one.result, one.trace, one.stack_run
    stats = loop_statistics(stack_run)
    period_us = 1e6 * experiment.params.sample_time_s
    rate = experiment.params.hardware.sample_rate_hz
    in_run = trace.mask(0.0, duration_s) & np.isfinite(trace.measured_state[:, 0])
    samples = int(np.count_nonzero(in_run))
    result.data.update(stats=stats, duration_s=duration_s, samples=samples)
    result.rows += [
        Row(f"samples from the driver in the {duration_s:g} s (recorded)", str(samples),
            f"{rate * duration_s:.0f} at {rate:g} Hz"),
        Row("rig ticks from its start to its last diagnostics", fmt(stats.samples, 0), "-"),
        Row("sample-to-command latency at the card p50 / p99 / p99.9 / max",
            f"{fmt(stats.latency_p50_us, 0)} / {fmt(stats.latency_p99_us, 0)} / {fmt(stats.latency_p999_us, 0)} / "
            f"{fmt(stats.latency_max_us, 0)} us", f"< {period_us:.0f} us (one sample)"),
        Row("rig tick lateness p99 / max", f"{fmt(stats.tick_lateness_p99_us, 0)} / "
            f"{fmt(stats.tick_lateness_max_us, 0)} us", "-"),
        Row("late rig ticks (> 0.5 ms) / overruns", f"{fmt(stats.late_ticks, 0)} / {fmt(stats.overruns, 0)}", "-"),
        Row("driver late cycles (> 1.5 periods between samples) / lost samples",
            f"{fmt(stats.late_cycles, 0)} / {fmt(stats.lost_samples, 0)}", "-"),
        Row("watchdog trips: driver / card", f"{fmt(stats.watchdog_trips, 0)} / {fmt(stats.card_watchdog_trips, 0)}",
            "0"),
        Row("driver trips of any kind (to the last diagnostics, 1.3 s after the run)", fmt(stats.faults, 0), "0"),
        Row("controller step p99 (worst 1 s diagnostics period)", f"{fmt(stats.compute_p99_us, 0)} us", "-"),
    ]
    add_driver_row(result, stack_run)
    fault = m.first_fault_time(trace, before=duration_s)
    result.data["fault_time_s"] = fault
    driver = stack_run.node_diagnostics(DRIVER_STATUS)
    result.check(f"the loop ran the whole {duration_s:g} s without a driver trip (a watchdog, sample or "
                 "heartbeat timeout, a limit: each puts the driver in FAULT)",
                 fault is None and not stack_run.ended_early,
                 "none" if fault is None else f"FAULT at t = {fault:.2f} s ({driver.get('reason', '?')})")
    result.data["trips_after_run"] = fault is None and stats.faults > 0
    result.check(f"at least 98 % of the {rate * duration_s:.0f} samples reached the driver and the recording",
                 samples >= 0.98 * rate * duration_s, str(samples))
    result.check("median sample-to-command latency below one sample period",
                 stats.latency_p50_us < period_us, f"{fmt(stats.latency_p50_us, 0)} us")
    result.notes.append("The run starts exactly upright at rest: the rod stays put on the joint's friction, so the "
                        "run measures the loop, not the balance (8b does that).")
    result.notes.append(LATENCY_NOTE)
    return one.finish()
