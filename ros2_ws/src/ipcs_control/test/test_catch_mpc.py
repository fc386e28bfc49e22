"""The constraint-aware catch (ipcs_control.catch_mpc): the plan keeps the DAC and the table, and on the
simulated rig it recovers a release that the FL catch does not (issue 12)."""

import math

import numpy as np
import pytest

from ipcs_card.protocol import COMMAND_DELAY_SAMPLES
from ipcs_control.catch_mpc import CatchPlanner, CatchSettings
from ipcs_control.design import controller_config
from ipcs_control.hybrid_controller import HybridController, Law
from ipcs_model.params import load_rig_params

simulate_module = pytest.importorskip("ipcs_sim.simulate")
from ipcs_sim.scenario import Scenario  # noqa: E402

P = load_rig_params()
LIMIT = {a: P.hardware.dac_range_v * P.cart[a].servo_gain_n_per_v for a in "xy"}
ON_TABLE_M = 0.5 * P.hardware.table_travel_m - 0.004      # the MOA searches' "never on the end stops"


@pytest.mark.parametrize("axis", ["x", "y"])
def test_the_plan_brings_the_rod_to_rest_within_the_dac_and_the_table(axis):
    settings = CatchSettings.from_config(controller_config()["catch"])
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


def _release_on_x(angle_deg, config):
    controller = HybridController(P, config)
    start = (0.0, 0.0, math.radians(angle_deg), 0.0, 0.0, 0.0, 0.0, 0.0)
    r = simulate_module.simulate(controller, Scenario(params=P, initial_state=start), 2.5,
                                 command_delay_samples=COMMAND_DELAY_SAMPLES)
    laws = np.stack([r.info["law_x"], r.info["law_y"]], axis=1)
    recovered = (np.max(np.abs(r.true_state[:, 0])) < ON_TABLE_M and not np.any(laws == Law.FAULT)
                 and abs(math.degrees(r.true_state[-1, 2])) < 3.0)
    return controller, r, recovered


def test_the_mpc_catch_recovers_a_release_at_nine_and_a_half_degrees_that_the_fl_catch_does_not():
    """Measured: the FL catch (default) recovers up to 8.5 deg on X, the MPC catch 9.5 deg (docs/control.md)."""
    mpc, r, recovered = _release_on_x(9.5, {"catch": {"law": "mpc"}})
    assert recovered, np.max(np.abs(r.true_state[:, 0]))
    assert mpc.catches is not None and mpc.catches[0].solves > 10          # it re-planned on the way
    assert np.max(np.abs(r.forces[:, 0])) <= LIMIT["x"] + 1e-9
    assert r.info["law_x"][-1] == Law.HINF
    _, r_fl, recovered_fl = _release_on_x(9.5, None)
    assert not recovered_fl, np.max(np.abs(r_fl.true_state[:, 0]))
