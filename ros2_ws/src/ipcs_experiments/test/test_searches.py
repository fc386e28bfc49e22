"""The in-process searches' edge finding (ipcs_experiments.searches) on predicates with a known edge."""

import pytest

from ipcs_experiments.searches import bisect_largest, scan_largest


def test_bisect_largest_finds_the_edge():
    edge = 7.3
    value, tried = bisect_largest(lambda v: v < edge, 1.0, 18.0, 0.25)
    assert edge - 0.25 <= value < edge
    assert all(ok == (v < edge) for v, ok in tried)
    assert bisect_largest(lambda v: True, 1.0, 18.0, 0.5)[0] == 18.0
    assert bisect_largest(lambda v: False, 1.0, 18.0, 0.5)[0] < 1.0
    with pytest.raises(ValueError):
        bisect_largest(lambda v: True, 2.0, 1.0, 0.5)


def test_scan_largest_follows_the_papers_procedure():
    edge = 12.6
    calls = []

    def recovers(angle):
        calls.append(angle)
        return angle < edge

    value, tried = scan_largest(recovers, step=2.0, top=18.0, resolution=0.25)
    assert edge - 0.25 <= value < edge
    assert calls[:7] == [2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0], "goes up in steps to the first failure"
    assert [v for v, _ in tried] == calls
    # Recoverable again above the first failure: the MOA stays below the first failure.
    value, _ = scan_largest(lambda a: a < 5.0 or a > 15.0, step=1.0, top=18.0, resolution=0.5)
    assert value < 5.0
    assert scan_largest(lambda a: True, step=3.0, top=18.0, resolution=0.5)[0] == 18.0
    assert scan_largest(lambda a: False, step=3.0, top=18.0, resolution=0.5)[0] == 0.0
