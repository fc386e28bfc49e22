"""The experiments as data (ipcs_experiments.definitions): checked on construction, the paper's settings
taken from data/paper_results.yaml."""

import math

import pytest

from ipcs_experiments import definitions as sc
from ipcs_experiments.paper_results import load_paper_results
from ipcs_sim.scenario import CartForce

PAPER = load_paper_results()


def test_experiment_definitions_are_checked():
    with pytest.raises(ValueError, match="duration"):
        sc.Experiment("bad", "bad", 0.0)
    with pytest.raises(ValueError, match="mode"):
        sc.Experiment("bad", "bad", 1.0, mode="fast")
    with pytest.raises(ValueError, match="cart force needs a duration"):
        sc.Experiment("bad", "bad", 1.0, events=(CartForce(0.5, (1.0, 0.0)),))
    with pytest.raises(ValueError, match="impulse"):
        sc.headline(impulse_ns=-1.0)
    assert sc.BATTERY_IMPULSE_NS == pytest.approx(sc.BATTERY_MASS_KG * sc.BATTERY_SPEED_M_S)


def test_the_demo_hits_the_head_at_the_papers_times_into_the_balance():
    swing_s = 6.0
    demo = sc.headline(swing_s)
    assert [e.time_s for e in demo.events] == pytest.approx([swing_s + t for t in PAPER.battery_impact_times_s])
    assert [e.impulse_ns for e in demo.events] == [(sc.BATTERY_IMPULSE_NS, 0.0), (0.0, sc.BATTERY_IMPULSE_NS)]
    assert demo.phase_at(0.0) == "swing-up" and demo.phase_at(demo.duration_s) == "shift back"
    assert demo.setpoints[1][1] == pytest.approx((-1e-3 * PAPER.shift_mm,) * 2)


def test_the_experiments_start_where_the_paper_says():
    swing = sc.swing_up()
    stop_rad = math.radians(swing.params.pendulum.stop_angle_deg)
    assert [abs(a) for a in swing.initial_state[2:4]] == pytest.approx([stop_rad, stop_rad]), "not on the stops"
    impacts = sc.impacts()
    assert [e.time_s for e in impacts.events] == pytest.approx(list(PAPER.battery_impact_times_s))
    shift = sc.shift()
    assert [t for t, _ in shift.setpoints[1:]] == pytest.approx(list(PAPER.shift_undershoot_times_s))
    assert shift.setpoints[1][1] == pytest.approx((-1e-3 * PAPER.shift_mm,) * 2)
    inclined = sc.inclined_tracking(steps=3)
    assert inclined.inclination_rad == pytest.approx((math.radians(PAPER.inclination_deg), 0.0))
    assert [x for _, (x, _y) in inclined.setpoints] == pytest.approx([1e-3 * PAPER.tracking_step_mm * k
                                                                       for k in range(4)])


def test_the_50g_head_rig_is_the_papers_light_head():
    params = sc.head_50g().params
    mass_g, height_cm = PAPER.light_head
    assert 1e3 * params.pendulum.head_mass_kg == pytest.approx(mass_g)
    assert 1e2 * params.pendulum.head_length_m == pytest.approx(height_cm)
