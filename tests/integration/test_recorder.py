"""`ros2 run ipcs_tools record` against numbered 500 Hz publishers in another process.

The bags are read back with rosbags' Reader: valid, closed (metadata written), every message there in
order up to the stop signal, type hashes as rosidl generated them.
"""

import json
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from harness import wait_for_line
from rosbags.rosbag2 import Reader

from ipcs_tools.recorder import ipcs_typestore
from ipcs_tools.recorder import main as recorder_main

pytestmark = pytest.mark.integration

INSTALL_SHARE = Path(__file__).resolve().parents[2] / "ros2_ws" / "install" / "ipcs_msgs" / "share" / "ipcs_msgs"

# Publishes COUNT numbered messages per topic at RATE Hz, with the suite's QoS for each topic, once every
# topic has a subscriber. Prints "sent N" after message MARK and a summary at the end.
PUBLISHER = """
import sys, time
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from ipcs_msgs.msg import ActuatorCommand, ControllerStatus, PendulumState
from sensor_msgs.msg import JointState
count, rate, mark, ntopics = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
rclpy.init()
node = rclpy.create_node("numbered_publisher")
reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
control = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)

def state(i):
    return PendulumState(sample_counter=i, x=i * 1e-4, theta=-i * 1e-5)

def joints(i):
    return JointState(name=["cart_x"], position=[float(i)])

def command(i):
    return ActuatorCommand(sequence=i, force_x=float(i))

def status(i):
    return ControllerStatus(compute_time_us=float(i), strategy="hybrid")

topics = [("/ipcs/state", PendulumState, qos_profile_sensor_data, state),
          ("/ipcs/command", ActuatorCommand, control, command),
          ("/ipcs/controller/status", ControllerStatus, reliable, status),
          ("/ipcs/joint_states", JointState, qos_profile_sensor_data, joints),
          ("/ipcs/rig/dac", ActuatorCommand, reliable, command)][:ntopics]   # under /ipcs/, not in names.py
publishers = [(node.create_publisher(cls, topic, qos), make) for topic, cls, qos, make in topics]
while not all(p.get_subscription_count() > 0 for p, _ in publishers):
    time.sleep(0.01)
time.sleep(0.3)   # let the subscriber's matching with every publisher settle
start = time.monotonic()
late = 0
for i in range(count):
    for publisher, make in publishers:
        publisher.publish(make(i))
    if i + 1 == mark:
        print(f"sent {mark}", flush=True)
    delay = start + (i + 1) / rate - time.monotonic()
    if delay > 0:
        time.sleep(delay)
    else:
        late += 1
print(f"sent {count} per topic in {time.monotonic() - start:.3f} s ({late} late)", flush=True)
time.sleep(1.0)   # stay matched until the last samples are delivered
"""


def start_recorder(processes, bag: Path, *arguments):
    return processes.start("recorder", ["ros2", "run", "ipcs_tools", "record", "-o", str(bag), *arguments])


def start_publisher(processes, count, rate, mark, ntopics):
    return processes.start("publisher", [sys.executable, "-u", "-c", PUBLISHER, str(count), str(rate), str(mark),
                                         str(ntopics)], pipe=True)


def stop(process, timeout=10):
    process.send_signal(signal.SIGINT)
    return process.wait(timeout)


def read_bag(bag: Path):
    """{topic: [message, ...]} in bag order, and the reader's per-topic counts from the metadata."""
    store = ipcs_typestore()
    messages = {}
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        connections = {c.topic: c for c in reader.connections}
        stamps = []
        for connection, timestamp, data in reader.messages():
            messages.setdefault(connection.topic, []).append(store.deserialize_cdr(data, connection.msgtype))
            stamps.append(timestamp)
    assert stamps == sorted(stamps)
    return messages, counts, connections


def rosidl_hash(name: str) -> str:
    description = json.loads((INSTALL_SHARE / "msg" / f"{name}.json").read_text())
    return next(h["hash_string"] for h in description["type_hashes"] if h["type_name"] == f"ipcs_msgs/msg/{name}")


