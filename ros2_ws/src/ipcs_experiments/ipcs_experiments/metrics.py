"""What the experiments measure, from a run's arrays (ROS-free; both backends give the same Trace).

Angles in rad and positions in m inside; the summaries report degrees and millimetres, as the paper
does. "Measured" signals are what the encoders report (whole counts, as the paper's figures and
Table VI), "true" signals the simulated plant's state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

AXIS_INDEX = {"x": 0, "y": 1}
ANGLE_NAME = {"x": "theta", "y": "phi"}
LAW_HINF = 3          # ipcs_msgs/ControllerStatus LAW_HINF (ipcs_control.hybrid_controller.Law.HINF)
LAW_FAULT = 4


class TraceCoverageError(ValueError):
    """The run's trace does not cover what a metric measures (a window without samples, a step it does not hold)."""


@dataclass(frozen=True)
class AppliedEvent:
    """A disturbance as it was applied: time (s, the run's clock), kind, axis and magnitude."""

    time_s: float
    kind: str            # "head_impulse" (N s) or "cart_force" (N)
    axis: str
    magnitude: float
    duration_s: float = 0.0


@dataclass
class Trace:
    """One run, sample k at t[k] (t = 0 at the first sample the controller acts on).

    true_state, measured_state: (n, 8) [x, y, theta, phi, rates]; measured positions are whole
    encoder counts, measured rates the driver's (or simulate()'s) estimate. volts, forces: (n, 2)
    the controller's command. laws: (n, 2) ControllerStatus LAW_* codes (-1 unknown). setpoint:
    (n, 2) cart setpoint in force. NaN marks a sample the recording does not hold.
    """

    t: np.ndarray
    true_state: np.ndarray
    measured_state: np.ndarray
    volts: np.ndarray
    forces: np.ndarray
    laws: np.ndarray
    setpoint: np.ndarray
    events: list[AppliedEvent] = field(default_factory=list)
    backend: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.t)
        for name, width in (("true_state", 8), ("measured_state", 8), ("volts", 2), ("forces", 2), ("laws", 2),
                            ("setpoint", 2)):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (n, width):
                raise ValueError(f"trace: {name} must have shape ({n}, {width}), got {value.shape}")
            setattr(self, name, value)
        self.t = np.asarray(self.t, dtype=float)
        if n and np.any(np.diff(self.t) <= 0):
            raise ValueError("trace: times must be strictly increasing")

    @property
    def duration_s(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    def mask(self, start: float = -math.inf, end: float = math.inf) -> np.ndarray:
        return (self.t >= start) & (self.t < end)

    def angle(self, axis: str, measured: bool = True) -> np.ndarray:
        state = self.measured_state if measured else self.true_state
        return state[:, 2 + AXIS_INDEX[axis]]

    def position_error(self, axis: str, measured: bool = True) -> np.ndarray:
        state = self.measured_state if measured else self.true_state
        i = AXIS_INDEX[axis]
        return state[:, i] - self.setpoint[:, i]

    def completeness(self) -> float:
        """Fraction of samples with both the true and the measured state recorded."""
        if not len(self.t):
            return 0.0
        ok = np.isfinite(self.true_state[:, 0]) & np.isfinite(self.measured_state[:, 0])
        return float(np.mean(ok))


def _check_axis(axis: str) -> None:
    if axis not in AXIS_INDEX:
        raise ValueError(f"axis '{axis}': must be 'x' or 'y'")


def _window(trace: Trace, start: float, end: float, what: str) -> np.ndarray:
    mask = trace.mask(start, end)
    if not mask.any():
        raise TraceCoverageError(f"{what}: no samples in [{start:g}, {end:g}) s (the run covers "
                         f"{trace.t[0] if len(trace.t) else 0:g}..{trace.duration_s:g} s)")
    return mask


def nanmax_abs(values: np.ndarray) -> float:
    values = np.asarray(values, dtype=float)
    finite = values[np.isfinite(values)]
    return float(np.max(np.abs(finite))) if finite.size else math.nan


# ---------------------------------------------------------------- steady state (Table VI)

@dataclass(frozen=True)
class SteadyState:
    """|theta_e|max, |phi_e|max (deg) and |x_e|max, |y_e|max (mm) over a window."""

    theta_deg: float
    phi_deg: float
    x_mm: float
    y_mm: float
    start_s: float
    end_s: float

    def angle_deg(self, axis: str) -> float:
        return self.theta_deg if axis == "x" else self.phi_deg

    def position_mm(self, axis: str) -> float:
        return self.x_mm if axis == "x" else self.y_mm


def steady_state_errors(trace: Trace, start: float, end: float = math.inf, measured: bool = True) -> SteadyState:
    """The largest angle error (reference: upright) and position error (reference: the setpoint); NaN when
    the trace does not reach the window."""
    mask = trace.mask(start, end)
    values = {}
    for axis in ("x", "y"):
        values[f"{ANGLE_NAME[axis]}_deg"] = math.degrees(nanmax_abs(trace.angle(axis, measured)[mask]))
        values[f"{axis}_mm"] = 1e3 * nanmax_abs(trace.position_error(axis, measured)[mask])
    return SteadyState(start_s=float(start), end_s=float(min(end, trace.duration_s)), **values)


# ---------------------------------------------------------------- settling, balance, faults

def settle_time(t: np.ndarray, values: np.ndarray, band: float, start: float = -math.inf,
                hold_s: float = 1.0) -> float | None:
    """The first time >= start from which |values| stays within `band` for at least `hold_s`
    (or up to the end of the data, if that comes first and is at least hold_s away); None if never.
    Unrecorded samples (NaN) are left out: a gap in the recording is not a departure from the band."""
    if band < 0 or not math.isfinite(band):
        raise ValueError(f"settle_time: band must be finite and >= 0, got {band}")
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float)
    after = (t >= start) & np.isfinite(values)
    times, inside = t[after], np.abs(values[after]) <= band
    if not times.size:
        return None
    # Index of the next sample outside the band, for every sample (n if none follows).
    n = len(times)
    next_out = np.full(n + 1, n)
    for k in range(n - 1, -1, -1):
        next_out[k] = next_out[k + 1] if inside[k] else k
    for k in np.flatnonzero(inside):
        stays_until = times[next_out[k] - 1]
        if stays_until - times[k] >= hold_s - 1e-9:
            return float(times[k])
    return None


