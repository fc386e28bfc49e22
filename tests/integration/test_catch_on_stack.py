"""The constraint-aware catch (catch.law: mpc) in the controller node, on the full stack in lockstep.

A battery impact 2.2 times the paper's on X while balancing (ipcs_experiments.definitions.strong_impact): in
process (ipcs_sim.simulate) the default FL catch loses the rod (the cart reaches the table's end) and the MPC
catch recovers it with the cart within 145 mm (measured 2026-12-18; with the FL catch this test's run on the
stack failed at 160.9 mm). Here the run goes through the nodes over DDS (rig, driver, controller composed,
recorded to a bag and read back); in lockstep the node solves each plan in its step, so no plan is late. How
the catch does against the wall clock (plans on a worker thread) is make bench's (bench/catch_realtime.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipcs_control.design import controller_config
from ipcs_experiments import definitions as sc
from ipcs_experiments.fullstack import run_fullstack
from ipcs_model.params import load_rig_params

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ON_TABLE_M = 0.5 * load_rig_params().hardware.table_travel_m - 0.004     # the MOA searches' "off the end stops"
HINF_EXIT_DEG = controller_config()["switching"]["hinf_exit_deg"]


def test_the_nodes_mpc_catch_recovers_an_impact_that_leaves_the_h_inf_region(tmp_path):
    run = run_fullstack(sc.strong_impact("mpc"), tmp_path / "mpc")
    trace = run.trace
    assert trace.completeness() == 1.0
    after = trace.t >= 1.0
    peak_deg = math.degrees(np.max(np.abs(trace.true_state[after, 2])))
    assert peak_deg > HINF_EXIT_DEG + 1.0, f"the impact kept the rod at {peak_deg:.2f} deg: no catch"
    travel_m = np.max(np.abs(trace.true_state[:, 0]))
    assert travel_m < ON_TABLE_M, f"the cart reached {1e3 * travel_m:.1f} mm"
    last_second = trace.t >= trace.t[-1] - 1.0
    assert math.degrees(np.max(np.abs(trace.true_state[last_second, 2]))) < 1.0, "not balanced again"
    controller = run.node_diagnostics("controller")
    assert int(controller["catch_plans_x"]) > 20, controller        # it re-planned through the catch
    assert int(controller["catch_late_plans_x"]) == 0, controller   # lockstep: each plan solved in the step
    assert (controller["law_x"], controller["law_y"]) == ("hinf", "hinf"), controller
