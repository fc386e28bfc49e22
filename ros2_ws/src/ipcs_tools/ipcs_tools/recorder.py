"""`record`: write topics to a rosbag2 (mcap or sqlite3) with the `rosbags` library.

ros2bag is not on PyPI; this writes rosbag2 version 9 (metadata.yaml plus one .mcap or .db3 file, the
message definitions and RIHS01 type hashes embedded), the format `ros2 bag` and rosbags' Reader read.
Usage:
  record -o BAG_DIR [--storage mcap|sqlite3] [--duration S] [--use-sim-time] (--all-ipcs | TOPIC...)
         [--ros-args ...]

Messages are taken serialized (CDR) and written as they are, stamped with the time they arrived: the
receive time rmw reports in the message info (system clock), or with --use-sim-time the node's ROS
clock at that moment (the rig's /clock in lockstep, so log times start at 0 as the header stamps do).
Per topic of PendulumState (sample_counter) or ActuatorCommand (sequence) the recorder counts the
samples missing from the bag (gaps in that counter, read from the CDR bytes without deserializing)
and reports them at the end.
Each topic is subscribed once a publisher for it exists, with a QoS its publishers can serve
(best effort if any of them offers only that) and a deep history (SUBSCRIPTION_DEPTH): a lockstep run
faster than the recorder only makes it lag, the samples wait in the subscription. The subscriptions
are taken in turn, a bounded batch each, so a busy topic does not starve the others. SIGINT or
SIGTERM stops the recording, takes what had arrived before the signal (the backlog of a lagging
recorder too, and a reliable stream's samples that its writer still owes: REPAIR_QUIET_S,
REPAIR_AFTER_STOP_S), and closes the bag.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

from rosbags.interfaces import Nodetype, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ipcs_common import names

PROGRAM = "record"
NODE_NAME = "ipcs_recorder"
# The node that holds the subscriptions (no executor spins it: the recorder takes its messages itself);
# whoever waits for the recorder to follow a topic looks for this name in the topic's subscriptions.
SUBSCRIBER_NODE_NAME = "ipcs_recorder_take"
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
BAG_VERSION = 9
# After the stop signal, take everything published before the signal + STOP_GRACE_S (the publisher's
# source timestamp: what a lagging recorder has not yet received of a fast composed lockstep run is still in
# the reliable writers' histories, and comes), until every topic has shown a message published after that
# (later messages are not written), or nothing arrived for DRAIN_QUIET_S once it has passed, at most
# DRAIN_MAX_S.
STOP_GRACE_S = 0.5
DRAIN_QUIET_S = 0.2
DRAIN_MAX_S = 60.0
# A reliable stream (STREAM_MIN_HZ on average) that stopped before the signal, while its writer is still there,
# may still owe samples: one lost on the way (a recorder that lagged, with two cores busy) comes again only at
# the writer's next heartbeat, every 3 s with Fast DDS's defaults. The drain waits REPAIR_QUIET_S for such a
# stream's next message, not DRAIN_QUIET_S: an identification bag's last 368 commands came after a 0.2 s quiet
# (2026-12-18, lockstep on two workers), and were lost.
# A stream can also stall long before the signal: a lost sample holds back every later one (reliable delivery is in
# order) until its repair, and under load one repair can miss too. A head_50g bag (2026-12-18, lockstep beside a
# second worker) got /ipcs/rig/true_state only to 2.6 s of a 6.2 s run, the state to the end: the stream went
# quiet more than REPAIR_QUIET_S before the stop, so the drain did not wait for it. A stream that went quiet while
# another reliable stream went on (by more than STALLED_S, judged at the stop) is now waited for until
# REPAIR_AFTER_STOP_S after the stop too (two heartbeats), and reported if still behind then. Streams that ended
# together (a publisher done, a session over) cost no more than REPAIR_QUIET_S.
STREAM_MIN_HZ = 10.0
REPAIR_QUIET_S = 3.5
REPAIR_AFTER_STOP_S = 6.5
STALLED_S = 0.5
# Executor events (graph, /clock) handled before each round of takes: spin_once handles one, and with
# --use-sim-time the clock must be current when a message is stamped.
EVENTS_PER_ROUND = 10
GRAPH_POLL_S = 0.2       # how often topics without a publisher are looked for again
# Per topic: 60 s at 500 Hz, 9 s of a composed lockstep run (~3400 samples/s). Fast DDS allocates the
# history as it fills: the recorder's RSS was 80 MB in an identification run, as with depth 1000.
SUBSCRIPTION_DEPTH = 30000
TAKE_BATCH = 200         # messages taken from one subscription before the next one's turn

SUITE_TOPICS = {
    names.STATE: "ipcs_msgs/msg/PendulumState",
    names.RIG_TRUTH: "ipcs_msgs/msg/PendulumState",
    names.JOINT_STATES: "sensor_msgs/msg/JointState",
    names.COMMAND: "ipcs_msgs/msg/ActuatorCommand",
    names.DAC: "ipcs_msgs/msg/ActuatorCommand",
    names.CONTROLLER_STATUS: "ipcs_msgs/msg/ControllerStatus",
    names.SETPOINT: "ipcs_msgs/msg/Setpoint",
    names.DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    names.CLOCK: "rosgraph_msgs/msg/Clock",
}

SUITE_NAMESPACE = names.NAMESPACE + "/"
# Counters whose gaps are samples that never reached the bag: message type -> (field, its index among the
# uint32 fields right after the header).
COUNTER_FIELDS = {"ipcs_msgs/msg/PendulumState": ("sample_counter", 0),
                  "ipcs_msgs/msg/ActuatorCommand": ("sequence", 0)}
# Topics whose counter is another field, or none: the DAC frames' `sequence` is the card's frame number
# (it wraps at 256), so the driver's DAC is counted by the sample each frame answers; the rig's DAC is
# published on changes only.
TOPIC_COUNTER_FIELDS = {names.DAC: ("state_sample_counter", 1), names.RIG_DAC: None}
_U32 = 1 << 32


def counter_from_cdr(data: bytes, index: int = 0) -> int:
    """The `index`-th uint32 after the std_msgs/Header of a CDR message (PendulumState's sample_counter: 0,
    ActuatorCommand's sequence: 0, its state_sample_counter: 1), without deserializing the message.

    Parameters
    ----------
    data : bytes
        The serialized message: the 4-byte encapsulation header (its second byte 1: little endian),
        then the Header (int32 sec, uint32 nanosec, the frame_id string: uint32 length with the NUL, the
        characters), then the uint32 fields, the first aligned to 4 bytes of the body.
    index : int
        Which uint32 after the header.

    Returns
    -------
    int
        The counter.
    """
    order = "little" if data[1] & 1 else "big"
    length = int.from_bytes(data[12:16], order)
    offset = 4 + ((12 + length + 3) & ~3) + 4 * index
    if offset + 4 > len(data):
        raise RecordError(f"a message of {len(data)} bytes ends before its counter (frame_id of {length} bytes)")
    return int.from_bytes(data[offset:offset + 4], order)


class GapCounter:
    """Samples missing between consecutive values of a uint32 counter (wrap-around aware)."""

    def __init__(self, field: str) -> None:
        self.field = field
        self.last: int | None = None
        self.missing = 0
        self.out_of_order = 0

    def add(self, value: int) -> None:
        if self.last is not None:
            step = (value - self.last) % _U32
            if step == 0 or step > _U32 // 2:
                self.out_of_order += 1
                return
            self.missing += step - 1
        self.last = value


class RecordError(RuntimeError):
    """A recording that cannot be made; the message names the cause."""


# --- message types for rosbags -------------------------------------------------------------------

def ament_prefixes() -> list[str]:
    return [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def find_msg_file(msgtype: str, prefixes: Sequence[str]) -> Path | None:
    package, kind, name = msgtype.split("/")
    for prefix in prefixes:
        path = Path(prefix) / "share" / package / kind / f"{name}.msg"
        if path.is_file():
            return path
    return None


def _referenced(description) -> list[str]:
    nodetype, rest = description
    if nodetype == Nodetype.NAME:
        return [rest]
    if nodetype in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _referenced(rest[0])
    return []


def ensure_type(store: Typestore, msgtype: str, prefixes: Sequence[str] | None = None) -> None:
    """Register `msgtype` (pkg/msg/Name) and what it uses from installed .msg files, unless known."""
    prefixes = ament_prefixes() if prefixes is None else prefixes
    pending = [msgtype]
    while pending:
        name = pending.pop()
        if name in store.fielddefs:
            continue
        path = find_msg_file(name, prefixes) if name.count("/") == 2 else None
        if path is None:
            raise RecordError(f"message type '{name}': no {name.split('/')[-1]}.msg installed "
                              "(is the workspace sourced?)")
        types = get_types_from_msg(path.read_text(), name)
        store.register(types)
        for _consts, fields in types.values():
            pending.extend(dep for _field, description in fields for dep in _referenced(description))


def ipcs_typestore(prefixes: Sequence[str] | None = None) -> Typestore:
    """rosbags' ROS 2 Jazzy types plus the installed ipcs_msgs messages (to read and write suite bags)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    for msgtype in sorted(set(SUITE_TOPICS.values())):
        ensure_type(store, msgtype, prefixes)
    return store


# --- the bag ------------------------------------------------------------------------------------

def bag_time(duration) -> QosTime:
    """rclpy Duration -> bag QoS time; infinite as rmw writes it."""
    nanoseconds = duration.nanoseconds
    if nanoseconds >= 2**63 - 1 or nanoseconds < 0:
        return QosTime(sec=2147483647, nsec=4294967295)
    return QosTime(sec=nanoseconds // 1_000_000_000, nsec=nanoseconds % 1_000_000_000)


def bag_qos(profile) -> Qos:
    """An rclpy QoSProfile (e.g. a publisher's, from the graph) as rosbags' Qos."""
    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)),
               deadline=bag_time(profile.deadline), lifespan=bag_time(profile.lifespan),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=bag_time(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


class BagWriter:
    """A rosbag2 being written: one connection per topic, CDR bytes in, counts kept."""

    def __init__(self, path: Path, storage: str = "mcap", store: Typestore | None = None) -> None:
        if storage not in STORAGES:
            raise RecordError(f"storage '{storage}': must be one of {', '.join(STORAGES)}")
        self.path = Path(path)
        self.store = store or ipcs_typestore()
        self.writer = Writer(self.path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
        try:
            self.writer.open()
        except WriterError as exc:
            raise RecordError(str(exc)) from None
        except OSError as exc:
            raise RecordError(f"cannot create '{self.path}': {exc.strerror}") from None
        self.connections = {}
        self.counts: dict[str, int] = {}

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        ensure_type(self.store, msgtype)
        self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store,
                                                             offered_qos_profiles=list(offered_qos))
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        self.writer.write(self.connections[topic], timestamp_ns, data)
        self.counts[topic] += 1

    def close(self) -> None:
        self.writer.close()


# --- the node -----------------------------------------------------------------------------------

class Recorder:
    """Subscribes to topics as their publishers appear and writes every message to the bag."""

    def __init__(self, node, bag: BagWriter, topics: Sequence[str], namespace: str | None = None,
                 use_sim_time: bool = False, taker=None) -> None:
        self.node = node
        # The recorded subscriptions live on `taker`, a node no executor spins: take_round() takes their
        # messages with the message info (the receive time), which the Jazzy EventsExecutor cannot pass
        # to a callback, and in batches, faster than a SingleThreadedExecutor's callbacks.
        self.taker = taker if taker is not None else node
        self.takes = []
        self.past_stop: set[int] = set()      # subscriptions done after the stop (take_round)
        self.stalled: set[int] = set()        # open streams that had stalled at the stop (note_stop)
        self.stopped_s = 0.0                  # time.monotonic() at the stop (note_stop)
        self.use_sim_time = use_sim_time
        self.gaps: dict[str, GapCounter] = {}
        self.bag = bag
        self.pending = list(dict.fromkeys(topics))
        self.namespace = namespace   # also record any other topic that appears under it
        self.known = set(self.pending)
        self.subscriptions = []
        self.received = 0

    def discover(self) -> None:
        """Subscribe to each pending topic that now has a publisher."""
        if not self.pending and self.namespace is None:
            return
        graph = dict(self.node.get_topic_names_and_types())
        if self.namespace is not None:
            new = sorted(t for t in graph if t.startswith(self.namespace) and t not in self.known)
            self.pending.extend(new)
            self.known.update(new)
        for topic in list(self.pending):
            types = graph.get(topic)
            publishers = self.node.get_publishers_info_by_topic(topic) if types else []
            if not publishers:
                continue
            self.pending.remove(topic)
            try:
                self.subscribe(topic, types[0], [info.qos_profile for info in publishers])
            except RecordError as exc:
                print(f"{PROGRAM}: warning: {exc}; not recorded", file=sys.stderr, flush=True)

    def subscribe(self, topic: str, msgtype: str, offered) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        from .echo import message_class
        try:
            cls = message_class(msgtype)
        except LookupError as exc:
            raise RecordError(f"topic '{topic}': {exc}") from None
        reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SUBSCRIPTION_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)
        self.bag.add_topic(topic, msgtype, [bag_qos(p) for p in offered])

        counter = TOPIC_COUNTER_FIELDS[topic] if topic in TOPIC_COUNTER_FIELDS else COUNTER_FIELDS.get(msgtype)
        gaps = self.gaps.setdefault(topic, GapCounter(counter[0])) if counter else None
        counter_index = counter[1] if counter else 0
        clock = self.node.get_clock()

        def on_message(data: bytes, info, topic=topic) -> None:
            self.received += 1
            if self.use_sim_time:
                stamp_ns = clock.now().nanoseconds
            else:
                stamp_ns = int(info.get("received_timestamp") or 0) or time.time_ns()
            self.bag.write(topic, stamp_ns, data)
            if gaps is not None:
                gaps.add(counter_from_cdr(data, counter_index))

        subscription = self.taker.create_subscription(cls, topic, on_message, qos, raw=True)
        self.subscriptions.append(subscription)
        self.takes.append((subscription, on_message, _Flow(reliable)))   # _Flow: what it has taken, and when
        print(f"{PROGRAM}: recording {topic} [{msgtype}] ({'reliable' if reliable else 'best effort'})",
              file=sys.stderr, flush=True)


    def take_round(self, published_before_ns: int | None = None) -> tuple[int, bool]:
        """Take up to TAKE_BATCH messages from each recorded subscription in turn, and write them.

        Parameters
        ----------
        published_before_ns : int, optional
            Write only messages published (the source timestamp, system clock; the reception time where
            the middleware gives none) before this time; a subscription whose next message is later is
            done (`past_stop`) and is not taken from again.

        Returns
        -------
        tuple[int, bool]
            How many messages were written, and whether a subscription may hold more (a full batch).
        """
        written, more = 0, False
        for index, (subscription, on_message, flow) in enumerate(self.takes):
            if index in self.past_stop:
                continue
            batch = 0
            with subscription.handle:
                while batch < TAKE_BATCH:
                    message = subscription.handle.take_message(subscription.msg_type, True)
                    if message is None:
                        break
                    data, info = message
                    published = int(info.get("source_timestamp") or 0) or int(info.get("received_timestamp") or 0)
                    if published_before_ns is not None and published > published_before_ns:
                        self.past_stop.add(index)     # not written, and this subscription is done
                        break
                    on_message(data, info)
                    batch += 1
            if batch:
                flow.took(batch, time.monotonic())
            written += batch
            more = more or (batch == TAKE_BATCH and index not in self.past_stop)
        return written, more


    def note_stop(self, now: float) -> None:
        """At the stop signal (`now`, time.monotonic()): which open streams had stalled while another reliable
        stream went on. Judged then, not during the drain, where one stream's repaired samples come after another's
        last."""
        self.stopped_s = now
        self.stalled = {index for index, _, flow in self._open_streams() if self._stalled(flow)}

    def owed_repair(self, now: float) -> list[str]:
        """The reliable streams (STREAM_MIN_HZ or more) not yet past the stop, their writer still matched, that may
        still get samples their writer owes: within REPAIR_QUIET_S of their last message, or, for one that had
        stalled at the stop (note_stop), within REPAIR_AFTER_STOP_S of the stop.

        Parameters
        ----------
        now : float
            time.monotonic().

        Returns
        -------
        list of str
            Their topics; the drain waits while it is not empty.
        """
        owed = []
        for index, subscription, flow in self._open_streams():
            deadline = flow.last_s + REPAIR_QUIET_S
            if index in self.stalled:
                deadline = max(deadline, self.stopped_s + REPAIR_AFTER_STOP_S)
            if now < deadline:
                owed.append(subscription.topic_name)
        return owed

    def behind_at_stop(self) -> list[str]:
        """What the drain could not complete: each stream that had stalled at the stop and is still open."""
        return [f"{subscription.topic_name}: its last message came {self.stopped_s - flow.last_s:.1f} s before the "
                "stop while other topics went on and its writer is still there: what it sent after that is missing"
                for index, subscription, flow in self._open_streams() if index in self.stalled]

    def _open_streams(self):
        """(index, subscription, flow) of each reliable stream not yet past the stop whose writer is still matched."""
        for index, (subscription, _, flow) in enumerate(self.takes):
            if index not in self.past_stop and flow.is_reliable_stream() and subscription.get_publisher_count() > 0:
                yield index, subscription, flow

    def _stalled(self, flow: _Flow) -> bool:
        """Another reliable stream went on after this one's last message (a 1 Hz topic such as /diagnostics does
        not count: it runs on after a lockstep session has ended every stream)."""
        return any(other.is_reliable_stream() and other.last_s > flow.last_s + STALLED_S for _, _, other in self.takes)


