"""Benchmark (not a test): the suite's shutdown, repeated; how often a node does not exit cleanly.

    python bench/shutdown_repeat.py [--cycles 15] [--run-s 2] [--mode realtime] [--out results/bench/shutdown.json]

Issue 15's by-hand path, automated: hub, rig, driver and controller from the installed workspace
(ipcs_bringup.stack.Stack) with PYTHONFAULTHANDLER=1 and MALLOC_CHECK_=3 (glibc checks its heap and
aborts at the first inconsistency); once all three nodes are on the graph, short-lived participants
(what `ros2 node list` and `ros2 topic list` do) join and leave the graph while the nodes run for
`--run-s`; then SIGINT to the three
nodes at once, and the hub stopped 3 s later. A clean exit is code 0 within 10 s with nothing of a
crash in its output (glibc's "malloc", "Fatal Python error", a traceback). Reported: clean shutdowns,
and for every other one the node, its exit code and its last lines.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from bench_stack import RESULTS, load_average, write_result

from ipcs_bringup.stack import Stack
from ipcs_common import names

NODES = ("rig", "driver", "controller")
CRASH_TEXTS = ("malloc", "Fatal Python error", "Traceback", "Segmentation fault", "corrupted", "double free")
EXIT_WAIT_S = 10.0


# A participant that joins the graph, lists it and leaves, as `ros2 node list` / `ros2 topic list` do.
GRAPH_PEEK = ("import sys, time, rclpy; rclpy.init(); n = rclpy.create_node('graph_peek'); time.sleep(0.5); "
              "print(*n.get_node_names(), *[t for t, _ in n.get_topic_names_and_types()]); "
              "n.destroy_node(); rclpy.shutdown()")


def peek(env: dict) -> str:
    return subprocess.run([sys.executable, "-c", GRAPH_PEEK], env=env, capture_output=True, text=True,
                          timeout=60).stdout


def _graph_has(env: dict, node_names: tuple[str, ...], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(name in peek(env).split() for name in node_names):
            return True
        time.sleep(0.5)
    return False


def one_cycle(index: int, mode: str, run_s: float, log_root: Path) -> dict:
    """Start, use and stop the suite once; what each node's exit looked like."""
    stack = Stack(mode=mode, log_dir=log_root / f"cycle{index:02d}")
    stack.env.update({"PYTHONFAULTHANDLER": "1", "MALLOC_CHECK_": "3"})
    outcome: dict = {"cycle": index}
    try:
        stack.start_hub()
        for name in NODES:
            stack.start(name, {"autostart": True, "auto_arm": True} if name == "driver" else None)
        outcome["on_graph"] = _graph_has(stack.env, (names.RIG_NODE, names.DRIVER_NODE, names.CONTROLLER_NODE), 90.0)
        end = time.monotonic() + run_s
        while time.monotonic() < end:           # participants joining and leaving the graph
            peek(stack.env)
        children = {name: stack.children[name] for name in NODES}
        for child in children.values():
            if child.process.poll() is None:
                os.killpg(child.process.pid, signal.SIGINT)
        exits = {}
        for name, child in children.items():
            try:
                exits[name] = child.process.wait(EXIT_WAIT_S)
            except subprocess.TimeoutExpired:
                exits[name] = None
        time.sleep(3.0)
    finally:
        stack.stop()
    outcome["exits"] = exits
    problems = {}
    for name, child in children.items():
        text = child.log_path.read_text(errors="replace") if child.log_path else ""
        crash = [line for line in text.splitlines() if any(t in line for t in CRASH_TEXTS)]
        if exits[name] != 0 or crash:
            problems[name] = {"exit": exits[name], "crash_lines": crash[:5],
                              "last_lines": text.splitlines()[-12:]}
    outcome["problems"] = problems
    return outcome


def run(cycles: int, run_s: float, mode: str, out: Path | None, progress=print) -> dict:
    load_before = load_average()
    outcomes = []
    for i in range(cycles):
        outcome = one_cycle(i, mode, run_s, RESULTS / "logs" / "shutdown")
        outcomes.append(outcome)
        status = "clean" if not outcome["problems"] else f"NOT CLEAN: {sorted(outcome['problems'])}"
        progress(f"shutdown {i + 1}/{cycles}: exits {outcome['exits']} {status}")
    bad = [o for o in outcomes if o["problems"]]
    result = {"benchmark": "shutdown_repeat", "date": time.strftime("%Y-%m-%d %H:%M"), "mode": mode,
              "cycles": cycles, "run_s": run_s, "clean": cycles - len(bad),
              "load_average_1min": [load_before, load_average()], "not_clean": bad}
    return write_result(result, out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=15)
    parser.add_argument("--run-s", type=float, default=2.0)
    parser.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    parser.add_argument("--out", type=Path, default=RESULTS / "shutdown.json")
    args = parser.parse_args(argv)
    if args.cycles < 1:
        parser.error("--cycles: must be at least 1")
    result = run(args.cycles, args.run_s, args.mode, args.out)
    print(f"shutdown: {result['clean']} of {result['cycles']} clean")
    print(json.dumps(result["not_clean"], indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