def first_fault_time(trace: Trace, before: float = math.inf) -> float | None:
    """The first sample (before `before`) with an axis in LAW_FAULT, None if there is none."""
    faults = np.flatnonzero(np.any(trace.laws == LAW_FAULT, axis=1) & (trace.t < before))
    return float(trace.t[faults[0]]) if faults.size else None


@dataclass(frozen=True)
class Balance:
    """Whether the pendulum is held up over [start, end): the largest measured angle (deg), the share of
    the recorded samples with both axes in the H-infinity law, the share of samples recorded at all, and
    whether the controller faulted anywhere."""

    balanced: bool
    max_angle_deg: float
    hinf_share: float
    fault_time_s: float | None
    bound_deg: float
    start_s: float
    coverage: float = 1.0


MIN_COVERAGE = 0.9   # a window with fewer recorded samples proves nothing either way


def balance(trace: Trace, start: float, bound_deg: float, end: float = math.inf) -> Balance:
    """Balanced: every recorded angle in the window below bound_deg, no fault up to the window's end (a
    fault latches), and at least MIN_COVERAGE of the window recorded. Not balanced when the trace does
    not reach the window."""
    mask = trace.mask(start, end)
    fault = first_fault_time(trace, before=end)
    if not mask.any():
        return Balance(False, math.nan, 0.0, fault, float(bound_deg), float(start), 0.0)
    angles = np.concatenate([trace.angle("x")[mask], trace.angle("y")[mask]])
    coverage = float(np.mean(np.isfinite(angles)))
    worst = math.degrees(nanmax_abs(angles))
    laws = trace.laws[mask]
    known = np.all(laws >= 0, axis=1)
    hinf = float(np.mean(np.all(laws[known] == LAW_HINF, axis=1))) if known.any() else 0.0
    ok = bool(math.isfinite(worst) and worst < bound_deg and fault is None and coverage >= MIN_COVERAGE)
    return Balance(ok, worst, hinf, fault, float(bound_deg), float(start), coverage)