class _Flow:
    """What one recorded subscription has taken: how many messages, the first and the last time (monotonic)."""

    def __init__(self, reliable: bool) -> None:
        self.reliable = reliable
        self.count = 0
        self.first_s = self.last_s = 0.0

    def took(self, n: int, now: float) -> None:
        if not self.count:
            self.first_s = now
        self.count += n
        self.last_s = now

    def is_reliable_stream(self) -> bool:
        span = self.last_s - self.first_s
        return self.reliable and self.count >= 20 and span > 0.0 and (self.count - 1) / span >= STREAM_MIN_HZ


def default_bag_name() -> str:
    return datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


def absolute(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("topics", nargs="*", metavar="TOPIC")
    parser.add_argument("-o", "--output", type=Path, help="bag directory to create (default rosbag2_DATE-TIME)")
    parser.add_argument("-s", "--storage", choices=sorted(STORAGES), default="mcap")
    parser.add_argument("--all-ipcs", action="store_true", help="record every topic of the suite: "
                        + ", ".join(SUITE_TOPICS) + f", and any other under {SUITE_NAMESPACE}")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after S seconds (0: until Ctrl-C)")
    parser.add_argument("--use-sim-time", action="store_true",
                        help="log times from /clock (the rig's, in lockstep) instead of the system clock")
    args, ros_args = parser.parse_known_args(sys.argv[1:] if argv is None else argv)
    before_ros_args = ros_args[:ros_args.index("--ros-args")] if "--ros-args" in ros_args else ros_args
    unknown = [a for a in before_ros_args if a.startswith("-")]
    if unknown:
        return fail(f"unknown option '{unknown[0]}'")
    topics = [absolute(t) for t in args.topics] + (list(SUITE_TOPICS) if args.all_ipcs else [])
    if not topics:
        return fail("no topics: name some or give --all-ipcs")
    if args.duration < 0:
        return fail(f"--duration {args.duration:g}: must be >= 0")
    output = args.output or Path(default_bag_name())
    if output.exists():
        return fail(f"'{output}' exists already; a bag is never overwritten")
    return record(output, args.storage, topics, ros_args, args.duration,
                  SUITE_NAMESPACE if args.all_ipcs else None, args.use_sim_time)


def fail(message: str, code: int = 2) -> int:
    print(f"{PROGRAM}: error: {message}", file=sys.stderr)
    return code


def record(output: Path, storage: str, topics: list[str], ros_args: list[str], duration: float,
           namespace: str | None = None, use_sim_time: bool = False) -> int:
    """Record until SIGINT/SIGTERM/SIGHUP or `duration` seconds (0: no limit).

    Parameters
    ----------
    output : Path
        The bag directory to create.
    storage : str
        "mcap" or "sqlite3".
    topics : list of str
        Absolute topic names.
    ros_args : list of str
        Passed to rclpy.init.
    duration : float
        Seconds (wall clock); 0: until a signal.
    namespace : str, optional
        Also record topics that appear under it.
    use_sim_time : bool
        Log times from /clock instead of the receive time on the system clock.

    Returns
    -------
    int
        The exit code.
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ipcs_common.runner import make_executor

    stop = {"signal": None}

    def request_stop(signum, _frame):
        stop["signal"] = signum

    handled = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    previous = {sig: signal.signal(sig, request_stop) for sig in handled}
    try:
        rclpy.init(args=[PROGRAM, *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # RCLError: bad --ros-args
        return fail(str(exc).splitlines()[0] if str(exc) else "invalid ROS arguments")
    try:
        bag = BagWriter(output, storage)
    except RecordError as exc:
        rclpy.try_shutdown()
        return fail(str(exc))
    from rclpy.parameter import Parameter
    node = rclpy.create_node(NODE_NAME, start_parameter_services=False,
                             parameter_overrides=[Parameter("use_sim_time", value=True)] if use_sim_time else [])
    taker = rclpy.create_node(SUBSCRIBER_NODE_NAME, start_parameter_services=False, enable_rosout=False)
    recorder = Recorder(node, bag, topics, namespace, use_sim_time, taker)
    executor = make_executor("events")     # the graph and, with --use-sim-time, /clock
    executor.add_node(node)
    code = 0
    try:
        start = next_discovery = time.monotonic()
        busy = False
        while stop["signal"] is None:
            now = time.monotonic()
            if now >= next_discovery:
                recorder.discover()
                next_discovery = now + GRAPH_POLL_S
            if duration and now - start >= duration:
                break
            # The executor (the graph, /clock) first; it waits up to 1 ms for an event only when nothing is queued.
            executor.spin_once(timeout_sec=0 if busy else 0.001)
            for _ in range(EVENTS_PER_ROUND - 1):
                executor.spin_once(timeout_sec=0)
            _, busy = recorder.take_round()
        # Take what was published by the stop (and in flight, STOP_GRACE_S), then close the bag.
        stopped_ns = time.time_ns() + int(STOP_GRACE_S * 1e9)
        drain_end = quiet_since = stopped = time.monotonic()
        drain_end += DRAIN_MAX_S
        recorder.note_stop(stopped)
        announced = False
        while time.monotonic() < drain_end:
            for _ in range(EVENTS_PER_ROUND):
                executor.spin_once(timeout_sec=0)
            written, more = recorder.take_round(published_before_ns=stopped_ns)
            if written:
                quiet_since = time.monotonic()
            if len(recorder.past_stop) == len(recorder.takes):
                break
            if not more and time.time_ns() > stopped_ns and time.monotonic() - quiet_since > DRAIN_QUIET_S:
                owed = recorder.owed_repair(time.monotonic())
                if not owed:
                    break
                if not announced:
                    announced = True
                    print(f"{PROGRAM}: waiting for what {', '.join(owed)} may still owe (at most "
                          f"{REPAIR_AFTER_STOP_S:g} s after the stop)", file=sys.stderr, flush=True)
            if not more:
                time.sleep(0.001)
        for warning in recorder.behind_at_stop():
            print(f"{PROGRAM}: warning: {warning}", file=sys.stderr, flush=True)
    except (RecordError, WriterError, OSError) as exc:
        print(f"{PROGRAM}: error: {exc}", file=sys.stderr)
        code = 1
    finally:
        executor.shutdown(timeout_sec=0)
        node.destroy_node()
        taker.destroy_node()
        rclpy.try_shutdown()
        bag.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    total = sum(bag.counts.values())
    print(f"{PROGRAM}: wrote {total} messages to {bag.path}: "
          + (", ".join(f"{t} {n}" for t, n in bag.counts.items()) or "no topic had a publisher"),
          file=sys.stderr, flush=True)
    for topic, gaps in recorder.gaps.items():
        print(f"{PROGRAM}: {topic}: {gaps.missing} samples dropped ({gaps.field} gaps), "
              f"{gaps.out_of_order} out of order", file=sys.stderr, flush=True)
    for topic in recorder.pending:
        print(f"{PROGRAM}: warning: {topic}: no publisher appeared; not recorded", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
