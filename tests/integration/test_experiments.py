"""The paper's experiments, end to end (ipcs_experiments.registry: one module per experiment in ipcs_experiments.paper).

Full stack (rig, driver and controller over DDS, recorded to a rosbag2 and read back; in lockstep
composed in one process, each setpoint and disturbance sent ahead for its sample; in real time separate
processes on the CAN hub: fullstack.composed_by_default): swing-up, battery impacts, the 75 mm shift, the 50 g
head and the inclined table. The real-time run (`experiments realtime`) is make bench's (realtime_experiment):
real time on a shared machine gives a figure, not a verdict (issue 15). In process (ipcs_sim.simulate, the same
plant and controller library): the Table VI sweep and the maximum-operation-angle search. The assertions are
physical properties of the runs (balanced, recovered, the sign of the undershoot, the ordering of Table
VI), with bounds taken from the controller's own configuration, the encoders' resolution and the paper's
settings (ipcs_experiments/data/paper_results.yaml).

Three properties the paper reports are not reproduced by the
current controller on the simulated rig; they are strict xfails with the measured reason
(docs/experiments.md, "Measured"): they fail the suite as soon as they start to hold, so that the
mark is removed.
"""

from __future__ import annotations

import math

import pytest

from ipcs_control.design import controller_config
from ipcs_experiments import definitions as sc
from ipcs_experiments import metrics as m
from ipcs_experiments import registry
from ipcs_experiments.paper_results import load_paper_results
from ipcs_experiments.results import ExperimentResult

pytestmark = [pytest.mark.integration, pytest.mark.slow]

SWITCHING = controller_config()["switching"]
PAPER = load_paper_results()

NOT_REPRODUCED = {
    "table_vi": "measured (the defaults of 2026-12-18, 6 s after 5 s): full compensation 0.78 / 0.74 mm, H-inf "
                "alone 0.69 / 0.65 mm, both 0.05 / 0.05 deg; with 8 s then 10 s (experiments table_vi) H-inf + "
                "Tustin 0.03 / 0.14 mm against full 0.40 / 0.43 mm: every row within a count and half a "
                "millimetre, too close to rank (docs/experiments.md)",
    "compensation": "measured (W2 = diag(400, 360), the default since 2026-12-18; 6 s after 5 s): H-inf alone "
                    "0.69 / 0.65 mm, full compensation 0.78 / 0.74 mm, both 0.05 / 0.05 deg (one count). With this "
                    "design the law holds the rod within a count without compensation; over 30 s (3 starts, true "
                    "state) every row stays within 0.6 mm: H-inf alone max 0.57 / 0.18 mm, full 0.32 / 0.24 mm "
                    "(docs/control.md section 0)",
    "moa": "measured (the defaults of 2026-12-18, experiments moa: 1 deg steps, then 0.25 deg): hybrid 9.25 / 8.75 "
           "deg against 10.50 / 10.75 deg for H-inf alone; from rest the FL catch at the DAC limit spends table, "
           "and the larger angle weight made H-inf the better catch; the constraint-aware catch (catch.law: mpc) is "
           "opt-in: against the wall clock on this machine its plans come back late (docs/control.md 5b)",
}


def progress(message: str) -> None:
    print(message, flush=True)


def run(name: str, out_dir, **options) -> ExperimentResult:
    """The registered experiment `name`, as `experiments NAME` runs it, with progress on stdout."""
    return registry.get(name)(out_dir, say=progress, **options)


def recorded(result: ExperimentResult) -> m.Trace:
    """The run was recorded and read back: a bag, every sample (the 500 Hz streams are published reliable
    with a 4 s history, the recorder subscribes reliable: a stalled recorder gets them re-sent), time zero
    at arming."""
    trace = result.traces["run"]
    assert result.bag is not None and (result.bag / "metadata.yaml").is_file()
    assert trace.completeness() == 1.0, f"only {100 * trace.completeness():.2f} % of the samples were recorded"
    assert trace.backend.startswith("full stack")
    return trace


# ---------------------------------------------------------------- 1. swing-up