# ---------------------------------------------------------------- swing-up

@dataclass(frozen=True)
class SwingUp:
    """Per axis: when the H-infinity law took over for good and when the angle settled within the band."""

    hinf_time_s: dict[str, float | None]
    settle_time_s: dict[str, float | None]
    band_deg: float

    @property
    def time_s(self) -> float | None:
        """Both axes settled: the later of the two."""
        values = list(self.settle_time_s.values())
        return None if any(v is None for v in values) else max(values)


def swing_up(trace: Trace, band_deg: float, hold_s: float = 1.0) -> SwingUp:
    hinf, settled = {}, {}
    for axis in ("x", "y"):
        i = AXIS_INDEX[axis]
        law = trace.laws[:, i]
        not_hinf = np.where(law < 0, np.nan, (law != LAW_HINF).astype(float))   # -1: not recorded
        hinf[axis] = settle_time(trace.t, not_hinf, 0.5, hold_s=hold_s)
        settled[axis] = settle_time(trace.t, trace.angle(axis), math.radians(band_deg), hold_s=hold_s)
    return SwingUp(hinf, settled, float(band_deg))


# ---------------------------------------------------------------- impacts

@dataclass(frozen=True)
class Recovery:
    """After a disturbance at time_s on `axis`: the peak |angle| (deg) and when, the peak cart excursion
    from its setpoint (mm), and the time until the angle is back within band_deg for hold_s (None: never)."""

    axis: str
    time_s: float
    peak_angle_deg: float
    peak_time_s: float
    peak_position_mm: float
    band_deg: float
    recovery_time_s: float | None


def recovery(trace: Trace, event_time: float, axis: str, end: float = math.inf, before_s: float = 1.0,
             hold_s: float = 1.0, margin_rad: float = 0.0) -> Recovery:
    """The band is what the angle did in the `before_s` before the event, plus `margin_rad` (one encoder
    count, say): recovered means back to the pre-impact steady state."""
    _check_axis(axis)
    pre = _window(trace, event_time - before_s, event_time, "recovery (before the event)")
    post = _window(trace, event_time, end, "recovery (after the event)")
    angle = trace.angle(axis)
    band = nanmax_abs(angle[pre]) + margin_rad
    after = np.where(post, np.abs(angle), -np.inf)
    k = int(np.nanargmax(after))
    position = trace.position_error(axis)
    settled = settle_time(trace.t[post], angle[post], band, start=event_time, hold_s=hold_s)
    return Recovery(axis, float(event_time), math.degrees(abs(angle[k])), float(trace.t[k] - event_time),
                    1e3 * nanmax_abs(position[post]), math.degrees(band),
                    None if settled is None else settled - float(event_time))


def impact_recoveries(trace: Trace, end_s: float, count_rad: float) -> list[Recovery]:
    """Peak and recovery after each head impulse in the trace.

    Parameters
    ----------
    trace : Trace
        The run, with its applied events.
    end_s : float
        Where the window after the last impulse ends (s).
    count_rad : float
        One angle-encoder count (rad), added to the band as the resolution margin.

    Returns
    -------
    list of Recovery
        One per head impulse. The band is the wider of the angle's band in the 1 s before the impact and
        in the 2 s before the next event (or `end_s`), plus one count.
    """
    impulses = [e for e in trace.events if e.kind == "head_impulse"]
    out = []
    for k, event in enumerate(impulses):
        stop = impulses[k + 1].time_s if k + 1 < len(impulses) else end_s
        steady = trace.mask(stop - 2.0, stop)
        angle = trace.angle(event.axis)
        steady_band = nanmax_abs(angle[steady]) if steady.any() else 0.0
        pre = trace.mask(event.time_s - 1.0, event.time_s)
        pre_band = nanmax_abs(angle[pre]) if pre.any() else 0.0
        extra = max(0.0, steady_band - pre_band) if math.isfinite(steady_band) else 0.0
        out.append(recovery(trace, event.time_s, event.axis, end=stop, before_s=1.0, hold_s=1.0,
                            margin_rad=count_rad + extra))
    return out


