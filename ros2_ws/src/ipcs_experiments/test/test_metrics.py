"""The experiments' metrics (ipcs_experiments.metrics) on synthetic traces whose answers follow analytically."""

import math

import numpy as np
import pytest

from ipcs_experiments import metrics as m

DT = 0.002


def make_trace(seconds=10.0, angle=None, position=None, setpoint=None, laws=None, events=()):
    """A trace whose measured and true states carry `angle(t)` on both angles and `position(t)` on both carts."""
    t = np.arange(int(round(seconds / DT))) * DT
    n = len(t)
    state = np.zeros((n, 8))
    if angle is not None:
        state[:, 2] = state[:, 3] = angle(t)
    if position is not None:
        state[:, 0] = state[:, 1] = position(t)
    sp = np.zeros((n, 2)) if setpoint is None else np.column_stack([setpoint(t), setpoint(t)])
    law = np.full((n, 2), float(m.LAW_HINF)) if laws is None else laws(t)
    return m.Trace(t, state, state.copy(), np.zeros((n, 2)), np.zeros((n, 2)), law, sp, list(events), "synthetic")


def test_trace_rejects_bad_shapes_and_times():
    t = np.arange(10) * DT
    good = (np.zeros((10, 8)), np.zeros((10, 8))) + tuple(np.zeros((10, 2)) for _ in range(4))
    with pytest.raises(ValueError, match="true_state must have shape"):
        m.Trace(t, np.zeros((9, 8)), *good[1:])
    with pytest.raises(ValueError, match="strictly increasing"):
        m.Trace(t[::-1], *good)


def test_steady_state_is_the_largest_error_in_the_window():
    amplitude, offset = math.radians(0.3), 0.004
    trace = make_trace(angle=lambda t: amplitude * np.sin(2 * np.pi * 1.3 * t) * (t >= 2.0),
                       position=lambda t: offset + 0.002 * np.cos(2 * np.pi * 0.7 * t),
                       setpoint=lambda t: 0.001 + 0 * t)
    ss = m.steady_state_errors(trace, 2.0)
    assert ss.theta_deg == pytest.approx(0.3, rel=1e-3) and ss.phi_deg == pytest.approx(0.3, rel=1e-3)
    # |0.004 + 0.002 cos - 0.001| peaks at 5 mm
    assert ss.x_mm == pytest.approx(5.0, rel=1e-3) and ss.y_mm == pytest.approx(5.0, rel=1e-3)
    assert math.isnan(m.steady_state_errors(trace, 20.0).x_mm)


def test_settle_time_of_a_decay():
    tau, band = 0.4, 0.05
    t = np.arange(5000) * DT
    expected = tau * math.log(1.0 / band)
    settled = m.settle_time(t, np.exp(-t / tau), band, hold_s=1.0)
    assert settled == pytest.approx(expected, abs=DT)
    assert m.settle_time(t, 1.0 + 0 * t, band) is None
    # Inside the band only briefly (shorter than hold_s): not settled then.
    blip = np.where((t > 1.0) & (t < 1.5), 0.0, 1.0)
    assert m.settle_time(t, blip, band, hold_s=1.0) is None
    # A gap in the recording (NaN) is neither in nor out of the band.
    gapped = np.where((t > 3.0) & (t < 3.1), np.nan, np.exp(-t / tau))
    assert m.settle_time(t, gapped, band, hold_s=1.0) == pytest.approx(expected, abs=DT)
    with pytest.raises(ValueError, match="band"):
        m.settle_time(t, t, -1.0)


def test_balance_needs_small_angles_and_no_fault():
    small = make_trace(angle=lambda t: math.radians(0.5) * np.sin(t))
    assert m.balance(small, 1.0, bound_deg=1.0).balanced
    assert not m.balance(small, 1.0, bound_deg=0.4).balanced
    fault = make_trace(angle=lambda t: 0 * t, laws=lambda t: np.column_stack([np.where(t > 3, m.LAW_FAULT, 3)] * 2))
    result = m.balance(fault, 5.0, bound_deg=1.0)
    assert not result.balanced and result.fault_time_s == pytest.approx(3.0, abs=1.5 * DT)
    assert m.balance(fault, 1.0, bound_deg=1.0, end=2.9).balanced, "a later fault does not undo an earlier balance"
    beyond = m.balance(small, 50.0, bound_deg=1.0)
    assert not beyond.balanced and math.isnan(beyond.max_angle_deg)
    # A few unrecorded samples (NaN) do not decide; a mostly unrecorded window does not prove balance.
    gaps = make_trace(angle=lambda t: np.where((t > 4.0) & (t < 4.2), np.nan, 0.001 * np.sin(t)))
    assert m.balance(gaps, 1.0, bound_deg=1.0).balanced
    assert m.balance(gaps, 1.0, bound_deg=1.0).coverage == pytest.approx(1 - 0.2 / 9.0, abs=1e-3)
    mostly_gaps = make_trace(angle=lambda t: np.where(t > 2.0, np.nan, 0.0))
    assert not m.balance(mostly_gaps, 1.0, bound_deg=1.0).balanced


