"""fullstack.load_bag on real rosbag2 files written here with rosbags: the counters of the rig's truth and
the driver's state are aligned, and a recording where they never overlap is a clear FullStackError."""

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from ipcs_common import names
from ipcs_experiments.definitions import Experiment
from ipcs_experiments.fullstack import ARMED, FullStackError, load_bag
from ipcs_tools.recorder import ipcs_typestore

STATE_TYPE = "ipcs_msgs/msg/PendulumState"


def write_bag(path, truth_counters, state_counters, armed_from=0, angle_rad=0.01, rig_ahead=0, truth_late_ns=0):
    """A bag with the rig's truth and the driver's state at the given sample counters, ARMED from
    `armed_from` on (DISARMED before). The rig's own counter runs `rig_ahead` samples ahead of the driver's
    (real time), and its stamps `truth_late_ns` after the driver's for the same sample."""
    store = ipcs_typestore()
    state_t = store.types[STATE_TYPE]
    header_t, time_t = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {topic: writer.add_connection(topic, STATE_TYPE, typestore=store)
                       for topic in (names.RIG_TRUTH, names.STATE)}
        for topic, counters in ((names.RIG_TRUTH, truth_counters), (names.STATE, state_counters)):
            for k in counters:
                truth = topic == names.RIG_TRUTH
                ns = 10 ** 9 + 2_000_000 * k + (truth_late_ns if truth else 0)
                msg = state_t(header=header_t(stamp=time_t(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9), frame_id=""),
                              sample_counter=k + (rig_ahead if truth else 0), x=0.001 * k, y=0.0, theta=angle_rad,
                              phi=0.0, x_dot=0.0, y_dot=0.0,
                              theta_dot=0.0, phi_dot=0.0, x_counts=0, y_counts=0, theta_counts=0, phi_counts=0,
                              driver_state=ARMED if k >= armed_from else ARMED - 1)
                writer.write(connections[topic], ns, store.serialize_cdr(msg, STATE_TYPE))
    return path


def test_the_trace_holds_the_counters_both_streams_recorded_from_the_first_armed_sample(tmp_path):
    bag = write_bag(tmp_path / "bag", range(0, 40), range(10, 30), armed_from=14)
    # The conductor saw ARMED later than the recorder did (best-effort subscriptions): the earliest counts.
    trace, _diagnostics, counts = load_bag(bag, Experiment("bag", "bag", 1.0), {"first_armed_counter": 16})
    assert counts[names.RIG_TRUTH] == 40 and counts[names.STATE] == 20
    assert len(trace.t) == 20
    assert trace.t[0] == pytest.approx(-4 * 0.002) and trace.t[-1] == pytest.approx(15 * 0.002)
    assert np.allclose(trace.measured_state[:, 0], 0.001 * np.arange(10, 30))
    assert np.allclose(trace.true_state[:, 2], 0.01)


def test_streams_that_never_overlap_are_a_full_stack_error_naming_both_ranges(tmp_path):
    bag = write_bag(tmp_path / "bag", range(0, 10), range(20, 30))
    with pytest.raises(FullStackError, match=r"no sample counter with both .*\(0\.\.9\).*\(20\.\.29\)"):
        load_bag(bag, Experiment("bag", "bag", 1.0), {"first_armed_counter": 20})


def test_a_truth_stream_that_stops_short_of_the_run_while_the_state_goes_on_is_a_full_stack_error(tmp_path):
    # A head_50g bag (2026-12-18) held the truth to 2.64 s and the state to the end of a 6 s run.
    bag = write_bag(tmp_path / "bag", range(0, 300), range(0, 700))
    with pytest.raises(FullStackError, match=r"holds /ipcs/rig/true_state only to t = 0\.60 s and /ipcs/state to "
                                             r"t = 1\.40 s of the 1 s run"):
        load_bag(bag, Experiment("bag", "bag", 1.0), {"first_armed_counter": 0})


def test_both_streams_stopping_together_before_the_end_is_a_short_trace_not_an_error(tmp_path):
    # The recorder stopped early (a run that ended early): both streams end within a few samples of each other.
    bag = write_bag(tmp_path / "bag", range(0, 300), range(0, 303))
    trace, _diagnostics, _counts = load_bag(bag, Experiment("bag", "bag", 1.0), {"first_armed_counter": 0})
    assert trace.t[-1] == pytest.approx(299 * 0.002)


@pytest.mark.parametrize("truth_late_ns", [-900_000, 0, 900_000])
def test_in_real_time_the_rigs_counter_ahead_by_whole_turns_is_aligned_with_the_drivers_by_the_stamps(
        tmp_path, truth_late_ns):
    # Real time, 2026-12-18: the rig had counted 3328 samples (13 turns of the wire's byte) when the driver's
    # first frame came, so truth and state of one sample carried counters 3328 apart.
    bag = write_bag(tmp_path / "bag", range(0, 400), range(0, 400), rig_ahead=13 * 256, truth_late_ns=truth_late_ns)
    trace, _diagnostics, _counts = load_bag(bag, Experiment("bag", "bag", 0.5), {"first_armed_counter": 0})
    assert trace.meta["truth_counter_offset"] == 13 * 256
    assert len(trace.t) == 251
    assert np.allclose(trace.true_state[:, 0], trace.measured_state[:, 0])


def test_in_lockstep_the_counters_agree_and_nothing_is_shifted(tmp_path):
    bag = write_bag(tmp_path / "bag", range(0, 100), range(0, 100))
    trace, _diagnostics, _counts = load_bag(bag, Experiment("bag", "bag", 0.1), {"first_armed_counter": 0})
    assert trace.meta["truth_counter_offset"] == 0
    assert np.allclose(trace.true_state[:, 0], trace.measured_state[:, 0])