# ---------------------------------------------------------------- non-minimum phase

@dataclass(frozen=True)
class Undershoot:
    """The cart's first move against a setpoint step on `axis` at time_s: how far (mm, >= 0) and when
    (s after the step), next to the step (mm, signed) and the pre-step cart motion (peak-to-peak mm)."""

    axis: str
    time_s: float
    step_mm: float
    undershoot_mm: float
    undershoot_time_s: float
    pre_step_ptp_mm: float
    final_error_mm: float
    setpoint_step_mm: float = math.nan   # the setpoint's change (step_mm is from where the cart was)


def undershoot(trace: Trace, step_time: float, axis: str, window_s: float = 1.0, before_s: float = 0.5,
               settle_window: tuple[float, float] | None = None) -> Undershoot:
    """settle_window (start, end): where the final error |x - x_d| is measured (default: the last second
    before the next setpoint change or the end)."""
    _check_axis(axis)
    i = AXIS_INDEX[axis]
    pre = _window(trace, max(step_time - before_s, float(trace.t[0])), step_time, "undershoot (before the step)")
    post = _window(trace, step_time, step_time + window_s, "undershoot (after the step)")
    x = trace.measured_state[:, i]
    start = float(np.nanmean(x[pre]))
    target = trace.setpoint[post][-1, i]
    step = target - start
    if abs(step) < 1e-9:
        raise TraceCoverageError(f"undershoot: no setpoint step on {axis} at {step_time:g} s")
    direction = math.copysign(1.0, step)
    against = -direction * (x[post] - start)
    k = int(np.nanargmax(against))
    if settle_window is None:
        changes = np.flatnonzero(np.any(np.diff(trace.setpoint, axis=0) != 0, axis=1)) + 1
        # The step itself may land a sample or two late (the full stack applies it from the next state).
        later = [trace.t[c] for c in changes if trace.t[c] > step_time + 0.1]
        stop = later[0] if later else trace.duration_s + 1e-9
        settle_window = (stop - 1.0, stop)
    final = _window(trace, *settle_window, "undershoot (final error)")
    final_error = float(np.nanmean(x[final] - trace.setpoint[final, i]))
    finite_pre = x[pre][np.isfinite(x[pre])]
    setpoint_step = target - trace.setpoint[pre][-1, i]
    return Undershoot(axis, float(step_time), 1e3 * step, 1e3 * max(0.0, float(against[k])),
                      float(trace.t[post][k] - step_time), 1e3 * float(np.ptp(finite_pre)) if finite_pre.size else 0.0,
                      1e3 * final_error, 1e3 * float(setpoint_step))


MIN_BEFORE_STEP_S = 0.25


def setpoint_undershoots(trace: Trace) -> list[Undershoot]:
    """The undershoot after every setpoint change in the trace, per axis that changed.

    Parameters
    ----------
    trace : Trace
        The run; changes in its first `MIN_BEFORE_STEP_S` are left out (too short a window before the step;
        a shorter one than `undershoot`'s before_s is clipped to the trace's start: the full stack records
        0.1 s before arming, and the paper's shift comes 0.4 s after).

    Returns
    -------
    list of Undershoot
        In time order, X before Y at the same time.
    """
    changes = np.flatnonzero(np.any(np.diff(trace.setpoint, axis=0) != 0, axis=1)) + 1
    out = []
    for c in changes:
        t = float(trace.t[c])
        for axis in ("x", "y"):
            i = AXIS_INDEX[axis]
            if trace.setpoint[c, i] != trace.setpoint[c - 1, i] and t >= trace.t[0] + MIN_BEFORE_STEP_S:
                out.append(undershoot(trace, t, axis))
    return out


