"""The suite's nodes composed in one process, as ROS 2 does with a component container.

    ros2 run ipcs_bringup composed [mode:=lockstep|realtime] [nodes:=rig,driver,controller]
                                   [NODE_params_files:=F,...] [NODE.PARAM:=VALUE ...]

`nodes:=rig,driver,sequencer` is the identification's lockstep run (`ros2 run ipcs_experiments
identify`): the sequencer (ipcs_experiments.sequencer_node, configured by sequencer.PARAM:=VALUE)
answers the driver in the controller's place and ends the process when its session is done.

The same nodes as the separate processes (RigNode, DriverNode, ControllerNode: the same names, topics,
services and parameters, so `ros2 topic echo` and `ros2 param` see everything), built in one process
and spun by one executor. With the rig among them (simulation) the two CAN ends talk through
python-can's in-process `virtual` bus on a channel of this process's own, not through the hub; the
driver and the controller alone (`nodes:=driver,controller`) are the real-rig variant: the driver
keeps the bus of its parameter file (socketcan, pcan, ...), and the state and the command between
driver and controller no longer cross to another process (one process to wake, not two, per sample).

Each node gets only its own parameters: the package's config/<executable>.yaml (or the given
files), the mode's (as the launcher gives them) and the NODE.PARAM overrides. The separate processes
stay the default (`ros2 run ipcs_bringup launch`): one node's crash does not take the others down.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable

from ipcs_common.runner import exit_process, run_nodes

from .launcher import split_arguments
from .suite import CAN_NODES, SuiteError, SuiteOptions, node_spec, options_from_arguments

PROGRAM = "composed"
# name -> (module, class): imported only when composed (the real-rig variant needs no simulator)
NODE_CLASSES = {
    "rig": ("ipcs_sim.rig_node", "RigNode"),
    "driver": ("ipcs_driver.driver_node", "DriverNode"),
    "controller": ("ipcs_control.controller_node", "ControllerNode"),
    "sequencer": ("ipcs_experiments.sequencer_node", "SequencerNode"),   # suite.HOSTED_NODES: identify's
}
VIRTUAL_INTERFACE = "virtual"


def virtual_channel() -> str:
    """A python-can virtual channel of this process alone."""
    return f"ipcs-composed-{os.getpid()}"


def composed_arguments(options: SuiteOptions, channel: str | None = None) -> dict[str, list[str]]:
    """Each composed node's own ROS arguments (`--ros-args --params-file ... -p ...`).

    Parameters
    ----------
    options : SuiteOptions
        The nodes, the mode, parameter files and overrides (as the launcher reads them).
    channel : str | None
        The virtual bus channel the rig and the driver share when the rig is composed too
        (default: virtual_channel()).

    Returns
    -------
    dict[str, list[str]]
        Node name -> its arguments, in the suite's start order.
    """
    if not options.nodes:
        raise SuiteError("no nodes to compose")
    unknown = [name for name in options.nodes if name not in NODE_CLASSES]
    if unknown:
        raise SuiteError(f"node '{unknown[0]}': unknown (known: {', '.join(NODE_CLASSES)})")
    simulated = "rig" in options.nodes
    bus = {"can_interface": VIRTUAL_INTERFACE, "can_channel": channel or virtual_channel()} if simulated else {}
    out = {}
    for name in NODE_CLASSES:
        if name not in options.nodes:
            continue
        files = options.params_files.get(name)
        overrides = {**(bus if name in CAN_NODES else {}), **options.overrides.get(name, {})}
        out[name] = node_spec(name, options.mode, None, files, overrides, namespace=options.namespace).ros_args()
    return out


def node_factories(arguments: dict[str, list[str]]) -> list[tuple[str, Callable[[], object]]]:
    """(name, factory) per node: the node's class built with only its own arguments."""
    factories = []
    for name, args in arguments.items():
        module, cls = NODE_CLASSES[name]
        node_class = getattr(importlib.import_module(module), cls)

        def make(node_class=node_class, args=args):
            return node_class(cli_args=args, use_global_arguments=False)

        factories.append((name, make))
    return factories


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in args):
        print(__doc__)
        return 0
    tokens = args[:args.index("--ros-args")] if "--ros-args" in args else args
    try:
        options = options_from_arguments(split_arguments(tokens))
        arguments = composed_arguments(options)
    except SuiteError as exc:
        print(f"{PROGRAM}: error: {exc}", file=sys.stderr)
        return 2
    return exit_process(run_nodes(PROGRAM, node_factories(arguments), [sys.argv[0], *args[len(tokens):]],
                                  extra_args=[a for node_args in arguments.values() for a in node_args]))


if __name__ == "__main__":
    sys.exit(main())
