"""Benchmark (not a test): peak resident memory of each process of the suite.

    python bench/node_memory.py [--seconds 20] [--out results/bench/node_memory.json]

Standalone it runs the suite in real time (balancing from near upright) for `--seconds`; `make
bench` takes the same figures during the loop-latency run instead (bench/loop_latency.py). Per
process: the kernel's high-water mark of the resident set (VmHWM in /proc/PID/status: the true
peak, also between our samples) and the largest RSS psutil saw while sampling.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import psutil


def vm_hwm_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


class MemoryWatch:
    """Samples the RSS of named processes (and anything they started) with psutil."""

    def __init__(self, pids: dict[str, int]) -> None:
        self.processes = {}
        for name, pid in pids.items():
            try:
                self.processes[name] = psutil.Process(pid)
            except psutil.NoSuchProcess:
                continue
        self.max_rss = dict.fromkeys(self.processes, 0.0)
        self.sample()

    def sample(self) -> None:
        for name, process in self.processes.items():
            try:
                tree = [process, *process.children(recursive=True)]
                rss = sum(p.memory_info().rss for p in tree) / 2**20
            except psutil.NoSuchProcess:
                continue
            self.max_rss[name] = max(self.max_rss[name], rss)

    def peaks(self) -> dict[str, dict[str, float | None]]:
        """Call while the processes still run: the kernel forgets the high-water mark at exit."""
        self.sample()
        out = {}
        for name, process in self.processes.items():
            hwm = vm_hwm_mb(process.pid)
            out[name] = {"peak_rss_mb": round(hwm, 1) if hwm is not None else None,
                         "max_sampled_rss_mb": round(self.max_rss[name], 1)}
        return out


def main(argv=None) -> int:
    from loop_latency import RESULTS, run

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