def test_swing_up_times_follow_the_law_and_the_angle():
    takeover = 2.5
    trace = make_trace(angle=lambda t: math.radians(18.0) * np.exp(-t),
                       laws=lambda t: np.column_stack([np.where(t >= takeover, 3, 1)] * 2))
    up = m.swing_up(trace, band_deg=3.0)
    assert up.hinf_time_s["x"] == pytest.approx(takeover, abs=DT)
    assert up.settle_time_s["y"] == pytest.approx(math.log(18.0 / 3.0), abs=DT)
    assert up.time_s == pytest.approx(math.log(6.0), abs=DT)


def test_recovery_of_a_damped_oscillation():
    t0, peak_rate, zeta, wn = 2.0, 1.0, 0.3, 6.0
    wd = wn * math.sqrt(1 - zeta ** 2)

    def angle(t):
        s = np.clip(t - t0, 0, None)
        return np.where(t >= t0, peak_rate / wd * np.exp(-zeta * wn * s) * np.sin(wd * s), 0.0)

    trace = make_trace(seconds=8.0, angle=angle)
    margin = math.radians(0.05)
    r = m.recovery(trace, t0, "x", margin_rad=margin)
    # Peak of e^{-a s} sin(wd s): tan(wd s) = wd / a.
    a = zeta * wn
    s_peak = math.atan2(wd, a) / wd
    assert r.peak_time_s == pytest.approx(s_peak, abs=DT)
    assert r.peak_angle_deg == pytest.approx(math.degrees(peak_rate / wd * math.exp(-a * s_peak)
                                                          * math.sin(wd * s_peak)), rel=1e-3)
    # The envelope enters the band (the pre-impact band is 0, so one count) at ln(A / band) / a.
    envelope_exit = math.log(peak_rate / wd / margin) / a
    assert r.recovery_time_s is not None and r.recovery_time_s <= envelope_exit + DT
    assert r.band_deg == pytest.approx(0.05)
    never = m.recovery(make_trace(seconds=8.0, angle=lambda t: np.where(t > t0, 0.1, 0.0)), t0, "y")
    assert never.recovery_time_s is None


def test_undershoot_of_a_non_minimum_phase_step():
    step_t, dip, dip_time, step = 1.0, 0.003, 0.2, -0.075

    def position(t):
        s = t - step_t
        first = np.where((s >= 0) & (s < 2 * dip_time), dip * np.sin(np.pi * s / (2 * dip_time)), 0.0)
        ramp = np.where(s >= 2 * dip_time, step * np.clip((s - 2 * dip_time) / 0.5, 0, 1), 0.0)
        return first + ramp

    trace = make_trace(seconds=6.0, position=position, setpoint=lambda t: np.where(t >= step_t, step, 0.0))
    u = m.undershoot(trace, step_t, "x")
    assert u.step_mm == pytest.approx(-75.0) and u.setpoint_step_mm == pytest.approx(-75.0)
    assert u.undershoot_mm == pytest.approx(3.0, rel=1e-3)
    assert u.undershoot_time_s == pytest.approx(dip_time, abs=DT)
    assert u.final_error_mm == pytest.approx(0.0, abs=1e-9)
    # A minimum-phase step (straight there) has none.
    direct = make_trace(seconds=6.0, position=lambda t: np.where(t >= step_t, step * np.clip(t - step_t, 0, 1), 0.0),
                        setpoint=lambda t: np.where(t >= step_t, step, 0.0))
    assert m.undershoot(direct, step_t, "y").undershoot_mm == 0.0
    with pytest.raises(ValueError, match="no setpoint step"):
        m.undershoot(make_trace(), 1.0, "x")


