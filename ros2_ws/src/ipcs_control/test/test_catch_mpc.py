"""The constraint-aware catch (ipcs_control.catch_mpc): on the simulated rig it recovers a release that the FL
catch does not (issue 12); a plan asked for one block ahead runs from the next block, a late one lets the last go on."""

import math
import time

import numpy as np
import pytest

from ipcs_card.protocol import COMMAND_DELAY_SAMPLES
from ipcs_control.catch_mpc import BackgroundSolver, CatchMPC, InlineSolver
from ipcs_control.hybrid_controller import HybridController, Law
from ipcs_model.params import load_rig_params

simulate_module = pytest.importorskip("ipcs_sim.simulate")
from ipcs_sim.scenario import Scenario  # noqa: E402

P = load_rig_params()
LIMIT = {a: P.hardware.dac_range_v * P.cart[a].servo_gain_n_per_v for a in "xy"}
ON_TABLE_M = 0.5 * P.hardware.table_travel_m - 0.004      # the MOA searches' "never on the end stops"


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
    assert mpc.catches is not None and mpc.catches[0].planner.solves > 10          # it re-planned on the way
    assert np.max(np.abs(r.forces[:, 0])) <= LIMIT["x"] + 1e-9
    assert r.info["law_x"][-1] == Law.HINF
    _, r_fl, recovered_fl = _release_on_x(9.5, None)
    assert not recovered_fl, np.max(np.abs(r_fl.true_state[:, 0]))


class _HeldSolver(InlineSolver):
    """The real planner, but a plan comes back only when the test lets it (a solve longer than a block)."""

    def __init__(self, planner):
        super().__init__(planner)
        self.back = True

    def ready(self):
        return self.back


def _catch_of_x(solver_type=InlineSolver):
    controller = HybridController(P, {"catch": {"law": "mpc"}})
    planner = controller.catches[0].planner
    solver = solver_type(planner)
    return CatchMPC(planner, P.sample_time_s, solver), planner, solver


def test_a_plan_asked_for_one_block_ahead_runs_from_the_next_block_and_a_late_one_lets_the_last_go_on():
    catch, planner, solver = _catch_of_x(_HeldSolver)
    block = planner.settings.block_samples
    state, pending = [0.0, 0.0, math.radians(9.0), 0.0], [0.0]
    catch.start()
    assert catch.force(state, pending) is None and not catch.has_force      # the first block has no plan
    catch.hold(-20.0, state, pending)                                       # the caller's FL force, held
    first_plan = solver.result()
    assert first_plan is not None and len(first_plan) == planner.max_blocks - 1
    for _ in range(block - 1):
        assert catch.force(state, pending) == -20.0
    assert catch.force(state, pending) == first_plan[0]                     # block 1: the plan asked at block 0
    second_plan = solver.result()
    solver.back = False                                                     # the plan for block 2 is late
    for _ in range(block - 1):
        catch.force(state, pending)
    assert catch.force(state, pending) == first_plan[1] and catch.late_plans == 1
    solver.back = True
    for _ in range(block - 1):
        catch.force(state, pending)
    assert catch.force(state, pending) == second_plan[1]                    # block 3: the late plan, a block on
    assert not np.array_equal(first_plan[1:3], second_plan[:2])


def test_the_background_solver_returns_the_plan_the_inline_solver_does():
    inline_catch, _, inline = _catch_of_x(InlineSolver)
    _, _, background = _catch_of_x(BackgroundSolver)
    try:
        state, pending = [0.01, 0.2, math.radians(8.0), 0.1], [3.0]
        inline.request(state, pending, 100)
        background.request(state, pending, 100)
        deadline = time.monotonic() + 30.0
        while not background.ready() and time.monotonic() < deadline:
            time.sleep(0.001)
        assert background.ready()
        assert np.array_equal(background.result(), inline.result())
    finally:
        background.close()
