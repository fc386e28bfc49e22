"""The suite description (suite.py), the launcher's argument handling, and the launch file's mapping.

No process is started here; tests/integration/test_launcher.py runs the launcher for real.
"""

import importlib.util
import sys
import types
from pathlib import Path

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from ipcs_bringup.launcher import LaunchError, child_specs, find_executable, split_arguments
from ipcs_bringup.suite import (
    LAUNCH_ARGUMENTS,
    LOCKSTEP_RIG_ANSWER_TIMEOUT_S,
    SuiteError,
    SuiteOptions,
    build_suite,
    fifo_allowed,
    options_from_arguments,
    parse_value,
    render_value,
)

LAUNCH_FILE = Path(__file__).resolve().parents[1] / "launch" / "ipcs_sim.launch.py"
NO_PREFIXES = []


def fixed_port(port):
    return lambda: port


def params_of(node):
    return dict(node.parameters)


def test_lockstep_suite_wires_the_bus_and_sim_time():
    suite = build_suite(SuiteOptions(mode="lockstep"), prefixes=NO_PREFIXES, pick_port=fixed_port(41234))
    assert suite.hub.command()[1:] == ["-m", "can_remote", "-i", "virtual", "-c", "ipcs",
                                       "-H", "127.0.0.1", "-p", "41234"]
    assert [(n.name, n.package, n.executable) for n in suite.nodes] == [
        ("rig", "ipcs_sim", "rig"), ("driver", "ipcs_driver", "driver"), ("controller", "ipcs_control", "controller")]
    url = "ws://127.0.0.1:41234/"
    assert params_of(suite.node("rig")) == {"can_channel": url, "mode": "lockstep",
                                            "lockstep_timeout_s": LOCKSTEP_RIG_ANSWER_TIMEOUT_S}
    assert params_of(suite.node("driver")) == {"can_channel": url, "use_sim_time": True}
    assert params_of(suite.node("controller")) == {"use_sim_time": True}


def test_realtime_suite_runs_on_wall_time():
    suite = build_suite(SuiteOptions(mode="realtime", can_port=5000), prefixes=NO_PREFIXES)
    assert suite.hub.url == "ws://127.0.0.1:5000/"
    assert params_of(suite.node("rig"))["mode"] == "realtime"
    assert "lockstep_timeout_s" not in params_of(suite.node("rig"))
    assert all("use_sim_time" not in params_of(n) for n in suite.nodes)


def test_the_hub_gets_fifo_in_real_time_only_where_allowed():
    realtime = build_suite(SuiteOptions(mode="realtime", can_port=5000, hub_priority=15), prefixes=NO_PREFIXES)
    lockstep = build_suite(SuiteOptions(mode="lockstep", can_port=5000, hub_priority=15), prefixes=NO_PREFIXES)
    off = build_suite(SuiteOptions(mode="realtime", can_port=5000, hub_priority=0), prefixes=NO_PREFIXES)
    assert lockstep.hub.command()[0] != "chrt" and off.hub.command()[0] != "chrt"
    if fifo_allowed(15):
        assert realtime.hub.command()[:3] == ["chrt", "-f", "15"]
        assert realtime.hub.command()[3:] == off.hub.command()
    else:
        assert realtime.hub.command() == off.hub.command()


def test_hub_priority_argument_is_checked():
    assert options_from_arguments({"hub_priority": "0"}).hub_priority == 0
    for bad in ("x", "-1", "100"):
        with pytest.raises(SuiteError, match="hub_priority"):
            options_from_arguments({"hub_priority": bad})


def test_port_zero_asks_for_a_free_port_once():
    calls = []

    def pick():
        calls.append(1)
        return 40001

    suite = build_suite(SuiteOptions(), prefixes=NO_PREFIXES, pick_port=pick)
    assert calls == [1]
    assert params_of(suite.node("driver"))["can_channel"] == params_of(suite.node("rig"))["can_channel"] \
        == "ws://127.0.0.1:40001/"


