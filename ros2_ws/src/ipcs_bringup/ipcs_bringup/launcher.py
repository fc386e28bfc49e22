"""`launch`: run the suite (CAN hub, rig, driver, controller) as child processes.

Usage (also as `ros2 launch ipcs_bringup ipcs_sim.launch.py ARGS` through the minimal ros2):
  launch [ipcs_bringup ipcs_sim.launch.py] [NAME:=VALUE ...] [--log-dir DIR] [--dry-run] [--show-args]

Arguments are those of the launch file (see --show-args), e.g. mode:=realtime, plus NODE.PARAM:=VALUE to
override one parameter of one node. Each child's output is prefixed with its name. Ctrl-C (SIGINT) or
SIGTERM stops every child in reverse start order; when a child exits on its own, the others are stopped
too, and a failing child (non-zero exit) makes the launcher exit 1 with a one-line reason naming it.
"""

from __future__ import annotations

import argparse
import collections
import os
import shlex
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from .processes import Child, DomainLease, ProcessGroup, ros_environment
from .suite import LAUNCH_ARGUMENTS, Suite, SuiteError, build_suite, options_from_arguments

PROGRAM = "launch"
LAUNCH_PACKAGE = "ipcs_bringup"
LAUNCH_FILE = "ipcs_sim.launch.py"


class LaunchError(RuntimeError):
    """A run that cannot start; the message names the cause."""


@dataclass(frozen=True)
class ChildSpec:
    name: str
    command: list[str]
    ready_port: int | None = None   # the next child starts once something listens on 127.0.0.1:ready_port


def find_executable(package: str, executable: str, prefixes: list[str] | None = None) -> str:
    """lib/PACKAGE/EXECUTABLE on AMENT_PREFIX_PATH, as `ros2 run` finds it."""
    if prefixes is None:
        prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes:
        path = Path(prefix) / "lib" / package / executable
        if path.is_file() and os.access(path, os.X_OK):
            return str(path)
    raise LaunchError(f"no executable '{executable}' in package '{package}' "
                      "(is ros2_ws/install/setup.bash sourced?)")


def child_specs(suite: Suite, prefixes: list[str] | None = None) -> list[ChildSpec]:
    specs = [ChildSpec(suite.hub.name, suite.hub.command(), ready_port=suite.hub.port)]
    for node in suite.nodes:
        specs.append(ChildSpec(node.name, [find_executable(node.package, node.executable, prefixes),
                                           *node.ros_args()]))
    return specs


class OutputPump(threading.Thread):
    """Copies one child's output to ours, each line prefixed with the child's name; keeps the last lines."""

    def __init__(self, child: Child, console, lock: threading.Lock, log_dir: Path | None) -> None:
        super().__init__(name=f"output-{child.name}", daemon=True)
        self.child = child
        self.console = console
        self.lock = lock
        self.log_path = None if log_dir is None else log_dir / f"{child.name}.log"
        self.last_lines: collections.deque[str] = collections.deque(maxlen=20)

    def run(self) -> None:
        log = open(self.log_path, "w") if self.log_path else None
        try:
            for raw in iter(self.child.process.stdout.readline, b""):
                line = raw.decode(errors="replace").rstrip("\r\n")
                self.last_lines.append(line)
                with self.lock:
                    try:
                        self.console.write(f"[{self.child.name}] {line}\n")
                        self.console.flush()
                    except (OSError, ValueError):   # our stdout is gone: keep draining the child
                        pass
                if log:
                    log.write(line + "\n")
                    log.flush()
        finally:
            if log:
                log.close()
            self.child.process.stdout.close()

    def last_line(self) -> str:
        """The child's last error line (libraries often log something harmless on exit), else its last line."""
        lines = [line.strip() for line in self.last_lines if line.strip()]
        errors = [line for line in lines if "error" in line.lower()]
        return (errors or lines or [""])[-1]


def port_listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        return sock.connect_ex(("127.0.0.1", port)) == 0


def exit_description(code: int) -> str:
    if code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code}"


