"""ipcs_bringup.stack: the command lines of the one start-up of the suite (no process is started here)."""

import pytest

from ipcs_bringup.launcher import LaunchError
from ipcs_bringup.stack import Stack
from ipcs_bringup.suite import SuiteError, render_value


def _pairs(command):
    return [command[i + 1] for i, arg in enumerate(command) if arg == "-p"]


def _files(command):
    return [command[i + 1] for i, arg in enumerate(command) if arg == "--params-file"]


def test_a_lockstep_driver_gets_the_hub_sim_time_and_then_the_callers_overrides(tmp_path):
    extra = tmp_path / "driver_extra.yaml"
    extra.write_text("/**:\n  ros__parameters: {}\n")
    stack = Stack(mode="lockstep", params_files={"driver": [extra]})
    try:
        command = stack.command("driver", {"auto_arm": True, "safety.watchdog_s": 0.5})
    except LaunchError:
        pytest.skip("the workspace is not installed")
    finally:
        stack.stop()
    assert command[0].endswith("lib/ipcs_driver/driver")
    assert _pairs(command) == [f"can_channel:={stack.channel}", "use_sim_time:=true", "auto_arm:=true",
                               "safety.watchdog_s:=0.5"]
    files = _files(command)
    assert files[0].endswith("ipcs_driver/config/driver.yaml") and files[1:] == [str(extra)]


def test_a_realtime_rig_gets_its_mode_and_a_list_as_a_double_array():
    stack = Stack(mode="realtime")
    try:
        command = stack.command("rig", {"initial_state": [0, 0, 0.01, 0, 0, 0, 0, 0]})
    except LaunchError:
        pytest.skip("the workspace is not installed")
    finally:
        stack.stop()
    assert _pairs(command) == [f"can_channel:={stack.channel}", "mode:=realtime",
                               "initial_state:=[0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]"]


def test_two_stacks_get_two_domains_and_two_hub_ports():
    first, second = Stack(), Stack()
    try:
        assert first.domain_id != second.domain_id and first.port != second.port
    finally:
        first.stop()
        second.stop()


def test_an_unknown_mode_or_node_is_one_clear_error():
    with pytest.raises(SuiteError, match="mode 'fast'"):
        Stack(mode="fast")
    with pytest.raises(SuiteError, match="node 'plant'"):
        Stack(params_files={"plant": ["x.yaml"]})


def test_a_list_of_strings_renders_as_a_string_array():
    assert render_value(["a", "true"]) == "[a, 'true']"
