"""The catch's linear programme (ipcs_control.catch_lp): the plan keeps the DAC and the table, and its least
travel is the one a dense formulation solved apart by scipy's linprog finds, at every horizon the catch asks."""

import math

import numpy as np
import pytest
from scipy import optimize

from ipcs_card.protocol import COMMAND_DELAY_SAMPLES
from ipcs_control.catch_lp import CatchPlanner, CatchSettings
from ipcs_control.design import controller_config
from ipcs_model.params import load_rig_params

pytest.importorskip("highspy")

P = load_rig_params()
LIMIT = {a: P.hardware.dac_range_v * P.cart[a].servo_gain_n_per_v for a in "xy"}
SETTINGS = CatchSettings.from_config(controller_config()["catch"])


@pytest.mark.parametrize("axis", ["x", "y"])
def test_the_plan_brings_the_rod_to_rest_within_the_dac_and_the_table(axis):
    settings = SETTINGS
    planner = CatchPlanner(P, axis, settings, COMMAND_DELAY_SAMPLES, LIMIT[axis])
    start = [0.0, 0.0, math.radians(9.0), 0.0]
    forces = planner.plan(start, [0.0], planner.max_blocks)
    assert forces is not None
    z = planner.predict_start(start, [0.0])
    worst_dac, travel = 0.0, 0.0
    for f in forces:
        for _ in range(settings.block_samples):
            # what the DAC gives: the plan plus the Tustin share of the carts' friction it rides on
            worst_dac = max(worst_dac, abs(f + planner.viscous * z[1]) + planner.coulomb)
            z = planner.a @ z + planner.b * f
            travel = max(travel, abs(z[0]))
    assert worst_dac <= settings.force_fraction * LIMIT[axis] * 1.02     # within a block's change of v
    assert travel <= settings.travel_limit_m + 1e-6
    assert np.allclose(z[1:], 0.0, atol=1e-6)
    # 11 deg is out of reach on the table (the least travel is beyond it): no plan keeps the limit, the
    # fallback (least travel, unbounded) still returns one
    far = planner.plan([0.0, 0.0, math.radians(11.0), 0.0], [0.0], planner.max_blocks)
    assert far is not None and np.max(np.abs(far)) <= settings.force_fraction * LIMIT[axis] + 1e-6


def _least_travel_dense(planner, state, pending, blocks):
    """The same programme written the other way: the block-end states as dense sums of the forces (N)."""
    z = planner.predict_start(state, pending)
    n, s = blocks, planner.settings
    powers = [np.eye(4)]
    for _ in range(n):
        powers.append(planner.a_block @ powers[-1])
    response = np.zeros((n, 4, n))            # block j's force on the state at the end of block k
    for k in range(n):
        for j in range(k + 1):
            response[k, :, j] = powers[k - j] @ planner.b_block
    drift = np.array([powers[k + 1] @ z for k in range(n)])
    v_end = response[:, 1, :]
    v_start = np.vstack([np.zeros((1, n)), v_end[:-1]])
    v0_end = drift[:, 1]
    v0_start = np.concatenate([[z[1]], v0_end[:-1]])
    room = planner.force_limit - planner.coulomb
    a_ub, b_ub = [], []
    for sign in (1.0, -1.0):                  # |x_k| <= t
        a_ub.append(np.hstack([sign * response[:, 0, :], -np.ones((n, 1))]))
        b_ub.append(-sign * drift[:, 0])
    for v, v0 in ((v_start, v0_start), (v_end, v0_end)):   # |F + Td v| <= room
        total = np.eye(n) + planner.viscous * v
        for sign in (1.0, -1.0):
            a_ub.append(np.hstack([sign * total, np.zeros((n, 1))]))
            b_ub.append(room - sign * planner.viscous * v0)
    a_eq = np.hstack([response[-1, 1:, :], np.zeros((3, 1))])
    cost = np.zeros(n + 1)
    cost[-1] = 1.0
    for travel in (s.travel_limit_m, None):
        bounds = [(-planner.force_limit, planner.force_limit)] * n + [(0.0, travel)]
        result = optimize.linprog(cost, A_ub=np.vstack(a_ub), b_ub=np.concatenate(b_ub), A_eq=a_eq,
                                  b_eq=-drift[-1, 1:], bounds=bounds, method="highs-ipm")
        if result.status == 0:
            return result.fun
    return None


@pytest.mark.parametrize("axis", ["x", "y"])
def test_the_warm_started_plans_have_the_least_travel_of_a_dense_programme_solved_apart(axis):
    planner = CatchPlanner(P, axis, SETTINGS, COMMAND_DELAY_SAMPLES, LIMIT[axis])
    # A catch's requests one after another (the horizon shrinking), each warm-started from the last.
    requests = [([0.0, 0.0, math.radians(9.0), 0.0], 150), ([0.004, 0.1, math.radians(9.5), 0.05], 140),
                ([0.03, 0.4, math.radians(7.0), -0.4], 120), ([-0.05, -0.3, math.radians(-6.0), 0.2], 90),
                ([0.08, 0.2, math.radians(2.0), -0.1], 40)]
    for state, blocks in requests:
        forces = planner.plan(state, [1.0], blocks)
        assert forces is not None and len(forces) == blocks
        z, travel = planner.predict_start(state, [1.0]), 0.0
        for f in forces:
            for _ in range(SETTINGS.block_samples):
                z = planner.a @ z + planner.b * f
            travel = max(travel, abs(z[0]))        # at block ends, as the programme bounds it
        expected = _least_travel_dense(planner, state, [1.0], blocks)
        assert expected is not None
        assert travel == pytest.approx(expected, rel=1e-5, abs=1e-6), (state, blocks)