# ---------------------------------------------------------------- tracking small steps

@dataclass(frozen=True)
class StepLevel:
    start_s: float
    end_s: float
    setpoint_mm: float
    mean_mm: float          # mean measured position over the second half of the level
    error_mm: float


def tracking_levels(trace: Trace, axis: str, settle_fraction: float = 0.5) -> list[StepLevel]:
    """Each constant-setpoint stretch on `axis`: the mean position over its last (1 - settle_fraction)."""
    _check_axis(axis)
    i = AXIS_INDEX[axis]
    sp = trace.setpoint[:, i]
    edges = [0, *(np.flatnonzero(np.diff(sp) != 0) + 1), len(sp)]
    levels = []
    x = trace.measured_state[:, i]
    for a, b in zip(edges, edges[1:]):
        if b - a < 4:
            continue
        t0, t1 = trace.t[a], trace.t[b - 1]
        mask = trace.mask(t0 + settle_fraction * (t1 - t0), t1 + 1e-9)
        mean = float(np.nanmean(x[mask]))
        levels.append(StepLevel(float(t0), float(t1), 1e3 * float(sp[a]), 1e3 * mean, 1e3 * (mean - float(sp[a]))))
    return levels


# ---------------------------------------------------------------- real-time loop statistics

@dataclass(frozen=True)
class LoopStatistics:
    """The suite's timing over a run, from the nodes' own cumulative diagnostics (NaN: not reported)."""

    samples: float
    latency_p50_us: float       # the card's view: command frame arrival after the sample was sent
    latency_p99_us: float
    latency_p999_us: float
    latency_max_us: float
    tick_lateness_p99_us: float
    tick_lateness_max_us: float
    late_ticks: float           # rig ticks more than 0.5 ms late
    overruns: float             # rig fell more than 10 periods behind
    late_cycles: float          # driver: samples more than 1.5 periods after the previous one
    controller_misses: float    # lockstep only: samples the controller did not answer in time
    lost_samples: float
    watchdog_trips: float       # driver's command watchdog
    card_watchdog_trips: float  # the card's own watchdog
    lockstep_misses: float
    compute_p99_us: float       # controller step (as given: e.g. the worst diagnostics period)
    faults: float               # driver trips of any kind


_TRIP_COUNTERS = ("watchdog_trips", "sample_timeouts", "heartbeat_losses", "card_faults", "can_errors",
                  "limit_trips", "over_stop_trips", "fall_trips")


def _number(values: Mapping[str, str], key: str) -> float:
    try:
        return float(values[key])
    except (KeyError, TypeError, ValueError):
        return math.nan


def loop_statistics(rig: Mapping[str, str], driver: Mapping[str, str],
                    controller: Mapping[str, str]) -> LoopStatistics:
    """From the last /diagnostics values of the rig, the driver and the controller (key -> text)."""
    return LoopStatistics(
        samples=_number(rig, "ticks"),
        latency_p50_us=_number(rig, "command_after_tick_p50_us"),
        latency_p99_us=_number(rig, "command_after_tick_p99_us"),
        latency_p999_us=_number(rig, "command_after_tick_p999_us"),
        latency_max_us=_number(rig, "command_after_tick_max_us"),
        tick_lateness_p99_us=_number(rig, "tick_lateness_p99_us"),
        tick_lateness_max_us=_number(rig, "tick_lateness_max_us"),
        late_ticks=_number(rig, "late_ticks"),
        overruns=_number(rig, "overruns"),
        late_cycles=_number(driver, "late_cycles"),
        controller_misses=_number(driver, "controller_misses"),
        lost_samples=_number(driver, "lost_samples"),
        watchdog_trips=_number(driver, "watchdog_trips"),
        card_watchdog_trips=_number(rig, "card_watchdog_trips"),
        lockstep_misses=_number(rig, "lockstep_misses"),
        compute_p99_us=_number(controller, "compute_time_p99_us"),
        faults=sum(_number(driver, k) for k in _TRIP_COUNTERS if math.isfinite(_number(driver, k))),
    )
