"""The paper's experiments as plain data (ROS-free): what the rig starts from, what happens to it, what
it is asked to do. The paper's settings and results come from data/paper_results.yaml (`PAPER`).

One `Experiment` runs on either backend: in process with ipcs_sim.simulate (fast, for searches and
sweeps) or on the full suite of processes (fullstack.py). Events are ipcs_sim's HeadImpulse and
CartForce; on the full stack they go through the rig's ApplyDisturbance service.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from ipcs_model.params import RigParams, load_rig_params
from ipcs_sim.plant import DEFAULT_SUBSTEPS
from ipcs_sim.scenario import CartForce, HeadImpulse, Scenario

from .paper_results import load_paper_results

PAPER = load_paper_results()           # the paper's numbers (data/paper_results.yaml)
STOP_RAD = math.radians(load_rig_params().pendulum.stop_angle_deg)     # the rod's stops (the paper's 18 deg)
# The plant's RK4 substeps per 2 ms sample: the rig node's default, so that in-process and full-stack
# experiments integrate the same way.
SUBSTEPS = DEFAULT_SUBSTEPS

# The 9 V battery of experiment 2 (Figure 13). The paper gives neither its speed nor its path. A 9 V
# alkaline battery weighs about 45 g; stopping on the head it hands over J = m v. The paper's H-inf
# law absorbs at most about 0.06 N s within the 160 mm half table (ipcs_control.impulse_analysis, on the
# linear model; 2.7 m of cart per N s), and Figure 13 shows it recovering on that table, so the blow was
# softer than that: 0.9 m/s (a 4 cm drop) is taken. The report gives the largest impulse recovered too.
BATTERY_MASS_KG = 0.045
BATTERY_SPEED_M_S = 0.9
BATTERY_IMPULSE_NS = BATTERY_MASS_KG * BATTERY_SPEED_M_S     # 0.0405 N s

SHIFT_M = 1e-3 * PAPER.shift_mm                          # experiment 2's "75 mm rapid shift backward and forward"
TRACKING_STEP_M = 1e-3 * PAPER.tracking_step_mm          # experiment 3: the slot test moves in 0.1 mm steps
INCLINE_RAD = math.radians(PAPER.inclination_deg)        # experiment 3: the X axis inclined at 10 deg

HEAD_50G_FILE = "head_50g_8cm.yaml"


def _encoder_resolutions() -> tuple[float, float]:
    from ipcs_model.sensors import angle_rad_per_count, cart_metres_per_count
    params = load_rig_params()
    return math.degrees(angle_rad_per_count(params)), 1e3 * cart_metres_per_count(params)


DEG_PER_COUNT, MM_PER_COUNT = _encoder_resolutions()     # one encoder count: angle (deg), cart (mm)
ANGLE_COUNT_RAD = math.radians(DEG_PER_COUNT)


def paper_params_dir() -> Path:
    from ipcs_model.params import default_params_path
    return default_params_path().parent


@dataclass(frozen=True)
class Experiment:
    """One run. `plant_params` is the simulated rig (None: the paper's); the controller always gets
    the paper's parameters ("the same controller"). Times are seconds from the first controlled sample."""

    name: str
    title: str
    duration_s: float
    initial_state: tuple[float, ...] = (0.0,) * 8
    events: tuple[HeadImpulse | CartForce, ...] = ()
    setpoints: tuple[tuple[float, tuple[float, float]], ...] = ((0.0, (0.0, 0.0)),)
    inclination_rad: tuple[float, float] = (0.0, 0.0)
    strategy: str = "hybrid"
    plant_params: RigParams | None = None
    plant_label: str = "paper (Table III)"
    controller_config: Mapping = field(default_factory=dict)
    mode: str = "lockstep"
    seed: int = 0
    phases: tuple[tuple[float, str], ...] = ((0.0, "run"),)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"experiment {self.name}: duration must be finite and > 0 s, got {self.duration_s}")
        if self.mode not in ("lockstep", "realtime"):
            raise ValueError(f"experiment {self.name}: mode must be 'lockstep' or 'realtime', got {self.mode!r}")
        for event in self.events:
            if isinstance(event, CartForce) and event.duration_s is None:
                raise ValueError(f"experiment {self.name}: a cart force needs a duration (the rig's service does)")
        self.scenario()   # validates initial state, setpoints and events the way simulate() will

    @property
    def params(self) -> RigParams:
        return self.plant_params if self.plant_params is not None else load_rig_params()

    def scenario(self) -> Scenario:
        return Scenario(params=self.params, initial_state=self.initial_state, events=self.events,
                        setpoints=self.setpoints, incline_x_rad=self.inclination_rad[0],
                        incline_y_rad=self.inclination_rad[1], substeps=SUBSTEPS, name=self.name)

    def phase_at(self, t: float) -> str:
        label = self.phases[0][1]
        for start, name in self.phases:
            if t >= start:
                label = name
        return label

    def with_changes(self, **changes) -> Experiment:
        return replace(self, **changes)


