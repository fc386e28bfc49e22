"""Child processes of a suite run: start, watch, and stop them all cleanly.

Used by the launcher, the experiments, the benchmarks and the integration
tests, so that every run keeps DDS on loopback in a ROS domain of its own.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

DOMAIN_LOCK_DIR = Path("/tmp/ipcs-ros-domains")
DOMAIN_RANGE = range(10, 101)   # 0..101 are valid for Fast DDS's default ports


# The domain this process leased last: the next lease looks from the one after it. A domain just released can
# still hold a participant of the run that had it (a killed process's until its DDS lease expires, a node not
# destroyed): the next test in this process took the same domain, and its publisher counted a reader that an
# in-process test had left matched (2026-12-18).
_last_leased: int | None = None


class DomainLease:
    """An exclusive ROS_DOMAIN_ID for this process, held until release(); successive leases take different ids."""

    def __init__(self) -> None:
        global _last_leased
        DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
        ids = list(DOMAIN_RANGE)
        start = os.getpid() % len(ids) if _last_leased is None else (ids.index(_last_leased) + 1) % len(ids)
        for domain in ids[start:] + ids[:start]:
            handle = open(DOMAIN_LOCK_DIR / f"{domain}.lock", "w")
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                continue
            self.domain_id = domain
            self._handle = handle
            _last_leased = domain
            return
        raise RuntimeError("no free ROS domain id (all of 10..100 are leased)")

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None


def ros_environment(domain_id: int, base: dict | None = None) -> dict:
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["PYTHONUNBUFFERED"] = "1"
    return env


@contextlib.contextmanager
def local_ros_domain(domain_id: int) -> Iterator[None]:
    """This process's own rclpy contexts on `domain_id`, discovery on this machine only; restored on exit."""
    keys = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID")
    saved = {key: os.environ.get(key) for key in keys}
    os.environ.update({key: ros_environment(domain_id, {})[key] for key in keys})
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_for_port(port: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            if sock.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise TimeoutError(f"nothing listens on 127.0.0.1:{port} after {timeout:g} s")


def can_hub_command(port: int, channel: str = "ipcs", priority: int = 0, host: str = "127.0.0.1",
                    python: str | None = None) -> list[str]:
    """python-can-remote's hub on loopback over a virtual bus: the 'wire' between card and PC; at
    SCHED_FIFO `priority` through chrt if > 0 (check with ipcs_bringup.suite.fifo_allowed)."""
    hub = [python or sys.executable, "-m", "can_remote", "-i", "virtual", "-c", channel, "-H", host, "-p", str(port)]
    return (["chrt", "-f", str(priority)] if priority else []) + hub


def remote_can_channel(port: int) -> str:
    return f"ws://127.0.0.1:{port}/"


def signal_group(pgid: int, sig: int) -> bool:
    """Signal a process group; False when no process is left in it."""
    try:
        os.killpg(pgid, sig)
    except ProcessLookupError:
        return False
    except PermissionError:   # a reused id that is not ours: nothing of ours is left
        return False
    return True


@dataclass
class Child:
    name: str
    process: subprocess.Popen
    log_path: Path | None


@dataclass
class ProcessGroup:
    """Children started together and stopped together (SIGINT, then SIGTERM, then SIGKILL)."""

    env: dict
    log_dir: Path | None = None
    children: list[Child] = field(default_factory=list)

    def start(self, name: str, command: list[str], quiet: bool = True, pipe: bool = False) -> Child:
        """Start `command` in a session of its own (a terminal's Ctrl-C reaches only us; we stop it).

        Output (stdout and stderr together) goes to log_dir/NAME.log, or with pipe=True to
        child.process.stdout (bytes) for the caller to read, else nowhere if quiet.
        """
        log_path = None
        stdout = None
        log_file = None
        if pipe:
            stdout = subprocess.PIPE
        elif self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            log_path = self.log_dir / f"{name}.log"
            stdout = log_file = open(log_path, "w")
        elif quiet:
            stdout = subprocess.DEVNULL
        try:
            process = subprocess.Popen(command, env=self.env, stdout=stdout, stderr=subprocess.STDOUT,
                                       stdin=subprocess.DEVNULL, start_new_session=True)
        finally:
            if log_file is not None:
                log_file.close()   # the child holds its own copy
        child = Child(name, process, log_path)
        self.children.append(child)
        return child

    def failed(self) -> list[Child]:
        return [c for c in self.children if c.process.poll() not in (None, 0)]

    def exited(self) -> list[Child]:
        return [c for c in self.children if c.process.poll() is not None]

    def log_tail(self, child: Child, lines: int = 20) -> str:
        if child.log_path is None or not child.log_path.exists():
            return ""
        return "\n".join(child.log_path.read_text(errors="replace").splitlines()[-lines:])

    def stop(self, child: Child, timeout: float = 5.0, first: int = signal.SIGINT) -> int | None:
        """`first` (SIGINT), then SIGTERM, then SIGKILL, each to the child's whole process group."""
        process = child.process
        was_running = process.poll() is None
        steps = [(first, timeout)] + [(sig, 2.0) for sig in (signal.SIGTERM, signal.SIGKILL) if sig != first]
        for sig, wait in steps:
            if process.poll() is not None:
                break
            if not signal_group(process.pid, sig):
                break
            try:
                process.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        if was_running:
            # Anything the child started and left behind in its group goes too. (Only right after
            # reaping the child: much later its id may belong to an unrelated process.)
            signal_group(process.pid, signal.SIGKILL)
        return process.poll()

    def stop_all(self, timeout: float = 5.0) -> None:
        # Reverse start order: consumers first, the bus hub last.
        for child in reversed(self.children):
            self.stop(child, timeout)
