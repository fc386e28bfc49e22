"""`experiments`: the paper's experiments on the simulated rig, with a markdown report beside the paper's numbers.

Usage:
  experiments [NAME ...] [--out DIR] [--realtime-s S] [--list]

NAME is any of: swing_up, table_vi, moa, impacts, shift, head_50g, inclined, realtime (default: all).
Each experiment runs on one backend: "full stack" (rig, driver and controller as separate processes
over DDS and CAN, recorded to a rosbag2 and read back) or "in process" (ipcs_sim.simulate: the same
plant, estimator and controller library without ROS, for the sweeps). The report says which
produced each number. Progress goes to stderr; the exit code is 0 when every check passed, 1 when a
check failed, 2 on bad arguments, 3 when a run could not be made.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import definitions as sc
from . import metrics as m
from .definitions import Experiment

PROGRAM = "experiments"
FULL_STACK, IN_PROCESS = "full stack", "in process"
SIM_WORKERS = 2                         # the machine's cores


def _resolutions() -> tuple[float, float]:
    from ipcs_model.params import load_rig_params
    from ipcs_model.sensors import angle_rad_per_count, cart_metres_per_count
    params = load_rig_params()
    return math.degrees(angle_rad_per_count(params)), 1e3 * cart_metres_per_count(params)


DEG_PER_COUNT, MM_PER_COUNT = _resolutions()     # one encoder count: angle (deg), cart (mm)


class Stopwatch:
    """Progress lines on stderr: `[  12.3 s] message`."""

    def __init__(self, stream=None) -> None:
        self.start = time.monotonic()
        self.stream = stream or sys.stderr

    def __call__(self, message: str) -> None:
        print(f"[{time.monotonic() - self.start:7.1f} s] {message}", file=self.stream, flush=True)


def _quiet(_message: str) -> None:
    pass


@dataclass
class Check:
    description: str
    passed: bool
    detail: str = ""
    required: bool = True        # False: reported beside the others, not part of the verdict


@dataclass
class Row:
    quantity: str
    measured: str
    paper: str


@dataclass
class ExperimentResult:
    name: str
    title: str
    backend: str
    rows: list[Row] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    bag: Path | None = None
    wall_time_s: float = 0.0
    data: dict = field(default_factory=dict)          # the measured values, for tests and tables
    traces: dict[str, m.Trace] = field(default_factory=dict)
    tables: list[tuple[list[str], list[list[str]]]] = field(default_factory=list)   # extra (header, rows)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks if c.required)

    def check(self, description: str, passed: bool, detail: str = "", required: bool = True) -> bool:
        self.checks.append(Check(description, bool(passed), detail, required))
        return bool(passed)


def fmt(value, digits: int = 2, unit: str = "") -> str:
    if value is None:
        return "never"
    if isinstance(value, float) and not math.isfinite(value):
        return "n/a"   # not measured: the run did not get there
    return f"{value:.{digits}f}{(' ' + unit) if unit else ''}"


# ---------------------------------------------------------------- the in-process backend

def run_in_process(experiment: Experiment) -> m.Trace:
    """The experiment with ipcs_sim.simulate: the same plant, estimator and controller library and the
    card's timing (the answer to sample k acts from tick k + 1), no ROS."""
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


def _run_many(experiments: Sequence[Experiment], workers: int = SIM_WORKERS) -> list[m.Trace]:
    """In-process runs side by side (spawned workers: safe whatever this process has loaded)."""
    if len(experiments) == 1 or workers <= 1:
        return [run_in_process(e) for e in experiments]
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(run_in_process, experiments))


def _one_run(experiment: Experiment, backend: str, out_dir: Path, say, name: str, title: str):
    """An experiment of one run: its result (still empty), the trace, the full-stack run (or None), the start time."""
    started = time.monotonic()
    trace, run = _run(experiment, backend, out_dir, say)
    return ExperimentResult(name, title, trace.backend), trace, run, started


def _close(result: ExperimentResult, run, trace: m.Trace, started: float) -> ExperimentResult:
    _full_stack_notes(result, run, trace)
    result.traces["run"] = trace
    result.wall_time_s = time.monotonic() - started
    return result


def _run(experiment: Experiment, backend: str, out_dir: Path, say) -> tuple[m.Trace, object | None]:
    if backend == IN_PROCESS:
        say(f"{experiment.name}: in process, {experiment.duration_s:g} s")
        return run_in_process(experiment), None
    from .fullstack import run_fullstack
    run = run_fullstack(experiment, out_dir / experiment.name, progress=say)
    return run.trace, run


def _hinf_enter_deg(experiment: Experiment) -> float:
    from ipcs_control.design import controller_config
    return controller_config(dict(experiment.controller_config) or None)["switching"]["hinf_enter_deg"]


def _balance_detail(b: m.Balance) -> str:
    if b.coverage == 0.0:
        text = f"the run ended before {b.start_s:g} s"
    else:
        text = f"max {fmt(b.max_angle_deg)} deg"
        if b.coverage < 1.0:
            text += f", {100 * b.coverage:.1f} % of the window recorded"
    if b.fault_time_s is not None:
        text += f", fault (controller or driver) at {b.fault_time_s:.2f} s"
    return text


def _per_axis_s(values: dict) -> str:
    return f"{fmt(values['x'], unit='s')} / {fmt(values['y'], unit='s')}"