def test_tracking_levels_average_each_setpoint():
    levels_sp = [0.0, 1e-4, 2e-4]
    offset = 3e-5

    def setpoint(t):
        return np.select([t < 1.0, t < 2.0], levels_sp[:2], levels_sp[2])

    trace = make_trace(seconds=3.0, position=lambda t: setpoint(t) + offset, setpoint=setpoint)
    levels = m.tracking_levels(trace, "x")
    assert [round(lv.setpoint_mm, 6) for lv in levels] == [0.0, 0.1, 0.2]
    assert all(lv.error_mm == pytest.approx(1e3 * offset) for lv in levels)


def test_loop_statistics_parse_the_nodes_diagnostics():
    rig = {"ticks": "30000", "command_after_tick_p50_us": "640.0", "command_after_tick_p99_us": "1510.5",
           "late_ticks": "3", "card_watchdog_trips": "0"}
    driver = {"late_cycles": "2", "watchdog_trips": "1", "fall_trips": "1", "lost_samples": "0"}
    stats = m.loop_statistics(rig, driver, {"compute_time_p99_us": "bogus"})
    assert stats.samples == 30000 and stats.latency_p99_us == 1510.5 and stats.late_ticks == 3
    assert stats.watchdog_trips == 1 and stats.faults == 2
    assert math.isnan(stats.compute_p99_us) and math.isnan(stats.latency_max_us)


def test_impact_recoveries_take_the_band_from_before_each_impact_and_before_the_next():
    first, second, zeta, wn, kick = 2.0, 6.0, 0.7, 8.0, 0.3
    wd = wn * math.sqrt(1 - zeta ** 2)

    def ring(t, t0):
        s = np.clip(t - t0, 0, None)
        return np.where(t >= t0, kick / wd * np.exp(-zeta * wn * s) * np.sin(wd * s), 0.0)

    events = [m.AppliedEvent(first, "head_impulse", "x", 0.04), m.AppliedEvent(second, "head_impulse", "y", 0.04),
              m.AppliedEvent(4.0, "cart_force", "x", 1.0, 0.1)]
    trace = make_trace(seconds=10.0, angle=lambda t: ring(t, first) + ring(t, second), events=events)
    count = math.radians(0.05)
    recoveries = m.impact_recoveries(trace, 10.0, count)
    assert [(r.time_s, r.axis) for r in recoveries] == [(first, "x"), (second, "y")], "cart forces are not impacts"
    for r in recoveries:
        assert r.band_deg == pytest.approx(0.05, abs=1e-3), "at rest before and after: the band is one count"
        assert r.recovery_time_s is not None and r.recovery_time_s < math.log(kick / wd / count) / (zeta * wn) + DT
    # A limit cycle the impact leaves behind widens the band to it: recovered means back to that.
    cycle = math.radians(0.2)
    cycling = make_trace(seconds=10.0, angle=lambda t: ring(t, first) + cycle * np.sin(2 * np.pi * t) * (t >= first),
                         events=events[:1])
    (r,) = m.impact_recoveries(cycling, 10.0, count)
    assert r.band_deg == pytest.approx(0.25, abs=1e-3) and r.recovery_time_s is not None


def test_setpoint_undershoots_find_every_setpoint_change_per_axis():
    dip, step_mm = 0.002, -75.0

    def position(t):
        moving = (t >= 2.0) & (t < 2.4)
        return np.where(moving, dip * np.sin(np.pi * (t - 2.0) / 0.4), 0.0) + np.where(t >= 2.4, 1e-3 * step_mm, 0.0)

    trace = make_trace(seconds=5.0, position=position,
                       setpoint=lambda t: np.where(t >= 0.2, 0.0, 0.0) + np.where(t >= 2.0, 1e-3 * step_mm, 0.0))
    found = m.setpoint_undershoots(trace)
    assert [(u.time_s, u.axis) for u in found] == [(pytest.approx(2.0), "x"), (pytest.approx(2.0), "y")]
    assert all(u.undershoot_mm == pytest.approx(1e3 * dip, rel=1e-3) for u in found)
    assert all(u.setpoint_step_mm == pytest.approx(step_mm) for u in found)
    # A change in the first 0.25 s has too short a window before it: left out. One 0.4 s in (the paper's
    # shift, which the full stack records 0.1 s before arming) is measured against the 0.4 s there are.
    early = make_trace(seconds=3.0, setpoint=lambda t: np.where(t >= 0.2, 0.01, 0.0))
    assert m.setpoint_undershoots(early) == []
    later = make_trace(seconds=3.0, setpoint=lambda t: np.where(t >= 0.4, 0.01, 0.0))
    assert [(u.time_s, u.axis) for u in m.setpoint_undershoots(later)] == [(pytest.approx(0.4), "x"),
                                                                           (pytest.approx(0.4), "y")]
