"""Benchmark (not a test): the fraction of a numbered stream the recorder keeps, by publish rate.

    python bench/recorder_keeps_up.py [--rates 500,2000,5000] [--seconds 5] [--topics 1] [--qos sensor|reliable]
                                      [--out results/bench/recorder_keeps_up.json]

A publisher process sends PendulumState on `--topics` topics (/ipcs/state, /ipcs/rig/truth, ...) at each
rate for `--seconds`, each message numbered (sample_counter), with the suite's QoS for the 500 Hz streams
(sensor data: best effort, KEEP_LAST 5) or as the suite publishes them now (qos.STREAM: reliable, KEEP_LAST
500); the real `record` executable (its own process) records them, optionally stopped (SIGSTOP) for
`--stall-s` seconds once the publisher has sent a second of samples (a recorder starved on a loaded
machine); the bag is read back with rosbags and the kept fraction is the messages in the bag over the
messages sent. The publisher paces itself on the monotonic clock (a busy wait near each send) and reports
the rate it reached.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ipcs_bringup.launcher import find_executable
from ipcs_bringup.processes import DomainLease, ros_environment

ROOT = Path(__file__).resolve().parent.parent
TOPICS = ("/ipcs/state", "/ipcs/rig/truth", "/ipcs/joint_states_numbered", "/ipcs/extra_1", "/ipcs/extra_2")

PUBLISHER = r"""
import sys, time
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from ipcs_msgs.msg import PendulumState
rate, seconds, qos_name = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
topics = sys.argv[4].split(",")
rclpy.init()
node = rclpy.create_node("numbered_stream")
qos = qos_profile_sensor_data if qos_name == "sensor" else QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=int(sys.argv[5]), reliability=ReliabilityPolicy.RELIABLE)
pubs = [node.create_publisher(PendulumState, t, qos) for t in topics]
deadline = time.monotonic() + 30
while any(p.get_subscription_count() == 0 for p in pubs) and time.monotonic() < deadline:
    time.sleep(0.01)
time.sleep(0.5)
count = int(rate * seconds)
msg = PendulumState()
period = 1.0 / rate
print("start", flush=True)
start = time.monotonic()
for k in range(count):
    target = start + k * period
    while (now := time.monotonic()) < target:
        if target - now > 0.0015:
            time.sleep(target - now - 0.001)
    msg.sample_counter = k
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 2_000_000, 1_000_000_000)
    for p in pubs:
        p.publish(msg)
elapsed = time.monotonic() - start
print(f"sent {count} {elapsed:.4f}", flush=True)
time.sleep(1.0)
"""


def bag_counts(bag: Path) -> dict[str, int]:
    from rosbags.rosbag2 import Reader
    with Reader(bag) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def one_run(rate: float, seconds: float, topics: list[str], qos: str, work: Path, env: dict,
            stall_s: float = 0.0, depth: int = 500) -> dict:
    bag = work / f"bag_{int(rate)}_{len(topics)}_{qos}_{stall_s:g}"
    recorder = subprocess.Popen([find_executable("ipcs_tools", "record"), "-o", str(bag), *topics], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    publishing = subprocess.Popen([sys.executable, "-u", "-c", PUBLISHER, str(rate), str(seconds), qos,
                                   ",".join(topics), str(depth)], env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
    if stall_s > 0:
        started = publishing.stdout.readline()      # "start": the first sample goes out now
        assert started.startswith("start"), started
        time.sleep(1.0)
        recorder.send_signal(signal.SIGSTOP)
        time.sleep(stall_s)
        recorder.send_signal(signal.SIGCONT)
    out, err = publishing.communicate(timeout=seconds + 90)
    publisher = subprocess.CompletedProcess(publishing.args, publishing.returncode, out, err)
    recorder.send_signal(signal.SIGINT)
    _, log = recorder.communicate(timeout=30)
    line = [w for w in publisher.stdout.splitlines() if w.startswith("sent")]
    if not line:
        raise RuntimeError(f"publisher failed: {publisher.stderr[-500:]}")
    sent, elapsed = int(line[0].split()[1]), float(line[0].split()[2])
    counts = bag_counts(bag)
    kept = {t: counts.get(t, 0) / sent for t in topics}
    return {"rate_hz": rate, "stall_s": stall_s, "depth": depth, "reached_hz": round(sent / elapsed, 1),
            "topics": len(topics), "qos": qos,
            "sent_per_topic": sent, "kept_fraction": {t: round(v, 4) for t, v in kept.items()},
            "min_kept_fraction": round(min(kept.values()), 4), "load_before": round(os.getloadavg()[0], 2),
            "recorder_log_tail": log.strip().splitlines()[-len(topics):]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", default="500,2000,5000")
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--topics", type=int, default=1, choices=range(1, len(TOPICS) + 1))
    parser.add_argument("--qos", default="sensor", choices=("sensor", "reliable"))
    parser.add_argument("--depth", type=int, default=500, help="the reliable publishers' history depth")
    parser.add_argument("--stall-s", type=float, default=0.0, help="stop the recorder this long mid-stream")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    lease = DomainLease()
    env = {**os.environ, **ros_environment(lease.domain_id)}
    results = []
    try:
        with tempfile.TemporaryDirectory(prefix="recorder_keeps_up_") as work:
            for rate in (float(r) for r in args.rates.split(",")):
                result = one_run(rate, args.seconds, list(TOPICS[:args.topics]), args.qos, Path(work), env,
                                 args.stall_s, args.depth)
                results.append(result)
                print(f"{rate:7.0f} Hz (reached {result['reached_hz']:7.1f}) x {args.topics} topic(s), {args.qos}: "
                      f"depth {args.depth}, stall {args.stall_s:g} s: kept {100 * result['min_kept_fraction']:6.2f} % "
                      f"(load {result['load_before']})",
                      flush=True)
    finally:
        lease.release()
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