def _shown(path: Path) -> str:
    """A path as the report shows it: relative to the working directory when inside it."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _full_stack_notes(result: ExperimentResult, run, trace: m.Trace) -> None:
    if run is None:
        return
    result.bag = run.bag
    result.notes.append(f"Recorded in `{_shown(run.bag)}` ({sum(run.message_counts.values())} messages); "
                        f"{100 * trace.completeness():.2f} % of the samples have both the true and the measured state; "
                        f"wall time {run.wall_time_s:.1f} s.")
    if run.ended_early:
        result.notes.append(f"The run ended early: {run.ended_early}.")
    late = [e for e in trace.events]
    planned = {(round(e.time_s, 3)) for e in run.experiment.events}
    if late and planned:
        landed = ", ".join(f"{e.time_s:.3f} s ({e.axis})" for e in late)
        result.notes.append(f"Disturbances landed at t = {landed} (planned "
                            + ", ".join(f"{t:g} s" for t in sorted(planned)) + "): the full stack applies them "
                            "through the rig's service at the sample it is handling when the call arrives.")


# ---------------------------------------------------------------- 1. swing-up

def swing_up(out_dir: Path, backend: str = FULL_STACK, say=_quiet, duration_s: float = 8.0) -> ExperimentResult:
    experiment = sc.swing_up(duration_s)
    result, trace, run, started = _one_run(experiment, backend, out_dir, say,
                                           "swing_up",
                                           "1. Swing-up from rest at the 18 deg stops, both axes, then balance")
    enter = _hinf_enter_deg(experiment)
    up = m.swing_up(trace, band_deg=enter)
    final = m.balance(trace, duration_s - 3.0, enter)
    excursion = {a: 1e3 * m.nanmax_abs(trace.measured_state[:, m.AXIS_INDEX[a]]) for a in ("x", "y")}
    result.data.update(swing_up=up, balance=final, excursion_mm=excursion)
    result.rows += [
        Row("H-inf law takes over for good (X / Y)", _per_axis_s(up.hinf_time_s), "Figure 10 (time not printed)"),
        Row(f"angle within {enter:g} deg for good (X / Y)",
            _per_axis_s(up.settle_time_s), "-"),
        Row("largest cart excursion (X / Y)", f"{fmt(excursion['x'], 1)} mm / {fmt(excursion['y'], 1)} mm",
            "within the 320 mm travel"),
        Row("largest |angle| over the last 3 s", f"{fmt(final.max_angle_deg)} deg", "balanced (Figure 10)"),
    ]
    result.check(f"balanced after the swing-up: |theta|, |phi| < {enter:g} deg (the H-inf region) over the last 3 s, "
                 "no fault", final.balanced, _balance_detail(final))
    result.check("both axes in the H-inf law over the last 3 s", final.hinf_share > 0.99,
                 f"{100 * final.hinf_share:.1f} % of the samples")
    result.figures.append(_figure(trace, out_dir / "fig10_swing_up.png", "Figure 10: swing-up and balance"))
    return _close(result, run, trace, started)


def _figure(trace: m.Trace, path: Path, title: str, **kwargs) -> Path:
    from .plots import axis_figure
    return axis_figure(trace, path, title, **kwargs)


# ---------------------------------------------------------------- 2. Table VI

def table_vi(out_dir: Path, backend: str = IN_PROCESS, say=_quiet, settle_s: float = 8.0,
             window_s: float = 10.0) -> ExperimentResult:
    from ipcs_control.strategies import TABLE_VI

    started = time.monotonic()
    experiments = [sc.steady_state(name, settle_s, window_s) for name in TABLE_VI]
    say(f"table_vi: {len(experiments)} strategies, {settle_s + window_s:g} s each, {backend}")
    if backend == IN_PROCESS:
        traces = _run_many(experiments)
        runs = [None] * len(traces)
    else:
        traces, runs = zip(*(_run(e, backend, out_dir, say) for e in experiments))
    result = ExperimentResult("table_vi", "2. Table VI: steady-state errors of the seven compensation strategies",
                              traces[0].backend)
    errors = {name: m.steady_state_errors(trace, settle_s) for name, trace in zip(TABLE_VI, traces)}
    faults = {name: m.first_fault_time(trace) for name, trace in zip(TABLE_VI, traces)}
    result.data.update(errors=errors, faults=faults)
    header = ["strategy", "theta/phi measured (deg)", "theta/phi paper (deg)", "x/y measured (mm)", "x/y paper (mm)"]
    rows = []
    for name in TABLE_VI:
        e, p = errors[name], sc.PAPER_TABLE_VI[name]
        rows.append([sc.TABLE_VI_LABELS[name] + ("" if faults[name] is None else f" (FAULT at {faults[name]:.2f} s)"),
                     f"{e.theta_deg:.2f} / {e.phi_deg:.2f}", f"{p[0]:g} / {p[1]:g}",
                     f"{e.x_mm:.2f} / {e.y_mm:.2f}", f"{p[2]:g} / {p[3]:g}"])
    result.tables.append((header, rows))
    full = errors["hinf_dob_tustin"]
    others = [n for n in TABLE_VI if n != "hinf_dob_tustin"]
    position_best = all(full.x_mm <= errors[n].x_mm and full.y_mm <= errors[n].y_mm for n in others)
    angle_best = all(full.theta_deg <= errors[n].theta_deg + DEG_PER_COUNT
                     and full.phi_deg <= errors[n].phi_deg + DEG_PER_COUNT for n in others)
    result.check("full compensation (H-inf + DOB + Tustin) best: the smallest |x_e|max and |y_e|max of the seven, "
                 "and angles within one encoder count (0.05 deg) of the smallest",
                 position_best and angle_best and faults["hinf_dob_tustin"] is None,
                 f"full: {full.theta_deg:.2f}/{full.phi_deg:.2f} deg, {full.x_mm:.2f}/{full.y_mm:.2f} mm")

    def size(name: str) -> tuple[float, float]:
        e = errors[name]
        return e.x_mm + e.y_mm, e.theta_deg + e.phi_deg

    coulomb = size("hinf_tustin_no_coulomb")
    coulomb_most = all(coulomb[0] > size(n)[0] and coulomb[1] >= size(n)[1]
                       for n in ("hinf_tustin_no_viscous", "hinf_tustin_no_stribeck"))
    result.check("Coulomb the most important Tustin term: dropping it costs more (x + y, theta + phi) than dropping "
                 "the viscous or the Stribeck term", coulomb_most,
                 "x+y mm, theta+phi deg: " + ", ".join(f"{n.removeprefix('hinf_tustin_')} {size(n)[0]:.2f}, "
                                                        f"{size(n)[1]:.2f}"
                                                        for n in ("hinf_tustin_no_coulomb", "hinf_tustin_no_viscous",
                                                                  "hinf_tustin_no_stribeck")))
    tustin_vs_dob = size("hinf_tustin")[0] < size("hinf_dob")[0]
    result.check("(the paper's discussion) Tustin compensation matters more than the DOB: H-inf + Tustin has "
                 "smaller position errors than H-inf + DOB", tustin_vs_dob,
                 f"{size('hinf_tustin')[0]:.2f} vs {size('hinf_dob')[0]:.2f} mm", required=False)
    improvement = size("hinf")[0] / size("hinf_dob_tustin")[0] if size("hinf_dob_tustin")[0] > 0 else math.inf
    result.rows.append(Row("improvement of the position error, H-inf alone / full compensation",
                           f"{improvement:.1f} x", "more than 7 x"))
    result.notes.append(f"Each strategy starts 1 deg off upright on both axes, balances for {settle_s:g} s, and the "
                        f"errors are the largest over the next {window_s:g} s, as the encoders report them "
                        f"(0.05 deg and 1.25 um per count); the reference is upright and the setpoint (0, 0).")
    from .plots import table_vi_figure
    result.figures.append(table_vi_figure(
        [(sc.TABLE_VI_LABELS[n], (errors[n].theta_deg, errors[n].phi_deg, errors[n].x_mm, errors[n].y_mm),
          sc.PAPER_TABLE_VI[n]) for n in TABLE_VI], out_dir / "table_vi.png"))
    for name, title in (("hinf_dob_tustin", "Figure 11: H-inf with friction compensation and DOB"),
                        ("hinf", "Figure 12: H-inf without friction compensation and DOB")):
        result.figures.append(_figure(traces[TABLE_VI.index(name)], out_dir / f"fig{11 if name != 'hinf' else 12}_"
                                      f"{name}.png", title, start=settle_s))
    for run, trace in zip(runs, traces):
        _full_stack_notes(result, run, trace)
    result.traces = dict(zip(TABLE_VI, traces))
    result.wall_time_s = time.monotonic() - started
    return result


# ---------------------------------------------------------------- 3. maximum operation angle

class _Fell(Exception):
    """The controller faulted: the outcome of a search run is known, the rest need not be simulated."""


class _StopOnFault:
    def __init__(self, controller) -> None:
        self.controller = controller

    def step(self, t, state, setpoint):
        forces = self.controller.step(t, state, setpoint)
        if m.LAW_FAULT in (self.controller.last_info["law_x"], self.controller.last_info["law_y"]):
            raise _Fell()
        return forces


def _recovers(experiment: Experiment) -> bool:
    from ipcs_control.hybrid_controller import HybridController
    from ipcs_model.params import load_rig_params
    from ipcs_sim.simulate import simulate

    controller = HybridController(load_rig_params(), dict(experiment.controller_config) or None,
                                  strategy=experiment.strategy)
    try:
        result = simulate(_StopOnFault(controller), experiment.scenario(), experiment.duration_s, experiment.seed)
    except _Fell:
        return False
    window = result.t >= experiment.duration_s - 1.5
    bound = math.radians(_hinf_enter_deg(experiment))
    angles = result.counts[window, 2:] * math.radians(DEG_PER_COUNT)
    return bool(np.all(np.abs(angles) < bound))


def scan_largest(predicate, step: float, top: float, resolution: float) -> tuple[float, list[tuple[float, bool]]]:
    """The paper's procedure: raise the angle in `step`s up to `top` until the first failure, then bisect
    between the last success and it to `resolution`. Returns the largest angle below the first failure that
    recovered (0 if even `step` failed) and every (angle, outcome) tried."""
    tried: list[tuple[float, bool]] = []
    good = 0.0
    angle = step
    bad = None
    while angle <= top + 1e-9:
        ok = bool(predicate(angle))
        tried.append((angle, ok))
        if not ok:
            bad = angle
            break
        good = angle
        angle = min(top, angle + step) if angle < top else top + step
    if bad is not None:
        low = good
        while bad - low > resolution + 1e-9:
            mid = 0.5 * (low + bad)
            ok = bool(predicate(mid))
            tried.append((mid, ok))
            if ok:
                low = good = mid
            else:
                bad = mid
    return good, tried


def _moa_search(job: tuple[str, str, float, float, float]) -> tuple[float, list[tuple[float, bool]]]:
    strategy, axis, step, resolution, duration = job
    return scan_largest(lambda angle: _recovers(sc.operation_angle(axis, angle, strategy, duration)),
                        step, math.degrees(sc.STOP_RAD), resolution)


def moa(out_dir: Path, backend: str = IN_PROCESS, say=_quiet, step_deg: float = 1.0, resolution_deg: float = 0.25,
        duration_s: float = 5.0) -> ExperimentResult:
    if backend != IN_PROCESS:
        raise ValueError("moa: the search runs in process only (dozens of runs)")
    started = time.monotonic()
    jobs = [(s, a, step_deg, resolution_deg, duration_s) for s in ("hybrid", "hinf_only") for a in ("x", "y")]
    say(f"moa: {len(jobs)} searches (up in {step_deg:g} deg steps to the first failure, then to "
        f"{resolution_deg:g} deg), in process")
    with ProcessPoolExecutor(SIM_WORKERS, mp_context=multiprocessing.get_context("spawn")) as pool:
        found = list(pool.map(_moa_search, jobs))
    result = ExperimentResult("moa", "3. Maximum operation angle (MOA)", "in process (ipcs_sim.simulate)")
    values = {}
    for (strategy, axis, _s, _r, _d), (angle, tried) in zip(jobs, found):
        values[(strategy, axis)] = angle
        result.data.setdefault("tried", {})[(strategy, axis)] = tried
    result.data["moa_deg"] = values
    for strategy, label in (("hybrid", "hybrid controller"), ("hinf_only", "H-inf control alone")):
        paper = sc.PAPER_MOA_DEG[strategy]
        result.rows.append(Row(f"MOA, {label} (X / Y)",
                               f"{_moa_text(values[(strategy, 'x')])} / {_moa_text(values[(strategy, 'y')])} deg",
                               f"{paper[0]:g} / {paper[1]:g} deg"))
    for axis in ("x", "y"):
        result.check(f"hybrid MOA larger than H-inf alone on {axis.upper()}",
                     values[("hybrid", axis)] > values[("hinf_only", axis)],
                     f"{_moa_text(values[('hybrid', axis)])} vs {_moa_text(values[('hinf_only', axis)])} deg")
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
             for s, a, _s, _r, _d in jobs]
    result.notes.append("Angles tried (+ recovered, - not): " + "; ".join(tried) + ".")
    result.wall_time_s = time.monotonic() - started
    return result


def _moa_text(angle: float) -> str:
    return "none" if angle <= 0.0 else f"{angle:.2f}"


# ---------------------------------------------------------------- 4. battery impacts

def _survives_impulse(job: tuple[str, float]) -> bool:
    axis, impulse = job
    experiment = sc.Experiment(f"impulse_{axis}_{impulse:g}", "impulse tolerance", 5.0,
                               events=(sc.battery(1.0, axis, impulse_ns=impulse),))
    return _recovers(experiment)


def _largest_impulse(axis: str, resolution_ns: float) -> tuple[float, list[tuple[float, bool]]]:
    return m.bisect_largest(lambda j: _survives_impulse((axis, j)), resolution_ns, 0.2, resolution_ns)


def impulse_tolerance(resolution_ns: float = 0.005) -> dict[str, tuple[float, list[tuple[float, bool]]]]:
    """The largest head impulse (N s) the hybrid controller recovers from, per axis, in process."""
    with ProcessPoolExecutor(SIM_WORKERS, mp_context=multiprocessing.get_context("spawn")) as pool:
        found = list(pool.map(_largest_impulse, ("x", "y"), (resolution_ns, resolution_ns)))
    return dict(zip(("x", "y"), found))


def impacts(out_dir: Path, backend: str = FULL_STACK, say=_quiet, impulse_ns: float = sc.BATTERY_IMPULSE_NS,
            first_s: float = 1.0, second_s: float = 9.9, duration_s: float = 14.0,
            tolerance: bool = True) -> ExperimentResult:
    experiment = sc.impacts(first_s, second_s, duration_s, impulse_ns)
    result, trace, run, started = _one_run(experiment, backend, out_dir, say,
                                           "impacts", "4. 9 V battery impact on the head at 1 s and 9.9 s")
    if tolerance:
        say("impacts: the largest impulse the controller recovers from, in process")
        limits = impulse_tolerance()
        result.data["tolerance_ns"] = {axis: value for axis, (value, _tried) in limits.items()}
        result.rows.append(Row("largest head impulse recovered from, upright at rest, X / Y (in process)",
                               f"{limits['x'][0]:.3f} / {limits['y'][0]:.3f} N s",
                               f"a 9 V battery (estimate: {impulse_ns:.3f} N s)"))
        result.notes.append("Impulse tolerance (in process, bisection to 0.005 N s on 0.005-0.2 N s, impact at 1 s "
                            "from upright at rest, recovered = no fault and within the H-inf region over the last "
                            "1.5 s of 5 s): " + "; ".join(
                                f"{a.upper()}: " + ", ".join(f"{v:.3f}{'+' if ok else '-'}" for v, ok in tried)
                                for a, (_v, tried) in limits.items()) + ".")
    recoveries = impact_recoveries(trace, duration_s)
    enter = _hinf_enter_deg(experiment)
    final = m.balance(trace, duration_s - 2.0, enter)
    result.data.update(recoveries=recoveries, balance=final)
    for r in recoveries:
        result.rows += [
            Row(f"impact at {r.time_s:.2f} s on {r.axis.upper()}: peak |{m.ANGLE_NAME[r.axis]}|",
                f"{fmt(r.peak_angle_deg)} deg, {fmt(r.peak_time_s, unit='s')} after", "Figure 13 (not printed)"),
            Row(f"impact at {r.time_s:.2f} s on {r.axis.upper()}: recovery time",
                f"{fmt(r.recovery_time_s, unit='s')} (band {fmt(r.band_deg)} deg)", "Figure 13 (not printed)"),
            Row(f"impact at {r.time_s:.2f} s on {r.axis.upper()}: peak cart excursion",
                f"{fmt(r.peak_position_mm, 1)} mm", "-"),
        ]
    for r in recoveries:
        result.check(f"recovers from the impact at {r.time_s:.2f} s (finite recovery time)",
                     r.recovery_time_s is not None, f"peak {fmt(r.peak_angle_deg)} deg")
    result.check(f"balanced at the end (|angle| < {enter:g} deg over the last 2 s, no fault)", final.balanced,
                 _balance_detail(final))
    from ipcs_control.impulse_analysis import head_impulse_response
    from ipcs_model.params import load_rig_params

    paper = load_rig_params()
    bounds = {axis: head_impulse_response(paper, axis) for axis in ("x", "y")}
    half = 0.5 * paper.hardware.table_travel_m
    result.rows.append(Row("largest head impulse the H-inf law absorbs within the half table, X / Y "
                           "(linear model)",
                           " / ".join(f"{bounds[a].admissible_impulse_ns(half):.3f}" for a in ("x", "y")) + " N s",
                           "Figure 13 recovers"))
    result.notes.append(
        f"Impulse: a 9 V battery (~{sc.BATTERY_MASS_KG * 1e3:.0f} g) meeting the head at ~{sc.BATTERY_SPEED_M_S:g} m/s "
        f"and stopping there hands over J = m v = {impulse_ns:.4f} N s, horizontal, at the head. The paper gives no "
        "speed; on the linear model the paper's H-inf law moves the cart "
        + " / ".join(f"{bounds[a].excursion_m_per_ns:.2f}" for a in ("x", "y"))
        + f" m per N s (X / Y), so a blow above {min(b.admissible_impulse_ns(half) for b in bounds.values()):.3f} N s "
        "would take the cart to the table's end, and Figure 13 shows recovery. The first blow pushes toward +x, the "
        "second toward +y.")
    result.notes.append("Recovery time: from the impact until the angle stays for 1 s within the band it kept "
                        "before the impact or in the 2 s before the next event (whichever is wider), plus one "
                        "encoder count.")
    result.figures.append(_figure(trace, out_dir / "fig13_impacts.png", "Figure 13: 9 V battery impacts"))
    return _close(result, run, trace, started)


def impact_recoveries(trace: m.Trace, end_s: float) -> list[m.Recovery]:
    """Per head impulse in the trace: peak and recovery, the band from before the impact and from the
    steady window that ends at the next event (or the end of the run)."""
    impulses = [e for e in trace.events if e.kind == "head_impulse"]
    out = []
    for k, event in enumerate(impulses):
        stop = impulses[k + 1].time_s if k + 1 < len(impulses) else end_s
        steady = trace.mask(stop - 2.0, stop)
        angle = trace.angle(event.axis)
        steady_band = m.nanmax_abs(angle[steady]) if steady.any() else 0.0
        pre = trace.mask(event.time_s - 1.0, event.time_s)
        pre_band = m.nanmax_abs(angle[pre]) if pre.any() else 0.0
        extra = max(0.0, steady_band - pre_band) if math.isfinite(steady_band) else 0.0
        out.append(m.recovery(trace, event.time_s, event.axis, end=stop, before_s=1.0, hold_s=1.0,
                              margin_rad=math.radians(DEG_PER_COUNT) + extra))
    return out


# ---------------------------------------------------------------- 5. 75 mm shift

def shift(out_dir: Path, backend: str = FULL_STACK, say=_quiet, first_s: float = 0.4, back_s: float = 10.4,
          duration_s: float = 15.0) -> ExperimentResult:
    experiment = sc.shift(first_s, back_s, duration_s)
    result, trace, run, started = _one_run(experiment, backend, out_dir, say,
                                           "shift", "5. 75 mm rapid shift backward and forward: non-minimum phase")
    steps = shift_undershoots(trace)
    enter = _hinf_enter_deg(experiment)
    final = m.balance(trace, duration_s - 2.0, enter)
    result.data.update(undershoots=steps, balance=final)
    for u in steps:
        result.rows.append(Row(f"setpoint {u.setpoint_step_mm:+.0f} mm at {u.time_s:.2f} s on {u.axis.upper()} (cart "
                               f"{u.step_mm:+.1f} mm from where it was): move against it",
                               f"{fmt(u.undershoot_mm, 2)} mm, peak {fmt(u.undershoot_time_s, unit='s')} after "
                               f"(cart moved {fmt(u.pre_step_ptp_mm, 2)} mm p-p before)",
                               f"undershoot at {'0.4' if u.time_s < 5 else '10.4'} s (Figure 14)"))
        result.rows.append(Row(f"step at {u.time_s:.2f} s on {u.axis.upper()}: mean error over the last 1 s",
                               f"{fmt(u.final_error_mm, 1)} mm", "-"))
    first = [u for u in steps if u.time_s < back_s - 0.1]
    for u in first:
        result.check(f"{u.axis.upper()}: the cart first moves against the {u.setpoint_step_mm:+.0f} mm step "
                     "(undershoot opposite in sign to the shift, larger than its motion before the step and than "
                     "one count)",
                     u.undershoot_mm > max(u.pre_step_ptp_mm, MM_PER_COUNT) and u.undershoot_time_s < 0.75,
                     f"{u.undershoot_mm:.3f} mm at {u.undershoot_time_s:.2f} s")
    result.check(f"balanced at the end (|angle| < {enter:g} deg over the last 2 s, no fault)", final.balanced,
                 _balance_detail(final))
    result.notes.append("Both axes shift together, -75 mm at 0.4 s and back at 10.4 s, as in Figure 14. The "
                        "controller moves its position reference toward a new setpoint at hinf.setpoint_rate_m_s, "
                        "so the shift is a ramp of the reference, not a step of the force. Undershoot: the largest "
                        "move against the step within 1 s; the return step starts from wherever the cart is, so "
                        "its undershoot is hidden when the cart is still moving toward it.")
    result.figures.append(_figure(trace, out_dir / "fig14_shift.png", "Figure 14: 75 mm shift (non-minimum phase)"))
    return _close(result, run, trace, started)


def shift_undershoots(trace: m.Trace) -> list[m.Undershoot]:
    changes = np.flatnonzero(np.any(np.diff(trace.setpoint, axis=0) != 0, axis=1)) + 1
    out = []
    for c in changes:
        t = float(trace.t[c])
        for axis in ("x", "y"):
            i = m.AXIS_INDEX[axis]
            if trace.setpoint[c, i] != trace.setpoint[c - 1, i] and t >= trace.t[0] + 0.5:
                out.append(m.undershoot(trace, t, axis))
    return out


# ---------------------------------------------------------------- 6. 50 g head at 8 cm

def head_50g(out_dir: Path, backend: str = FULL_STACK, say=_quiet, duration_s: float = 8.0,
             impact_s: float = 3.0) -> ExperimentResult:
    experiment = sc.head_50g(duration_s, impact_s)
    result, trace, run, started = _one_run(experiment, backend, out_dir, say,
                                           "head_50g", "6. 50 g head at 8 cm, the same controller, battery impact")
    enter = _hinf_enter_deg(experiment)
    before = m.balance(trace, 1.0, enter, end=impact_s)
    final = m.balance(trace, duration_s - 2.0, enter)
    recoveries = impact_recoveries(trace, duration_s)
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
    result.check("balanced after the impact, to the end", final.balanced, _balance_detail(final))
    result.notes.append("The simulated rig has the 50 g head 8 cm above the joint (ipcs_model/config/"
                        "head_50g_8cm.yaml); the controller is unchanged, designed for the paper's 250 g at 32 cm. "
                        "The run starts 1 deg off upright on both axes, the battery hits toward +x.")
    result.figures.append(_figure(trace, out_dir / "head_50g.png", "50 g head at 8 cm, same controller"))
    return _close(result, run, trace, started)


# ---------------------------------------------------------------- 7. inclined table, 0.1 mm steps

def inclined(out_dir: Path, backend: str = FULL_STACK, say=_quiet, steps: int = 5, hold_s: float = 1.5,
             settle_s: float = 3.0) -> ExperimentResult:
    experiment = sc.inclined_tracking(steps, hold_s, settle_s)
    result, trace, run, started = _one_run(experiment, backend, out_dir, say,
                                           "inclined", "7. X axis inclined 10 deg, tracking 0.1 mm position steps")
    enter = _hinf_enter_deg(experiment)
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
            f"{fmt(held.max_angle_deg)} deg", "stable, ball kept in the 22 mm slot (film)"),
        Row("|x_e|max while stepping (limit cycle)", f"{fmt(steady.x_mm)} mm", "0.1 mm steps tracked (film)"),
        Row("mean tracking error over the 0.1 mm steps", f"{fmt(mean_error, 3)} mm", "-"),
    ]
    result.check(f"balanced on the 10 deg incline (|angle| < {enter:g} deg from the vertical from 1 s on, no fault)",
                 held.balanced, f"max {fmt(held.max_angle_deg)} deg")
    resolved = bool(stepping) and all(abs(lv.error_mm) < 0.5 * sc.TRACKING_STEP_M * 1e3 for lv in stepping)
    result.check("each 0.1 mm level held on average to better than half a step", resolved,
                 f"errors {', '.join(f'{lv.error_mm:+.3f}' for lv in stepping)} mm", required=False)
    result.notes.append("The table is tilted 10 deg about y (the +x end raised). The angle encoders are referenced "
                        "to the vertical, which is 10 deg off the table's normal: the simulated theta encoder "
                        "carries that offset, so theta = 0 is the balance point. Gravity pulls the X stage "
                        "downhill with a constant k0x g sin(10 deg) that the DOB has to take up.")
    result.figures.append(_figure(trace, out_dir / "inclined.png", "X inclined 10 deg, 0.1 mm steps",
                                  start=settle_s - 1.0))
    return _close(result, run, trace, started)


# ---------------------------------------------------------------- 8. real time

def realtime(out_dir: Path, backend: str = FULL_STACK, say=_quiet, duration_s: float = 60.0) -> ExperimentResult:
    """The loop alone: real time from exactly upright at rest (the rod stays put), the nodes' timing."""
    if backend != FULL_STACK:
        raise ValueError("realtime: only the full stack runs in real time")
    experiment = sc.realtime(duration_s)
    result, trace, run, started = _one_run(experiment, backend, out_dir, say,
                                           "realtime", f"8. {duration_s:g} s in real time: loop statistics")
    stats = _loop_statistics(run)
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
    _driver_row(result, run)
    fault = m.first_fault_time(trace, before=duration_s)
    result.data["fault_time_s"] = fault
    driver = run.node_diagnostics("driver")
    result.check(f"the loop ran the whole {duration_s:g} s without a driver trip (a watchdog, sample or "
                 "heartbeat timeout, a limit: each puts the driver in FAULT)", fault is None and not run.ended_early,
                 "none" if fault is None else f"FAULT at t = {fault:.2f} s ({driver.get('reason', '?')})")
    result.data["trips_after_run"] = fault is None and stats.faults > 0
    result.check(f"at least 98 % of the {rate * duration_s:.0f} samples reached the driver and the recording",
                 samples >= 0.98 * rate * duration_s, str(samples))
    result.check("median sample-to-command latency below one sample period",
                 stats.latency_p50_us < period_us, f"{fmt(stats.latency_p50_us, 0)} us")
    result.notes.append("The run starts exactly upright at rest: the rod stays put on the joint's friction, so the "
                        "run measures the loop, not the balance (8b does that).")
    result.notes.append(LATENCY_NOTE)
    return _close(result, run, trace, started)


