"""`make bench`: every benchmark of the suite, on this machine; results/bench/*.json and summary.md.

    python bench/run_all.py [--quick] [--soak] [--skip NAME ...]

Benchmarks, not tests: nothing here fails on a missed target; the summary says which were met.
  control_step    one HybridController.step, pure Python (bench/control_step.py)      p99 <= 50 us
  rig_alone       the simulated card + plant without ROS or a bus (and bench/sim_speed.py)  >= 50x real time
  executors       single vs events (vs multi-threaded) for a 500 Hz subscription + timer
  loop_latency    sample -> DAC through driver, DDS, controller, driver, CAN; 60 s real time,
                  and peak RSS per process (bench/loop_latency.py, bench/node_memory.py)
                  p99 <= 1 ms, deadline misses <= 0.1 %
  lockstep_speed  the full stack in lockstep (bench/lockstep_speed.py)                >= 2x real time
  model_check     60 s of data, and 10 min with --full (bench/model_check_speed.py)   <= 20 s for 60 s
  realtime_experiment  `experiments realtime`: the recorded full stack in real time (separate processes,
                  CAN hub), its checks and every sample recorded (was a test; real time is a figure here)
  catch_realtime  the MPC catch (catch.law mpc) against the wall clock, a battery x2.2 on X, 3 runs
                  (bench/catch_realtime.py; in lockstep tests/integration/test_catch_on_stack.py)
  safety_latency  e-stop, killed controller, killed CAN hub -> 0 V at the card, 3 runs each
                  (bench/safety_latency.py; the tests check the reactions in samples)  2 T + 5 ms; watchdog + 2 T + 5 ms
--soak adds the 10-minute real-time run of the default watchdog (false trips; about 11 minutes,
results/bench/soak.json); --full adds the model check of 10 min of data (about 2.5 min).
The summary always shows the latest of both on file, with their dates.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH))

import loop_latency  # noqa: E402
from bench_stack import FIFO, RESULTS, load_average  # noqa: E402

PYTHON = sys.executable
PROTOCOL_LIMIT = 32767
_ROW = re.compile(r"^\s*(\S[\w ]*?)\s+n=\s*(\d+)\s+p50=\s*([\d.]+)\s+p99=\s*([\d.]+)\s+max=\s*([\d.]+) us")


def _run(command: list[str], timeout: float) -> str:
    result = subprocess.run(command, capture_output=True, text=True, timeout=timeout, cwd=BENCH.parent)
    if result.returncode not in (0, 1):
        raise RuntimeError(f"{' '.join(command[1:3])} exited with {result.returncode}:\n{result.stderr[-2000:]}")
    return result.stdout


def control_step(quick: bool) -> dict:
    out = _run([PYTHON, str(BENCH / "control_step.py"), "--seconds", "10", "--repeat", "2" if quick else "3"], 300)
    rows = {}
    for line in out.splitlines():
        match = _ROW.match(line)
        if match:
            name, n, p50, p99, worst = match.groups()
            rows[name.strip()] = {"n": int(n), "p50_us": float(p50), "p99_us": float(p99), "max_us": float(worst)}
    design = re.search(r"H-inf design at start-up: ([\d.]+) ms", out)
    return {"benchmark": "control_step", "strategy": "hybrid", "steps": rows,
            "hinf_design_ms": float(design.group(1)) if design else None, "output": out}


def rig_alone(seconds: float = 10.0) -> dict:
    """The rig node's per-sample work without ROS or a bus: card checks and sample frames, one command
    frame decoded, one plant step. Codes recorded from an LQR balancing run, then replayed (best of 3)."""
    sys.path.insert(0, str(BENCH.parent / "ros2_ws" / "src" / "ipcs_sim"))
    import sim_speed

    from ipcs_card.protocol import NmtCommand, PcEncoder
    from ipcs_model.actuator import force_to_code
    from ipcs_model.params import load_rig_params
    from ipcs_sim.card_emulator import CardEmulator
    from ipcs_sim.plant import RigPlant

    params = load_rig_params()
    n = int(round(seconds * params.hardware.sample_rate_hz))
    tilted = [0.01, -0.02, 0.03, -0.02, 0.0, 0.0, 0.0, 0.0]
    lqr = sim_speed.ReferenceLqr(params)
    plant = RigPlant(params)
    plant.reset(tilted)
    codes = []
    for _ in range(n):
        f = lqr.step(0.0, plant.state, (0.0, 0.0))
        limit = PROTOCOL_LIMIT     # force_to_code saturates at -32768, which the card refuses
        codes.append(tuple(max(-limit, min(limit, force_to_code(params, a, v))) for a, v in zip("xy", f)))
        plant.step(codes[-1])
    best = math.inf
    for _ in range(3):
        plant = RigPlant(params)
        plant.reset(tilted)
        card = CardEmulator(plant)
        pc = PcEncoder(card.config)
        card.receive(pc.nmt_frame(NmtCommand.ENABLE))
        frames = [pc.command_frame(cx, cy) for cx, cy in codes]
        t0 = time.perf_counter()
        for frame in frames:
            card.begin_sample()
            card.receive(frame)
            card.finish_sample()
        best = min(best, time.perf_counter() - t0)
    out = _run([PYTHON, str(BENCH / "sim_speed.py"), "--seconds", "5"], 300)
    plant_alone = {m.group(1): float(m.group(2)) for m in re.finditer(r"plant alone, (.+?): ([\d.]+)x real time", out)}
    simulate = re.search(r"simulate\(\) .*?: ([\d.]+)x real time", out)
    return {"benchmark": "rig_alone", "seconds": seconds, "card_and_plant_x_real_time": round(seconds / best, 1),
            "per_sample_us": round(1e6 * best / n, 1), "plant_alone_x_real_time": plant_alone,
            "simulate_x_real_time": float(simulate.group(1)) if simulate else None}


def model_check(full: bool) -> dict:
    """60 s of data always; 10 min with --full (simulating the 10 min recording alone takes over a minute).
    Without --full the 10-minute figure on file, if any, is kept (with its date)."""
    script = BENCH / "model_check_speed.py"
    if not script.exists():
        return {"benchmark": "model_check", "missing": "bench/model_check_speed.py is not there"}
    durations = ["60", "600"] if full else ["60"]
    out = _run([PYTHON, str(script), "--durations", *durations], 900)
    previous = RESULTS / "model_check.json"
    kept = {}
    if not full and previous.exists():
        try:
            old = json.loads(previous.read_text())
            kept = {k: {**v, "date": v.get("date", old.get("date"))} for k, v in old.get("runs", {}).items()
                    if k != "60"}
        except (ValueError, AttributeError):
            kept = {}
    rows = dict(kept)
    for m in re.finditer(r"^\s*([\d.]+) s of data \((\d+) samples\): model check\s+([\d.]+) s.*?\[simulating it "
                         r"took ([\d.]+) s\]", out, re.M):
        rows[m.group(1)] = {"samples": int(m.group(2)), "model_check_s": float(m.group(3)),
                            "simulation_s": float(m.group(4)), "date": time.strftime("%Y-%m-%d %H:%M")}
    return {"benchmark": "model_check", "runs": rows, "output": out}


def realtime_experiment(seconds: float) -> dict:
    """`ros2 run ipcs_experiments experiments realtime`, in this process: the recorded real-time run."""
    import tempfile

    from ipcs_experiments import registry

    with tempfile.TemporaryDirectory(prefix="ipcs-bench-realtime-") as out:
        result = registry.get("realtime")(Path(out), duration_s=seconds)
        trace = result.traces["run"]
        stats = result.data["stats"]
        return {"benchmark": "realtime_experiment", "seconds": seconds, "samples_recorded": result.data["samples"],
                "recorded_percent": round(100.0 * trace.completeness(), 3),
                "fault_time_s": result.data["fault_time_s"],
                "latency_us": {"p50": stats.latency_p50_us, "p99": stats.latency_p99_us,
                               "max": stats.latency_max_us},
                "checks": [{"check": c.description, "passed": c.passed, "detail": c.detail} for c in result.checks],
                "passed": result.passed}


# ---------------------------------------------------------------- the summary

def _fmt(value, unit: str = "", digits: int = 1) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.{digits}f}{unit}"
    return f"{value}{unit}"


def _verdict(ok) -> str:
    return "n/a" if ok is None else ("met" if ok else "**missed**")


def summary_markdown(results: dict, started: float) -> str:
    rows = []

    def row(figure, measured, target, ok):
        rows.append(f"| {figure} | {measured} | {target} | {_verdict(ok)} |")

    step = results.get("control_step", {}).get("steps", {}).get("all steps")
    if step:
        row("control step (hybrid, pure Python) p50 / p99 / max", f"{step['p50_us']} / {step['p99_us']} / "
            f"{step['max_us']} us", "p99 <= 50 us", step["p99_us"] <= 50.0)
    host = results.get("control_step", {}).get("steps", {}).get("host reference")
    if host:
        row("host reference: a fixed pure-Python loop of the step's median, p50 / p99 (the machine's own spread)",
            f"{host['p50_us']} / {host['p99_us']} us", "-", None)
    loop = results.get("loop_latency", {})
    lat = loop.get("latency_us", {})
    if lat.get("n"):
        row(f"sample -> DAC frame at the hub, {loop['seconds']:g} s real time, p50 / p99 / max",
            f"{lat['p50']} / {lat['p99']} / {lat['max']} us ({lat['n']} samples)", "p99 <= 1 ms",
            lat["p99"] <= 1000.0)
        row("late cycles (answer > 1 ms)", f"{loop['late_cycles_over_1ms']}", "-", None)
        row("deadline misses (answer after the next sample, or none)",
            f"{loop['deadline_misses']} ({loop['deadline_miss_percent']} %)", "<= 0.1 %",
            loop["deadline_miss_percent"] <= 0.1)
        rig = loop.get("rig", {})
        at_card = rig.get("command_after_tick_us", {})
        row("rig: command frame after its tick (both hub hops) p50 / p99 / max",
            f"{at_card.get('p50')} / {at_card.get('p99')} / {at_card.get('max')} us", "-", None)
        row("rig: late ticks (> 0.5 ms) / tick lateness p99",
            f"{rig.get('late_ticks_over_0.5ms')} / {rig.get('tick_lateness_us', {}).get('p99')} us", "-", None)
        driver = loop.get("driver", {})
        trips = {k: driver.get(k) for k in ("watchdog_trips", "sample_timeouts", "heartbeat_losses", "card_faults",
                                            "can_errors", "fall_trips", "limit_trips")}
        row("driver: late cycles (sample > 1.5 T after the previous)", f"{driver.get('late_cycles')}", "-", None)
        row(f"false trips in {loop['seconds']:g} s (driver state at the end: {driver.get('state_at_end')})",
            ", ".join(f"{k} {_fmt(v, digits=0)}" for k, v in trips.items()), "0",
            all((v or 0) == 0 for v in trips.values()))
        balance = loop.get("balance", {})
        row("largest angle while armed", f"{balance.get('max_abs_angle_deg')} deg", "-", None)
    elif loop:
        row("sample -> DAC latency", f"not measured: {loop.get('error', 'no data')}", "p99 <= 1 ms", None)
    soak = results.get("soak")
    if soak and soak.get("driver"):
        driver = soak["driver"]
        watchdog = driver.get("watchdog_trips") or 0
        row(f"default watchdog over {soak['seconds']:g} s real time ({soak['date']}): false trips",
            f"watchdog {_fmt(watchdog, digits=0)} (command gaps > 50 ms: "
            f"{_fmt(driver.get('command_gaps_over_50ms'), digits=0)}, longest {driver.get('command_gap_max_ms')} ms); "
            f"also sample timeouts {_fmt(driver.get('sample_timeouts'), digits=0)}, heartbeat losses "
            f"{_fmt(driver.get('heartbeat_losses'), digits=0)}", "0", watchdog == 0)
        latency = driver.get("answer_latency_us") or {}
        if latency:
            figures = " / ".join(f"{_fmt((latency.get(k) or 0) / 1e3, digits=2)}" for k in ("p50", "p99", "max"))
            row("the same run: sample -> its answer's frame at the driver, p50 / p99 / max", figures + " ms", "-", None)
    else:
        row("watchdog default over 10 min real time: false trips", "not run (python bench/run_all.py --soak)", "0",
            None)
    for name, value in results.items():
        if isinstance(value, dict) and value.get("error"):
            row(f"{name}", f"not measured: {value['error']}", "-", None)
    rig_alone_result = results.get("rig_alone", {})
    if rig_alone_result.get("card_and_plant_x_real_time"):
        row("rig simulator alone (card + plant, balancing)", f"{rig_alone_result['card_and_plant_x_real_time']}x "
            f"real time ({rig_alone_result['per_sample_us']} us per sample)", ">= 50x",
            rig_alone_result["card_and_plant_x_real_time"] >= 50)
        for case, factor in rig_alone_result.get("plant_alone_x_real_time", {}).items():
            row(f"plant alone, {case}", f"{factor}x real time", ">= 50x", factor >= 50)
    for name, label, target in (("lockstep_speed", "separate processes", 2.0),
                                ("lockstep_speed_composed", "composed process", 5.0)):
        lock = results.get(name, {})
        if lock.get("x_real_time"):
            row(f"full stack in lockstep, {label}", f"{lock['x_real_time']}x real time ({lock['round_trip_ms']} ms "
                f"per sample)", f">= {target:g}x", lock["x_real_time"] >= target)
    for name in ("loop_latency", "loop_latency_composed"):
        run = results.get(name, {})
        driver = run.get("driver", {})
        since_start = driver.get("answer_latency_since_start_us") or {}
        if since_start.get("p99") is not None and driver.get("answers_timed"):
            late = 100.0 * (driver.get("late_answers") or 0) / driver["answers_timed"]
            row(f"{run.get('configuration')}: sample in -> its answer's frame out, at the driver, since its start, "
                f"p50 / p99 / max; answers after the next sample",
                f"{since_start.get('p50')} / {since_start.get('p99')} / {since_start.get('max')} us; "
                f"{late:.3f} % of {_fmt(driver['answers_timed'], digits=0)}",
                *(("p99 <= 1 ms, <= 0.1 %", since_start["p99"] <= 1000.0 and late <= 0.1)
                  if name.endswith("composed") else ("-", None)))
    rte = results.get("realtime_experiment", {})
    if rte.get("checks"):
        failed = [c["check"] for c in rte["checks"] if not c["passed"]]
        row(f"`experiments realtime`, {rte['seconds']:g} s: samples recorded; its checks",
            f"{rte['recorded_percent']} %; " + ("all passed" if not failed else "failed: " + "; ".join(failed)),
            "100 %, all pass", rte["recorded_percent"] == 100.0 and not failed)
    catch = results.get("catch_realtime", {})
    if catch.get("mpc_runs"):
        worst = max((r["worst_callback_p99_us"] or 0.0) for r in catch["runs"] if r["catch_law"] == "mpc")
        travel = ", ".join(str(r.get("travel_before_fault_mm")) for r in catch["runs"] if r["catch_law"] == "mpc")
        row(f"MPC catch against the wall clock (catch.law mpc, {catch['block_samples']}-sample blocks, plans on a "
            "worker thread), battery x2.2 on X: recovered; plans late at a block's start / solved; cart travel "
            "before any fault; worst 1 s callback p99",
            f"{catch['recovered']}/{catch['mpc_runs']}; {catch['late_plans']} / {catch['plans']}; {travel} mm; "
            f"{worst:.0f} us", "recovered (as in lockstep)", catch["recovered"] == catch["mpc_runs"])
    labels = {"estop": "e-stop called", "controller_killed": "controller killed (the driver's watchdog)",
              "bus_lost": "CAN hub killed (the card's own watchdog)"}
    for reaction, entry in results.get("safety_latency", {}).get("reactions", {}).items():
        missing = f", {entry['missing']} not seen within 3 s" if entry.get("missing") else ""
        row(f"{labels.get(reaction, reaction)} -> 0 V at the card, {len(entry['runs'])} runs",
            f"{entry['latency_ms']} ms{missing}", f"<= {entry['target_ms']:g} ms", entry["met"])
    mc = results.get("model_check", {})
    if mc.get("missing"):
        row("model check", mc["missing"], "<= 20 s for 60 s", None)
    for seconds, entry in sorted(mc.get("runs", {}).items(), key=lambda kv: float(kv[0])):
        row(f"model check of {float(seconds):g} s of data ({entry.get('date', '')})", f"{entry['model_check_s']} s",
            "<= 20 s" if float(seconds) == 60 else "-", entry["model_check_s"] <= 20 if float(seconds) == 60 else None)
    memory = loop.get("memory_peak_rss_mb", {})
    if memory:
        row("peak RSS per process (VmHWM)", ", ".join(f"{k} {v['peak_rss_mb']} MB" for k, v in memory.items()),
            "-", None)
    executors = results.get("executors", {}).get("results", [])
    for entry in executors:
        rt = entry.get("round_trip_us", {})
        row(f"executor {entry['executor']}: 500 Hz ping-pong round trip p50 / p99, answered, timer, CPU",
            f"{rt.get('p50')} / {rt.get('p99')} us, {entry.get('answered_percent')} %, {entry.get('timer_rate_hz')} "
            f"Hz (of 10), {entry.get('child_cpu_percent')} %", "-", None)
    header = [
        "# Benchmarks (`make bench`)", "",
        f"Run {time.strftime('%Y-%m-%d %H:%M')} on {platform.node() or 'this machine'}: {os.cpu_count()} CPUs, "
        f"{platform.system()} {platform.release()}, Python {platform.python_version()}; load average at the "
        f"start {results.get('load_before')}, at the end {load_average()}; took {time.monotonic() - started:.0f} s. "
        f"SCHED_FIFO granted: {FIFO}.", "",
        "| figure | measured | target | |", "|---|---|---|---|", *rows, "",
        "Definitions: see docs/performance.md. Raw figures: results/bench/*.json.", ""]
    return "\n".join(header)


STEPS = ("control_step", "rig_alone", "executors", "loop_latency", "loop_latency_composed", "lockstep_speed",
         "lockstep_speed_composed", "model_check",
         "realtime_experiment", "catch_realtime", "safety_latency")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs (a smoke test of the benchmarks)")
    parser.add_argument("--soak", action="store_true", help="also the 10-minute real-time run (about 11 min)")
    parser.add_argument("--full", action="store_true", help="also the model check of 10 min of data (about 2.5 min)")
    parser.add_argument("--skip", nargs="*", default=[], choices=STEPS)
    args = parser.parse_args(argv)
    RESULTS.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    results: dict = {"load_before": load_average()}

    def step(name: str, function, *fargs, **kwargs) -> None:
        if name in args.skip:
            return
        print(f"[bench] {name} ...", flush=True)
        t0 = time.monotonic()
        try:
            value = function(*fargs, **kwargs)
        except Exception as exc:  # one broken benchmark must not hide the others
            value = {"benchmark": name, "error": f"{type(exc).__name__}: {exc}"}
            print(f"[bench] {name} failed: {value['error']}", flush=True)
        value["took_s"] = round(time.monotonic() - t0, 1)
        value.setdefault("date", time.strftime("%Y-%m-%d %H:%M"))
        results[name] = value
        (RESULTS / f"{name}.json").write_text(json.dumps(value, indent=2))

    step("control_step", control_step, args.quick)
    step("rig_alone", rig_alone, 5.0 if args.quick else 10.0)
    import executors
    step("executors", executors.run, 3.0 if args.quick else 6.0, ["single", "events", "multi"], None)
    step("loop_latency", loop_latency.run, 15.0 if args.quick else 60.0, None)
    step("loop_latency_composed", loop_latency.run, 15.0 if args.quick else 60.0, None, composed=True)
    if "loop_latency" in results and results["loop_latency"].get("memory_peak_rss_mb"):
        (RESULTS / "node_memory.json").write_text(json.dumps(
            {"benchmark": "node_memory", "date": results["loop_latency"]["date"],
             "during": "loop_latency", "processes": results["loop_latency"]["memory_peak_rss_mb"]}, indent=2))
    import lockstep_speed
    step("lockstep_speed", lockstep_speed.run, 10.0 if args.quick else 20.0, None)
    step("lockstep_speed_composed", lockstep_speed.run, 10.0 if args.quick else 20.0, None, composed=True)
    step("model_check", model_check, args.full)
    step("realtime_experiment", realtime_experiment, 15.0 if args.quick else 60.0)
    import catch_realtime
    step("catch_realtime", catch_realtime.run, 1 if args.quick else 3)
    import safety_latency
    step("safety_latency", safety_latency.run, 1 if args.quick else 3, None)
    if args.soak:
        step("soak", loop_latency.soak, 600.0, None)
    elif (RESULTS / "soak.json").exists():
        results["soak"] = json.loads((RESULTS / "soak.json").read_text())
    text = summary_markdown(results, started)
    (RESULTS / "summary.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
