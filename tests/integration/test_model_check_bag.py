"""A bag written by the suite's recorder gives the model check the same result as the CSV of the same run.

A lockstep simulation of the rig (LQR balancer, a 50 mV DAC offset hidden on Y) is written as CSV; another
process publishes it over DDS as the suite's topics (`/ipcs/state` PendulumState and `/ipcs/dac`
ActuatorCommand, sample counters and header stamps of the run, reliable QoS, 10 times real time);
`ros2 run ipcs_tools record` records both into an mcap bag; `model_check` checks the bag and the CSV.
"""

import json
import signal
import sys
from dataclasses import replace

import numpy as np
import pytest
from harness import wait_for_line

from ipcs_identification.model_check import data, simulated_recordings
from ipcs_identification.model_check.cli import main as model_check
from ipcs_model.params import load_rig_params

pytestmark = pytest.mark.integration

SECONDS = 16.0
# Publishes every row of a CSV recording as the suite's state and DAC messages, once both topics have a
# subscriber; prints "done N acked" once the recorder has acknowledged every message.
PUBLISHER = """
import sys, time
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from builtin_interfaces.msg import Time
from std_msgs.msg import Header
from ipcs_msgs.msg import ActuatorCommand, PendulumState
from ipcs_identification.model_check.data import read_csv
rec = read_csv(sys.argv[1])
rate = float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("recording_player")
# every row kept until acknowledged: a reliable writer of depth 1000 overwrote 21 unacknowledged states when
# the recorder stalled with one core busy (keeping up is bench/recorder_keeps_up.py's, not this test's)
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=rec.n, reliability=ReliabilityPolicy.RELIABLE)
states = node.create_publisher(PendulumState, "/ipcs/state", qos)
dac = node.create_publisher(ActuatorCommand, "/ipcs/dac", qos)
while states.get_subscription_count() == 0 or dac.get_subscription_count() == 0:
    time.sleep(0.01)
time.sleep(0.5)
start = time.monotonic()
for k in range(rec.n):
    ns = int(round(rec.t[k] * 1e9)) + 10 ** 9
    header = Header(stamp=Time(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9))
    states.publish(PendulumState(header=header, sample_counter=k, x=float(rec.x[k]), y=float(rec.y[k]),
                                 theta=float(rec.theta[k]), phi=float(rec.phi[k]), driver_state=2))
    dac.publish(ActuatorCommand(header=header, sequence=k, state_sample_counter=k,
                                volts_x=float(rec.u_x[k]), volts_y=float(rec.u_y[k])))
    delay = start + (k + 1) / rate - time.monotonic()
    if delay > 0:
        time.sleep(delay)
# Reliable: once the recorder has acknowledged every sample it holds them all (it takes what had arrived
# before it closes at SIGINT).
from rclpy.duration import Duration
acked = all(p.wait_for_all_acked(Duration(seconds=30)) for p in (states, dac))
print(f"done {rec.n} {'acked' if acked else 'not acked'}", flush=True)
time.sleep(10.0)   # stay matched until the test stops the recorder
"""


def simulated_csv(path):
    nominal = load_rig_params()
    truth = nominal.with_changes(imperfections=replace(
        nominal.imperfections, y=replace(nominal.imperfections.y, dac_offset_v=0.05)))
    data.write_csv(simulated_recordings.balancing_recording(truth, nominal, SECONDS, 7), path)


def test_a_recorder_bag_checks_the_same_as_the_csv_of_the_run(processes, tmp_path):
    csv = tmp_path / "run.csv"
    simulated_csv(csv)
    bag = tmp_path / "bag"
    recorder = processes.start("recorder", ["ros2", "run", "ipcs_tools", "record", "-o", str(bag),
                                            "/ipcs/state", "/ipcs/dac"])
    player = processes.start("player", [sys.executable, "-u", "-c", PUBLISHER, str(csv), "5000"], pipe=True)
    assert wait_for_line(player.process, "done", 120).split()[-1] == "acked"
    recorder.process.send_signal(signal.SIGINT)
    assert recorder.process.wait(20) == 0, processes.log_tail(recorder, 5)

    from_csv, from_bag = data.read_csv(csv), data.load_recording(bag)
    assert from_bag.n == from_csv.n, "every sample recorded"
    for column in ("x", "y", "theta", "phi", "u_x", "u_y"):
        assert np.array_equal(getattr(from_bag, column), getattr(from_csv, column)), column
    # The bag's clock is the header stamps (the run's time plus 1 s): the same steps to the nanosecond.
    assert np.allclose(np.diff(from_bag.t), np.diff(from_csv.t), rtol=0, atol=2e-9)
    reports = {}
    for name, source in (("csv", csv), ("bag", bag)):
        out = tmp_path / f"report_{name}"
        assert model_check([str(source), "--out", str(out), "--quiet"]) == 0
        reports[name] = json.loads((out / "report.json").read_text())
    a, b = reports["csv"], reports["bag"]
    assert (a["cause"], a["axis"]) == (b["cause"], b["axis"]) == ("dac_offset", "y"), (a["cause"], b["cause"])
    # The same data on another time origin: the block boundaries (t - t0) // length may put a sample
    # one block over (float rounding), which moves the fit by a few 1e-5 (measured 2e-5 relative).
    assert b["parameters"]["offset_v"] == pytest.approx(a["parameters"]["offset_v"], rel=1e-3)
    assert b["gain"]["reduction"] == pytest.approx(a["gain"]["reduction"], rel=1e-3)
    assert [c["cause"] for c in b["causes"]] == [c["cause"] for c in a["causes"]]
