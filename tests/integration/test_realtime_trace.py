"""A full-stack run in real time, read back from its bag: the rig's truth and the driver's state line up.

The wire carries the card's sample counter's low byte only, so in real time the driver counts on from its first
frame while the simulated rig has counted since it started: the two counters of one sample differ by whole turns
of 256 (2026-12-18: 3328). The trace pairs them by the stamps (fullstack.truth_counter_offset), and a
disturbance, which the rig can only place by its own counter, goes out when its sample's state arrives
(fullstack.Conductor). Before, the truth of the held rod at start-up was paired with the measured fall after the
impact, and the impact landed at the first armed sample instead of at 0.5 s.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ipcs_experiments import definitions as sc
from ipcs_experiments.fullstack import run_fullstack

pytestmark = pytest.mark.integration

IMPACT_S = 0.5


def test_in_real_time_the_truth_lines_up_with_the_state_and_the_impact_lands_after_its_time(tmp_path):
    base = sc.impacts(first_s=IMPACT_S, second_s=1.9, duration_s=2.0)
    run = run_fullstack(replace(base, name="realtime_impact", events=base.events[:1], mode="realtime"), tmp_path)
    trace = run.trace
    assert trace.meta["truth_counter_offset"] % 256 == 0
    moved = np.max(np.abs(trace.true_state[:, 2]))
    assert math.degrees(moved) > 1.0, "the impact should move the rod"
    both = np.isfinite(trace.true_state[:, 2]) & np.isfinite(trace.measured_state[:, 2])
    assert both.sum() > 900
    # The measured angle is the true one in whole encoder counts, sample for sample.
    assert np.max(np.abs(trace.measured_state[both, 2] - trace.true_state[both, 2])) <= sc.ANGLE_COUNT_RAD
    (impact,) = trace.events
    assert impact.time_s >= IMPACT_S - 1e-9, "a disturbance never lands before its time"
    # The rod's rate jumps in the sample the trace says the impact came in.
    jump = int(np.nanargmax(np.abs(np.diff(trace.true_state[:, 6])))) + 1
    assert trace.t[jump] == pytest.approx(impact.time_s, abs=2 * 0.002 + 1e-9)
