"""What the controller node refuses to run against the wall clock (controller_node.realtime_config_error)."""

from ipcs_control.controller_node import realtime_config_error
from ipcs_control.design import controller_config


def test_the_mpc_catch_is_refused_in_real_time_with_one_line_naming_the_key():
    error = realtime_config_error(controller_config({"catch": {"law": "mpc"}}), use_sim_time=False)
    assert error is not None and error.startswith("parameter 'catch.law': ") and "\n" not in error


def test_the_mpc_catch_runs_in_lockstep_and_the_default_catch_runs_anywhere():
    assert realtime_config_error(controller_config({"catch": {"law": "mpc"}}), use_sim_time=True) is None
    for use_sim_time in (False, True):
        assert realtime_config_error(controller_config(), use_sim_time=use_sim_time) is None
