"""The nodes started and stopped again and again: a clean exit every time (issue 15, item 3).

The by-hand crash of the issue (the driver killed by glibc's "malloc_consolidate(): unaligned fastbin
chunk detected" in one of about 15 shutdowns) came from the stop: rclpy's SIGINT handler shut the
context down from its own thread while the driver's CAN reader and its executor still published
(docs/driver.md, "Shutdown"). Each cycle here runs the rig, the driver and the controller in real
time with glibc's heap checks on (MALLOC_CHECK_=3: abort at the first inconsistency) and Python's
fault handler, lets a test participant join the graph, watch the loop run and leave, then sends
SIGINT to the three nodes at once: every node must exit 0 with nothing of a crash in its output.
"""

from __future__ import annotations

import os
import signal
import subprocess

import pytest
from harness import Probe

from ipcs_bringup.stack import Stack

pytestmark = pytest.mark.integration

CYCLES = 4
NODES = ("rig", "driver", "controller")
CRASH_TEXTS = ("malloc", "Fatal Python error", "Traceback", "Segmentation fault", "corrupted", "double free")
EXIT_WAIT_S = 10.0


def test_the_nodes_exit_cleanly_at_sigint_cycle_after_cycle(processes, domain):
    stack = Stack(group=processes, hub_channel="shutdown")
    stack.env.update({"PYTHONFAULTHANDLER": "1", "MALLOC_CHECK_": "3"})
    stack.start_hub()
    for cycle in range(CYCLES):
        children = {name: stack.start(name, {"auto_arm": True} if name == "driver" else None,
                                      label=f"{name}_{cycle}") for name in NODES}
        probe = Probe(name=f"shutdown_probe_{cycle}", domain_id=domain, commands=True)
        try:
            # The loop runs: the driver's reader and the rig's tick thread are busy when SIGINT comes.
            probe.wait_for(lambda p=probe: len(p.states) > 100 and len(p.commands) > 100, 60,
                           f"cycle {cycle}: states and commands", stack)
        finally:
            probe.close()
        for child in children.values():
            os.killpg(child.process.pid, signal.SIGINT)
        for name, child in children.items():
            try:
                code = child.process.wait(EXIT_WAIT_S)
            except subprocess.TimeoutExpired:
                code = None
            log = child.log_path.read_text(errors="replace")
            crash = [line for line in log.splitlines() if any(text in line for text in CRASH_TEXTS)]
            assert code == 0 and not crash, (f"cycle {cycle}: {name} exited with {code}; "
                                             f"{crash[:3] or log.splitlines()[-8:]}")
        for name in NODES:
            del stack.children[name]
