"""The suite run as plain data: which processes, with which parameter files and overrides.

One description serves both ways of starting the suite: the launcher
(`ros2 run ipcs_bringup launch`, subprocesses) and the ROS 2 launch file
(`launch/ipcs_sim.launch.py`, launch_ros Node actions). Nothing here starts a
process or imports rclpy.

The run: a python-can-remote hub on loopback (the CAN "wire"), the simulated
rig (the motion card plus plant), the driver and the controller. In lockstep
mode the rig publishes /clock and the driver and controller use sim time.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ipcs_common import names, realtime

MODES = ("lockstep", "realtime")
HUB_NAME = "can_hub"
HUB_HOST = "127.0.0.1"
HUB_READY_TEXT = "Server listening on"   # what the hub prints (stderr) once it accepts connections

# name -> (package, executable), in start order: each consumer starts after what it talks to.
NODES = {
    "rig": ("ipcs_sim", "rig"),
    "driver": ("ipcs_driver", "driver"),
    "controller": ("ipcs_control", "controller"),
}
# name -> package: nodes only a composed process hosts (`ros2 run ipcs_bringup composed`), no executable of
# their own; the sequencer is the identification's stand-in for the controller (ros2 run ipcs_experiments identify).
HOSTED_NODES = {"sequencer": "ipcs_experiments"}
CAN_NODES = ("rig", "driver")            # the two ends of the CAN bus
SIM_TIME_NODES = ("driver", "controller")  # follow the rig's /clock in lockstep
# In lockstep the driver of the suite's runs (experiments, tests) waits this long (wall time) for its controller's
# answer to a sample before it goes on with the held command (its package default, 0.2 s, lets a stall of a busy
# machine hold one output, and the run then depends on the load, not only on its seed). A hang guard: nothing is
# timed by it. 2 s until 2026-12-18; 10 s since the lockstep tests run on two workers.
LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S = 10.0
# In lockstep the rig waits this long (wall time) for the driver's answer to a sample before it goes on with the
# held output. It must outlast the driver's own wait for its controller (LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S, the
# identification's 10 s): with the rig's own default of 1 s, a stall of a busy machine let the rig go on while
# the driver still waited, and that sample stayed unanswered (an identification run missed a DAC frame,
# 2026-12-18, one core busy).
LOCKSTEP_RIG_ANSWER_TIMEOUT_S = 30.0

ParamValue = bool | int | float | str | tuple | list     # a list: of numbers (sent as doubles) or of strings


class SuiteError(ValueError):
    """Options that do not describe a runnable suite."""


@dataclass(frozen=True)
class HubSpec:
    """python-can-remote's hub serving one virtual bus on loopback."""

    channel: str
    port: int
    name: str = HUB_NAME
    host: str = HUB_HOST
    ready_text: str = HUB_READY_TEXT
    priority: int = 0                  # SCHED_FIFO priority (through chrt); 0: normal scheduling

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}/"

    def command(self, python: str | None = None) -> list[str]:
        from .processes import can_hub_command
        return can_hub_command(self.port, self.channel, self.priority, self.host, python)


def fifo_allowed(priority: int) -> bool:
    """Whether chrt can start a child at SCHED_FIFO `priority` here."""
    return shutil.which("chrt") is not None and realtime.fifo_allowed(priority)


@dataclass(frozen=True)
class NodeSpec:
    """One node: `ros2 run PACKAGE EXECUTABLE --ros-args --params-file F... -p K:=V...`."""

    name: str
    package: str
    executable: str
    params_files: tuple[str, ...] = ()
    parameters: tuple[tuple[str, ParamValue], ...] = ()   # applied after the files, in this order
    required: bool = True                                 # its exit ends the run
    namespace: str = names.NAMESPACE                      # -r __ns:=; the topics and services live under it
    remaps: tuple[tuple[str, str], ...] = ()              # -r FROM:=TO, e.g. a namespaced /clock

    def ros_args(self) -> list[str]:
        args = ["--ros-args", "-r", f"__ns:={self.namespace}"]
        for source, target in self.remaps:
            args += ["-r", f"{source}:={target}"]
        for path in self.params_files:
            args += ["--params-file", path]
        for key, value in self.parameters:
            args += ["-p", f"{key}:={render_value(value)}"]
        return args

    def run_command(self) -> list[str]:
        return ["ros2", "run", self.package, self.executable, *self.ros_args()]