def test_sigint_mid_stream_closes_a_complete_mcap_bag(processes, tmp_path):
    bag = tmp_path / "bag"
    recorder = start_recorder(processes, bag, "/ipcs/state", "ipcs/command")
    publisher = start_publisher(processes, count=1500, rate=500, mark=1000, ntopics=2)
    wait_for_line(publisher.process, "sent 1000", 15)
    code = stop(recorder.process)
    log = processes.log_tail(recorder, 5)
    assert code == 0, log
    assert (bag / "metadata.yaml").exists(), "closed: metadata written"
    messages, counts, connections = read_bag(bag)
    counters = [m.sample_counter for m in messages["/ipcs/state"]]
    received = len(counters)
    print(f"recorded {received} of the 1500 states; SIGINT after the 1000th was sent")
    assert counters == list(range(received)), "in order, no gaps"
    assert 1000 <= received < 1500, "everything sent before the signal, nothing after the stop"
    assert [m.x for m in messages["/ipcs/state"][:3]] == [0.0, 1e-4, 2e-4]
    sequences = [m.sequence for m in messages["/ipcs/command"]]
    assert sequences == list(range(len(sequences))) and len(sequences) >= 1000
    assert counts == {"/ipcs/state": received, "/ipcs/command": len(sequences)}
    assert connections["/ipcs/state"].digest == rosidl_hash("PendulumState")
    assert "uint32 sample_counter" in connections["/ipcs/state"].msgdef.data
    assert f"wrote {received + len(sequences)} messages" in log


def test_all_ipcs_to_sqlite3_records_every_message_published(processes, tmp_path):
    bag = tmp_path / "bag"
    recorder = start_recorder(processes, bag, "--storage", "sqlite3", "--all-ipcs")
    publisher = start_publisher(processes, count=600, rate=500, mark=600, ntopics=5)
    wait_for_line(publisher.process, "sent 600 per topic", 15)
    time.sleep(0.2)
    assert stop(recorder.process) == 0, processes.log_tail(recorder)
    messages, counts, connections = read_bag(bag)
    assert counts == {"/ipcs/state": 600, "/ipcs/command": 600, "/ipcs/controller/status": 600,
                      "/ipcs/joint_states": 600, "/ipcs/rig/dac": 600}
    assert [m.compute_time_us for m in messages["/ipcs/controller/status"]] == [float(i) for i in range(600)]
    assert [m.position[0] for m in messages["/ipcs/joint_states"]] == [float(i) for i in range(600)]
    assert connections["/ipcs/command"].digest == rosidl_hash("ActuatorCommand")
    database = sqlite3.connect(next(bag.glob("*.db3")))
    assert database.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    assert database.execute("SELECT COUNT(*) FROM messages").fetchone() == (3000,)
    database.close()


def test_four_topics_at_500_hz_for_10_s_without_a_drop(processes, tmp_path):
    bag = tmp_path / "bag"
    recorder = start_recorder(processes, bag, "/ipcs/state", "/ipcs/command", "/ipcs/controller/status",
                              "/ipcs/joint_states")
    publisher = start_publisher(processes, count=5000, rate=500, mark=5000, ntopics=4)
    summary = wait_for_line(publisher.process, "sent 5000 per topic", 20)
    time.sleep(0.2)
    assert stop(recorder.process) == 0, processes.log_tail(recorder)
    _, counts, _ = read_bag(bag)
    print(f"publisher: {summary}; recorded: {counts}")
    assert counts == {topic: 5000 for topic in ("/ipcs/state", "/ipcs/command", "/ipcs/controller/status",
                                                "/ipcs/joint_states")}


@pytest.mark.parametrize("arguments, message", [
    ([], "record: error: no topics: name some or give --all-ipcs"),
    (["/ipcs/state", "--bogus"], "record: error: unknown option '--bogus'"),
    (["/ipcs/state", "--duration", "-1"], "record: error: --duration -1: must be >= 0"),
])
def test_bad_arguments_give_one_line_and_exit_2(tmp_path, capsys, arguments, message):
    # The recorder's own argument checks, in this process; the executable's exit path (the same main()) is
    # run by test_an_existing_bag_is_never_overwritten.
    code = recorder_main(["-o", str(tmp_path / "bag"), *arguments])
    assert (code, capsys.readouterr().err.strip().splitlines()) == (2, [message])
    assert not (tmp_path / "bag").exists()