def test_swing_up_from_the_stops_then_balance(tmp_path):
    result = run("swing_up", tmp_path)
    trace = recorded(result)
    start = trace.measured_state[trace.t <= 0.0][-1]
    assert abs(start[2]) == pytest.approx(sc.STOP_RAD, abs=math.radians(0.1)), "did not start on the stop"
    assert abs(start[3]) == pytest.approx(sc.STOP_RAD, abs=math.radians(0.1))
    assert all(abs(v) < 1e-3 for v in start[:2]), "the carts did not start at the centre of the table"
    up, final = result.data["swing_up"], result.data["balance"]
    assert up.hinf_time_s["x"] is not None and up.hinf_time_s["y"] is not None, "never reached the H-inf region"
    assert final.balanced, f"not balanced over the last 3 s: {final}"
    assert final.hinf_share > 0.99
    half_table_mm = 0.5e3 * sc.swing_up().params.hardware.table_travel_m
    assert max(result.data["excursion_mm"].values()) < half_table_mm, "a cart left the table"


# ---------------------------------------------------------------- 2. Table VI (in process)

@pytest.fixture(scope="module")
def table_vi_result(tmp_path_factory):
    """The seven strategies, each balancing from 1 deg off upright; errors over 6 s after 5 s."""
    result = run("table_vi", tmp_path_factory.mktemp("table_vi"), settle_s=5.0, window_s=6.0)
    faults = result.data["faults"]
    assert all(f is None for f in faults.values()), f"a strategy faulted while balancing: {faults}"
    return result


@pytest.fixture(scope="module")
def table_vi(table_vi_result):
    return table_vi_result.data["errors"]


def test_table_vi_report_shows_the_papers_values_beside_the_measured(table_vi_result):
    (header, rows), = table_vi_result.tables
    assert len(rows) == len(PAPER.table_vi)
    for row, (name, paper) in zip(rows, PAPER.table_vi.items()):
        measured = table_vi_result.data["errors"][name]
        assert row[0] == paper.label
        assert row[1] == f"{measured.theta_deg:.2f} / {measured.phi_deg:.2f}"
        assert row[2] == f"{paper.theta_deg:g} / {paper.phi_deg:g}" and row[4] == f"{paper.x_mm:g} / {paper.y_mm:g}"


@pytest.mark.xfail(strict=True, reason=NOT_REPRODUCED["compensation"])
def test_table_vi_compensation_helps(table_vi):
    full, none = table_vi["hinf_dob_tustin"], table_vi["hinf"]
    assert none.x_mm > full.x_mm and none.y_mm > full.y_mm
    assert none.theta_deg > full.theta_deg and none.phi_deg > full.phi_deg


@pytest.mark.xfail(strict=True, reason=NOT_REPRODUCED["table_vi"])
def test_table_vi_full_compensation_is_best(table_vi):
    full = table_vi["hinf_dob_tustin"]
    for name, e in table_vi.items():
        if name == "hinf_dob_tustin":
            continue
        assert full.x_mm <= e.x_mm and full.y_mm <= e.y_mm, \
            f"{name} has smaller position errors ({e.x_mm:.2f}/{e.y_mm:.2f} mm) than full compensation " \
            f"({full.x_mm:.2f}/{full.y_mm:.2f} mm)"
        assert full.theta_deg <= e.theta_deg + sc.DEG_PER_COUNT and full.phi_deg <= e.phi_deg + sc.DEG_PER_COUNT, \
            f"{name} has smaller angle errors than full compensation"


def test_table_vi_coulomb_is_the_most_important_term(table_vi):
    without_coulomb = table_vi["hinf_tustin_no_coulomb"]
    for name in ("hinf_tustin_no_viscous", "hinf_tustin_no_stribeck"):
        other = table_vi[name]
        assert without_coulomb.x_mm + without_coulomb.y_mm > other.x_mm + other.y_mm, \
            f"dropping Coulomb costs less position error than {name}"
        assert without_coulomb.theta_deg + without_coulomb.phi_deg >= other.theta_deg + other.phi_deg


# ---------------------------------------------------------------- 3. maximum operation angle (in process)

@pytest.fixture(scope="module")
def moa(tmp_path_factory):
    result = run("moa", tmp_path_factory.mktemp("moa"), step_deg=2.0, resolution_deg=0.5)
    return result.data["moa_deg"]


def test_moa_of_hinf_alone_is_bounded_by_its_fault_angle(moa):
    for axis in ("x", "y"):
        assert moa[("hinf_only", axis)] > 0.0, f"H-inf alone recovers from no angle on {axis}"
        assert moa[("hinf_only", axis)] <= SWITCHING["fault_deg"]