@dataclass(frozen=True)
class Suite:
    mode: str
    hub: HubSpec
    nodes: tuple[NodeSpec, ...]

    def node(self, name: str) -> NodeSpec:
        for node in self.nodes:
            if node.name == name:
                return node
        raise KeyError(name)


# SCHED_FIFO of the CAN hub where allowed: it stands in for the CAN wire, below the nodes' own threads (rig 20,
# controller 25, driver 30); the launcher's default and the Stack's (docs/performance.md, item 11).
HUB_PRIORITY = 15


@dataclass(frozen=True)
class SuiteOptions:
    mode: str = "lockstep"
    can_port: int = 0                  # 0: any free port, picked when the suite is built
    can_channel: str = "ipcs"          # the hub's virtual bus name
    hub_priority: int = HUB_PRIORITY   # SCHED_FIFO of the hub in real time (0: normal scheduling)
    nodes: tuple[str, ...] = tuple(NODES)
    # node -> parameter files used INSTEAD of the package's config/<executable>.yaml
    params_files: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    # node -> extra parameter overrides, applied last
    overrides: Mapping[str, Mapping[str, ParamValue]] = field(default_factory=dict)
    namespace: str = names.NAMESPACE   # of every node: two suites with two namespaces share a domain
    composed: bool = False             # the nodes in one process (ipcs_bringup composed), no hub


