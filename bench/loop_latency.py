"""Benchmark (not a test): the 500 Hz loop in real time, sample -> DAC, measured from the CAN traffic.

    python bench/loop_latency.py [--seconds 60] [--out results/bench/loop_latency.json]

The suite runs as users run it (CAN hub, rig, driver, controller: separate processes, DDS on
loopback in a domain of its own), balancing the pendulum from near upright with the hybrid
controller. A CAN tap (a python-can-remote client on the hub) records every frame with the hub's
own timestamp, taken when the hub received the frame from its sender; a DDS subscriber records
the controller's commands. The answer to sample k is the first command frame after sample k's
first frame that carries the codes the driver makes of the controller's answer to k (the driver's
conversion, recomputed here), so the keep-alive frames the driver sends for a late sample are
not mistaken for answers.

Measured: latency = hub time of the answer frame - hub time of sample k's first frame. That is
hub -> driver, the driver, DDS, the controller, DDS, the driver, driver -> hub; it leaves out the
two legs rig -> hub and hub -> rig (one hub relay each). The rig's own figure over both legs
(`command_after_tick`, which counts every command frame after the latest tick, keep-alives included,
so a late answer shows as an early one) is reported next to it; the difference of the medians is
the two legs' share.

A late cycle is an answer after 1 ms; a deadline miss an answer that comes after the next
sample's first frame (the card applies it one sample late) or never comes.

The frames are read with the card protocol's own decoders (ipcs_bringup.can_tap); the suite starts
through bench/bench_stack.py (ipcs_bringup.stack.Stack underneath).
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import os
import sys
import time
from pathlib import Path

from bench_stack import (
    CONTROLLER_PRIORITY,
    CONTROLLER_STATUS,
    DRIVER_STATUS,
    FIFO,
    PARAMS,
    RESULTS,
    RIG_STATUS,
    STRATEGY,
    BenchNode,
    load_average,
    start_composed,
    start_suite,
    stop_suite,
    write_result,
)
from process_memory import MemoryWatch

from ipcs_bringup.can_tap import CanTap, command_frames, sample_frames
from ipcs_bringup.stack import Stack
from ipcs_common.histogram import percentiles
from ipcs_model.actuator import force_to_volts, volts_to_code

LATE_S = 1e-3
# A rig or hub stall on this shared machine trips the default 20 ms sample timeout several times a
# minute; the run reports those gaps (sample_gaps_at_the_hub) instead of ending at the first. The
# watchdog (the controller's side) keeps its default.
SAMPLE_TIMEOUT_S = 0.2


# ---------------------------------------------------------------- analysis

def driver_codes(force_x: float, force_y: float) -> tuple[int, int] | None:
    """The DAC codes the driver writes for these forces (its supervisor: volts, clipped to the DAC's range)."""
    limit = PARAMS.hardware.dac_range_v
    codes = []
    for axis, force in (("x", force_x), ("y", force_y)):
        if not math.isfinite(force):
            return None
        volts = force_to_volts(PARAMS, axis, force)
        codes.append(volts_to_code(PARAMS, max(-limit, min(limit, volts))))
    return codes[0], codes[1]


def tapped_samples(frames) -> list[tuple[float, int]]:
    """(hub time of the first half, rig sample index) of each sample the driver would decode."""
    return [(sample.hub_time_s, sample.index) for sample in sample_frames(frames)]


def tapped_commands(frames) -> list[tuple[float, tuple[int, int], bool]]:
    """(hub time, codes, output enabled) of each command frame the card would accept."""
    return [(command.hub_time_s, command.codes, command.output_enabled) for command in command_frames(frames)]


def index_offset(samples, commands, cmd_frames) -> int | None:
    """driver index - rig index (a multiple of 256): the one under which most of the controller's answers
    show up, as the codes the driver makes of them, among the first command frames after their sample.

    Matched by codes, not by when the bench received the commands: at load 18 its DDS callbacks ran
    seconds behind the wire, and the earlier timing rule picked an offset three wraps off."""
    if not samples or not commands or not cmd_frames:
        return None
    by_index = {index: t for t, index in samples}
    frame_times = [t for t, _codes, _live in cmd_frames]
    probe = [(k, driver_codes(fx, fy)) for k, fx, fy, _wall in commands[len(commands) // 2:][:300]]
    ks = [k for k, _codes in probe]
    lo = (min(ks) - samples[-1][1]) // 256 - 1
    hi = (max(ks) - samples[0][1]) // 256 + 2
    best = None
    for wraps in range(lo, hi):
        offset = 256 * wraps
        hits = 0
        for k, codes in probe:
            t = by_index.get(k - offset)
            if t is None:
                continue
            j = bisect.bisect_right(frame_times, t)
            hits += any(cmd_frames[m][1] == codes for m in range(j, min(j + 3, len(cmd_frames))))
        if hits and (best is None or hits > best[0]):
            best = (hits, offset)
    return None if best is None else best[1]


def answer_latencies(frames, commands, armed_from: int | None = None) -> dict:
    """Match every sample to the command frame answering it; the latencies and the misses."""
    samples = tapped_samples(frames)
    cmd_frames = tapped_commands(frames)
    offset = index_offset(samples, commands, cmd_frames)
    if offset is None:
        return {"error": "no sample or no command recorded"}
    expected = {k: driver_codes(fx, fy) for k, fx, fy, _wall in commands}
    frame_times = [t for t, _c, _live in cmd_frames]
    first = next((i for i, (_t, _c, live) in enumerate(cmd_frames) if live), None)
    if first is None:
        return {"error": "the driver never enabled the output"}
    # The armed stretch: from the first live frame to the last one before the output was disabled again.
    end = next((i for i in range(first, len(cmd_frames)) if not cmd_frames[i][2]), len(cmd_frames))
    first_live, last_live = cmd_frames[first][0], cmd_frames[end - 1][0]
    latencies, unobserved, missing, after_next, late, equal_codes = [], 0, 0, 0, 0, 0
    j = 0
    previous = None
    for i, (t, index) in enumerate(samples):
        k = index + offset
        if t < first_live or t > last_live or (armed_from is not None and k < armed_from):
            continue
        if i + 1 >= len(samples):
            break
        codes = expected.get(k)
        if codes is None:
            unobserved += 1
            previous = None
            continue
        if codes == previous:
            equal_codes += 1
        previous = codes
        j = max(j, bisect.bisect_right(frame_times, t))
        found = None
        for m in range(j, len(cmd_frames)):
            ft, fcodes, live = cmd_frames[m]
            if ft - t > 0.1:
                break
            if live and fcodes == codes:
                found = m
                break
        if found is None:
            missing += 1
            continue
        j = found + 1
        latency = cmd_frames[found][0] - t
        latencies.append(latency)
        if latency > LATE_S:
            late += 1
        if cmd_frames[found][0] > samples[i + 1][0]:
            after_next += 1
    answered = len(latencies)
    considered = answered + missing
    return {
        "armed_s": round(last_live - first_live, 3), "output_disabled_during_run": end < len(cmd_frames),
        "max_abs_angle_while_armed_deg": max_angle_deg(frames, first_live, last_live),
        "samples_considered": considered, "answered": answered, "no_answer_frame": missing,
        "answers_not_recorded_by_the_bench": unobserved, "same_codes_as_previous_answer": equal_codes,
        "latency_us": percentiles(latencies), "late_cycles_over_1ms": late,
        "deadline_misses": after_next + missing,
        "deadline_miss_percent": round(100.0 * (after_next + missing) / considered, 4) if considered else None,
        "offset_driver_minus_rig": offset,
    }


def max_angle_deg(frames, start: float, end: float) -> float | None:
    """The largest |theta|, |phi| of the samples whose first half the hub saw between start and end."""
    per_count = 360.0 / PARAMS.hardware.angle_counts_per_rev
    angles = [max(abs(s.sample.theta), abs(s.sample.phi)) * per_count
              for s in sample_frames(frames) if start <= s.hub_time_s <= end]
    return max(angles) if angles else None


def sample_gaps(frames) -> dict:
    """Gaps between consecutive samples as the hub saw them: what the driver's sample timeout sees."""
    times = [t for t, _index in tapped_samples(frames)]
    gaps = [b - a for a, b in zip(times, times[1:])]
    if not gaps:
        return {}
    return {"max_ms": round(max(gaps) * 1e3, 2), "over_10ms": sum(g > 0.010 for g in gaps),
            "over_20ms_default_sample_timeout": sum(g > 0.020 for g in gaps), "over_50ms": sum(g > 0.050 for g in gaps)}


def diag_number(values: dict, key: str, default=None):
    try:
        return float(values[key])
    except (KeyError, ValueError):
        return default


# ---------------------------------------------------------------- the run

def start_armed(start, record_commands: bool = True, attempts: int = 5, arm_within_s: float = 5.0,
                max_angle_deg: float = 2.0, progress=print, record_rig_dac: bool = False
                ) -> tuple[Stack, BenchNode, list[str]]:
    """A started stack whose driver armed with the pendulum still within `max_angle_deg` of upright.

    A start that fails is retried, and the notes say why: on this code base the driver sometimes never
    decodes a sample (it pairs the halves of two different samples for ever: rejected.inconsistent_sample),
    and a controller that answers late lets the pendulum fall before the driver arms."""
    notes = []
    for attempt in range(1, attempts + 1):
        bench = BenchNode(record_commands=record_commands, record_rig_dac=record_rig_dac)
        stack = start(bench)
        try:
            deadline = time.monotonic() + arm_within_s
            while bench.first_armed_counter is None and time.monotonic() < deadline:
                stack.check_alive()
                time.sleep(0.02)
            time.sleep(0.3)
        except BaseException:
            stop_suite(stack)
            raise
        driver = bench.diag(DRIVER_STATUS)
        if bench.first_armed_counter is None:
            rejected = {k: v for k, v in driver.items() if k.startswith("rejected.")}
            notes.append(f"start {attempt}: the driver did not arm within {arm_within_s:g} s (driver samples "
                         f"{driver.get('samples')}, state {driver.get('state')}, {rejected or 'no rejected frames'})")
        elif math.degrees(bench.max_angle_rad) > max_angle_deg:
            notes.append(f"start {attempt}: the driver armed with the pendulum {math.degrees(bench.max_angle_rad):.1f}"
                         f" deg off upright (it had fallen: the controller answered late)")
        else:
            return stack, bench, notes
        progress("loop latency: " + notes[-1] + "; starting again")
        stop_suite(stack)
    raise RuntimeError("; ".join(notes))


def run(seconds: float, out: Path | None, theta0_deg: float = 0.5, phi0_deg: float = -0.3,
        memory: bool = True, progress=print, controller_priority: int = CONTROLLER_PRIORITY, strategy: str = STRATEGY,
        sample_timeout_s: float = SAMPLE_TIMEOUT_S, dump: Path | None = None, composed: bool = False) -> dict:
    """`seconds` of real-time balancing, separate processes or (`composed`) the one composed process.

    Separate: the latency from the CAN traffic at the hub (module docstring). Composed (no hub: the
    virtual bus is inside the process): the driver's own figure, sample in -> its answer's frame out
    (`answer_latency_total_*`, since the driver's start), and its late answers (written after the next
    sample: the card applies them a sample late), which the separate run reports too, for comparison."""
    initial = [0.0, 0.0, math.radians(theta0_deg), math.radians(phi0_deg), 0.0, 0.0, 0.0, 0.0]
    driver_params = {"auto_arm": True, "autostart": False, "safety.sample_timeout_s": sample_timeout_s}
    label = "loop_latency_composed" if composed else "loop_latency"

    def start(bench: BenchNode) -> Stack:
        return (start_composed if composed else start_suite)(
            bench, rig={"initial_state": initial}, driver=driver_params, controller={"strategy": strategy},
            log_dir=RESULTS / "logs" / label, controller_priority=controller_priority)

    tap = None
    watch = None
    load_before = load_average()
    stack, bench, notes = start_armed(start, progress=progress)
    ended_early = ""
    try:
        if not composed:             # the composed process has no hub to tap; the angles come from the states
            tap = CanTap(stack.channel, priority=0)
            bench.stop_states()
        watch = MemoryWatch(stack.pids()) if memory else None
        before = {name: bench.fresh_diag(name) for name in (DRIVER_STATUS, RIG_STATUS)}
        progress(f"loop latency: armed; running {seconds:g} s in real time (load average {load_before})")
        started = time.monotonic()
        cpu_before = cpu_jiffies()
        next_report = started + 15
        controller_running = bench.fresh_diag(CONTROLLER_STATUS)
        while time.monotonic() - started < seconds:
            stack.check_alive()
            if watch is not None:
                watch.sample()
            now = time.monotonic()
            driver_now = bench.diag(DRIVER_STATUS)
            if driver_now and driver_now.get("state") != "armed":
                ended_early = f"the driver left ARMED after about {now - started:.1f} s: {driver_now.get('reason')}"
                progress(f"loop latency: {ended_early}")
                break
            if now >= next_report:
                next_report += 15
                progress(f"loop latency: {now - started:5.0f} / {seconds:g} s")
            time.sleep(0.2)
        cpu = cpu_share(cpu_before, cpu_jiffies())
        time.sleep(1.2)                  # one more diagnostics period covers the end
        after = {name: bench.fresh_diag(name) for name in (DRIVER_STATUS, RIG_STATUS, CONTROLLER_STATUS)}
        memory_mb = watch.peaks() if watch is not None else {}
        if tap is not None:
            tap.close()
        with bench.lock:
            commands = list(bench.commands)
            start_angle = bench.max_angle_rad
    finally:
        if tap is not None:
            tap.close()
        stop_suite(stack)
    result = {"benchmark": label, "configuration": "composed" if composed else "separate",
              "date": time.strftime("%Y-%m-%d %H:%M"), "seconds": seconds, "ended_early": ended_early,
              "start_notes": notes,
              "load_average_1min": [load_before, load_average()], "fifo_priorities": FIFO,
              "controller_priority": controller_priority if FIFO else 0, "strategy": strategy,
              "driver_overrides": driver_params, "initial_angles_deg": [theta0_deg, phi0_deg],
              "machine_cpu_during_run": cpu}
    if dump is not None and tap is not None:
        import pickle
        dump.write_bytes(pickle.dumps({"frames": tap.frames, "commands": commands}))
    if tap is not None:
        result.update(answer_latencies(tap.frames, commands, armed_from=None))
        result["sample_gaps_at_the_hub"] = sample_gaps(tap.frames)
    else:
        result["max_abs_angle_while_armed_deg"] = round(math.degrees(start_angle), 3)
    driver, rig, controller = after[DRIVER_STATUS], after[RIG_STATUS], after[CONTROLLER_STATUS]
    safety_keys = ("watchdog_trips", "sample_timeouts", "heartbeat_losses", "card_faults", "can_errors", "fall_trips",
                   "limit_trips", "over_stop_trips", "bad_samples")
    result["driver"] = {
        "state_at_end": driver.get("state"), "reason": driver.get("reason"),
        "late_cycles": _delta(driver, before[DRIVER_STATUS], "late_cycles"),
        "lost_samples": _delta(driver, before[DRIVER_STATUS], "lost_samples"),
        "samples": _delta(driver, before[DRIVER_STATUS], "samples"),
        "command_gap_max_ms": diag_number(driver, "command_gap_max_ms"),
        "command_gaps_over_10ms": diag_number(driver, "command_gaps_over_10ms"),
        "answer_latency_last_period_us": {k: diag_number(driver, f"answer_latency_{k}_us") for k in
                                          ("p50", "p99", "max")},
        "answer_latency_since_start_us": {k: diag_number(driver, f"answer_latency_total_{k}_us")
                                          for k in ("p50", "p99", "p999", "max")},
        "answers_timed": diag_number(driver, "answers_timed"), "late_answers": diag_number(driver, "late_answers"),
        **{k: diag_number(driver, k) for k in safety_keys},
    }
    result["rig"] = {
        "late_ticks_over_0.5ms": _delta(rig, before[RIG_STATUS], "late_ticks"),
        "ticks": _delta(rig, before[RIG_STATUS], "ticks"),
        "overruns": _delta(rig, before[RIG_STATUS], "overruns"),
        "card_watchdog_trips": diag_number(rig, "card_watchdog_trips"),
        "tick_lateness_us": {k: diag_number(rig, f"tick_lateness_{k}_us") for k in ("p50", "p99", "p999", "max")},
        "command_after_tick_us": {k: diag_number(rig, f"command_after_tick_{k}_us")
                                  for k in ("p50", "p99", "p999", "max")},
        "note": "rig histograms cover the whole run (from the rig's start), 10 us bins",
    }
    result["controller"] = {k: diag_number(controller, k) for k in
                            ("compute_time_p50_us", "compute_time_p99_us", "compute_time_max_us",
                             "callback_time_p50_us", "callback_time_p99_us", "callback_time_max_us", "sample_gaps")}
    result["controller"]["laws_while_armed"] = [controller_running.get("law_x"), controller_running.get("law_y")]
    result["balance"] = {"max_abs_angle_deg": result.get("max_abs_angle_while_armed_deg"),
                         "max_abs_angle_at_arming_deg": round(math.degrees(start_angle), 3)}
    result["memory_peak_rss_mb"] = memory_mb
    return write_result(result, out)


def soak(seconds: float, out: Path | None, progress=print, controller_priority: int = CONTROLLER_PRIORITY) -> dict:
    """The default watchdog over `seconds` of real time: false trips, re-arming after each.

    The pendulum rests on its 18 deg stop and the controller (strategy hinf_only: no swing-up, so law
    FAULT beyond 12.5 deg, zero force) answers every state: the command stream the watchdog guards is
    the real controller's, at 500 Hz, and nothing moves, so the driver can be re-armed after a trip and
    the run goes on. All safety parameters are the defaults.

    Latency (every answer is 0 N here, so the frames cannot tell an answer from a keep-alive): the
    driver's own since-start figure, sample in -> the frame of the controller's answer to it out, late
    answers included (`answer_latency_total_*`, `late_answers`: written after the next sample came),
    and the rig's `command_after_tick` (its tick -> the next command frame at the card, both hub legs;
    a frame later than a tick counts from the next one). The load averages are os.getloadavg() (as
    `uptime` shows them) before and after."""
    def start(bench: BenchNode) -> Stack:
        return start_suite(bench, driver={"auto_arm": True, "autostart": False},
                           controller={"strategy": "hinf_only"}, log_dir=RESULTS / "logs" / "soak",
                           controller_priority=controller_priority)

    load_before = [round(v, 2) for v in os.getloadavg()]
    stack, bench, notes = start_armed(start, record_commands=False, max_angle_deg=90.0, progress=progress)
    trips: list[dict] = []
    try:
        bench.stop_states()
        before = {name: bench.fresh_diag(name) for name in (DRIVER_STATUS, RIG_STATUS)}
        progress(f"soak: armed; {seconds:g} s in real time, defaults (load average {load_before})")
        started = time.monotonic()
        cpu_before = cpu_jiffies()
        next_report = started + 60
        while time.monotonic() - started < seconds:
            stack.check_alive()
            time.sleep(0.25)
            driver = bench.diag(DRIVER_STATUS)
            if driver and driver.get("state") != "armed":
                trips.append({"after_s": round(time.monotonic() - started, 1), "reason": driver.get("reason")})
                progress(f"soak: trip at {trips[-1]['after_s']} s: {trips[-1]['reason']}; re-arming")
                time.sleep(0.2)
                trips[-1]["rearmed"] = bench.arm_driver()
                bench.fresh_diag(DRIVER_STATUS)
            if time.monotonic() >= next_report:
                next_report += 60
                progress(f"soak: {time.monotonic() - started:5.0f} / {seconds:g} s, {len(trips)} trips")
        cpu = cpu_share(cpu_before, cpu_jiffies())
        time.sleep(1.2)
        after = {name: bench.fresh_diag(name) for name in (DRIVER_STATUS, RIG_STATUS)}
    finally:
        stop_suite(stack)
    driver, rig = after[DRIVER_STATUS], after[RIG_STATUS]
    counters = ("watchdog_trips", "sample_timeouts", "heartbeat_losses", "card_faults", "can_errors", "fall_trips",
                "limit_trips", "over_stop_trips")
    gaps = ("command_gaps_over_10ms", "command_gaps_over_20ms", "command_gaps_over_50ms", "command_gaps_over_100ms")
    result = {"benchmark": "soak", "date": time.strftime("%Y-%m-%d %H:%M"), "seconds": seconds,
              "start_notes": notes, "load_average_1_5_15min": {"before": load_before,
                                                               "after": [round(v, 2) for v in os.getloadavg()]},
              "machine_cpu_during_run": cpu, "fifo_priorities": FIFO,
              "controller_priority": controller_priority if FIFO else 0, "strategy": "hinf_only (on the stop)",
              "trips": trips,
              "driver": {**{k: _delta(driver, before[DRIVER_STATUS], k) for k in (*counters, "samples", "late_cycles")},
                         **{k: diag_number(driver, k) for k in (*gaps, "command_gap_max_ms")},
                         "answer_latency_us": {k: diag_number(driver, f"answer_latency_total_{k}_us")
                                               for k in ("p50", "p99", "p999", "max")},
                         "answers_timed": diag_number(driver, "answers_timed"),
                         "late_answers": diag_number(driver, "late_answers"),
                         "state_at_end": driver.get("state")},
              "rig": {"late_ticks_over_0.5ms": _delta(rig, before[RIG_STATUS], "late_ticks"),
                      "ticks": _delta(rig, before[RIG_STATUS], "ticks"),
                      "tick_lateness_us": {k: diag_number(rig, f"tick_lateness_{k}_us") for k in
                                           ("p50", "p99", "p999", "max")},
                      "card_watchdog_trips": _delta(rig, before[RIG_STATUS], "card_watchdog_trips"),
                      "command_after_tick_us": {k: diag_number(rig, f"command_after_tick_{k}_us")
                                                for k in ("p50", "p99", "p999", "max")}}}
    return write_result(result, out)


def _delta(after: dict, before: dict, key: str):
    a, b = diag_number(after, key), diag_number(before, key, 0.0)
    return None if a is None else a - (b or 0.0)


def cpu_jiffies() -> tuple[int, int, int] | None:
    """(idle, steal, total) CPU time of the machine so far, from /proc/stat (steal: a VM's vCPUs waiting
    for the host)."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().splitlines()[0].split()[1:9]]
    except (OSError, IndexError, ValueError):
        return None
    return fields[3] + fields[4], fields[7], sum(fields)


def cpu_share(before, after) -> dict:
    if before is None or after is None or after[2] <= before[2]:
        return {}
    total = after[2] - before[2]
    return {"busy_percent": round(100.0 * (1 - (after[0] - before[0]) / total), 1),
            "steal_percent": round(100.0 * (after[1] - before[1]) / total, 2)}


def describe(result: dict) -> str:
    lat = result.get("latency_us", {})
    return (f"sample -> answer frame at the hub ({result.get('answered')} samples): p50 {lat.get('p50')} us, "
            f"p99 {lat.get('p99')} us, max {lat.get('max')} us; late (> 1 ms) {result.get('late_cycles_over_1ms')}, "
            f"deadline misses {result.get('deadline_misses')} ({result.get('deadline_miss_percent')} %); "
            f"watchdog trips {result['driver'].get('watchdog_trips')}, driver {result['driver'].get('state_at_end')}, "
            f"max |angle| {result['balance']['max_abs_angle_deg']} deg")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--out", type=Path, default=RESULTS / "loop_latency.json")
    parser.add_argument("--controller-priority", type=int, default=25,
                        help="the controller's realtime_priority (0: normal scheduling)")
    parser.add_argument("--composed", action="store_true", help="the composed process (ipcs_bringup composed)")
    parser.add_argument("--dump", type=Path, help="also write the raw frames and commands (pickle) here")
    parser.add_argument("--soak", action="store_true", help="the soak instead (default watchdog, --seconds of real "
                        "time, results/bench/soak.json)")
    args = parser.parse_args(argv)
    if args.soak:
        out = args.out if args.out != RESULTS / "loop_latency.json" else RESULTS / "soak.json"
        print(json.dumps(soak(args.seconds, out, controller_priority=args.controller_priority), indent=2))
        return 0
    result = run(args.seconds, args.out, controller_priority=args.controller_priority, dump=args.dump,
                 composed=args.composed)
    print(describe(result))
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
