"""ipcs_common.sample_schedule: modular 'reached' and the order items come out in."""

from ipcs_common.sample_schedule import COUNTER_RANGE, SampleSchedule, reached


def test_a_counter_reaches_its_own_sample_and_every_later_one_but_not_an_earlier_one():
    assert reached(100, 100)
    assert reached(101, 100)
    assert not reached(99, 100)


def test_reached_holds_across_the_32_bit_wrap():
    assert reached(3, COUNTER_RANGE - 2)            # 5 samples after the wrap
    assert not reached(COUNTER_RANGE - 2, 3)
    assert reached(COUNTER_RANGE + 7, 7)


def test_reached_is_false_more_than_half_the_range_ahead():
    assert reached(COUNTER_RANGE // 2 - 1, 0)
    assert not reached(COUNTER_RANGE // 2, 0)


def test_nothing_is_due_before_its_sample_and_each_item_is_handed_out_once():
    s = SampleSchedule()
    s.add(10, "a")
    assert s.due(9) == []
    assert s.due(10) == ["a"]
    assert s.due(11) == [] and len(s) == 0


def test_items_come_out_oldest_target_first_then_in_their_order_of_arrival():
    s = SampleSchedule()
    s.add(COUNTER_RANGE - 1, "before the wrap")
    s.add(5, "second at 5")
    s.add(2, "at 2")
    s.add(5, "third at 5")
    s.add(9, "later")
    assert s.due(5) == ["before the wrap", "at 2", "second at 5", "third at 5"]
    assert len(s) == 1 and s.due(9) == ["later"]


def test_an_offer_for_a_sample_not_yet_handled_is_kept_and_one_for_a_handled_sample_is_late():
    s = SampleSchedule()
    assert s.offer(10, "first", handled=None)        # nothing handled yet
    assert s.offer(11, "next", handled=10)
    assert not s.offer(10, "this one", handled=10)   # its sample is done: the caller applies it at once
    assert len(s) == 2 and s.due(11) == ["first", "next"]
    wrapping = SampleSchedule()
    assert not wrapping.offer(COUNTER_RANGE - 1, "before the wrap", handled=2)
    assert wrapping.offer(3, "after the wrap", handled=COUNTER_RANGE - 1)
    assert wrapping.due(2) == [] and wrapping.due(3) == ["after the wrap"]