# Where the swing-up starts: the carts at the centre of the table. The swing-up's travel guard ends eq. (21)'s
# first push when braking would need the rest of the table, so all 8 lean combinations swing up from the centre
# with the carts within 0.140 m (docs/control.md). `at_rest_on_stops(start_m=0.14)` is the table-end start the
# suite used before (eq. (21)'s full 0.5 s push there needs about 0.33 m of the 0.32 m table).
SWING_START_M = 0.0


def at_rest_on_stops(theta_sign: float = 1.0, phi_sign: float = 1.0,
                     start_m: float = SWING_START_M) -> tuple[float, ...]:
    """At rest on the 18 deg stops; each cart `start_m` from the centre on the side its rod leans to."""
    return (theta_sign * start_m, phi_sign * start_m, theta_sign * STOP_RAD, phi_sign * STOP_RAD,
            0.0, 0.0, 0.0, 0.0)


def battery(time_s: float, axis: str, sign: float = 1.0, impulse_ns: float = BATTERY_IMPULSE_NS) -> HeadImpulse:
    vector = (sign * impulse_ns, 0.0) if axis == "x" else (0.0, sign * impulse_ns)
    return HeadImpulse(time_s, vector)


# ---------------------------------------------------------------- the experiments

def swing_up(duration_s: float = 8.0) -> Experiment:
    """Experiment 1 (Figure 10): from rest on the 18 deg stops of both axes, swing up, then balance."""
    return Experiment("swing_up", f"Swing-up from the {math.degrees(STOP_RAD):g} deg stops (both axes), then balance",
                      duration_s,
                      initial_state=at_rest_on_stops(), phases=((0.0, "swing-up"), (4.0, "balance")))


def steady_state(strategy: str, settle_s: float = 8.0, window_s: float = 10.0) -> Experiment:
    """Table VI: balance near upright with one strategy; the errors are measured after settle_s.
    The run starts 1 deg off upright on both axes (inside the H-inf region) so that the friction
    limit cycle, not the initial condition, is what is left to measure."""
    tilt = math.radians(1.0)
    return Experiment(f"table_vi_{strategy}", f"Steady state, {strategy}", settle_s + window_s,
                      initial_state=(0.0, 0.0, tilt, tilt, 0.0, 0.0, 0.0, 0.0), strategy=strategy,
                      phases=((0.0, "settle"), (settle_s, "measure")))


def operation_angle(axis: str, angle_deg: float, strategy: str, duration_s: float = 5.0) -> Experiment:
    """Experiment 1 of Section 5 (MOA): the rod was pushed slowly to `angle_deg` on one axis and is let go
    at rest there, the cart at rest, as the controller takes over."""
    state = [0.0] * 8
    state[2 if axis == "x" else 3] = math.radians(angle_deg)
    return Experiment(f"moa_{strategy}_{axis}_{angle_deg:g}", f"Release at {angle_deg:g} deg on {axis}, {strategy}",
                      duration_s, initial_state=tuple(state), strategy=strategy)