LATENCY_NOTE = ("Latency is the card's view: from the rig sending a sample frame to the command frame for it "
                "arriving back (CAN hub -> driver -> DDS -> controller -> DDS -> driver -> CAN hub), cumulative "
                "over the run, from the rig's last /diagnostics. The rig's, the driver's and the controller's "
                "threads (DDS threads included) ask for SCHED_FIFO (their realtime_priority parameters); the CAN "
                "hub runs at normal priority. The machine is shared: other jobs' load shows here.")


def _loop_statistics(run) -> m.LoopStatistics:
    # The controller reports its step times per diagnostics period: the worst period's p99.
    controller = dict(run.node_diagnostics("controller"))
    p99s = [float(d["compute_time_p99_us"]) for d in run.diagnostics_history("controller")
            if "compute_time_p99_us" in d]
    if p99s:
        controller["compute_time_p99_us"] = str(max(p99s))
    return m.loop_statistics(run.node_diagnostics("rig"), run.node_diagnostics("driver"), controller)


def _driver_row(result: ExperimentResult, run) -> None:
    driver = run.node_diagnostics("driver")
    if driver:
        result.rows.append(Row("driver at the end (state: reason)",
                               f"{driver.get('state', '?')}: {driver.get('reason', '-')}", "armed"))


def _balances_with_delay(job: tuple[float, float]) -> bool:
    delay_s, duration_s = job
    experiment = sc.with_input_delay(sc.realtime(duration_s, tilt_deg=1.0), delay_s).with_changes(mode="lockstep")
    return _recovers(experiment)