def render_value(value: ParamValue) -> str:
    """A parameter value as `-p key:=VALUE` text that rcl parses back to the same type.

    A list of numbers becomes a double array (the rig's initial_state, ...), a list of strings a string array."""
    if isinstance(value, (list, tuple)):
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        return "[" + ", ".join(render_value(float(v)) if numeric else render_value(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        if "e" in text and "." not in text:   # YAML 1.1 reads 1e-05 as a string
            mantissa, exponent = text.split("e")
            text = f"{mantissa}.0e{exponent}"
        return text
    text = str(value)
    # Plain unless YAML would read another type; rcl also reads y/n as booleans.
    if not text.isprintable():
        return double_quoted(text)
    if text and text.lower() not in ("y", "n") and safe_load_or_none(text) == text:
        return text
    return "'" + text.replace("'", "''") + "'"


def double_quoted(text: str) -> str:
    """A YAML double-quoted scalar, non-printable characters escaped."""
    escaped = []
    for char in text:
        if char in "\"\\":
            escaped.append("\\" + char)
        elif char.isprintable():
            escaped.append(char)
        else:
            escaped.append(f"\\u{ord(char):04x}" if ord(char) <= 0xFFFF else f"\\U{ord(char):08x}")
    return '"' + "".join(escaped) + '"'


def safe_load_or_none(text: str):
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return None


def parse_value(text: str) -> ParamValue:
    """`key:=text` as rcl reads it: YAML scalars (true, 3, 0.5), lists of them ([0.0, 0.1]), else a string."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, list) and value and all(isinstance(v, (bool, int, float, str)) for v in value):
        return value
    return text


def package_config(package: str, executable: str, prefixes: Sequence[str] | None = None) -> str | None:
    """The package's installed default parameter file share/<package>/config/<executable>.yaml, if any."""
    if prefixes is None:
        prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes:
        path = Path(prefix) / "share" / package / "config" / f"{executable}.yaml"
        if path.is_file():
            return str(path)
    return None


def build_suite(options: SuiteOptions | None = None, prefixes: Sequence[str] | None = None,
                pick_port=None) -> Suite:
    """The description of one run. `pick_port()` chooses the hub port when options.can_port is 0."""
    options = options or SuiteOptions()
    if options.mode not in MODES:
        raise SuiteError(f"mode '{options.mode}': must be one of {', '.join(MODES)}")
    unknown = [name for name in (*options.nodes, *options.params_files, *options.overrides) if name not in NODES]
    if unknown:
        raise SuiteError(f"node '{unknown[0]}': unknown (known: {', '.join(NODES)})")
    if not options.nodes:
        raise SuiteError("no nodes to run")
    if not options.can_channel:
        raise SuiteError("can_channel: must not be empty")
    if not valid_namespace(options.namespace):
        raise SuiteError(f"namespace '{options.namespace}': must be absolute, e.g. /ipcs or /rig2 "
                         "(letters, digits, _ and /, no token starting with a digit)")
    port = options.can_port
    if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
        raise SuiteError(f"can_port: must be 0 (any free port) or 1..65535, got {port!r}")
    if port == 0:
        if pick_port is None:
            from .processes import free_tcp_port
            pick_port = free_tcp_port
        port = pick_port()
    lockstep = options.mode == "lockstep"
    # In real time the hub is the CAN wire of every sample and command: it runs at SCHED_FIFO beside the
    # rig's and the driver's threads where that is allowed, else normally.
    priority = options.hub_priority if not lockstep and fifo_allowed(options.hub_priority) else 0
    hub = HubSpec(channel=options.can_channel, port=port, priority=priority)
    nodes = []
    for name in NODES:       # fixed start order, whatever order the options list them in
        if name not in options.nodes:
            continue
        files = None
        if name in options.params_files:
            files = tuple(str(f) for f in options.params_files[name])
            missing = [f for f in files if not Path(f).is_file()]
            if missing:
                raise SuiteError(f"{name} parameter file '{missing[0]}': no such file")
        nodes.append(node_spec(name, options.mode, hub.url, files, options.overrides.get(name, {}), prefixes,
                               namespace=options.namespace))
    return Suite(mode=options.mode, hub=hub, nodes=tuple(nodes))


def node_spec(name: str, mode: str, hub_url: str | None, params_files: Sequence[str] | None = None,
              overrides: Mapping[str, ParamValue] | None = None, prefixes: Sequence[str] | None = None,
              namespace: str = names.NAMESPACE) -> NodeSpec:
    """One node of a suite run in `mode` on the hub at `hub_url`.

    Parameters
    ----------
    name : str
        A key of NODES (or of HOSTED_NODES: no package file of its own).
    mode : str
        "lockstep" or "realtime": the rig's mode; in lockstep the driver and the controller use sim time.
    hub_url : str | None
        The CAN hub's URL, the rig's and the driver's can_channel; None: their files' (or overrides').
    params_files : Sequence[str] | None
        Parameter files; None: the package's config/<executable>.yaml (if installed).
    overrides : Mapping[str, ParamValue] | None
        Parameters applied last, after the mode's own.
    prefixes : Sequence[str] | None
        Install prefixes to find the package's file in (default: AMENT_PREFIX_PATH).
    namespace : str
        The node's namespace (its topics and services live under it). A lockstep suite outside the
        default namespace keeps its /clock to itself (remapped to NAMESPACE/clock), so that two
        lockstep rigs can share a domain.

    Returns
    -------
    NodeSpec
        The node's package, executable, files, parameters, namespace and remaps.
    """
    package, executable = NODES[name] if name in NODES else (HOSTED_NODES[name], "")
    if params_files is None:
        default = package_config(package, executable, prefixes) if executable else None
        params_files = (default,) if default else ()
    parameters: dict[str, ParamValue] = {}
    if name in CAN_NODES and hub_url is not None:
        parameters["can_channel"] = hub_url
    if name == "rig":
        parameters["mode"] = mode
        if mode == "lockstep":
            parameters["lockstep_timeout_s"] = LOCKSTEP_RIG_ANSWER_TIMEOUT_S
    if mode == "lockstep" and name in SIM_TIME_NODES:
        parameters["use_sim_time"] = True
    parameters.update(overrides or {})
    remaps = ((names.CLOCK, names.in_namespace("clock", namespace)),) \
        if mode == "lockstep" and namespace != names.NAMESPACE else ()
    return NodeSpec(name, package, executable, tuple(str(f) for f in params_files), tuple(parameters.items()),
                    namespace=namespace, remaps=remaps)


def valid_namespace(namespace: str) -> bool:
    """A ROS 2 absolute namespace: "/" or "/a/b", tokens of [A-Za-z0-9_] not starting with a digit."""
    if namespace == "/":
        return True
    if not namespace.startswith("/") or namespace.endswith("/"):
        return False
    tokens = namespace[1:].split("/")
    return all(t and not t[0].isdigit() and all(c.isalnum() or c == "_" for c in t) and t.isascii()
               for t in tokens)


# Launch arguments (name, default, description), shared by the launcher and the launch file.
LAUNCH_ARGUMENTS = (
    ("namespace", names.NAMESPACE, "namespace of every node, topic and service (/diagnostics and /clock stay "
     "absolute); e.g. /rig2 for a second rig in the same domain"),
    ("mode", "lockstep", "lockstep (the rig advances one sample per driver cycle, /clock) or realtime (500 Hz)"),
    ("can_port", "0", "TCP port of the CAN hub on 127.0.0.1; 0 picks a free one"),
    ("can_channel", "ipcs", "virtual bus name inside the CAN hub"),
    ("hub_priority", str(HUB_PRIORITY),
     "SCHED_FIFO priority of the CAN hub in real time, where allowed (0: normal scheduling)"),
    ("nodes", ",".join(NODES), "comma-separated nodes to run, of: " + ", ".join(NODES)),
    ("composed", "false", "true: the nodes in one process, one executor, python-can's virtual bus for the rig and "
     "the driver, no hub (`ros2 run ipcs_bringup composed`)"),
    *((f"{name}_params_files", "", f"parameter files for the {name} (comma-separated), instead of the package's "
       f"config/{NODES[name][1]}.yaml") for name in NODES),
)
# Besides these, NODE.PARAM:=VALUE overrides one parameter of one node (e.g. controller.strategy:=hinf).


def options_from_arguments(arguments: Mapping[str, str], strict: bool = True) -> SuiteOptions:
    """SuiteOptions from launch-argument strings (`name:=value` on the command line).

    strict=False ignores names that are neither arguments nor NODE.PARAM (a launch context holds
    the configurations of every launch file included with this one)."""
    known = {name for name, _, _ in LAUNCH_ARGUMENTS}
    values = {name: default for name, default, _ in LAUNCH_ARGUMENTS}
    overrides: dict[str, dict[str, ParamValue]] = {}
    for key, text in arguments.items():
        if key in known:
            values[key] = text
        elif "." in key and key.split(".", 1)[0] in (*NODES, *HOSTED_NODES) and key.split(".", 1)[1]:
            node, param = key.split(".", 1)
            overrides.setdefault(node, {})[param] = parse_value(text)
        elif strict:
            raise SuiteError(f"argument '{key}': unknown (known: {', '.join(sorted(known))}, or NODE.PARAM)")
    try:
        port = int(values["can_port"])
    except ValueError:
        raise SuiteError(f"can_port: must be an integer, got '{values['can_port']}'") from None
    try:
        hub_priority = int(values["hub_priority"])
    except ValueError:
        raise SuiteError(f"hub_priority: must be an integer, got '{values['hub_priority']}'") from None
    if not 0 <= hub_priority <= 99:
        raise SuiteError(f"hub_priority: must be 0..99, got {hub_priority}")
    nodes = tuple(n.strip() for n in values["nodes"].split(",") if n.strip())
    params_files = {name: tuple(f.strip() for f in values[f"{name}_params_files"].split(",") if f.strip())
                    for name in NODES if values[f"{name}_params_files"].strip()}
    composed = parse_value(values["composed"])
    if not isinstance(composed, bool):
        raise SuiteError(f"composed: must be true or false, got '{values['composed']}'")
    return SuiteOptions(mode=values["mode"], can_port=port, can_channel=values["can_channel"],
                        hub_priority=hub_priority, nodes=nodes, params_files=params_files, overrides=overrides,
                        namespace=values["namespace"], composed=composed)
