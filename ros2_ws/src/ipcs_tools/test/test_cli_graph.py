"""The shim's graph listings: when a listing is whole enough to print, and which names are hidden."""

import pytest

from ipcs_tools.cli import ANNOUNCEMENT_PERIOD_S, QUIET_S, hidden, listing_done

SPIN_TIME_S = 10.0
WHOLE_S = ANNOUNCEMENT_PERIOD_S + QUIET_S


def test_a_quiet_named_graph_prints_only_after_one_announcement_period():
    assert not listing_done(WHOLE_S - 0.1, WHOLE_S - 0.1, True, SPIN_TIME_S)
    assert listing_done(WHOLE_S, QUIET_S, True, SPIN_TIME_S)


def test_a_graph_that_just_changed_waits_for_the_quiet_time():
    assert not listing_done(WHOLE_S + 2.0, QUIET_S - 0.1, True, SPIN_TIME_S)
    assert listing_done(WHOLE_S + 2.0, QUIET_S, True, SPIN_TIME_S)


def test_an_endpoint_without_its_node_waits_up_to_twice_the_spin_time():
    assert not listing_done(SPIN_TIME_S + 1.0, 5.0, False, SPIN_TIME_S)
    assert listing_done(2 * SPIN_TIME_S, 0.0, False, SPIN_TIME_S)


def test_the_spin_time_bounds_a_graph_that_keeps_changing():
    assert not listing_done(SPIN_TIME_S - 0.1, 0.0, True, SPIN_TIME_S)
    assert listing_done(SPIN_TIME_S, 0.0, True, SPIN_TIME_S)


def test_a_spin_time_shorter_than_the_announcement_period_is_the_shortest_wait():
    assert listing_done(1.0, QUIET_S, True, 1.0)


@pytest.mark.parametrize("name, is_hidden", [
    ("/_ros2cli_1234/get_type_description", True), ("/ipcs/_private", True), ("/ipcs/state", False),
    ("/parameter_events", False), ("/ipcs/driver/arm", False)])
def test_a_name_with_a_token_starting_with_an_underscore_is_hidden(name, is_hidden):
    assert hidden(name) is is_hidden
