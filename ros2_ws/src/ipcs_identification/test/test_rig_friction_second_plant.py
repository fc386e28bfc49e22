"""The fitting CLI on recordings from a second, independent simulator of the rig.

`SecondPlant` shares no integrator, friction or quantisation code with ipcs_sim.plant: each axis is
its own cart-plus-pendulum (x, theta) / (y, phi) with the point-joint equations written out here,
stepped by semi-implicit Euler at 4 substeps per sample, with its own Tustin law and stick logic.
The same sequence runs against both simulators of the same (perturbed) rig, and the CLI must give
the same parameters from the two recordings.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipcs_identification.model_check.data import Recording, write_csv
from ipcs_identification.rig_friction import cli
from ipcs_identification.rig_friction.sequence import CartSession, JointSession
from ipcs_identification.rig_friction.simulated import perturbed_friction, simulate_identification
from ipcs_model.params import load_rig_params

SEED = 2
SUBSTEPS = 4


class _Axis:
    """One cart with the rod either resting on its stop (carried rigidly) or hanging and free."""

    def __init__(self, params, axis: str, angle: str, hanging: bool) -> None:
        cart = params.cart[axis]
        self.m = params.k0(axis)
        self.k1, self.k2, self.g = params.k1, params.k2, params.gravity_m_s2
        self.gain = cart.servo_gain_n_per_v
        self.branches = {1: cart.friction.positive, -1: cart.friction.negative}
        r = params.pendulum.joint_radius_m
        self.joint_c = params.pendulum.joint_viscous_kg_per_s[angle] * r * r
        self.joint_tau = params.pendulum.joint_coulomb_n[angle] * r
        self.hanging = hanging
        self.x = self.v = 0.0
        self.q = 0.0 if hanging else math.radians(params.pendulum.stop_angle_deg)
        self.w = 0.0

    def _tustin(self, v: float) -> float:
        b = self.branches[1 if v > 0 else -1]
        s = abs(v)
        return math.copysign(b.coulomb_n + (b.stiction_n - b.coulomb_n) * math.exp(-s / b.stribeck_velocity_m_s)
                             + b.viscous_n_s_per_m * s, v)

    def step(self, volts: float, h: float) -> None:
        force = self.gain * volts
        if not self.hanging:
            self._cart_only(force, h)
            return
        # coupled (x, q):  m x'' + k1 cos q q'' = F - f + k1 sin q w^2;  k1 cos q x'' + k2 q'' = -k1 g sin q - tau
        c, s = math.cos(self.q), math.sin(self.q)
        tau = self.joint_c * self.w + (math.copysign(self.joint_tau, self.w) if self.w else 0.0)
        rhs_q = -self.k1 * self.g * s - tau
        if self.v == 0.0:
            qdd = rhs_q / self.k2
            hold = force + self.k1 * s * self.w ** 2 - self.k1 * c * qdd
            branch = self.branches[1 if hold > 0 else -1]
            if abs(hold) <= branch.stiction_n:
                self.w += h * qdd
                self.q += h * self.w
                return
        friction = self._tustin(self.v) if self.v else math.copysign(self.branches[1 if force > 0 else -1].stiction_n,
                                                                      force)
        rhs_x = force - friction + self.k1 * s * self.w ** 2
        det = self.m * self.k2 - (self.k1 * c) ** 2
        xdd = (self.k2 * rhs_x - self.k1 * c * rhs_q) / det
        qdd = (self.m * rhs_q - self.k1 * c * rhs_x) / det
        self._advance_cart(xdd, h)
        self.w += h * qdd
        self.q += h * self.w

    def _cart_only(self, force: float, h: float) -> None:
        if self.v == 0.0:
            branch = self.branches[1 if force > 0 else -1]
            if abs(force) <= branch.stiction_n:
                return
            self._advance_cart((force - math.copysign(branch.stiction_n, force)) / self.m, h)
            return
        self._advance_cart((force - self._tustin(self.v)) / self.m, h)

    def _advance_cart(self, xdd: float, h: float) -> None:
        v = self.v + h * xdd
        if self.v != 0.0 and v * self.v < 0.0:     # the cart stops inside the substep: it sticks
            v = 0.0
        self.v = v
        self.x += h * v


class SecondPlant:
    def __init__(self, params, hanging: bool) -> None:
        self.params = params
        self.axes = (_Axis(params, "x", "theta", hanging), _Axis(params, "y", "phi", hanging))
        self.cart_count = params.hardware.ball_screw_pitch_m / params.hardware.cart_counts_per_rev
        self.angle_count = 2 * math.pi / params.hardware.angle_counts_per_rev
        self.volt_step = params.hardware.dac_range_v / (2 ** (params.hardware.dac_bits - 1) - 1)

    def measure(self) -> tuple[float, float, float, float]:
        def q(value, step):
            return math.floor(value / step + 0.5) * step
        x, y = (q(a.x, self.cart_count) for a in self.axes)
        theta, phi = (q(a.q, self.angle_count) for a in self.axes)
        return x, y, theta, phi

    def dac(self, volts: float) -> float:
        return max(-32768, min(32767, math.floor(abs(volts) / self.volt_step + 0.5) * (1 if volts >= 0 else -1))) \
            * self.volt_step

    def step(self, volts) -> None:
        h = self.params.sample_time_s / SUBSTEPS
        for _ in range(SUBSTEPS):
            for axis, v in zip(self.axes, volts):
                axis.step(v, h)


def run_second(params, known, session, hanging: bool) -> Recording:
    plant = SecondPlant(params, hanging)
    rows, volts = [], []
    while not session.done and len(rows) < 300_000:
        q = plant.measure()
        u = [plant.dac(v) for v in session.step(q)]
        rows.append(q)
        volts.append(u)
        plant.step(u)
    q, u = np.array(rows), np.array(volts)
    t = np.arange(len(q)) * params.sample_time_s
    return Recording(t=t, x=q[:, 0], y=q[:, 1], theta=q[:, 2], phi=q[:, 3], u_x=u[:, 0], u_y=u[:, 1],
                     source="second plant")


def _fit(tmp_path, name, recordings):
    paths = []
    for i, rec in enumerate(recordings):
        path = tmp_path / f"{name}{i}.csv"
        write_csv(rec, path)
        paths.append(str(path))
    out = tmp_path / name
    assert cli.main([*paths, "--out", str(out), "--no-figures"]) == 0
    return load_rig_params(out / "identified_params.yaml")


@pytest.fixture(scope="module")
def fits(tmp_path_factory):
    paper = load_rig_params()
    true = perturbed_friction(paper, SEED)
    tmp = tmp_path_factory.mktemp("second_plant")
    suite = _fit(tmp, "suite", simulate_identification(true, paper, seed=SEED))
    second = _fit(tmp, "second", [run_second(true, paper, CartSession(paper), False),
                                  run_second(true, paper, JointSession(paper), True)])
    return true, suite, second


def _values(params):
    out = {}
    for axis in ("x", "y"):
        for direction in ("positive", "negative"):
            b = getattr(params.cart[axis].friction, direction)
            for key in ("coulomb_n", "stiction_n", "stribeck_velocity_m_s", "viscous_n_s_per_m"):
                out[f"{axis}.{direction}.{key}"] = getattr(b, key)
    for angle in ("theta", "phi"):
        out[f"{angle}.jc"] = params.pendulum.joint_coulomb_n[angle]
        out[f"{angle}.jd"] = params.pendulum.joint_viscous_kg_per_s[angle]
    return out


def test_the_second_plant_is_a_different_simulator_of_the_same_rig(fits):
    true, _, _ = fits
    plant = SecondPlant(true, hanging=False)
    assert type(plant).__module__ != "ipcs_sim.plant"
    start = plant.measure()
    plant.step((0.0, 0.0))
    assert plant.measure() == start        # at rest stays at rest


def test_the_cli_gives_the_same_values_from_both_simulators(fits):
    _, suite, second = fits
    a, b = _values(suite), _values(second)
    differences = {k: b[k] / a[k] - 1.0 for k in a}
    tolerance = {k: (0.15 if "stribeck" in k else 0.05) for k in a}
    assert {k: round(d, 4) for k, d in differences.items() if abs(d) > tolerance[k]} == {}


def test_both_simulators_recordings_recover_the_rig_they_simulate(fits):
    true, suite, second = fits
    t = _values(true)
    for fitted in (suite, second):
        f = _values(fitted)
        assert {k: round(f[k] / t[k] - 1, 4) for k in t
                if abs(f[k] / t[k] - 1) > (0.25 if "stribeck" in k else 0.10)} == {}