def test_an_existing_bag_is_never_overwritten(tmp_path, ros_env):
    (tmp_path / "bag").mkdir()
    result = subprocess.run(["ros2", "run", "ipcs_tools", "record", "-o", str(tmp_path / "bag"), "/ipcs/state"],
                            env=ros_env, capture_output=True, text=True, timeout=20)
    assert (result.returncode, result.stderr.strip()) == (
        2, f"record: error: '{tmp_path / 'bag'}' exists already; a bag is never overwritten")


# The suite's state publisher (qos.STREAM), 500 Hz, numbered; prints "sent 250", "sent COUNT" after the last
# sample and then whether every reliable reader acknowledged every sample.
STREAM_PUBLISHER = """
import sys, time
import rclpy
from rclpy.duration import Duration
from ipcs_common import qos
from ipcs_msgs.msg import PendulumState
count, rate = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("stream_publisher")
publisher = node.create_publisher(PendulumState, "/ipcs/state", qos.STREAM)
while publisher.get_subscription_count() == 0:
    time.sleep(0.01)
time.sleep(0.3)
start = time.monotonic()
for i in range(count):
    publisher.publish(PendulumState(sample_counter=i))
    if i + 1 == 250:
        print("sent 250", flush=True)
    delay = start + (i + 1) / rate - time.monotonic()
    if delay > 0:
        time.sleep(delay)
print(f"sent {count}", flush=True)
acked = publisher.wait_for_all_acked(Duration(seconds=20))
print(f"done {'acked' if acked else 'not acked'}", flush=True)
deadline = time.monotonic() + 20.0          # until the group's SIGINT (rclpy.ok() turns false), at most 20 s
while rclpy.ok() and time.monotonic() < deadline:
    time.sleep(0.05)
"""


def stream_into_a_stopped_recorder(processes, tmp_path):
    """A recorder of /ipcs/state and STREAM_PUBLISHER's 1500 samples at 500 Hz; the recorder SIGSTOPped after 250."""
    bag = tmp_path / "bag"
    recorder = start_recorder(processes, bag, "/ipcs/state")
    publisher = processes.start("publisher", [sys.executable, "-u", "-c", STREAM_PUBLISHER, "1500", "500"],
                                pipe=True)
    wait_for_line(publisher.process, "sent 250", 20)
    recorder.process.send_signal(signal.SIGSTOP)
    return bag, recorder, publisher


def test_a_recorder_stopped_for_1_5_s_mid_stream_still_records_every_sample(processes, tmp_path):
    """The suite's 500 Hz streams are published reliable with a 4 s history (qos.STREAM): a recorder that
    gets no CPU for a while (SIGSTOP here, a loaded machine in practice) has what it missed re-sent."""
    bag, recorder, publisher = stream_into_a_stopped_recorder(processes, tmp_path)
    time.sleep(1.5)
    recorder.process.send_signal(signal.SIGCONT)
    assert wait_for_line(publisher.process, "done", 40) == "done acked"
    assert stop(recorder.process) == 0, processes.log_tail(recorder)
    messages, _, _ = read_bag(bag)
    assert [m.sample_counter for m in messages["/ipcs/state"]] == list(range(1500))
    assert "/ipcs/state: 0 samples dropped" in processes.log_tail(recorder, 5)


def test_a_stream_that_ended_while_the_recorder_was_stopped_is_recorded_whole(processes, tmp_path):
    """The stream ends while the recorder gets no CPU, and the recorder is stopped as soon as it runs again,
    its writer still there. Samples lost on the way while it was stopped come again only at the writer's next
    heartbeat (every 3 s): the drain waits for them (recorder.REPAIR_QUIET_S), where a 0.2 s quiet ended it
    (an identification bag lost its last 368 commands so, 2026-12-18)."""
    bag, recorder, publisher = stream_into_a_stopped_recorder(processes, tmp_path)
    try:
        wait_for_line(publisher.process, "sent 1500", 40)
    finally:
        recorder.process.send_signal(signal.SIGCONT)
    assert stop(recorder.process, timeout=30) == 0, processes.log_tail(recorder)
    messages, _, _ = read_bag(bag)
    counters = [m.sample_counter for m in messages["/ipcs/state"]]
    assert counters == list(range(1500)), (f"{len(counters)} of 1500 recorded; first missing: "
                                           f"{sorted(set(range(1500)) - set(counters))[:5]}")


