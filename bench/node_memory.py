"""Benchmark (not a test): peak resident memory of each process of the suite.

    python bench/node_memory.py [--seconds 20] [--out results/bench/node_memory.json]

Standalone it runs the suite in real time (balancing from near upright) for `--seconds`; `make
bench` takes the same figures during the loop-latency run instead (bench/loop_latency.py). Per
process: the kernel's high-water mark of the resident set (VmHWM in /proc/PID/status: the true
peak, also between our samples) and the largest RSS psutil saw while sampling (bench/process_memory.py).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from bench_stack import RESULTS
from loop_latency import run


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--out", type=Path, default=RESULTS / "node_memory.json")
    args = parser.parse_args(argv)
    result = run(args.seconds, None)
    memory = {"benchmark": "node_memory", "date": time.strftime("%Y-%m-%d %H:%M"), "seconds": args.seconds,
              "processes": result["memory_peak_rss_mb"]}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(memory, indent=2))
    for name, values in memory["processes"].items():
        print(f"{name:<12} peak RSS {values['peak_rss_mb']} MB (largest sampled {values['max_sampled_rss_mb']} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
