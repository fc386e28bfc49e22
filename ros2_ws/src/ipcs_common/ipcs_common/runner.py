"""Run one node as a process: clean errors, clean stop, and the executor choice.

Executors in the PyPI Jazzy wheels: the MultiThreadedExecutor stalls with a
subscription plus a timer (rclpy #1452) and the EventsExecutor dispatches only
from spin_once(timeout_sec=...). We therefore drive an executor with
spin_once in our own loop; `events` is the default (see bench/ for figures).

Once the node exists, the objects of the start-up (imports, the controller's design, ...) are
frozen out of the garbage collector (ipcs_common.realtime.freeze_startup_objects): a full
collection of them takes 45-60 ms in the controller, longer than the driver's watchdog.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable, Sequence

import rclpy
import yaml
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from .parameters import ParameterError
from .realtime import freeze_startup_objects

try:  # available in Jazzy
    from rclpy.experimental import EventsExecutor
except ImportError:  # pragma: no cover
    EventsExecutor = None


class StartupError(RuntimeError):
    """A node that cannot start for a reason the user can fix (bus, file, ...)."""


def fail(program: str, message: str, code: int = 2) -> int:
    print(f"{program}: error: {message}", file=sys.stderr)
    return code


def params_file_problem(args: list[str]) -> str | None:
    """Check every --params-file before rcl does: rcl's own message is a multi-line log."""
    for flag, path in zip(args, args[1:]):
        if flag != "--params-file":
            continue
        try:
            with open(path) as handle:
                data = yaml.safe_load(handle)
        except OSError as exc:
            return f"parameter file {path}: cannot read: {exc.strerror or exc}"
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f" at line {mark.line + 1}" if mark is not None else ""
            return f"parameter file {path}: not valid YAML{where}"
        if not isinstance(data, dict):
            return f"parameter file {path}: expected 'NODE_NAME: {{ros__parameters: {{...}}}}' at the top level"
    return None


def make_executor(kind: str, context=None):
    """An executor of `kind` ("events", or "single"; "events" falls back to single where rclpy lacks it)
    on `context` (None: rclpy's default context)."""
    if kind == "events" and EventsExecutor is not None:
        return EventsExecutor(context=context)
    if kind in ("single", "events"):
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor '{kind}' (events, single)")


def run_node(program: str, factory: Callable[[], object], argv: list[str] | None = None,
             executor: str = "events", expected_errors: tuple[type[BaseException], ...] = ()) -> int:
    """Create the node with `factory()` and spin it until SIGINT/SIGTERM or node.finished; end the process."""
    return exit_process(run_nodes(program, [(program, factory)], argv, executor, expected_errors))


def exit_process(code: int) -> int:
    """End the process now, with `code`, once the nodes are closed and rclpy is shut down.

    The rest of a normal exit is the interpreter's finalization and the C++ static destructors of the
    DDS libraries, with a dozen middleware threads still running (15 tasks left after rclpy.shutdown()
    in every node, one of them Python's): glibc aborted the driver there ("malloc_consolidate():
    unaligned fastbin chunk detected", SIGABRT, no Python frame left for the fault handler) in about
    one exit in ten under load. Nothing of ours is left to tear down by then: the bus is closed, the
    DAC zeroed, the nodes destroyed, the context shut down; only the output is flushed.

    Parameters
    ----------
    code : int
        The exit code.

    Returns
    -------
    int
        Never returns.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def run_nodes(program: str, factories: Sequence[tuple[str, Callable[[], object]]], argv: list[str] | None = None,
              executor: str = "events", expected_errors: tuple[type[BaseException], ...] = (),
              extra_args: Sequence[str] = ()) -> int:
    """Create the nodes in order and spin them with one executor until SIGINT/SIGTERM or one is finished.

    The stop is ours, in one order (issue 15): rclpy's signal handlers are not installed (on SIGINT
    they shut the context down from their own thread while our threads, the CAN readers and tick
    loops, still publish: an RCLError in a callback, exit 1, and rcl torn down under a thread that is
    inside it). SIGINT and SIGTERM only end the spin loop; then every node's close() stops and joins
    its threads (the driver zeroes the DAC and disables the card with the context still valid),
    every node is destroyed, and rclpy shuts down last, when no thread of ours is in rcl.

    Parameters
    ----------
    program : str
        The name the one-line errors start with.
    factories : Sequence[tuple[str, Callable[[], object]]]
        (node name, a callable that builds the node), in start order.
    argv : list[str] | None
        The process's arguments (default sys.argv), ROS arguments included.
    executor : str
        "events" (default) or "single".
    expected_errors : tuple[type[BaseException], ...]
        Further start-up errors reported as one line and exit code 2.
    extra_args : Sequence[str]
        The nodes' own arguments (composed nodes), also checked for unreadable parameter files.

    Returns
    -------
    int
        The exit code: 0, 2 for an error the user can fix, or a node's own exit_code.
    """
    args = sys.argv if argv is None else argv
    problem = params_file_problem([*args, *extra_args])
    if problem:
        return fail(program, problem)
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else "invalid ROS arguments"
        return fail(program, first.replace("failed to initialize rcl: ", ""))
    stopping = {"flag": False}

    def request_stop(_signum, _frame):
        stopping["flag"] = True

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    nodes: list = []
    code = 0
    try:
        try:
            for _name, factory in factories:
                nodes.append(factory())
        except (ParameterError, StartupError, *expected_errors) as exc:
            return fail(program, str(exc))
        freeze_startup_objects()
        spinner = make_executor(executor)
        for node in nodes:
            spinner.add_node(node)
        while rclpy.ok() and not stopping["flag"] and not any(getattr(n, "finished", False) for n in nodes):
            spinner.spin_once(timeout_sec=0.05)
        code = max((int(getattr(n, "exit_code", 0) or 0) for n in nodes), default=0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in reversed(nodes):
            close = getattr(node, "close", None)
            if close is not None:
                close()
        for node in reversed(nodes):
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code