def test_a_stream_that_stalled_while_another_went_on_is_waited_for_after_the_stop(ros_env, tmp_path):
    """A lost sample holds back every later one of a reliable stream until its repair; under load the repair can
    take more than one heartbeat. A head_50g bag (2026-12-18) got the rig's truth only to 2.6 s of a 6.2 s run,
    the state to the end: the truth went quiet more than REPAIR_QUIET_S before the stop, and the drain did not
    wait for it. Now a stream that stalled while another went on is waited for until REPAIR_AFTER_STOP_S after the
    stop, and reported if still behind; streams that ended together are not, nor one whose writer is gone. Time is
    an input: the streams' takes are given."""
    import rclpy

    from ipcs_common import qos
    from ipcs_msgs.msg import PendulumState
    from ipcs_tools.recorder import REPAIR_AFTER_STOP_S, REPAIR_QUIET_S, BagWriter, Recorder

    context = rclpy.Context()
    rclpy.init(context=context)
    bag = BagWriter(tmp_path / "bag")
    topics = ["/ipcs/state", "/ipcs/rig/true_state"]
    node = rclpy.create_node("stalled_stream", context=context)
    try:
        publishers = [node.create_publisher(PendulumState, topic, qos.STREAM) for topic in topics]
        recorder = Recorder(node, bag, topics)
        deadline = time.monotonic() + 10.0
        while len(recorder.takes) < 2 and time.monotonic() < deadline:
            recorder.discover()
            time.sleep(0.05)
        assert len(recorder.takes) == 2, "the recorder did not find its own node's publishers"
        flows = {subscription.topic_name: (subscription, flow) for subscription, _, flow in recorder.takes}
        index = {subscription.topic_name: i for i, (subscription, _, _) in enumerate(recorder.takes)}
        truth, state = flows["/ipcs/rig/true_state"][1], flows["/ipcs/state"][1]
        for flow in (truth, state):
            flow.took(1, 100.0)
            flow.took(999, 102.0)                   # both at 500 Hz for 2 s, then quiet: they ended together
        stopped = 102.0 + REPAIR_QUIET_S + 1.5      # quiet for more than REPAIR_QUIET_S at the stop
        recorder.note_stop(stopped)
        assert recorder.owed_repair(stopped) == [] and recorder.behind_at_stop() == []
        truth.took(10, stopped + 1.0)               # a repair during the drain does not make the other one stalled:
        assert recorder.owed_repair(stopped + 1.0 + REPAIR_QUIET_S) == []   # not waited to the 6.5 s
        assert recorder.behind_at_stop() == []
        truth.last_s = 102.0
        state.took(2250, 106.5)                     # the state went on to the stop, the truth stalled at 102 s
        recorder.note_stop(stopped)
        recorder.past_stop.add(index["/ipcs/state"])  # and showed a message published after it
        assert recorder.owed_repair(stopped) == ["/ipcs/rig/true_state"]
        assert recorder.owed_repair(stopped + REPAIR_AFTER_STOP_S - 0.01) == ["/ipcs/rig/true_state"]
        assert recorder.owed_repair(stopped + REPAIR_AFTER_STOP_S) == []
        assert recorder.behind_at_stop() == [
            f"/ipcs/rig/true_state: its last message came {REPAIR_QUIET_S + 1.5:.1f} s before the stop while other "
            "topics went on and its writer is still there: what it sent after that is missing"]
        node.destroy_publisher(publishers[1])
        subscription = flows["/ipcs/rig/true_state"][0]
        deadline = time.monotonic() + 10.0
        while subscription.get_publisher_count() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert recorder.owed_repair(stopped) == [] and recorder.behind_at_stop() == []
    finally:
        bag.close()
        # The node first: a context shut down leaves its subscriptions matched in this domain, which the next
        # test in this process leases again (test_recorder_time_and_drops' publisher took one for the recorder
        # and started before the recorder had subscribed: 27 states lost, 2026-12-18).
        node.destroy_node()
        rclpy.try_shutdown(context=context)