def impacts(first_s: float = PAPER.battery_impact_times_s[0], second_s: float = PAPER.battery_impact_times_s[1],
            duration_s: float = 14.0,
            impulse_ns: float = BATTERY_IMPULSE_NS) -> Experiment:
    """Experiment 2 (Figure 13): the battery hits the head at 1 s (toward +x) and at 9.9 s (toward +y)."""
    return Experiment("impacts", f"9 V battery on the head at {first_s:g} s (X) and {second_s:g} s (Y)", duration_s,
                      events=(battery(first_s, "x", impulse_ns=impulse_ns),
                              battery(second_s, "y", impulse_ns=impulse_ns)),
                      phases=((0.0, "balance"), (first_s, "impact 1 (X)"), (second_s, "impact 2 (Y)")))


def shift(first_s: float = PAPER.shift_undershoot_times_s[0], back_s: float = PAPER.shift_undershoot_times_s[1],
          duration_s: float = 15.0, shift_m: float = SHIFT_M) -> Experiment:
    """Experiment 2 (Figure 14): a 75 mm shift backward on both axes at 0.4 s and forward again."""
    return Experiment("shift", f"{1e3 * shift_m:g} mm rapid shift backward and forward (both axes)", duration_s,
                      setpoints=((0.0, (0.0, 0.0)), (first_s, (-shift_m, -shift_m)), (back_s, (0.0, 0.0))),
                      phases=((0.0, "balance"), (first_s, f"shift -{1e3 * shift_m:g} mm"), (back_s, "shift back")))


def strong_impact(catch_law: str = "mpc", impulse_factor: float = 2.2, mode: str = "lockstep",
                  duration_s: float = 6.0) -> Experiment:
    """Balance, then one battery impact `impulse_factor` times the paper's on X at 1 s, with `catch.law`.

    At 2.2 times the rod leaves the H-inf region: in process (ipcs_sim.simulate, measured 2026-12-18) the
    default FL catch loses it (the cart reaches 160.9 mm, the end stop) and the MPC catch recovers it (peak
    6.5 deg, the cart within 144.7 mm); docs/control.md, section 5b.
    """
    return Experiment(f"strong_impact_{catch_law}",
                      f"battery x{impulse_factor:g} on the head at 1 s (X), catch.law {catch_law}", duration_s,
                      events=(battery(1.0, "x", impulse_ns=impulse_factor * BATTERY_IMPULSE_NS),),
                      controller_config={"catch": {"law": catch_law}}, mode=mode,
                      phases=((0.0, "balance"), (1.0, "impact (X)")))


def head_50g(duration_s: float = 8.0, impact_s: float = 3.0) -> Experiment:
    """Experiment 4: a 50 g head 8 cm above the joint, the controller designed for the 250 g head at
    32 cm, and the battery on the head."""
    params = load_rig_params(paper_params_dir() / HEAD_50G_FILE)
    tilt = math.radians(1.0)
    head = f"{PAPER.light_head[0]:g} g head at {PAPER.light_head[1]:g} cm"
    return Experiment("head_50g", f"{head}, same controller, battery at {impact_s:g} s", duration_s,
                      initial_state=(0.0, 0.0, tilt, tilt, 0.0, 0.0, 0.0, 0.0),
                      events=(battery(impact_s, "x"),), plant_params=params, plant_label=head,
                      phases=((0.0, "balance"), (impact_s, "impact")))