@pytest.mark.xfail(strict=True, reason=NOT_REPRODUCED["moa"])
def test_moa_of_the_hybrid_controller_is_larger(moa):
    for axis in ("x", "y"):
        assert moa[("hybrid", axis)] > moa[("hinf_only", axis)], \
            f"{axis}: hybrid MOA {moa[('hybrid', axis)]} deg not above H-inf alone {moa[('hinf_only', axis)]} deg"


# ---------------------------------------------------------------- 4. battery impacts

@pytest.fixture(scope="module")
def impacts(tmp_path_factory):
    return run("impacts", tmp_path_factory.mktemp("impacts"), tolerance=False)


def test_battery_impact_reaches_the_rod(impacts):
    trace = recorded(impacts)
    first = [e for e in trace.events if e.kind == "head_impulse"][0]
    assert first.axis == "x" and first.magnitude == pytest.approx(sc.BATTERY_IMPULSE_NS)
    # Sent ahead for its sample, the impulse lands on it exactly (lockstep, composed).
    assert first.time_s == pytest.approx(PAPER.battery_impact_times_s[0], abs=1e-9), "did not land on its sample"
    r = impacts.data["recoveries"][0]
    assert r.peak_angle_deg > r.band_deg + sc.DEG_PER_COUNT, "the impact did not move the rod"
    # Before the impact the rod is balanced.
    assert m.balance(trace, 0.0, SWITCHING["hinf_enter_deg"], end=first.time_s).balanced


def test_battery_impacts_recover(impacts):
    trace = impacts.traces["run"]
    assert [e.axis for e in trace.events if e.kind == "head_impulse"] == ["x", "y"]
    assert [e.time_s for e in trace.events] == pytest.approx(list(PAPER.battery_impact_times_s), abs=1e-9)
    assert trace.meta["configuration"] == "composed"
    for r in impacts.data["recoveries"]:
        assert r.recovery_time_s is not None, f"no recovery from the impact at {r.time_s:.2f} s " \
                                              f"(peak {r.peak_angle_deg:.2f} deg)"
    assert impacts.data["balance"].balanced


# ---------------------------------------------------------------- 5. the 75 mm shift

def test_rapid_shift_shows_the_non_minimum_phase_undershoot(tmp_path):
    result = run("shift", tmp_path, back_s=5.4, duration_s=8.0)
    recorded(result)
    first = [u for u in result.data["undershoots"] if u.time_s < 5.0]
    assert sorted(u.axis for u in first) == ["x", "y"]
    for u in first:
        assert u.time_s == pytest.approx(PAPER.shift_undershoot_times_s[0], abs=1e-9)   # on its sample
        assert u.setpoint_step_mm == pytest.approx(-PAPER.shift_mm) and u.step_mm < 0
        # The cart first moves the other way: against the step, beyond its motion before the step.
        assert u.undershoot_mm > max(u.pre_step_ptp_mm, sc.MM_PER_COUNT), \
            f"{u.axis}: no undershoot ({u.undershoot_mm:.4f} mm)"
        assert u.undershoot_time_s < 0.75
    assert result.data["balance"].balanced


# ---------------------------------------------------------------- 6. the 50 g head

@pytest.fixture(scope="module")
def head_50g(tmp_path_factory):
    return run("head_50g", tmp_path_factory.mktemp("head_50g"), duration_s=6.0)


def test_50g_head_balances_with_the_same_controller(head_50g):
    recorded(head_50g)
    assert head_50g.data["before"].balanced, f"not balanced before the impact: {head_50g.data['before']}"


def test_50g_head_survives_the_battery(head_50g):
    """A strict xfail until issue 12's defaults (the same controller recovers the 50 g head from the 0.0405 N s
    battery since then: measured 2026-12-17, full stack, lockstep)."""
    assert head_50g.data["balance"].balanced, "the 50 g head fell after the battery impact"


# ---------------------------------------------------------------- 7. the inclined table

def test_inclined_table_balances_and_steps(tmp_path):
    result = run("inclined", tmp_path)
    trace = recorded(result)
    assert result.data["balance"].balanced, "fell on the 10 deg incline"
    # The cart holds its place against the k0x g sin(10 deg) pull downhill: it does not run off the table.
    assert m.nanmax_abs(trace.measured_state[:, 0]) < 0.15
    levels = [lv for lv in result.data["levels"] if lv.setpoint_mm > 0]
    assert len(levels) == 5 and all(b.setpoint_mm > a.setpoint_mm for a, b in zip(levels, levels[1:]))
