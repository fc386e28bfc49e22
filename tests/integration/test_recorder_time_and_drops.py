"""The recorder's log times and dropped-sample counts, read back with an independent reader (mcap + mcap-ros2-support).

A publisher in another process sends /clock (k T, T = 2 ms) and then the state k on a reliable QoS, with
some sample counters left out on purpose: the recorder must report exactly those as dropped, and log
each message at its receive time: the ROS clock (/clock) with --use-sim-time, the system clock without.
"""

import re
import signal
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

pytestmark = pytest.mark.integration

PERIOD_NS = 2_000_000
COUNT = 400
LEFT_OUT = {37, 38, 39, 200, 333}   # 5 samples the "driver" never sent

PUBLISHER = """
import sys, time
import rclpy
from rclpy.duration import Duration
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from ipcs_msgs.msg import PendulumState
count, period_ns, left_out = int(sys.argv[1]), int(sys.argv[2]), {int(v) for v in sys.argv[3].split(",")}
rclpy.init()
node = rclpy.create_node("numbered_state_publisher")
reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
clock_pub = node.create_publisher(Clock, "/clock", reliable)
state_pub = node.create_publisher(PendulumState, "/ipcs/state", reliable)
# The recorder's own subscription, matched (a --use-sim-time recorder subscribes to /clock at start): a reader
# left in this domain by an earlier test is not the recorder.
while state_pub.get_subscription_count() == 0 or not any(
        info.node_name == "ipcs_recorder_take" for info in node.get_subscriptions_info_by_topic("/ipcs/state")):
    time.sleep(0.01)
time.sleep(0.5)
print(f"start {time.time_ns()}", flush=True)
for k in range(count):
    stamp = Clock()
    stamp.clock.sec, stamp.clock.nanosec = divmod(k * period_ns, 1_000_000_000)
    clock_pub.publish(stamp)
    time.sleep(0.004)
    if k not in left_out:
        state = PendulumState(sample_counter=k)
        state.header.stamp = stamp.clock
        state_pub.publish(state)
    time.sleep(0.002)
end_ns = time.time_ns()
# Reliable: once the recorder's reader has acknowledged every sample, the recorder holds them all (it takes
# what has arrived before it closes at SIGINT).
acked = all(p.wait_for_all_acked(Duration(seconds=30)) for p in (clock_pub, state_pub))
print(f"end {end_ns} {'acked' if acked else 'not acked'}", flush=True)
# Stay matched until the test stops the recorder; end at the group's SIGINT (rclpy's handler shuts the
# context down and raises nothing: a plain sleep here held every teardown for the 5 s SIGINT wait + SIGTERM).
deadline = time.monotonic() + 30.0
while rclpy.ok() and time.monotonic() < deadline:
    time.sleep(0.05)
"""


def read_mcap(bag: Path):
    (path,) = bag.glob("*.mcap")
    out = {}
    with path.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


def record(processes, tmp_path, *flags):
    bag = tmp_path / ("bag" + "".join(flags).replace("-", "_"))
    recorder = processes.start("recorder", ["ros2", "run", "ipcs_tools", "record", "-o", str(bag), *flags,
                                            "/ipcs/state"])
    publisher = processes.start("publisher", [sys.executable, "-u", "-c", PUBLISHER, str(COUNT), str(PERIOD_NS),
                                              ",".join(map(str, sorted(LEFT_OUT)))], pipe=True)
    lines = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (lines and lines[-1].startswith("end")):
        line = publisher.process.stdout.readline().decode()
        if line:
            lines.append(line.strip())
        elif publisher.process.poll() is not None:
            break
    assert lines and lines[-1].startswith("end") and lines[-1].split()[2] == "acked", lines
    recorder.process.send_signal(signal.SIGINT)
    assert recorder.process.wait(30) == 0
    window = (int(lines[0].split()[1]), int(lines[-1].split()[1]))
    return bag, processes.log_tail(recorder, 20), window


def test_sim_time_log_times_and_dropped_samples(processes, tmp_path):
    bag, log, _ = record(processes, tmp_path, "--use-sim-time")
    states = read_mcap(bag)["/ipcs/state"]
    counters = [m.sample_counter for _, m in states]
    assert counters == [k for k in range(COUNT) if k not in LEFT_OUT], "every state sent is in the bag"
    assert re.search(r"/ipcs/state: 5 samples dropped \(sample_counter gaps\), 0 out of order", log), log
    log_times = [t for t, _ in states]
    assert log_times == sorted(log_times)
    assert 0 <= log_times[0] and log_times[-1] <= (COUNT - 1) * PERIOD_NS, "on the sim clock, not the system's"
    assert all(t % PERIOD_NS == 0 for t in log_times), "each log time is a /clock the publisher sent"
    # The recorder's clock is the latest /clock it had taken when it took the state. How far that is from the
    # state's own stamp is timing, not logic: either way by as much as the recorder or DDS lags (with one core
    # busy a state was logged two periods before its stamp, 2026-12-17: its /clock samples came after it).
    lags = [(message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec - t) // PERIOD_NS
            for t, message in states]
    print(f"stamp - log time, in periods: {min(lags)} to {max(lags)}")


def test_without_sim_time_messages_are_logged_at_their_receive_time(processes, tmp_path):
    bag, log, (start_ns, end_ns) = record(processes, tmp_path)
    states = read_mcap(bag)["/ipcs/state"]
    assert len(states) == COUNT - len(LEFT_OUT)
    times = [t for t, _ in states]
    assert times == sorted(times)
    assert start_ns <= times[0] and times[-1] <= end_ns + 1_000_000_000, (start_ns, times[0], times[-1], end_ns)
    assert "/ipcs/state: 5 samples dropped" in log
