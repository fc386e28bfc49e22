"""Benchmark (not a test): how fast the full stack runs in lockstep, in multiples of real time.

    python bench/lockstep_speed.py [--seconds 20] [--composed] [--out results/bench/lockstep_speed.json]

Hub, rig (mode lockstep: one sample per driver answer, /clock), driver and controller (use_sim_time)
as separate processes, or (`--composed`) the three nodes in one process on python-can's virtual bus
(`ros2 run ipcs_bringup composed`). The factor is simulated time / wall time between the first ARMED
sample and `--seconds` of simulated time later, from the sample counters of the driver's states. Separate, every
sample is one full round trip: rig -> CAN -> driver -> DDS -> controller -> DDS -> driver -> CAN
-> rig; the rig's `command_after_tick` (its tick -> the answer frame's arrival) and the driver's
`answer_latency` (sample in -> command frame out) split it into the CAN hub's share and the rest.
The pendulum starts near upright (the H-inf law, strategy hinf_tustin, balances it) and the controller
runs with the priority of bench/bench_stack.py's start_suite. Targets: >= 2x separate, >= 5x composed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import bench_stack as shared
from bench_stack import BenchNode, start_composed, start_suite, stop_suite


def run(seconds: float, out: Path | None, progress=print, wall_limit_s: float = 90.0,
        composed: bool = False) -> dict:
    """`seconds` of simulated time in lockstep, separate processes or (`composed`) one composed process."""
    bench = BenchNode(record_commands=False)
    load_before = shared.load_average()
    start = start_composed if composed else start_suite
    stack = start(bench, mode="lockstep", rig={"initial_state": shared.NEAR_UPRIGHT},
                  controller={"strategy": shared.STRATEGY},
                  driver={"auto_arm": True, "lockstep_controller_wait_s": 60.0},
                  log_dir=shared.RESULTS / "logs" / ("lockstep_speed_composed" if composed else "lockstep_speed"))
    try:
        deadline = time.monotonic() + 60.0
        while bench.first_armed_counter is None:
            stack.check_alive()
            if time.monotonic() > deadline:
                raise RuntimeError("the driver did not arm within 60 s")
            time.sleep(0.01)
        with bench.lock:
            start_counter, start_wall = bench.last_state[0], time.monotonic()
        target = start_counter + round(seconds / shared.DT)
        limit = start_wall + wall_limit_s
        while True:
            stack.check_alive()
            with bench.lock:
                counter, now = bench.last_state[0], time.monotonic()
            if counter >= target or now > limit:
                break
            time.sleep(0.005)
        sim_s = (counter - start_counter) * shared.DT
        wall_s = now - start_wall
        statuses = (shared.DRIVER_STATUS, shared.RIG_STATUS, shared.CONTROLLER_STATUS)
        diag = {name: bench.fresh_diag(name) for name in statuses}
        with bench.lock:
            max_angle = bench.max_angle_rad
            driver_state = bench.last_state[1]
    finally:
        stop_suite(stack)
    factor = sim_s / wall_s if wall_s > 0 else None
    driver, rig, controller = (diag[name] for name in statuses)
    result = {"benchmark": "lockstep_speed", "date": time.strftime("%Y-%m-%d %H:%M"),
              "configuration": "composed" if composed else "separate", "strategy": shared.STRATEGY,
              "load_average_1min": [load_before, shared.load_average()],
              "simulated_s": round(sim_s, 3), "wall_s": round(wall_s, 3),
              "x_real_time": round(factor, 2) if factor else None,
              "round_trip_ms": round(1e3 * wall_s / max(1, counter - start_counter), 3),
              "driver_controller_misses": driver.get("controller_misses"),
              "rig_lockstep_misses": rig.get("lockstep_misses"),
              "driver_state_at_end": driver.get("state"), "driver_reason": driver.get("reason"),
              "controller_laws_at_end": [controller.get("law_x"), controller.get("law_y")],
              "driver_answer_latency_p50_us": driver.get("answer_latency_p50_us"),
              "driver_answer_latency_p99_us": driver.get("answer_latency_p99_us"),
              "rig_command_after_tick_p50_us": rig.get("command_after_tick_p50_us"),
              "rig_command_after_tick_p99_us": rig.get("command_after_tick_p99_us"),
              "controller_callback_p50_us": controller.get("callback_time_p50_us"),
              "controller_callback_p99_us": controller.get("callback_time_p99_us"),
              "max_abs_angle_while_armed_deg": round(max_angle * 180 / 3.141592653589793, 2),
              "last_driver_state_code": driver_state}
    return shared.write_result(result, out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds to time")
    parser.add_argument("--out", type=Path, default=shared.RESULTS / "lockstep_speed.json")
    parser.add_argument("--composed", action="store_true", help="one composed process instead of four")
    args = parser.parse_args(argv)
    result = run(args.seconds, args.out, composed=args.composed)
    print(f"full stack in lockstep ({result['configuration']}): {result['x_real_time']}x real time "
          f"({result['simulated_s']} s simulated in {result['wall_s']} s; {result['round_trip_ms']} ms per sample)")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