def test_package_config_files_are_the_default_parameter_files(tmp_path):
    rig_file = tmp_path / "share" / "ipcs_sim" / "config" / "rig.yaml"
    rig_file.parent.mkdir(parents=True)
    rig_file.write_text("{}\n")
    (tmp_path / "share" / "ipcs_driver" / "config").mkdir(parents=True)   # package without driver.yaml
    suite = build_suite(SuiteOptions(can_port=1), prefixes=[str(tmp_path)])
    assert suite.node("rig").params_files == (str(rig_file),)
    assert suite.node("driver").params_files == ()


def test_given_parameter_files_replace_the_default(tmp_path):
    mine = tmp_path / "fast_driver.yaml"
    mine.write_text("{}\n")
    suite = build_suite(SuiteOptions(can_port=1, params_files={"driver": (str(mine),)}), prefixes=NO_PREFIXES)
    args = suite.node("driver").ros_args()
    assert args[:5] == ["--ros-args", "-r", "__ns:=/ipcs", "--params-file", str(mine)]
    assert args[5:] == ["-p", "can_channel:=ws://127.0.0.1:1/", "-p", "use_sim_time:=true"]


def test_missing_parameter_file_is_named(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(SuiteError, match=f"controller parameter file '{missing}': no such file"):
        build_suite(SuiteOptions(can_port=1, params_files={"controller": (str(missing),)}), prefixes=NO_PREFIXES)


def test_overrides_come_last_and_win():
    suite = build_suite(SuiteOptions(can_port=1, overrides={"driver": {"use_sim_time": False, "watchdog_ms": 40}}),
                        prefixes=NO_PREFIXES)
    assert suite.node("driver").parameters[-1] == ("watchdog_ms", 40)
    assert params_of(suite.node("driver"))["use_sim_time"] is False


def test_node_subset_keeps_start_order():
    suite = build_suite(SuiteOptions(can_port=1, nodes=("controller", "rig")), prefixes=NO_PREFIXES)
    assert [n.name for n in suite.nodes] == ["rig", "controller"]


@pytest.mark.parametrize("options, message", [
    (SuiteOptions(mode="fast", can_port=1), "mode 'fast': must be one of lockstep, realtime"),
    (SuiteOptions(nodes=("rig", "planner"), can_port=1), "node 'planner': unknown"),
    (SuiteOptions(overrides={"rigg": {"a": 1}}, can_port=1), "node 'rigg': unknown"),
    (SuiteOptions(nodes=(), can_port=1), "no nodes to run"),
    (SuiteOptions(can_port=70000), "can_port: must be 0 .any free port. or 1..65535, got 70000"),
    (SuiteOptions(can_channel="", can_port=1), "can_channel: must not be empty"),
])
def test_bad_options_give_one_clear_error(options, message):
    with pytest.raises(SuiteError, match=message):
        build_suite(options, prefixes=NO_PREFIXES)


def test_launch_arguments_become_options():
    options = options_from_arguments({"mode": "realtime", "can_port": "4321", "nodes": "rig, driver",
                                      "driver.watchdog_ms": "40", "controller.strategy": "hinf_dob",
                                      "rig.seed": "7", "rig.inclination_deg": "10.0"})
    assert (options.mode, options.can_port, options.nodes) == ("realtime", 4321, ("rig", "driver"))
    assert options.overrides == {"driver": {"watchdog_ms": 40}, "controller": {"strategy": "hinf_dob"},
                                 "rig": {"seed": 7, "inclination_deg": 10.0}}
    defaults = options_from_arguments({})
    assert defaults.mode == dict((n, d) for n, d, _ in LAUNCH_ARGUMENTS)["mode"]


def test_unknown_launch_arguments_are_rejected_unless_lenient():
    with pytest.raises(SuiteError, match="argument 'mdoe': unknown"):
        options_from_arguments({"mdoe": "realtime"})
    with pytest.raises(SuiteError, match="can_port: must be an integer, got 'x'"):
        options_from_arguments({"can_port": "x"})
    assert options_from_arguments({"use_rviz": "true", "mode": "realtime"}, strict=False).mode == "realtime"


@given(st.one_of(st.booleans(), st.integers(-2**62, 2**62),
                 st.floats(allow_nan=False, allow_infinity=False),
                 st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=20)))