def inclined_tracking(steps: int = 5, hold_s: float = 1.5, settle_s: float = 3.0) -> Experiment:
    """Experiment 3: the X axis inclined 10 deg (the +x end raised), the cart stepped by 0.1 mm.

    The angle encoders are referenced to the vertical (as the paper does for its angle data): the rod
    balances vertical, which is 10 deg off the table's normal, so the simulated encoder carries that
    offset. Gravity pulls the X stage downhill with k0x g sin(10 deg), a constant load."""
    paper = load_rig_params()
    offsets = dict(paper.imperfections.encoder_offset_rad)
    offsets["theta"] = -INCLINE_RAD       # the vertical tilts to theta = +10 deg in table coordinates
    params = paper.with_changes(imperfections=replace(paper.imperfections, encoder_offset_rad=offsets))
    schedule = [(0.0, (0.0, 0.0))]
    for k in range(1, steps + 1):
        schedule.append((settle_s + (k - 1) * hold_s, (k * TRACKING_STEP_M, 0.0)))
    start = (0.0, 0.0, INCLINE_RAD, 0.0, 0.0, 0.0, 0.0, 0.0)
    incline, step = f"{PAPER.inclination_deg:g} deg", f"{PAPER.tracking_step_mm:g} mm"
    return Experiment("inclined_tracking", f"X inclined {incline}, {step} position steps", settle_s + steps * hold_s,
                      initial_state=start, setpoints=tuple(schedule), inclination_rad=(INCLINE_RAD, 0.0),
                      plant_params=params,
                      plant_label=f"paper, table tilted {incline} on X, angle zero at the vertical",
                      phases=((0.0, "settle"), (settle_s, f"{step} steps")))


def realtime(duration_s: float = 60.0, tilt_deg: float = 0.0) -> Experiment:
    """Experiment 8 (the suite's own): the suite in real time. From exactly upright at rest (tilt 0) the rod
    stays put on the joint's friction and the run measures the loop alone; from a tilt the controller
    has to balance with the real-time loop's delay."""
    tilt = math.radians(tilt_deg)
    name = "realtime" if tilt_deg == 0.0 else "realtime_balance"
    return Experiment(name, f"{duration_s:g} s in real time", duration_s, mode="realtime",
                      initial_state=(0.0, 0.0, tilt, tilt, 0.0, 0.0, 0.0, 0.0),
                      phases=((0.0, "real time"),))


def with_input_delay(experiment: Experiment, delay_s: float) -> Experiment:
    """The same run with the plant's input delay set (docs/model.md, imperfections.input_delay_s)."""
    params = experiment.params
    return experiment.with_changes(
        name=f"{experiment.name}_delay_{delay_s * 1e3:g}ms",
        plant_params=params.with_changes(imperfections=replace(params.imperfections, input_delay_s=delay_s)),
        plant_label=f"{experiment.plant_label}, input delay {delay_s * 1e3:g} ms")


def headline(swing_s: float = 6.0, impulse_ns: float = BATTERY_IMPULSE_NS) -> Experiment:
    """`make demo`: swing-up, balance, the two battery impacts (1 s and 9.9 s into the balance, as in
    Figure 13), then the 75 mm shift backward and forward (Figure 14)."""
    if not (math.isfinite(impulse_ns) and 0.0 <= impulse_ns <= 1.0):
        raise ValueError(f"impulse {impulse_ns} N s: must be in [0, 1] N s")
    first, second = (swing_s + t for t in PAPER.battery_impact_times_s)
    out, back = second + 4.5, second + 9.5
    shift = f"{PAPER.shift_mm:g} mm"
    return Experiment("demo", f"Swing-up, balance, two battery impacts, {shift} shift", back + 5.0,
                      initial_state=at_rest_on_stops(),
                      events=(battery(first, "x", impulse_ns=impulse_ns), battery(second, "y", impulse_ns=impulse_ns)),
                      setpoints=((0.0, (0.0, 0.0)), (out, (-SHIFT_M, -SHIFT_M)), (back, (0.0, 0.0))),
                      phases=((0.0, "swing-up"), (4.0, "balance"), (first, "impact 1 (X)"),
                              (second, "impact 2 (Y)"), (out, f"shift -{shift}"), (back, "shift back")))
