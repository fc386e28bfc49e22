"""Peak resident memory of processes: the kernel's high-water mark and psutil's samples.

Used by the loop-latency benchmark (bench/loop_latency.py) during its run, and by bench/node_memory.py.
"""

from __future__ import annotations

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
