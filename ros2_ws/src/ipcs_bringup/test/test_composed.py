"""ipcs_bringup.composed: each composed node's own arguments (no process is started here)."""

import pytest

from ipcs_bringup.composed import composed_arguments
from ipcs_bringup.suite import SuiteError, SuiteOptions


def _pairs(args):
    return [args[i + 1] for i, arg in enumerate(args) if arg == "-p"]


def test_in_simulation_the_rig_and_the_driver_share_one_virtual_bus_and_the_controller_has_none():
    args = composed_arguments(SuiteOptions(mode="lockstep"), channel="ipcs-composed-test")
    assert list(args) == ["rig", "driver", "controller"]
    bus = ["can_interface:=virtual", "can_channel:=ipcs-composed-test"]
    assert _pairs(args["rig"]) == ["mode:=lockstep", "lockstep_timeout_s:=30.0", *bus]
    assert _pairs(args["driver"]) == ["use_sim_time:=true", *bus]
    assert _pairs(args["controller"]) == ["use_sim_time:=true"]


def test_the_real_rig_variant_keeps_the_drivers_own_bus_and_takes_overrides():
    options = SuiteOptions(mode="realtime", nodes=("driver", "controller"),
                           overrides={"controller": {"strategy": "hinf"}})
    args = composed_arguments(options)
    assert list(args) == ["driver", "controller"]
    assert not any("can_" in pair for pair in _pairs(args["driver"]))
    assert _pairs(args["controller"]) == ["strategy:=hinf"]


def test_an_unknown_node_is_one_clear_error():
    with pytest.raises(SuiteError, match="node 'plant'"):
        composed_arguments(SuiteOptions(nodes=("plant",)))


def test_the_launch_option_composed_is_read_as_a_boolean_and_refuses_other_text():
    from ipcs_bringup.suite import options_from_arguments
    assert options_from_arguments({"composed": "true"}).composed is True
    assert options_from_arguments({}).composed is False
    with pytest.raises(SuiteError, match="composed: must be true or false, got 'maybe'"):
        options_from_arguments({"composed": "maybe"})


def test_each_composed_node_gets_the_suites_namespace_and_a_lockstep_suite_outside_ipcs_its_own_clock():
    default = composed_arguments(SuiteOptions(mode="lockstep"), channel="c")
    assert all(args[1:3] == ["-r", "__ns:=/ipcs"] and "/clock:=/ipcs/clock" not in args for args in default.values())
    moved = composed_arguments(SuiteOptions(mode="lockstep", namespace="/rig2"), channel="c")
    for args in moved.values():
        assert args[1:5] == ["-r", "__ns:=/rig2", "-r", "/clock:=/rig2/clock"]


def test_the_identifications_sequencer_is_hosted_beside_the_rig_and_driver_with_only_its_own_parameters():
    from ipcs_bringup.launcher import split_arguments
    from ipcs_bringup.suite import options_from_arguments
    options = options_from_arguments(split_arguments(["nodes:=rig,driver,sequencer", "sequencer.session:=joints"]))
    args = composed_arguments(options, channel="c")
    assert list(args) == ["rig", "driver", "sequencer"]
    assert _pairs(args["sequencer"]) == ["session:=joints"]
    assert "--params-file" not in args["sequencer"]
