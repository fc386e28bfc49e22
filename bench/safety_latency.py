"""How long the safety chain takes to put the card at 0 V, in real time.

The integration tests check what each reaction does (in lockstep: from which tick, counted in samples);
how long it takes on this machine is a figure, measured here. Three reactions, each on a suite of its
own (CAN hub, controller, rig, driver as users run them, balancing near upright, separate processes):

- `estop`: /ipcs/driver/estop called -> the card's DAC at 0 V (the driver's first line);
- `controller_killed`: SIGKILL to the controller -> 0 V (the driver's command watchdog);
- `bus_lost`: SIGKILL to the CAN hub -> 0 V (the card's own watchdog: the driver cannot reach it).

Each latency is the rig's stamp of the card's first 0 V output after the event, less the wall time
just before the event (the rig stamps each DAC change with the tick it takes effect). Targets: the
e-stop within 2 samples + 5 ms (two hub legs and the rig's tick); a watchdog within its period + 2
samples + 5 ms.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import yaml
from bench_stack import (
    DRIVER_STATUS,
    DT,
    NEAR_UPRIGHT,
    RESULTS,
    ROOT,
    STRATEGY,
    BenchNode,
    load_average,
    start_suite,
    stop_suite,
    write_result,
)
from loop_latency import SAMPLE_TIMEOUT_S, start_armed

from ipcs_bringup.stack import HUB_LABEL
from ipcs_common import names

REACTIONS = ("estop", "controller_killed", "bus_lost")
ZERO_WITHIN_S = 3.0          # a reaction not seen by then is reported as missing


def _parameter(package: str, file: str, path: tuple[str, ...]) -> float:
    tree = yaml.safe_load((ROOT / "ros2_ws" / "src" / package / "config" / file).read_text())
    node = next(iter(tree.values()))["ros__parameters"]
    for key in path:
        node = node[key]
    return float(node)


def targets_s() -> dict[str, float]:
    driver_watchdog = _parameter("ipcs_driver", "driver.yaml", ("safety", "watchdog_s"))
    card_watchdog = _parameter("ipcs_sim", "rig.yaml", ("card_watchdog_s",))
    return {"estop": 2 * DT + 0.005, "controller_killed": driver_watchdog + 2 * DT + 0.005,
            "bus_lost": card_watchdog + 2 * DT + 0.005}


def _trigger(reaction: str, stack, bench: BenchNode) -> float:
    """Cause `reaction`; the wall time just before it."""
    if reaction == "estop":
        from std_srvs.srv import Trigger
        client = bench.node.create_client(Trigger, names.ESTOP)
        if not client.wait_for_service(timeout_sec=5.0):
            raise RuntimeError("the driver's e-stop service did not appear")
        before = time.time()
        client.call_async(Trigger.Request())
        return before
    child = stack.children["controller" if reaction == "controller_killed" else HUB_LABEL]
    before = time.time()
    child.process.kill()
    return before


def measure_once(reaction: str, balance_s: float, progress=print, attempts: int = 3) -> dict:
    """One suite, balanced for `balance_s`, then `reaction`; the latency to 0 V at the card and what the driver said.

    A start whose driver left ARMED before the event (a stall of this shared machine) is started again, up to
    `attempts` times; the notes say why."""
    notes: list[str] = []
    for _ in range(attempts):
        result = _measure_on_a_new_suite(reaction, balance_s, progress)
        notes += result.pop("start_notes")
        if result["driver_state_before"] == "armed":
            return {**result, "start_notes": notes}
        notes.append(f"the driver was {result['driver_state_before']} before the {reaction} "
                     f"({result['driver_reason_before']}); started again")
        progress(f"safety latency: {notes[-1]}")
    return {**result, "latency_ms": None, "start_notes": notes}


def _measure_on_a_new_suite(reaction: str, balance_s: float, progress) -> dict:
    # The driver's sample timeout as loop_latency's: this shared machine's stalls trip the default 20 ms.
    driver = {"auto_arm": True, "autostart": False, "safety.sample_timeout_s": SAMPLE_TIMEOUT_S}

    def start(bench: BenchNode):
        return start_suite(bench, rig={"initial_state": NEAR_UPRIGHT}, driver=driver,
                           controller={"strategy": STRATEGY}, log_dir=RESULTS / "logs" / f"safety_{reaction}")

    stack, bench, notes = start_armed(start, record_commands=False, record_rig_dac=True, progress=progress)
    try:
        time.sleep(balance_s)
        before_diag = bench.fresh_diag(DRIVER_STATUS)
        state_before = before_diag.get("state")
        load = load_average()
        before = _trigger(reaction, stack, bench)
        deadline = time.monotonic() + ZERO_WITHIN_S
        zero_stamp = None
        while zero_stamp is None and time.monotonic() < deadline:
            with bench.lock:
                zero_stamp = next((stamp for stamp, cx, cy in bench.rig_dac if stamp >= before and cx == cy == 0), None)
            time.sleep(0.01)
        time.sleep(0.5)              # past the driver's own reaction (its sample timeout, when the bus is lost)
        after = bench.fresh_diag(DRIVER_STATUS)
    finally:
        stop_suite(stack)
    return {"reaction": reaction, "latency_ms": None if zero_stamp is None else round((zero_stamp - before) * 1e3, 2),
            "driver_state_before": state_before, "driver_reason_before": before_diag.get("reason"),
            "driver_state_after": after.get("state"),
            "driver_reason_after": after.get("reason"), "load_average": load, "start_notes": notes}


def run(repeats: int, out: Path | None, balance_s: float = 1.0, progress=print) -> dict:
    """Each reaction `repeats` times, each on a fresh suite; per reaction the latencies, their max and the target."""
    targets = targets_s()
    result: dict = {"benchmark": "safety_latency", "repeats": repeats, "load_before": load_average(),
                    "strategy": STRATEGY, "reactions": {}}
    for reaction in REACTIONS:
        runs = []
        for i in range(repeats):
            progress(f"safety latency: {reaction} {i + 1}/{repeats}")
            runs.append(measure_once(reaction, balance_s, progress))
        latencies = [r["latency_ms"] for r in runs if r["latency_ms"] is not None]
        worst = max(latencies) if len(latencies) == len(runs) else None
        result["reactions"][reaction] = {
            "latency_ms": latencies, "max_ms": worst, "target_ms": round(targets[reaction] * 1e3, 1),
            "met": worst is not None and worst <= targets[reaction] * 1e3,
            "missing": len(runs) - len(latencies), "runs": runs}
    return write_result(result, out)


def describe(result: dict) -> str:
    parts = []
    for reaction, r in result["reactions"].items():
        missing = f", {r['missing']} not seen" if r["missing"] else ""
        parts.append(f"{reaction}: {r['latency_ms']} ms (max {r['max_ms']}, target {r['target_ms']} ms, "
                     f"{'met' if r['met'] else 'MISSED'}{missing})")
    return "; ".join(parts)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=RESULTS / "safety_latency.json")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        print("safety_latency: --repeats must be at least 1", file=sys.stderr)
        return 2
    result = run(args.repeats, args.out)
    print(describe(result))
    print(json.dumps({k: v for k, v in result.items() if k != "reactions"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
