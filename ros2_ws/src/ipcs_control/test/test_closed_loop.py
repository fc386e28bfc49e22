"""Done-when of issue 4: on the simulated rig with the paper's friction, the hybrid controller swings
the pendulum up from the 18 deg rest and balances it for 60 s; and every Table VI strategy balances.
Every run has the card's timing: the answer to sample k acts from tick k + 1.

The swing-up starts with the carts at the centre of the table: the travel guard ends eq. (21)'s first
push when braking would need the rest of the table (docs/control.md), so every lean combination swings
up with the carts within 0.140 m of the centre.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from ipcs_card.protocol import COMMAND_DELAY_SAMPLES
from ipcs_control.design import PAPER_DESIGN
from ipcs_control.hybrid_controller import HybridController, Law
from ipcs_control.strategies import STRATEGIES
from ipcs_model.params import load_rig_params

simulate_module = pytest.importorskip("ipcs_sim.simulate")
from ipcs_sim.scenario import Scenario  # noqa: E402

P = load_rig_params()
HALF_TABLE = 0.5 * P.hardware.table_travel_m
SWING_TRAVEL_M = 0.140   # the carts stay this close to the centre during a swing-up from the centre (issue 12)
LEANS = [(18.0, 18.0), (18.0, -18.0), (-18.0, 18.0), (-18.0, -18.0), (18.0, 0.0), (-18.0, 0.0), (0.0, 18.0),
         (0.0, -18.0)]


def run(initial, seconds, strategy="hybrid", config=None, plant=P):
    controller = HybridController(P, config, strategy=strategy)
    result = simulate_module.simulate(controller, Scenario(params=plant, initial_state=tuple(initial)), seconds,
                                      command_delay_samples=COMMAND_DELAY_SAMPLES)
    return controller, result


TWO_DEGREES = [0.0, 0.0, math.radians(2.0), math.radians(-1.5), 0, 0, 0, 0]


def rest_on_the_stop(lean):
    """At rest on the stops, the carts at the centre of the table."""
    return [0.0, 0.0, math.radians(lean[0]), math.radians(lean[1]), 0.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("lean", LEANS, ids=[f"{a:+g},{b:+g}" for a, b in LEANS])
def test_every_lean_swings_up_from_the_centre_and_balances_with_the_carts_within_140_mm(lean):
    controller, r = run(rest_on_the_stop(lean), 4.0)
    laws = np.stack([r.info["law_x"], r.info["law_y"]], axis=1)
    for i in (0, 1):
        if lean[i]:
            assert laws[0, i] == Law.SWING_UP
    assert not np.any(laws == Law.FAULT)
    assert np.all(laws[r.t >= 2.0] == Law.HINF)
    assert np.max(np.abs(r.true_state[:, :2])) <= SWING_TRAVEL_M, np.max(np.abs(r.true_state[:, :2]), axis=0)
    assert np.max(np.abs(np.degrees(r.true_state[-1, 2:4]))) < 1.0


@pytest.mark.slow
# Both axes at once from the centre (the "done when"); the 8 starts of 4 s above check each lean.
@pytest.mark.parametrize("lean", [(18.0, 18.0)], ids=["both"])
def test_swing_up_from_rest_and_balance_for_60_s(lean):
    controller, r = run(rest_on_the_stop(lean), 62.0)
    laws = np.stack([r.info["law_x"], r.info["law_y"]], axis=1)
    swung = [i for i in (0, 1) if lean[i]]
    for i in swung:
        assert laws[0, i] == Law.SWING_UP
    assert not np.any(laws == Law.FAULT)
    assert np.max(np.abs(r.true_state[:, :2])) < HALF_TABLE - 0.004     # never on the table's end stops
    balanced = r.t >= 2.0
    assert np.all(laws[balanced] == Law.HINF)                           # 60 s in the H-inf region
    assert np.max(np.abs(np.degrees(r.true_state[balanced][:, 2:4]))) < 3.0
    late = r.t >= 12.0
    assert np.max(np.abs(np.degrees(r.true_state[late][:, 2:4]))) < 0.5
    assert np.max(np.abs(r.true_state[late][:, :2])) < 0.02              # back at the setpoint (0, 0)


@pytest.mark.parametrize("strategy", sorted(STRATEGIES))
def test_every_strategy_balances_from_two_degrees(strategy):
    controller, r = run(TWO_DEGREES, 3.0, strategy)
    assert controller.last.law == (Law.HINF, Law.HINF)
    late = r.t >= 1.5
    assert np.max(np.abs(np.degrees(r.true_state[late][:, 2:4]))) < 1.0
    assert np.max(np.abs(r.true_state[:, :2])) < 0.1


def test_the_dob_knows_the_card_delay_and_does_not_chatter():
    """With the DOB's Q path delayed like the card (default), balancing needs newtons; told there is
    no delay, the DOB drives both axes into a limit cycle near the DAC's limit (23 N on X)."""
    # The paper's design: the defaults' dither adds its own 3 N sine to the median force.
    _, told = run(TWO_DEGREES, 10.0, config=PAPER_DESIGN)
    _, untold = run(TWO_DEGREES, 10.0, config={**PAPER_DESIGN, "timing": {"command_delay_samples": 0}})
    late = told.t >= 5.0
    median_told = np.median(np.abs(told.forces[late]), axis=0)
    median_untold = np.median(np.abs(untold.forces[late]), axis=0)
    assert median_told[0] < 2.0 and median_told[1] < 8.0, median_told
    assert median_untold[0] > 10.0 and median_untold[1] > 40.0, median_untold


def test_the_balancing_limit_cycle_comes_from_the_joint_coulomb_friction():
    """The named cause of the Table VI gap of the paper's design (docs/control.md): remove the joint's Coulomb
    term of eq. (8) from the simulated rig and the cart's limit cycle shrinks to a third or less."""
    frictionless_joint = P.with_changes(pendulum=replace(P.pendulum, joint_coulomb_n={"theta": 0.0, "phi": 0.0}))
    amplitude = {}
    for name, plant in (("paper", P), ("no joint coulomb", frictionless_joint)):
        _, r = run(TWO_DEGREES, 20.0, config=PAPER_DESIGN, plant=plant)
        late = r.t >= 10.0
        amplitude[name] = np.max(np.abs(r.true_state[late][:, :2]), axis=0)
    assert np.all(amplitude["paper"] > 5e-3), amplitude
    assert np.all(amplitude["no joint coulomb"] < amplitude["paper"] / 3.0), amplitude


@pytest.mark.parametrize("start, recovers", [("cost_to_go", True), ("least_norm", False)])
def test_a_release_at_six_degrees_needs_the_cost_to_go_handover(start, recovers):
    """Let go at rest at 6 deg on X: FL catches the rod at the DAC limit and hands over at 3 deg; from
    the cost-to-go state the H-inf law stops the cart on the table, from the least-norm one it does not. The
    paper's design: with the issue-12 defaults the least-norm start recovers from 6 deg too (measured)."""
    initial = [0.0, 0.0, math.radians(6.0), 0.0, 0.0, 0.0, 0.0, 0.0]
    controller, r = run(initial, 5.0, config={**PAPER_DESIGN, "switching": {"hinf_start": start}})
    laws = np.stack([r.info["law_x"], r.info["law_y"]], axis=1)
    on_table = np.max(np.abs(r.true_state[:, 0])) < HALF_TABLE - 0.004
    balanced = not np.any(laws == Law.FAULT) and abs(math.degrees(r.true_state[-1, 2])) < 1.0
    assert (on_table and balanced) == recovers, (np.max(np.abs(r.true_state[:, 0])), r.true_state[-1, 2])
