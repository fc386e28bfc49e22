"""The MOA bound (ipcs_control.moa_bound): least cart travel to recover, on the sampled linear model."""

import math

import numpy as np
import pytest
from scipy import signal

from ipcs_control.moa_bound import least_travel
from ipcs_model.linear import linear_axis_model
from ipcs_model.params import load_rig_params

P = load_rig_params()
HORIZON_S = 2.0


@pytest.fixture(scope="module")
def ten_degrees():
    return least_travel(P, "x", 10.0, horizon_s=HORIZON_S)


def test_the_least_travel_sequence_recovers_within_the_force_limit_on_the_continuous_model(ten_degrees):
    forces = np.array(ten_degrees.forces_n)
    limit = P.hardware.dac_range_v * P.cart["x"].servo_gain_n_per_v
    assert np.max(np.abs(forces)) <= limit * (1 + 1e-9)
    # Replay it (one sample late, held over each sample) on eq. (13) integrated finely.
    m = linear_axis_model(P, "x")
    fine = 20
    applied = np.repeat(np.concatenate([[0.0], forces[:-1]]), fine)
    t = np.arange(applied.size) * P.sample_time_s / fine
    x0 = [0.0, 0.0, math.radians(10.0), 0.0]
    _, _, states = signal.lsim((m.A, m.B, np.eye(4), np.zeros((4, 1))), applied, t, X0=x0, interp=False)
    assert np.max(np.abs(states[:, 0])) == pytest.approx(ten_degrees.travel_m, rel=0.01)
    end = states[-1] + (m.A @ states[-1] + m.B[:, 0] * applied[-1]) * P.sample_time_s / fine
    assert abs(end[1]) < 1e-3 and abs(math.degrees(end[2])) < 0.01 and abs(math.degrees(end[3])) < 0.1


def test_the_papers_fourteen_degrees_cannot_be_recovered_from_rest_on_the_table(ten_degrees):
    half_table = 0.5 * P.hardware.table_travel_m
    assert ten_degrees.travel_m < half_table
    assert least_travel(P, "x", 14.0, horizon_s=HORIZON_S, travel_limit_m=half_table).travel_m is None


def test_an_inward_push_needs_less_travel(ten_degrees):
    pushed = least_travel(P, "x", 10.0, rate_deg_s=-20.0, horizon_s=HORIZON_S)
    assert pushed.travel_m < ten_degrees.travel_m


def test_with_the_carts_friction_the_bound_lets_the_friction_help_the_drive_brake():
    """A lower bound must allow every force sequence the drive can make: braking, the viscous (and Coulomb)
    friction adds to the DAC's force, so the net force may exceed the DAC's range; the DAC itself never does."""
    axis, limit = "x", P.hardware.dac_range_v * P.cart["x"].servo_gain_n_per_v
    bound = least_travel(P, axis, 8.0, horizon_s=1.0, check_every_samples=1, cart_friction=True)
    net = np.array(bound.forces_n)
    # The cart's velocity under the sequence, on the sampled model (command k acts from sample k + 1).
    m = linear_axis_model(P, axis)
    ad, bd, *_ = signal.cont2discrete((m.A, m.B, m.C, np.zeros((2, 1))), P.sample_time_s, method="zoh")
    state, velocity = np.array([0.0, 0.0, math.radians(8.0), 0.0]), []
    for k in range(net.size):
        velocity.append(state[1])
        state = ad @ state + bd[:, 0] * (net[k - 1] if k else 0.0)
    acting = net[:-1]                               # command k against the velocity at sample k + 1
    dac = acting + P.nominal_viscous(axis) * np.array(velocity[1:])
    coulomb = max(P.cart[axis].friction.positive.coulomb_n, P.cart[axis].friction.negative.coulomb_n)
    assert np.max(np.abs(dac)) <= (limit + coulomb) * (1 + 1e-6)
    assert np.max(np.abs(acting)) > 1.05 * limit, "the net force never went beyond the DAC's range"
    assert bound.travel_m > least_travel(P, axis, 8.0, horizon_s=1.0, check_every_samples=1).travel_m
