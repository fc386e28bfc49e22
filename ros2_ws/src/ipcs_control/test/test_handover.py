"""The H-inf handover state (ipcs_control.handover): it continues the FL force, and among the states
that do, it is the one with the least cost to come (checked by running the sampled loop forward)."""

import warnings

import numpy as np
import pytest
from scipy import signal

from ipcs_control.design import controller_config, design_hinf
from ipcs_control.handover import cost_to_go_start
from ipcs_control.lsdp import DiscreteController
from ipcs_model.linear import linear_axis_model
from ipcs_model.params import load_rig_params

P = load_rig_params()
WEIGHTS = controller_config()["switching"]["start_cost"]


def run_cost(axis, controller_state, plant, pending, steps=5000):
    """The cost sum of the sampled linear loop (card delay of one sample) from this start."""
    m = linear_axis_model(P, axis)
    ad, bd, _, _, _ = signal.cont2discrete((m.A, m.B, m.C, np.zeros((2, 1))), P.sample_time_s, method="zoh")
    k = DiscreteController(design_hinf(P, axis).discrete)
    k.x = list(controller_state)
    x, waiting, cost = np.array(plant, dtype=float), pending, 0.0
    for _ in range(steps):
        e = (-x[0], -x[2])
        u = k.output(e)
        cost += WEIGHTS["position"] * x[0] ** 2 + WEIGHTS["angle"] * x[2] ** 2 + WEIGHTS["force"] * u ** 2
        k.advance(e)
        x = ad @ x + bd[:, 0] * waiting
        waiting = u
    return cost


@pytest.mark.parametrize("axis", ["x", "y"])
def test_the_start_continues_the_force_and_costs_least(axis):
    design = design_hinf(P, axis)
    start = cost_to_go_start(P, axis, design.discrete, 1, WEIGHTS)
    k = DiscreteController(design.discrete)
    rng = np.random.default_rng(3)
    for _ in range(5):
        plant = rng.normal(0, [0.01, 0.2, 0.04, 0.5])
        pending, force = rng.normal(0, 5.0, 2)
        errors = (-plant[0], -plant[2])
        chosen = start.state(plant, [pending], errors, force)
        k.x = list(chosen)
        assert k.output(errors) == pytest.approx(force, abs=1e-9)
        best = run_cost(axis, chosen, plant, pending)
        # Any other state with the same force costs more: move along the force's null space.
        for _ in range(4):
            step = rng.normal(0, 1.0, len(chosen))
            step -= start.c * (start.c @ step) / (start.c @ start.c)
            other = np.array(chosen) + 0.05 * np.linalg.norm(chosen) * step / np.linalg.norm(step)
            k.x = list(other)
            assert k.output(errors) == pytest.approx(force, abs=1e-6)
            assert run_cost(axis, other, plant, pending) > best


def test_an_unstable_sampled_loop_is_refused():
    design = design_hinf(P, "x")
    with pytest.raises(ValueError, match="not stable"):
        cost_to_go_start(P, "x", design.discrete, 30, WEIGHTS)   # 60 ms: the loop tolerates 40


@pytest.mark.parametrize("axis", ["x", "y"])
def test_the_start_is_designed_without_a_numerical_warning(axis):
    """The loop's Lyapunov equation is solved on the balanced matrix: on the raw one scipy warned of an
    ill-conditioned matrix (rcond 1e-18) at every controller start, a warning a user cannot act on."""
    design = design_hinf(P, axis)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        start = cost_to_go_start(P, axis, design.discrete, 1, WEIGHTS)
    assert np.all(np.isfinite(start.weighting))