def test_rendered_values_read_back_as_the_same_value_and_type(value):
    # The `-p key:=VALUE` text goes through a YAML scalar parser (rcl's); pyyaml stands in for it here,
    # tests/integration/test_launcher.py checks a few against rcl itself.
    text = render_value(value)
    read = yaml.safe_load(text)
    if isinstance(value, str) and text.lower() in ("y", "n"):
        pytest.fail("y/n would be booleans for rcl")
    assert type(read) is type(value)
    assert read == value


def test_parse_value_reads_scalars_and_lists_like_rcl():
    assert [parse_value(t) for t in ("true", "3", "-0.5", "ws://127.0.0.1:1/", "hinf", "[1, 2]", "{a: 1}")] == \
        [True, 3, -0.5, "ws://127.0.0.1:1/", "hinf", [1, 2], "{a: 1}"]


def test_launcher_accepts_only_this_launch_file():
    assert split_arguments(["ipcs_bringup", "ipcs_sim.launch.py", "mode:=realtime"]) == {"mode": "realtime"}
    assert split_arguments(["/some/where/ipcs_sim.launch.py"]) == {}
    assert split_arguments(["driver.frame_id:=a:=b"]) == {"driver.frame_id": "a:=b"}
    with pytest.raises(SuiteError, match="runs only 'ipcs_bringup ipcs_sim.launch.py'"):
        split_arguments(["other_pkg", "demo.launch.py"])


def install_executable(prefix: Path, package: str, name: str) -> Path:
    path = prefix / "lib" / package / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("#!/bin/sh\n")
    path.chmod(0o755)
    return path


def test_children_are_the_hub_then_the_installed_executables(tmp_path):
    for package, name in (("ipcs_sim", "rig"), ("ipcs_driver", "driver"), ("ipcs_control", "controller")):
        install_executable(tmp_path, package, name)
    suite = build_suite(SuiteOptions(can_port=2345), prefixes=NO_PREFIXES)
    specs = child_specs(suite, prefixes=[str(tmp_path)])
    assert [s.name for s in specs] == ["can_hub", "rig", "driver", "controller"]
    assert specs[0].ready_port == 2345 and all(s.ready_port is None for s in specs[1:])
    assert specs[2].command == [str(tmp_path / "lib/ipcs_driver/driver"), *suite.node("driver").ros_args()]


def test_missing_executable_is_named(tmp_path):
    install_executable(tmp_path, "ipcs_sim", "rig")
    (tmp_path / "lib" / "ipcs_sim" / "rig").chmod(0o644)   # present but not executable
    with pytest.raises(LaunchError, match="no executable 'rig' in package 'ipcs_sim'"):
        find_executable("ipcs_sim", "rig", [str(tmp_path)])


# --- the launch file -----------------------------------------------------------------------------

