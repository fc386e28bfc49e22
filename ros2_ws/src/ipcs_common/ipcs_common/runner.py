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

import signal
import sys
from collections.abc import Callable

import rclpy
import yaml
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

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


def make_executor(kind: str):
    if kind == "events" and EventsExecutor is not None:
        return EventsExecutor()
    if kind in ("single", "events"):
        return SingleThreadedExecutor()
    raise ValueError(f"unknown executor '{kind}' (events, single)")


def run_node(program: str, factory: Callable[[], object], argv: list[str] | None = None,
             executor: str = "events", expected_errors: tuple[type[BaseException], ...] = ()) -> int:
    """Create the node with `factory()` and spin it until SIGINT/SIGTERM or node.finished."""
    args = sys.argv if argv is None else argv
    problem = params_file_problem(args)
    if problem:
        return fail(program, problem)
    try:
        rclpy.init(args=args)
    except RCLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else "invalid ROS arguments"
        return fail(program, first.replace("failed to initialize rcl: ", ""))
    stopping = {"flag": False}

    def request_stop(_signum, _frame):
        stopping["flag"] = True

    signal.signal(signal.SIGTERM, request_stop)
    node = None
    code = 0
    try:
        try:
            node = factory()
        except (ParameterError, StartupError, *expected_errors) as exc:
            return fail(program, str(exc))
        freeze_startup_objects()
        spinner = make_executor(executor)
        spinner.add_node(node)
        while rclpy.ok() and not stopping["flag"] and not getattr(node, "finished", False):
            spinner.spin_once(timeout_sec=0.05)
        code = int(getattr(node, "exit_code", 0) or 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
