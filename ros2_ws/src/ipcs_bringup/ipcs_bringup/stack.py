"""The one way to start the suite's processes for the integration tests, the benchmarks and the experiments.

A Stack is a ROS domain (leased here, or the one of the caller's ProcessGroup), a python-can-remote
hub on loopback (the CAN wire) and the nodes of ipcs_bringup.suite.NODES, each started by name
when the caller says so, from the installed workspace: `lib/PACKAGE/EXECUTABLE --ros-args` with the
package's config/<executable>.yaml, the caller's further files, the mode's parameters (the rig's
`mode`, sim time for the driver and the controller in lockstep, the hub's URL for the two CAN ends)
and the caller's overrides, in this order. The start order is the caller's: a test starts what it
needs, a benchmark waits for each node on the graph before the next.

Nothing here imports rclpy: the caller's own node (a test probe, a benchmark's recorder) joins the
domain with `stack.domain_id`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from .launcher import find_executable
from .processes import (
    Child,
    DomainLease,
    ProcessGroup,
    can_hub_command,
    free_tcp_port,
    remote_can_channel,
    ros_environment,
    wait_for_port,
)
from .suite import (
    HUB_PRIORITY,
    MODES,
    NODES,
    ParamValue,
    SuiteError,
    fifo_allowed,
    node_spec,
    package_config,
    render_value,
)

HUB_LABEL = "can_hub"


class StackError(RuntimeError):
    """A process of the stack exited; the message names it and quotes its log."""


def node_command(name: str, mode: str, hub_url: str, params: Mapping[str, ParamValue] | None = None,
                 params_files: Sequence[str | Path] = ()) -> list[str]:
    """The command line of one installed node of the suite.

    Parameters
    ----------
    name : str
        A key of ipcs_bringup.suite.NODES ("rig", "driver", "controller").
    mode : str
        "lockstep" or "realtime".
    hub_url : str
        The CAN hub's URL (the rig's and the driver's can_channel).
    params : Mapping[str, ParamValue] | None
        Overrides, applied last (`-p key:=value`).
    params_files : Sequence[str | Path]
        Files applied after the package's own config/<executable>.yaml.

    Returns
    -------
    list[str]
        The executable's path and its ROS arguments.
    """
    package, executable = NODES[name]
    default = package_config(package, executable)
    files = tuple(str(f) for f in (default, *params_files) if f)
    spec = node_spec(name, mode, hub_url, files, params)
    return [find_executable(spec.package, spec.executable), *spec.ros_args()]


class Stack:
    """The hub and the nodes of one run, in one ProcessGroup, stopped together (reverse start order).

    Parameters
    ----------
    mode : str
        "realtime" (500 Hz wall clock) or "lockstep" (the rig steps once per driver cycle, /clock).
    group : ProcessGroup | None
        The caller's group (a test's `processes` fixture: its domain); None leases a domain and makes one.
    log_dir : Path | None
        Where each process's output goes (NAME.log), when this stack makes the group.
    hub_channel : str
        The hub's virtual bus name.
    hub_priority : int
        SCHED_FIFO priority of the hub where the OS allows it; 0: normal scheduling.
    params_files : Mapping[str, Sequence[str | Path]] | None
        Node name -> files applied after the package's own.
    """

    def __init__(self, mode: str = "realtime", group: ProcessGroup | None = None, log_dir: Path | None = None,
                 hub_channel: str = "ipcs", hub_priority: int = HUB_PRIORITY,
                 params_files: Mapping[str, Sequence[str | Path]] | None = None) -> None:
        if mode not in MODES:
            raise SuiteError(f"mode '{mode}': must be one of {', '.join(MODES)}")
        unknown = [name for name in (params_files or {}) if name not in NODES]
        if unknown:
            raise SuiteError(f"node '{unknown[0]}': unknown (known: {', '.join(NODES)})")
        self.mode = mode
        self._lease: DomainLease | None = None
        if group is None:
            self._lease = DomainLease()
            group = ProcessGroup(env=ros_environment(self._lease.domain_id), log_dir=log_dir)
        self.group = group
        self.domain_id = int(group.env["ROS_DOMAIN_ID"])
        self.port = free_tcp_port()
        self.hub_channel = hub_channel
        self.hub_priority = hub_priority if hub_priority and fifo_allowed(hub_priority) else 0
        self.params_files = {name: tuple(files) for name, files in (params_files or {}).items()}
        self.children: dict[str, Child] = {}
        self.hub_starts = 0

    @property
    def channel(self) -> str:
        """The hub's URL: the `can_channel` of a python-can `remote` bus."""
        return remote_can_channel(self.port)

    @property
    def env(self) -> dict:
        return self.group.env

    def start_hub(self, timeout_s: float = 30.0) -> Child:
        """Start (or start again, on the same port) the CAN hub; returns once it accepts connections."""
        self.hub_starts += 1
        label = HUB_LABEL if self.hub_starts == 1 else f"{HUB_LABEL}_{self.hub_starts}"
        self.children[HUB_LABEL] = self.group.start(label, can_hub_command(self.port, self.hub_channel,
                                                                             self.hub_priority))
        wait_for_port(self.port, timeout=timeout_s)
        return self.children[HUB_LABEL]

    def command(self, name: str, params: Mapping[str, ParamValue] | None = None) -> list[str]:
        """The command line of node `name` in this stack (its mode, its hub, its files) with `params`."""
        return node_command(name, self.mode, self.channel, params, self.params_files.get(name, ()))

    def start(self, name: str, params: Mapping[str, ParamValue] | None = None, label: str | None = None) -> Child:
        """Start node `name` ("rig", "driver", "controller") with `params` as overrides."""
        self.children[name] = self.group.start(label or name, self.command(name, params))
        return self.children[name]

    def composed_command(self, params: Mapping[str, Mapping[str, ParamValue]] | None = None,
                         nodes: Sequence[str] = tuple(NODES)) -> list[str]:
        """The command line of the composed process (ipcs_bringup.composed) of `nodes`, in this stack's mode.

        Each node gets the package's file, this stack's further files for it, and `params[node]`."""
        command = [find_executable("ipcs_bringup", "composed"), f"mode:={self.mode}", f"nodes:={','.join(nodes)}"]
        for name in nodes:
            own = package_config(*NODES[name]) if name in NODES else None   # a hosted node has no file
            files = [str(f) for f in (own, *self.params_files.get(name, ())) if f]
            if files:
                command.append(f"{name}_params_files:={','.join(files)}")
            command += [f"{name}.{key}:={render_value(value)}" for key, value in (params or {}).get(name, {}).items()]
        return command

    def start_composed(self, params: Mapping[str, Mapping[str, ParamValue]] | None = None,
                       nodes: Sequence[str] = tuple(NODES), label: str = "composed") -> Child:
        """Start `nodes` composed in one process (no hub needed in simulation: python-can's virtual bus)."""
        self.children[label] = self.group.start(label, self.composed_command(params, nodes))
        return self.children[label]

    def pids(self) -> dict[str, int]:
        return {name: child.process.pid for name, child in self.children.items()}

    def check_alive(self) -> None:
        """Raise StackError naming the first process that exited, with the end of its log."""
        for name, child in self.children.items():
            code = child.process.poll()
            if code is not None:
                raise StackError(f"{name} exited with code {code}:\n{self.group.log_tail(child, 15)}")

    def stop(self) -> None:
        """Stop every process (SIGINT, then harder), and give the leased domain back."""
        try:
            self.group.stop_all()
        finally:
            if self._lease is not None:
                self._lease.release()
                self._lease = None

    def __enter__(self) -> Stack:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