class Recorded:
    """Stand-in for a launch action: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args = args
        self.kwargs = kwargs


@pytest.fixture
def launch_file(monkeypatch):
    """The launch file loaded against stand-in `launch` and `launch_ros` modules.

    launch and launch_ros are not installable here, so this tests only the file's mapping of the
    suite description onto launch actions, not that ROS 2 launch runs it.
    """
    classes = {}

    def module(name, *class_names):
        mod = types.ModuleType(name)
        for class_name in class_names:
            cls = classes[class_name] = type(class_name, (Recorded,), {})
            setattr(mod, class_name, cls)
        monkeypatch.setitem(sys.modules, name, mod)
        return mod

    launch = module("launch", "LaunchDescription")
    launch.actions = module("launch.actions", "DeclareLaunchArgument", "ExecuteProcess", "OpaqueFunction",
                            "RegisterEventHandler", "Shutdown")
    launch.event_handlers = module("launch.event_handlers", "OnProcessIO")
    launch_ros = module("launch_ros")
    launch_ros.actions = module("launch_ros.actions", "Node")
    spec = importlib.util.spec_from_file_location("ipcs_sim_launch", LAUNCH_FILE)
    loaded = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(loaded)
    return loaded, classes


def run_opaque(description, configurations):
    opaque = description.args[0][-1]
    context = types.SimpleNamespace(launch_configurations=configurations)
    return opaque.kwargs["function"](context)


def test_launch_file_declares_the_suite_arguments(launch_file):
    loaded, classes = launch_file
    description = loaded.generate_launch_description()
    declared = [a for a in description.args[0] if isinstance(a, classes["DeclareLaunchArgument"])]
    assert [(a.args[0], a.kwargs["default_value"]) for a in declared] == \
        [(n, d) for n, d, _ in LAUNCH_ARGUMENTS] + [("viewer", "none")]
    assert isinstance(description.args[0][-1], classes["OpaqueFunction"])


def test_launch_file_maps_the_description_onto_actions(launch_file, tmp_path):
    loaded, classes = launch_file
    driver_file = tmp_path / "driver.yaml"
    driver_file.write_text("{}\n")
    actions = run_opaque(loaded.generate_launch_description(), {
        "mode": "realtime", "can_port": "4567", "driver_params_files": str(driver_file), "driver.watchdog_ms": "40",
        "some_other_file_argument": "x"})
    handler, hub = actions
    assert isinstance(hub, classes["ExecuteProcess"]) and isinstance(handler, classes["RegisterEventHandler"])
    assert hub.kwargs["cmd"][-2:] == ["-p", "4567"] and "can_remote" in hub.kwargs["cmd"]
    assert isinstance(hub.kwargs["on_exit"], classes["Shutdown"])

    ready = handler.args[0]
    assert ready.kwargs["target_action"] is hub
    on_stderr = ready.kwargs["on_stderr"]
    assert on_stderr(types.SimpleNamespace(text=b"2026-12-13 Logging set to DEBUG\n")) is None
    nodes = on_stderr(types.SimpleNamespace(text=b"2026-12-13 Server listening on 127.0.0.1:4567\n"))
    assert on_stderr(types.SimpleNamespace(text=b"Server listening on 127.0.0.1:4567\n")) is None  # only once
    assert [(n.kwargs["package"], n.kwargs["executable"]) for n in nodes] == [
        ("ipcs_sim", "rig"), ("ipcs_driver", "driver"), ("ipcs_control", "controller")]
    rig, driver, controller = (n.kwargs["parameters"] for n in nodes)
    assert rig[-1] == {"can_channel": "ws://127.0.0.1:4567/", "mode": "realtime"}
    assert driver == [str(driver_file), {"can_channel": "ws://127.0.0.1:4567/", "watchdog_ms": 40}]
    assert controller[-1] == {}
    assert all(isinstance(n.kwargs["on_exit"], classes["Shutdown"]) for n in nodes)


def test_every_node_runs_in_the_suite_namespace_and_a_lockstep_suite_elsewhere_keeps_its_clock():
    default = build_suite(SuiteOptions(can_port=1), prefixes=NO_PREFIXES)
    assert {node.namespace for node in default.nodes} == {"/ipcs"}
    assert all(node.remaps == () for node in default.nodes)
    moved = build_suite(SuiteOptions(can_port=1, namespace="/rig2"), prefixes=NO_PREFIXES)
    args = moved.node("controller").ros_args()
    assert args[:5] == ["--ros-args", "-r", "__ns:=/rig2", "-r", "/clock:=/rig2/clock"]
    realtime = build_suite(SuiteOptions(can_port=1, namespace="/rig2", mode="realtime"), prefixes=NO_PREFIXES)
    assert all(node.remaps == () for node in realtime.nodes)


@pytest.mark.parametrize("namespace", ["ipcs", "/ipcs/", "/2rig", "/rig-2", ""])
def test_a_namespace_that_ros_would_refuse_is_a_suite_error(namespace):
    with pytest.raises(SuiteError, match="namespace"):
        build_suite(SuiteOptions(can_port=1, namespace=namespace), prefixes=NO_PREFIXES)
