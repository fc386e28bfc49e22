"""Issue 12's done-when: with the paper's friction, the default strategy balances within the paper's
Table VI figures (max |x|, |y| <= 1.4 mm, max |theta|, |phi| <= 0.1 deg over the last 20 s of 30 s from
1 deg / -0.7 deg), on the suite's simulator and on a second, structurally different plant written here;
the paper's design as printed (PAPER_DESIGN: Table IV's DOB on an H-inf law designed without Td, W2
position 30, no anti-windup, no dither) misses it.

A seed moves the start by up to +-0.5 mm on each cart and +-0.05 deg on each angle, so the runs differ.
The plant below shares the rigid-body equations (ipcs_model.dynamics) and the parameters but nothing
else with ipcs_sim: fixed-step RK4 instead of the event-located integrator, smooth friction (tanh
knees) on the carts and in the joint instead of exact stiction and Coulomb switching, its own
encoders and DAC path.
"""

import math

import numpy as np
import pytest

from ipcs_card.protocol import COMMAND_DELAY_SAMPLES
from ipcs_control.design import PAPER_DESIGN
from ipcs_control.hybrid_controller import HybridController
from ipcs_model.actuator import code_to_volts, force_to_code
from ipcs_model.dynamics import LumpedMasses, free_accelerations, level_gravity
from ipcs_model.estimation import StateEstimator
from ipcs_model.friction import joint_coulomb_torque, joint_viscous_coefficient, tustin_friction
from ipcs_model.params import load_rig_params
from ipcs_model.sensors import resolutions

simulate_module = pytest.importorskip("ipcs_sim.simulate")
from ipcs_sim.scenario import Scenario  # noqa: E402

P = load_rig_params()
SECONDS = 30.0
WINDOW_S = 20.0
START = (0.0, 0.0, math.radians(1.0), math.radians(-0.7), 0.0, 0.0, 0.0, 0.0)
SEEDS = (0, 1, 2)
POSITION_LIMIT_MM, ANGLE_LIMIT_DEG = 1.4, 0.1        # Table VI, this study's row
MARGIN = 0.85                                        # the default must hold 15 % inside the paper's figures
BEFORE_ISSUE_12 = PAPER_DESIGN
# The default of 2026-12-17: W2 = diag(150, 90), dither 3 / 1.5 N, no upright trim.
DEFAULT_OF_DEC_17 = {"hinf": {"w2_position": 150.0, "w2_angle": 90.0, "angle_trim_s": 0.0},
                     "dither": {"amplitude_n": {"x": 3.0, "y": 1.5}}}