class Supervisor:
    """Starts children in order, watches them, and stops them all; `run()` returns the exit code."""

    def __init__(self, env: dict, log_dir: Path | None = None, console=None, ready_timeout: float = 10.0,
                 stop_timeout: float = 5.0, poll_period: float = 0.05) -> None:
        self.group = ProcessGroup(env=env)
        self.log_dir = log_dir
        self.console = console or sys.stdout
        self.lock = threading.Lock()
        self.pumps: dict[str, OutputPump] = {}
        self.ready_timeout = ready_timeout
        self.stop_timeout = stop_timeout
        self.poll_period = poll_period
        self.stop_signal: int | None = None
        self.killed: list[str] = []

    def say(self, message: str) -> None:
        with self.lock:
            print(f"[{PROGRAM}] {message}", file=sys.stderr, flush=True)

    def request_stop(self, signum, _frame) -> None:
        if self.stop_signal is None:
            self.stop_signal = signum

    def run(self, specs: list[ChildSpec]) -> int:
        handled = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
        previous = {sig: signal.signal(sig, self.request_stop) for sig in handled}
        try:
            reason = self.start_all(specs) or self.watch()
        except LaunchError as exc:
            reason = (str(exc), 1)
        finally:
            self.stop_all()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        message, code = reason
        if code == 0 and self.killed:
            message, code = f"{message}, but {', '.join(self.killed)} had to be killed", 1
        if code == 0:
            self.say(message)
        else:
            print(f"{PROGRAM}: error: {message}", file=sys.stderr, flush=True)
        return code

    def start_all(self, specs: list[ChildSpec]) -> tuple[str, int] | None:
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        for spec in specs:
            if self.stop_signal is not None:
                return self.stopped_reason()
            if spec.ready_port is not None and port_listening(spec.ready_port):
                raise LaunchError(f"{spec.name}: something else already listens on 127.0.0.1:{spec.ready_port}")
            try:
                child = self.group.start(spec.name, spec.command, pipe=True)
            except OSError as exc:
                raise LaunchError(f"{spec.name}: cannot start '{spec.command[0]}': {exc.strerror}") from None
            pump = OutputPump(child, self.console, self.lock, self.log_dir)
            pump.start()
            self.pumps[spec.name] = pump
            self.say(f"{spec.name}: started (pid {child.process.pid}): {shlex.join(spec.command)}")
            if spec.ready_port is not None:
                reason = self.wait_ready(child, spec.ready_port)
                if reason:
                    return reason
        return None

    def wait_ready(self, child: Child, port: int) -> tuple[str, int] | None:
        deadline = time.monotonic() + self.ready_timeout
        while time.monotonic() < deadline:
            if self.stop_signal is not None:
                return self.stopped_reason()
            if child.process.poll() is not None:
                return self.exit_reason(child)
            if port_listening(port):
                return None
            time.sleep(self.poll_period)
        return (f"{child.name}: nothing listens on 127.0.0.1:{port} after {self.ready_timeout:g} s", 1)

    def watch(self) -> tuple[str, int]:
        while self.stop_signal is None:
            for child in self.group.children:
                if child.process.poll() is not None:
                    return self.exit_reason(child)
            time.sleep(self.poll_period)
        return self.stopped_reason()

    def exit_reason(self, child: Child) -> tuple[str, int]:
        code = child.process.returncode
        pump = self.pumps.get(child.name)
        if pump is not None:
            pump.join(1.0)   # its last words are the most useful part of the message
        last = pump.last_line() if pump is not None else ""
        if code == 0:
            return (f"{child.name} exited with code 0; stopped the others", 0)
        detail = f" (last output: {last})" if last else ""
        return (f"{child.name} {exit_description(code)}{detail}; stopped the others", 1)

    def stopped_reason(self) -> tuple[str, int]:
        return (f"stopped on {signal.Signals(self.stop_signal).name}", 0)

    def stop_all(self) -> None:
        running = [c for c in self.group.children if c.process.poll() is None]
        if running:
            self.say("stopping " + ", ".join(c.name for c in reversed(running)))
        # A child failed: the others may still be importing, where SIGINT prints a traceback;
        # SIGTERM ends them quietly, and running nodes stop cleanly on it (ipcs_common.runner).
        first = signal.SIGINT if self.stop_signal is not None else signal.SIGTERM
        for child in reversed(self.group.children):
            was_running = child.process.poll() is None
            code = self.group.stop(child, self.stop_timeout, first)
            if was_running and code == -signal.SIGKILL:
                self.killed.append(child.name)
                self.say(f"{child.name}: did not stop on SIGINT or SIGTERM; killed")
        for pump in self.pumps.values():
            pump.join(1.0)


