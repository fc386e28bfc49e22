"""The two ways an experiment runs: in process (ipcs_sim.simulate, no ROS) or on the full stack
(fullstack.run_fullstack: rig, driver and controller as processes over DDS and CAN, recorded to a
rosbag2). Both give a metrics.Trace.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import metrics as m
from .definitions import Experiment
from .results import ExperimentResult
from .searches import hinf_enter_deg

FULL_STACK, IN_PROCESS = "full stack", "in process"


def run_in_process(experiment: Experiment) -> m.Trace:
    """The experiment with ipcs_sim.simulate: the same plant, estimator and controller library and the
    card's timing (the answer to sample k acts from tick k + 1), no ROS.

    Parameters
    ----------
    experiment : Experiment
        The run.

    Returns
    -------
    Trace
        Its arrays; measured positions and angles in whole encoder counts.
    """
    from ipcs_card.protocol import COMMAND_DELAY_SAMPLES
    from ipcs_control.hybrid_controller import HybridController
    from ipcs_model.params import load_rig_params
    from ipcs_model.sensors import resolutions
    from ipcs_sim.simulate import simulate

    controller = HybridController(load_rig_params(), dict(experiment.controller_config) or None,
                                  strategy=experiment.strategy)
    scenario = experiment.scenario()
    result = simulate(controller, scenario, experiment.duration_s, seed=experiment.seed,
                      command_delay_samples=COMMAND_DELAY_SAMPLES)
    measured = result.estimated_state.copy()
    measured[:, :4] = result.counts * np.array(resolutions(scenario.params))
    laws = np.stack([result.info["law_x"], result.info["law_y"]], axis=1)
    setpoint = np.array([scenario.setpoint_at(t) for t in result.t])
    events = []
    for event in experiment.events:
        vector = getattr(event, "impulse_ns", None) or getattr(event, "force_n", ())
        kind = "head_impulse" if hasattr(event, "impulse_ns") else "cart_force"
        for axis, value in zip(("x", "y"), vector[:2]):
            if value:
                events.append(m.AppliedEvent(event.time_s, kind, axis, float(value),
                                             float(getattr(event, "duration_s", 0.0) or 0.0)))
    return m.Trace(result.t, result.true_state, measured, result.volts, result.forces, laws, setpoint, events,
                   backend="in process (ipcs_sim.simulate)", meta={"experiment": experiment.name})


def run_trace(experiment: Experiment, backend: str, out_dir: Path, say) -> tuple[m.Trace, object | None]:
    """Run the experiment on `backend`: its trace and the full-stack run (None in process).

    Parameters
    ----------
    experiment : Experiment
        The run.
    backend : str
        FULL_STACK or IN_PROCESS.
    out_dir : Path
        The full stack records to out_dir / experiment.name.
    say : callable
        Progress lines.

    Returns
    -------
    tuple
        (Trace, fullstack.FullStackRun or None).
    """
    if backend == IN_PROCESS:
        say(f"{experiment.name}: in process, {experiment.duration_s:g} s")
        return run_in_process(experiment), None
    if backend != FULL_STACK:
        raise ValueError(f"backend {backend!r}: must be {FULL_STACK!r} or {IN_PROCESS!r}")
    from .fullstack import run_fullstack
    run = run_fullstack(experiment, out_dir / experiment.name, progress=say)
    return run.trace, run


def _shown(path: Path) -> str:
    """A path as the report shows it: relative to the working directory when inside it."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def full_stack_notes(result: ExperimentResult, run, trace: m.Trace) -> None:
    """The recording's notes (bag, completeness, early end, where the disturbances landed); nothing in process.

    Parameters
    ----------
    result : ExperimentResult
        Gets the notes and the bag.
    run : fullstack.FullStackRun or None
        The full-stack run.
    trace : Trace
        Its trace.
    """
    if run is None:
        return
    result.bag = run.bag
    result.notes.append(f"Recorded in `{_shown(run.bag)}` ({sum(run.message_counts.values())} messages); "
                        f"{100 * trace.completeness():.2f} % of the samples have both the true and the measured state; "
                        f"wall time {run.wall_time_s:.1f} s.")
    if run.ended_early:
        result.notes.append(f"The run ended early: {run.ended_early}.")
    planned = {(round(e.time_s, 3)) for e in run.experiment.events}
    if trace.events and planned:
        landed = ", ".join(f"{e.time_s:.3f} s ({e.axis})" for e in trace.events)
        result.notes.append(f"Disturbances landed at t = {landed} (planned "
                            + ", ".join(f"{t:g} s" for t in sorted(planned)) + "): the full stack applies them "
                            "through the rig's service at the sample it is handling when the call arrives.")


@dataclass
class SingleRun:
    """An experiment of one run, between running it and handing back its result."""

    experiment: Experiment
    result: ExperimentResult
    trace: m.Trace
    stack_run: object | None
    started_s: float

    @property
    def hinf_enter_deg(self) -> float:
        return hinf_enter_deg(self.experiment)

    def finish(self) -> ExperimentResult:
        """The result, with the recording's notes, the trace (as "run") and the wall time."""
        full_stack_notes(self.result, self.stack_run, self.trace)
        self.result.traces["run"] = self.trace
        self.result.wall_time_s = time.monotonic() - self.started_s
        return self.result


def single_run(name: str, title: str, experiment: Experiment, backend: str, out_dir: Path, say) -> SingleRun:
    """Run one experiment and open its (still empty) result.

    Parameters
    ----------
    name, title : str
        The result's registry name and report title.
    experiment : Experiment
        The run.
    backend : str
        FULL_STACK or IN_PROCESS.
    out_dir : Path
        Where the full stack records.
    say : callable
        Progress lines.

    Returns
    -------
    SingleRun
        The run, its trace and the result to fill in; `finish()` closes it.
    """
    started = time.monotonic()
    trace, run = run_trace(experiment, backend, out_dir, say)
    return SingleRun(experiment, ExperimentResult(name, title, trace.backend), trace, run, started)