class SmoothFrictionPlant:
    """The rig with tanh friction knees, fixed-step RK4, floor-quantised encoders and a rounding DAC."""

    def __init__(self, params, seed: int, substeps: int = 4, cart_knee_m_s: float = 1e-3,
                 joint_knee_rad_s: float = 1e-3, noise_counts: float = 0.0) -> None:
        self.masses, self.gravity = LumpedMasses.of(params), level_gravity(params)
        self.h = params.sample_time_s / substeps
        self.substeps = substeps
        self.per_count = resolutions(params)
        self.branches = [(params.cart[a].friction.positive, params.cart[a].friction.negative) for a in "xy"]
        self.joint = [(joint_viscous_coefficient(params, a), joint_coulomb_torque(params, a)) for a in ("theta", "phi")]
        self.knees = (cart_knee_m_s, joint_knee_rad_s)
        self.gains = [params.cart[a].servo_gain_n_per_v for a in "xy"]
        self.rng = np.random.default_rng(seed)
        self.noise = noise_counts
        self.s = [0.0] * 8

    def _cart_friction(self, i: int, v: float) -> float:
        positive, negative = self.branches[i]
        branch = positive if v >= 0.0 else negative
        return math.tanh(v / self.knees[0]) * tustin_friction(branch, v)

    def _derivative(self, s, force):
        qx = force[0] - self._cart_friction(0, s[4])
        qy = force[1] - self._cart_friction(1, s[5])
        torques = [viscous * s[6 + j] + coulomb * math.tanh(s[6 + j] / self.knees[1])
                   for j, (viscous, coulomb) in enumerate(self.joint)]
        acc = free_accelerations(self.masses, s, qx, qy, -torques[0], -torques[1], self.gravity)
        return [s[4], s[5], s[6], s[7], *acc]

    def counts(self):
        noise = self.rng.normal(0.0, self.noise, 4) if self.noise else np.zeros(4)
        return [int(math.floor(self.s[j] / self.per_count[j] + noise[j])) for j in range(4)]

    def step(self, force):
        h, s = self.h, self.s
        for _ in range(self.substeps):
            k1 = self._derivative(s, force)
            k2 = self._derivative([a + 0.5 * h * b for a, b in zip(s, k1)], force)
            k3 = self._derivative([a + 0.5 * h * b for a, b in zip(s, k2)], force)
            k4 = self._derivative([a + h * b for a, b in zip(s, k3)], force)
            s = [a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
        self.s = s


def start(seed: int) -> tuple[float, ...]:
    """1 deg / -0.7 deg, cart at the centre, moved a little by the seed."""
    jitter = np.random.default_rng(seed).uniform(-1.0, 1.0, 4)
    return (START[0] + 5e-4 * jitter[0], START[1] + 5e-4 * jitter[1],
            START[2] + math.radians(0.05) * jitter[2], START[3] + math.radians(0.05) * jitter[3], 0.0, 0.0, 0.0, 0.0)


def run_smooth_plant(seed: int, config=None) -> np.ndarray:
    """30 s of the default controller on SmoothFrictionPlant; returns the true states (n, 8)."""
    plant = SmoothFrictionPlant(P, seed)
    plant.s = list(start(seed))
    controller = HybridController(P, config)
    estimator = StateEstimator(P)
    estimator.reset(plant.counts())
    pending = [(0.0, 0.0)] * COMMAND_DELAY_SAMPLES
    states = []
    for k in range(int(round(SECONDS / P.sample_time_s))):
        states.append(plant.s)
        force = controller.step(k * P.sample_time_s, estimator.update(plant.counts()))
        applied = [code_to_volts(P, force_to_code(P, a, f)) * g for a, f, g in zip("xy", force, plant.gains)]
        pending.append(tuple(applied))
        plant.step(pending.pop(0))
    return np.array(states)


def run_suite_simulator(seed: int, config=None) -> np.ndarray:
    controller = HybridController(P, config)
    scenario = Scenario(params=P, initial_state=start(seed))
    return simulate_module.simulate(controller, scenario, SECONDS, seed=seed,
                                    command_delay_samples=COMMAND_DELAY_SAMPLES).true_state


def late_extremes(states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """max |x|, |y| in mm and max |theta|, |phi| in deg over the last WINDOW_S."""
    late = states[-int(round(WINDOW_S / P.sample_time_s)):]
    return 1e3 * np.max(np.abs(late[:, :2]), axis=0), np.degrees(np.max(np.abs(late[:, 2:4]), axis=0))


def assert_within_table_vi(runs) -> None:
    for seed, (position_mm, angle_deg) in runs.items():
        assert np.all(position_mm <= MARGIN * POSITION_LIMIT_MM), f"seed {seed}: max |x|, |y| {position_mm} mm"
        assert np.all(angle_deg <= MARGIN * ANGLE_LIMIT_DEG), f"seed {seed}: max |theta|, |phi| {angle_deg} deg"


# One test per seed (no shared fixture), so that pytest-xdist spreads the three 30 s runs over its workers.
@pytest.mark.parametrize("seed", SEEDS)
def test_the_default_balances_within_table_vi_on_the_suite_simulator(seed):
    assert_within_table_vi({seed: late_extremes(run_suite_simulator(seed))})


# Measured 2026-12-18 (seeds 0-2, the default W2 = diag(400, 360)): 0.17 / 0.35, 0.18 / 0.32, 0.17 / 0.32 mm and at
# most 0.011 deg. Before the angle weight went to 360 with the upright trim, this plant missed (2.11 / 3.20 mm at
# seed 0): its encoders floor, half a count of angle offset that the law turned into 2 mm of cart, and the joint's
# smooth Coulomb term drove a 0.5 Hz cycle on Y (docs/control.md section 0).
@pytest.mark.parametrize("seed", SEEDS)
def test_the_default_balances_within_table_vi_on_a_smooth_friction_rk4_plant(seed):
    assert_within_table_vi({seed: late_extremes(run_smooth_plant(seed))})


def test_the_default_of_december_17_misses_table_vi_on_the_smooth_friction_plant():
    position_mm, _ = late_extremes(run_smooth_plant(SEEDS[0], DEFAULT_OF_DEC_17))
    assert np.any(position_mm > POSITION_LIMIT_MM), position_mm       # measured 2.11 / 3.20 mm


def test_the_design_before_issue_12_misses_table_vi_on_the_suite_simulator():
    position_mm, angle_deg = late_extremes(run_suite_simulator(SEEDS[0], BEFORE_ISSUE_12))
    assert np.all(position_mm > 2.0 * POSITION_LIMIT_MM) and np.all(angle_deg > ANGLE_LIMIT_DEG), \
        (position_mm, angle_deg)
