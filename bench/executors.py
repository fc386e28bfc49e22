"""Benchmark (not a test): which rclpy executor for a node with a 500 Hz subscription and a timer.

    python bench/executors.py [--seconds 8] [--kinds single events multi] [--out results/bench/executors.json]

A child process runs a "pong" node the way ipcs_common.runner runs the suite's nodes: a
subscription answering each PendulumState with an ActuatorCommand, plus a 10 Hz timer (as the
nodes' diagnostics timers), spun with `spin_once(timeout_sec=0.05)` in a loop (`multi`: the
MultiThreadedExecutor's own `spin()`). This process pings at 500 Hz and times each round trip.
Reported per executor: round trip p50/p99/max, answered pings, timer rate, and the child's CPU.

Known facts this checks on the PyPI Jazzy wheels: the MultiThreadedExecutor stalls with a
subscription plus a timer (rclpy #1452), and the EventsExecutor dispatches only from
spin_once(timeout_sec=...).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
from bench_stack import RESULTS, write_result

from ipcs_common.histogram import percentiles

TIMER_HZ = 10.0
RATE_HZ = 500.0


def pong(kind: str) -> int:
    import rclpy
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.node import Node

    from ipcs_common import qos
    from ipcs_msgs.msg import ActuatorCommand, PendulumState

    rclpy.init()
    node = Node("executor_pong")
    ticks = {"n": 0}
    pub = node.create_publisher(ActuatorCommand, "/bench/pong", qos.CONTROL)

    def on_ping(msg: PendulumState) -> None:
        out = ActuatorCommand()
        out.header.stamp = msg.header.stamp
        out.state_sample_counter = msg.sample_counter
        out.sequence = ticks["n"]
        pub.publish(out)

    def on_timer() -> None:
        ticks["n"] += 1

    node.create_subscription(PendulumState, "/bench/ping", on_ping, qos.SENSOR_DATA)
    node.create_timer(1.0 / TIMER_HZ, on_timer)
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor()
    elif kind == "multi":
        executor = MultiThreadedExecutor()
    else:
        executor = SingleThreadedExecutor()
    executor.add_node(node)
    print("pong ready", flush=True)
    try:
        if kind == "multi":
            executor.spin()
        else:
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.05)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def ping(kind: str, seconds: float, env: dict, domain_id: int) -> dict:
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from ipcs_common import qos
    from ipcs_msgs.msg import ActuatorCommand, PendulumState

    child = subprocess.Popen([sys.executable, __file__, "--pong", kind], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, start_new_session=True)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = Node("executor_ping", context=context, start_parameter_services=False)
    sent: dict[int, float] = {}
    trips: list[float] = []
    timer_ticks = {"last": 0}
    lock = threading.Lock()

    def on_pong(msg: ActuatorCommand) -> None:
        now = time.perf_counter()
        with lock:
            start = sent.pop(msg.state_sample_counter, None)
            if start is not None:
                trips.append(now - start)
            timer_ticks["last"] = msg.sequence

    deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)
    node.create_subscription(ActuatorCommand, "/bench/pong", on_pong, deep)
    pub = node.create_publisher(PendulumState, "/bench/ping", qos.SENSOR_DATA)
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    running = {"on": True}

    def spin() -> None:
        while running["on"] and context.ok():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    result = {"executor": kind}
    try:
        child.stdout.readline()                      # "pong ready"
        deadline = time.monotonic() + 20
        while node.count_subscribers("/bench/ping") == 0 or node.count_publishers("/bench/pong") == 0:
            if time.monotonic() > deadline or child.poll() is not None:
                raise RuntimeError(f"pong ({kind}) did not come up")
            time.sleep(0.05)
        msg = PendulumState()
        for k in range(250):                         # warm-up, 0.5 s: not timed
            msg.sample_counter = 10_000_000 + k
            pub.publish(msg)
            time.sleep(1.0 / RATE_HZ)
        time.sleep(0.2)
        with lock:
            sent.clear()
            trips.clear()
        process = psutil.Process(child.pid)
        cpu0 = sum(process.cpu_times()[:2])
        with lock:
            ticks0 = timer_ticks["last"]
        wall0 = time.perf_counter()
        n = int(seconds * RATE_HZ)
        next_t = wall0
        for k in range(n):
            next_t += 1.0 / RATE_HZ
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            msg.sample_counter = k
            with lock:
                sent[k] = time.perf_counter()
            pub.publish(msg)
        time.sleep(0.2)
        wall = time.perf_counter() - wall0
        cpu = sum(process.cpu_times()[:2]) - cpu0
        with lock:
            answered = len(trips)
            stats = percentiles(trips)
            ticks = timer_ticks["last"] - ticks0
        result.update({"pings": n, "answered": answered, "answered_percent": round(100.0 * answered / n, 2),
                       "round_trip_us": stats, "child_cpu_percent": round(100.0 * cpu / wall, 1),
                       "timer_rate_hz": round(ticks / wall, 1)})
    finally:
        running["on"] = False
        spinner.join(2)
        child.terminate()
        try:
            child.wait(5)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
        executor.shutdown(timeout_sec=0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return result


def run(seconds: float, kinds: list[str], out: Path | None, progress=print) -> dict:
    from ipcs_bringup.processes import DomainLease, ros_environment

    results = []
    for kind in kinds:
        lease = DomainLease()
        try:
            env = ros_environment(lease.domain_id)
            entry = ping(kind, seconds, env, lease.domain_id)
        finally:
            lease.release()
        results.append(entry)
        rt = entry.get("round_trip_us", {})
        progress(f"executor {kind:<7}: answered {entry.get('answered_percent')} %, round trip p50 {rt.get('p50')} "
                 f"p99 {rt.get('p99')} max {rt.get('max')} us, timer {entry.get('timer_rate_hz')} Hz "
                 f"(set {TIMER_HZ:g}), child CPU {entry.get('child_cpu_percent')} %")
    summary = {"benchmark": "executors", "date": time.strftime("%Y-%m-%d %H:%M"), "seconds": seconds,
               "rate_hz": RATE_HZ, "results": results}
    return write_result(summary, out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--kinds", nargs="+", default=["single", "events", "multi"],
                        choices=["single", "events", "multi"])
    parser.add_argument("--out", type=Path, default=RESULTS / "executors.json")
    parser.add_argument("--pong", choices=["single", "events", "multi"], help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.pong:
        return pong(args.pong)
    run(args.seconds, args.kinds, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
