"""The linear head-impulse analysis agrees with the nonlinear simulated rig it summarises."""

import math
from dataclasses import replace

import numpy as np
import pytest

from ipcs_card.protocol import COMMAND_DELAY_SAMPLES
from ipcs_control.design import PAPER_DESIGN, controller_config
from ipcs_control.hybrid_controller import HybridController
from ipcs_control.impulse_analysis import head_impulse_response
from ipcs_model.params import TustinFrictionParams, load_rig_params
from ipcs_sim.scenario import HeadImpulse, Scenario
from ipcs_sim.simulate import simulate

P = load_rig_params()


def frictionless(params):
    def still(branch):
        return replace(branch, coulomb_n=0.0, stiction_n=0.0, viscous_n_s_per_m=0.0)
    cart = {a: replace(params.cart[a], friction=TustinFrictionParams(still(params.cart[a].friction.positive),
                                                                    still(params.cart[a].friction.negative)))
            for a in ("x", "y")}
    pendulum = replace(params.pendulum, joint_coulomb_n={"theta": 0.0, "phi": 0.0},
                       joint_viscous_kg_per_s={"theta": 0.0, "phi": 0.0})
    return params.with_changes(cart=cart, pendulum=pendulum)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_excursion_per_impulse_matches_the_frictionless_rig(axis):
    impulse = 0.01
    linear = head_impulse_response(P, axis)
    vector = (impulse, 0.0) if axis == "x" else (0.0, impulse)
    scenario = Scenario(params=frictionless(P), events=(HeadImpulse(0.1, vector),))
    r = simulate(HybridController(P, strategy="hinf"), scenario, 8.0, command_delay_samples=COMMAND_DELAY_SAMPLES)
    i = 0 if axis == "x" else 1
    peak = np.max(np.abs(r.true_state[:, i]))
    assert peak == pytest.approx(linear.excursion_m_per_ns * impulse, rel=0.15)
    assert np.max(np.abs(r.true_state[:, 2 + i])) == pytest.approx(linear.angle_rad_per_ns * impulse, rel=0.15)


def test_the_paper_law_needs_more_than_the_table_for_a_hard_battery():
    """On the paper's rig the law spends about 2.7 m of cart per N s: 0.06 N s fill the 160 mm half table."""
    for axis in ("x", "y"):
        r = head_impulse_response(P, axis, controller_config(PAPER_DESIGN))
        assert 0.04 < r.admissible_impulse_ns(0.5 * P.hardware.table_travel_m) < 0.08
        assert math.isfinite(r.force_n_per_ns) and r.force_n_per_ns > 0
