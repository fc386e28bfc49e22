"""Real-time set-up of a node process: SCHED_FIFO for its threads, the GIL hand-over, the garbage collector.

What stalls a 500 Hz Python node on a loaded machine, and what each function here does about it:

* **Scheduling.** A thread with normal scheduling waits behind every other job on the machine. The
  driver, the rig and the controller take SCHED_FIFO (`realtime_priority`) for the calling thread
  and, with `with_middleware=True`, for the DDS middleware's threads (Fast DDS names them `dds.*`:
  receive, event, shared-memory watchdog), which exist once the node is created and through which
  every message the node gets reaches its executor. Threads started later by a FIFO thread inherit
  it. Not every thread of the process: the BLAS libraries' worker threads spin while they wait, and
  a spinning FIFO thread starves the machine.
* **The GIL.** Two threads of one node (e.g. the driver's CAN reader and its executor) hand the GIL
  over only every `sys.getswitchinterval()` (5 ms by default) when the holder runs Python; granted
  real-time priority, the switch interval drops to `SWITCH_INTERVAL_S`.
* **The garbage collector.** A full collection walks every tracked object: 45-60 ms in the controller
  process (77 000 objects after importing scipy and designing the H-infinity law), longer than a
  watchdog period. `freeze_startup_objects` (called by `ipcs_common.runner.run_node` once the node
  exists) moves everything allocated during start-up out of the collector's reach (gc.freeze), so a
  full collection later walks only what was allocated since (microseconds).
"""

from __future__ import annotations

import gc
import os
import sys

SWITCH_INTERVAL_S = 0.0005


MIDDLEWARE_THREAD_PREFIX = "dds."


def middleware_threads() -> list[int]:
    """Thread IDs of this process's DDS threads (by name; none without procfs)."""
    tids = []
    try:
        for tid in os.listdir("/proc/self/task"):
            with open(f"/proc/self/task/{tid}/comm") as handle:
                if handle.read().startswith(MIDDLEWARE_THREAD_PREFIX):
                    tids.append(int(tid))
    except OSError:
        pass
    return tids


def set_realtime_priority(priority: int, logger, with_middleware: bool = False) -> bool:
    """SCHED_FIFO at `priority` for the calling thread and, if asked, the DDS threads (0: leave them).

    A warning if the OS refuses (no CAP_SYS_NICE). Only for threads that block between their short
    jobs (a tick loop, a bus reader, an executor, DDS's receive threads): a FIFO thread that spins
    would starve the machine.
    """
    if not priority:
        return False
    try:
        param = os.sched_param(priority)
        for tid in [0, *(middleware_threads() if with_middleware else [])]:
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, param)   # Linux: a thread ID sets that thread
            except ProcessLookupError:                             # the thread ended meanwhile
                pass
    except (OSError, AttributeError) as exc:
        logger.warning(f"realtime_priority {priority}: not granted ({exc}); normal scheduling")
        return False
    if sys.getswitchinterval() > SWITCH_INTERVAL_S:
        sys.setswitchinterval(SWITCH_INTERVAL_S)
    return True


def fifo_allowed(priority: int = 1) -> bool:
    """Whether this process (and so a child it starts) may take SCHED_FIFO at `priority`: tried on the
    calling thread and put back. Root in a container without CAP_SYS_NICE is refused, as it should be."""
    if priority <= 0:
        return False
    try:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError):
        return False
    os.sched_setscheduler(0, policy, param)
    return True


def freeze_startup_objects() -> None:
    """Collect once, then keep every object alive now out of later collections (see the module doc)."""
    gc.collect()
    gc.freeze()