def supervise(specs: list[ChildSpec], env: dict, log_dir: Path | None = None, **kwargs) -> int:
    """Run `specs` until one exits or we are signalled; the launcher's exit code."""
    return Supervisor(env, log_dir, **kwargs).run(specs)


def split_arguments(tokens: list[str]) -> dict[str, str]:
    """[PKG FILE] NAME:=VALUE... -> {NAME: VALUE}; only this package's launch file is accepted."""
    arguments = {}
    positional = []
    for token in tokens:
        if ":=" in token:
            name, value = token.split(":=", 1)
            if not name:
                raise SuiteError(f"argument '{token}': empty name")
            arguments[name] = value
        else:
            positional.append(token)
    if positional and positional != [LAUNCH_PACKAGE, LAUNCH_FILE] and \
            not (len(positional) == 1 and Path(positional[0]).name == LAUNCH_FILE):
        raise SuiteError(f"this launcher runs only '{LAUNCH_PACKAGE} {LAUNCH_FILE}' (got '{' '.join(positional)}')")
    return arguments


def ros_domain() -> tuple[int, DomainLease | None]:
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if text:
        try:
            return int(text), None
        except ValueError:
            raise LaunchError(f"ROS_DOMAIN_ID '{text}': not an integer") from None
    lease = DomainLease()
    return lease.domain_id, lease


def run_composed(arguments: dict[str, str], args) -> int:
    """composed:=true: one child, `composed` with the same arguments (no hub)."""
    command = [find_executable("ipcs_bringup", "composed"),
               *(f"{name}:={value}" for name, value in arguments.items() if name != "composed")]
    if args.dry_run:
        print(shlex.join(command))
        return 0
    domain, lease = ros_domain()
    try:
        print(f"[{PROGRAM}] composed, ROS_DOMAIN_ID={domain} (localhost only)", file=sys.stderr, flush=True)
        return supervise([ChildSpec("composed", command)], ros_environment(domain), args.log_dir,
                         stop_timeout=args.stop_timeout)
    finally:
        if lease is not None:
            lease.release()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("arguments", nargs="*", metavar="NAME:=VALUE")
    parser.add_argument("--log-dir", type=Path, help="also write each child's output to DIR/NAME.log")
    parser.add_argument("--dry-run", action="store_true", help="print the commands and exit")
    parser.add_argument("--show-args", "-s", action="store_true", help="list the launch arguments and exit")
    parser.add_argument("--stop-timeout", type=float, default=5.0,
                        help="seconds each child gets to exit after SIGINT (then SIGTERM, SIGKILL)")
    args = parser.parse_intermixed_args(sys.argv[1:] if argv is None else argv)
    if args.show_args:
        for name, default, description in LAUNCH_ARGUMENTS:
            print(f"'{name}': {description}\n    (default: '{default}')")
        print("'NODE.PARAM': one parameter of one node, e.g. controller.strategy:=hinf")
        return 0
    try:
        arguments = split_arguments(args.arguments)
        options = options_from_arguments(arguments)
        if options.composed:
            return run_composed(arguments, args)
        suite = build_suite(options)
        if args.dry_run:
            print(shlex.join(suite.hub.command()))
            for node in suite.nodes:
                print(shlex.join(node.run_command()))
            return 0
        specs = child_specs(suite)
        domain, lease = ros_domain()
    except (SuiteError, LaunchError) as exc:
        print(f"{PROGRAM}: error: {exc}", file=sys.stderr)
        return 2
    try:
        print(f"[{PROGRAM}] mode {suite.mode}, CAN hub {suite.hub.url}, ROS_DOMAIN_ID={domain} (localhost only)",
              file=sys.stderr, flush=True)
        return supervise(specs, ros_environment(domain), args.log_dir, stop_timeout=args.stop_timeout)
    finally:
        if lease is not None:
            lease.release()


if __name__ == "__main__":
    sys.exit(main())
