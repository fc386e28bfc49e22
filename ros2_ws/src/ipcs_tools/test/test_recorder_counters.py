"""The recorder reads the sample counters for its gap count straight from the CDR bytes rclpy serialized."""

import pytest
from rclpy.serialization import serialize_message

from ipcs_msgs.msg import ActuatorCommand, PendulumState
from ipcs_tools.recorder import GapCounter, RecordError, counter_from_cdr


@pytest.mark.parametrize("frame_id", ["", "t", "ta", "tab", "table", "a_longer_frame_name"])
def test_the_counter_after_the_header_is_read_for_every_frame_id_length(frame_id):
    state = PendulumState(sample_counter=4_000_000_123, x=1.5, driver_state=2)
    state.header.frame_id = frame_id
    state.header.stamp.sec, state.header.stamp.nanosec = 17, 999_999_999
    command = ActuatorCommand(sequence=77, state_sample_counter=2**32 - 1, force_x=-3.0)
    command.header.frame_id = frame_id
    assert counter_from_cdr(serialize_message(state)) == 4_000_000_123
    assert counter_from_cdr(serialize_message(command)) == 77
    assert counter_from_cdr(serialize_message(command), 1) == 2**32 - 1


def test_a_message_cut_before_its_counter_is_refused():
    data = serialize_message(PendulumState(sample_counter=5))
    with pytest.raises(RecordError, match="ends before its counter"):
        counter_from_cdr(data[:18])


def test_gaps_and_wrap_around_are_counted_from_the_counters():
    gaps = GapCounter("sample_counter")
    for value in (2**32 - 2, 2**32 - 1, 0, 3, 3, 4):
        gaps.add(value)
    assert (gaps.missing, gaps.out_of_order) == (2, 1)