def realtime_balance(out_dir: Path, backend: str = FULL_STACK, say=_quiet, duration_s: float = 10.0,
                     delays: bool = True) -> ExperimentResult:
    """Balancing in real time: from 1 deg off upright, with the real-time loop's latency."""
    if backend != FULL_STACK:
        raise ValueError("realtime_balance: only the full stack runs in real time")
    experiment = sc.realtime(duration_s, tilt_deg=1.0)
    result, trace, run, started = _one_run(experiment, backend, out_dir, say,
                                           "realtime_balance",
                                           f"8b. Balancing in real time ({duration_s:g} s from 1 deg)")
    enter = _hinf_enter_deg(experiment)
    held = m.balance(trace, 2.0, enter)
    stats = _loop_statistics(run)
    result.data.update(balance=held, stats=stats)
    result.rows += [
        Row("largest |angle| from 2 s on", f"{fmt(held.max_angle_deg)} deg", "balanced"),
        Row("sample-to-command latency at the card p50 / p99", f"{fmt(stats.latency_p50_us, 0)} / "
            f"{fmt(stats.latency_p99_us, 0)} us", "-"),
    ]
    _driver_row(result, run)
    result.check(f"balanced in real time (|angle| < {enter:g} deg from 2 s on, no fault)", held.balanced,
                 _balance_detail(held))
    if delays:
        grid = (0.0, 0.5e-3, 1.0e-3, 1.5e-3, 2.0e-3)
        say("realtime_balance: the same start in process with an input delay of " +
            ", ".join(f"{d * 1e3:g}" for d in grid) + " ms")
        with ProcessPoolExecutor(SIM_WORKERS, mp_context=multiprocessing.get_context("spawn")) as pool:
            outcomes = list(pool.map(_balances_with_delay, [(d, 8.0) for d in grid]))
        result.data["delay_outcomes"] = dict(zip(grid, outcomes))
        result.rows.append(Row("in process, the same start with a plant input delay of 0 / 0.5 / 1 / 1.5 / 2 ms "
                               "beyond the card's sample: balanced?",
                               " / ".join("yes" if ok else "no" for ok in outcomes),
                               "the rig's own delay is not given"))
        result.notes.append("In lockstep the answer to sample k always reaches the card before tick k + 1 and acts "
                            "from there (the card's one sample, which the controller's design knows); in real time a "
                            "command that arrives after tick k + 1 acts a sample later still. The in-process rows "
                            "add such a delay to the plant (imperfections.input_delay_s) on top of the card's "
                            "sample, to show how much of it the controller tolerates.")
    result.notes.append(LATENCY_NOTE)
    result.figures.append(_figure(trace, out_dir / "realtime_balance.png", f"Balancing in real time, "
                                  f"{duration_s:g} s"))
    return _close(result, run, trace, started)


# ---------------------------------------------------------------- the demo's headline run

def headline(out_dir: Path, say=_quiet, swing_s: float = 6.0,
             impulse_ns: float = sc.BATTERY_IMPULSE_NS) -> ExperimentResult:
    """`make demo`: swing-up, balance, two battery impacts, the 75 mm shift, on the full stack in lockstep."""
    from .fullstack import run_fullstack

    experiment = sc.headline(swing_s, impulse_ns)
    started = time.monotonic()
    run = run_fullstack(experiment, out_dir, progress=say, label="demo")
    trace = run.trace
    say("demo: measuring and plotting")
    result = ExperimentResult("demo", experiment.title, trace.backend)
    enter = _hinf_enter_deg(experiment)
    up = m.swing_up(trace, band_deg=enter)
    impulses = [e for e in trace.events if e.kind == "head_impulse"]
    first_impact = impulses[0].time_s if impulses else swing_s + 1.0
    before = m.balance(trace, max(0.0, first_impact - 1.0), enter, end=first_impact)
    steady = m.steady_state_errors(trace, max(0.0, first_impact - 1.0), first_impact)
    shift_start = experiment.setpoints[1][0]
    recoveries = impact_recoveries(trace, shift_start)
    undershoots = shift_undershoots(trace)
    final = m.balance(trace, experiment.duration_s - 2.0, enter)
    result.data.update(swing_up=up, before=before, steady=steady, recoveries=recoveries, undershoots=undershoots,
                       balance=final)
    result.rows += [
        Row("swing-up: H-inf law takes over for good (X / Y)",
            _per_axis_s(up.hinf_time_s), "Figure 10 (time not printed)"),
        Row("balance in the 1 s before the first impact: |theta|/|phi| max, |x|/|y| max",
            f"{fmt(steady.theta_deg)}/{fmt(steady.phi_deg)} deg, {fmt(steady.x_mm)}/{fmt(steady.y_mm)} mm",
            "Table VI: 0.1/0.1 deg, 1.4/1.2 mm"),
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
    for u in undershoots[:2]:
        # An undershoot smaller than the cart's own motion before the step cannot be told from it.
        visible = u.pre_step_ptp_mm < 1.0
        result.check(f"{u.axis.upper()}: the cart first moves against the {u.setpoint_step_mm:+.0f} mm shift",
                     u.undershoot_mm > max(u.pre_step_ptp_mm, MM_PER_COUNT),
                     f"{u.undershoot_mm:.3f} mm" + ("" if visible else f"; not assessable here: the cart moved "
                                                    f"{u.pre_step_ptp_mm:.1f} mm p-p just before (limit cycle), "
                                                    "see the shift experiment, which starts at rest"),
                     required=visible)
    result.check(f"balanced at the end (|angle| < {enter:g} deg over the last 2 s, no fault)", final.balanced,
                 _balance_detail(final))
    estimate = (f" (the estimate for a {sc.BATTERY_MASS_KG * 1e3:.0f} g battery at {sc.BATTERY_SPEED_M_S:g} m/s, "
                "no bounce)" if impulse_ns == sc.BATTERY_IMPULSE_NS else
                f" (given with --impulse; the estimate for the battery is {sc.BATTERY_IMPULSE_NS:.4f} N s)")
    result.notes.append(f"The battery: J = {impulse_ns:.4f} N s at the head{estimate}, toward +x then +y, 1 s and "
                        "9.9 s into the balance as in Figure 13; the shift goes -75 mm on both axes and back 5 s "
                        "later. A run whose driver stays in FAULT for 1 s ends there; the later phases then do "
                        "not happen.")
    windows = [("demo_all.png", "The whole run", None, None),
               ("fig10_swing_up.png", "Figure 10: swing-up and balance", None, first_impact - 0.5),
               ("fig13_impacts.png", "Figure 13: 9 V battery impacts", first_impact - 1.0, shift_start),
               ("fig14_shift.png", "Figure 14: 75 mm shift", shift_start - 0.5, None)]
    for name, title, start, end in windows:
        result.figures.append(_figure(trace, out_dir / name, title, start=start, end=end))
    return _close(result, run, trace, started)


DESCRIPTIONS = {
    "swing_up": "1. swing-up from the 18 deg stops, both axes, then balance (full stack, lockstep)",
    "table_vi": "2. Table VI: steady-state errors of the seven strategies (in process)",
    "moa": "3. maximum operation angle, hybrid and H-inf alone (in process)",
    "impacts": "4. 9 V battery on the head at 1 s and 9.9 s (full stack, lockstep) + impulse tolerance (in process)",
    "shift": "5. 75 mm rapid shift backward and forward, non-minimum phase (full stack, lockstep)",
    "head_50g": "6. 50 g head at 8 cm with the same controller (full stack, lockstep)",
    "inclined": "7. X inclined 10 deg, 0.1 mm position steps (full stack, lockstep)",
    "realtime": "8. real-time run from upright at rest, loop statistics (full stack, real time; --realtime-s)",
    "realtime_balance": "8b. balancing in real time from 1 deg (full stack) + input-delay tolerance (in process)",
}
EXPERIMENTS: dict[str, Callable[..., ExperimentResult]] = {
    "swing_up": swing_up, "table_vi": table_vi, "moa": moa, "impacts": impacts, "shift": shift,
    "head_50g": head_50g, "inclined": inclined, "realtime": realtime, "realtime_balance": realtime_balance,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("names", nargs="*", metavar="NAME")
    parser.add_argument("--out", type=Path, default=Path("results/experiments"), help="output directory")
    parser.add_argument("--realtime-s", type=float, default=60.0, help="length of the real-time run (s)")
    parser.add_argument("--list", action="store_true", help="list the experiments and exit")
    args, extra = parser.parse_known_args(sys.argv[1:] if argv is None else argv)
    unknown = (extra[:extra.index("--ros-args")] if "--ros-args" in extra else extra)
    if unknown:
        print(f"{PROGRAM}: error: unrecognized argument '{unknown[0]}'", file=sys.stderr)
        return 2
    if args.list:
        for name, text in DESCRIPTIONS.items():
            print(f"{name:10s} {text}")
        return 0
    unknown = [n for n in args.names if n not in EXPERIMENTS]
    if unknown:
        print(f"{PROGRAM}: error: unknown experiment '{unknown[0]}' (known: {', '.join(EXPERIMENTS)})", file=sys.stderr)
        return 2
    if not (math.isfinite(args.realtime_s) and 1.0 <= args.realtime_s <= 3600.0):
        print(f"{PROGRAM}: error: --realtime-s {args.realtime_s:g}: must be in [1, 3600]", file=sys.stderr)
        return 2
    out = args.out
    if (out / "report.md").exists() or any(out.glob("*/rosbag2")):
        print(f"{PROGRAM}: error: '{out}' holds an earlier report or bags; choose another --out", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    say = Stopwatch()
    results = []
    from .fullstack import FullStackError
    from .report import write_report
    for name in args.names or list(EXPERIMENTS):
        kwargs = {"duration_s": args.realtime_s} if name == "realtime" else {}
        say(f"{name}: start")
        try:
            result = EXPERIMENTS[name](out, say=say, **kwargs)
        except FullStackError as exc:
            print(f"{PROGRAM}: error: {name}: {exc}", file=sys.stderr)
            return 3
        results.append(result)
        say(f"{name}: done in {result.wall_time_s:.1f} s, " + ("all checks passed" if result.passed else
            "FAILED: " + "; ".join(c.description for c in result.checks if not c.passed)))
    path = write_report(results, out / "report.md", "The paper's experiments on the simulated rig",
                        wall_time_s=time.monotonic() - say.start)
    say(f"report: {path}")
    return 0 if all(r.passed for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
