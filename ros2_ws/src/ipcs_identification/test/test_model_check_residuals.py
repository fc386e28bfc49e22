"""The equation error: its smoothing kernel, its model pieces against the plant's, and its size on data."""

from dataclasses import replace

import numpy as np
import pytest

from ipcs_identification.model_check import simulated_recordings
from ipcs_identification.model_check.residuals import (
    EquationError,
    Kernel,
    cart_spring_forces,
    direction_from_counts,
    drive_side,
    driver_volts,
)
from ipcs_model import actuator
from ipcs_model.params import load_rig_params
from ipcs_sim.plant import RigPlant
from ipcs_sim.scenario import Scenario
from ipcs_sim.simulate import simulate

P = load_rig_params()
DT = P.sample_time_s


def test_kernel_turns_positions_into_exact_accelerations():
    k = Kernel(DT, 0.05)
    s = np.arange(-k.n, k.n + 1) * DT
    for c0, c1, c2, c3 in [(0.3, -0.2, 1.7, 0.0), (-0.1, 0.05, -4.0, 9.0)]:
        x = c0 + c1 * s + c2 * s ** 2 + c3 * s ** 3          # x'' at s = 0 is 2 c2
        assert np.dot(k.k2, x) == pytest.approx(2 * c2, rel=1e-9, abs=1e-9)
    assert k.k.sum() == pytest.approx(1.0, abs=1e-8)


def test_the_joint_sign_follows_the_counts_through_a_stay_and_turns_in_its_middle():
    step = 0.01
    assert direction_from_counts(step * np.array([0, 0, 1, 1, 1, 1, 1, 0, 0]), step).tolist() == \
        [1, 1, 1, 1, 0, -1, -1, -1, -1]
    assert direction_from_counts(step * np.array([3, 3, 2, 2, 2, 1, 1]), step).tolist() == [-1] * 7
    # A slow swing (0.03 counts per sample at most): the rate estimate is zero on most samples, the
    # counts still tell the way the joint moves everywhere but next to the turns.
    t = np.arange(0.0, 4.0, DT)
    angle = step * np.round(5.0 * np.sin(np.pi * t))
    agree = direction_from_counts(angle, step) == np.sign(np.cos(np.pi * t))
    assert np.mean(agree) > 0.95


@pytest.mark.parametrize("delay", [0.0, 0.0007, 0.002, 0.0053])
def test_held_weights_integrate_the_kernel_over_each_hold(delay):
    k = Kernel(DT, 0.04)
    w, m0 = k.held_weights(delay)
    assert w.sum() == pytest.approx(1.0, abs=1e-12)
    # A held step from sample 0 on, delayed: K * F at t = 0 is the kernel's area beyond the delay.
    m = m0 + np.arange(len(w))
    assert w[m <= 0].sum() == pytest.approx(1.0 - k.cumulative(np.array([delay]))[0], abs=1e-12)


def test_spring_and_cogging_law_is_the_plants():
    params = P.with_changes(imperfections=replace(P.imperfections, y=replace(
        P.imperfections.y, cable_spring_n_per_m=37.0, cogging_amplitude_n=0.8, cogging_period_m=0.0041)))
    plant = RigPlant(params)
    x = np.random.default_rng(3).uniform(-0.15, 0.15, 50)
    ours = cart_spring_forces(params, "y", x)
    theirs = [plant._cart_extra(1, float(v), 0.0) for v in x]
    np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12)


def test_drive_law_is_the_actuator_models():
    imp = replace(P.imperfections.x, dac_offset_v=0.037, dac_deadzone_v=0.061)
    u = np.random.default_rng(4).uniform(-0.5, 0.5, 200)
    np.testing.assert_allclose(driver_volts(imp, u), [actuator.driver_input_volts(imp, v) for v in u])


def test_backlash_side_matches_the_plants_encoder():
    """The plant's encoder leads the cart by half the play on the side of the last nonzero drive force."""
    width = 40e-6
    params = P.with_changes(imperfections=replace(P.imperfections, x=replace(P.imperfections.x, backlash_m=width)))
    plant = RigPlant(params)
    plant.reset()
    rng = np.random.default_rng(5)
    volts = np.repeat(rng.choice([-0.4, 0.0, 0.35], 60), 3)
    lead = []
    for v in volts:
        counts = plant.step((actuator.volts_to_code(params, v), 0))
        lead.append(counts[0] * 1.25e-6 - plant.state[0])
    side = drive_side(params, "x", volts)
    np.testing.assert_allclose(lead, 0.5 * width * side, atol=0.7e-6)   # quantisation: half a count


def closed_loop(truth, seconds=12.0, seed=21):
    scenario = simulated_recordings.balancing_scenario(truth, seconds, seed)
    result = simulate(simulated_recordings.LqrBalancer(P), scenario, seconds, seed)
    return simulated_recordings.recording_from_sim(result, P)


@pytest.fixture(scope="module")
def clean_ee():
    return EquationError(closed_loop(P), P)


def test_nominal_model_explains_clean_closed_loop_data(clean_ee):
    ee = clean_ee
    r = np.sqrt(np.mean(ee.baseline ** 2, axis=0))
    signal = np.sqrt(np.mean(ee.measured ** 2, axis=0))
    # What is left is the quantisation of the encoders and the unknowable timing of friction reversals.
    assert np.all(r[:2] < 0.1 * signal[:2]), (r, signal)
    assert np.all(r[2:] < 0.5 * signal[2:]), (r, signal)


def test_a_windows_residual_is_the_whole_recordings_on_its_samples(clean_ee):
    """The intervals' per-block refits run on windows: every term there must equal the whole analysis's."""
    ee = clean_ee
    imp = P.imperfections
    other = P.with_changes(imperfections=replace(
        imp, input_delay_s=0.004, encoder_offset_rad={"theta": 0.002, "phi": -0.001},
        x=replace(imp.x, dac_offset_v=0.03, dac_deadzone_v=0.02), y=replace(imp.y, cable_spring_n_per_m=20.0)))
    lead = np.zeros((ee.rec.n, 2))
    lead[:, 1] = 0.5 * np.concatenate([[0.0], ee.drive_side(P, "y")[:-1]])
    whole_other = ee.residual(other)
    whole_moved = ee.with_cart_positions(ee.q[:, :2] - 2e-5 * lead).residual(P)
    for rows in (np.arange(0, 300), np.arange(len(ee.out) // 2, len(ee.out) // 2 + 400),
                 np.arange(len(ee.out) - 250, len(ee.out))):
        window, span = ee.window(rows)
        assert span == slice(int(rows[0]), int(rows[-1]) + 1)
        np.testing.assert_array_equal(window.rec.t[window.out], ee.t[span])
        np.testing.assert_array_equal(window.residual(other), whole_other[span])
        np.testing.assert_array_equal(window.drive_side(P, "y"), ee.drive_side(P, "y")[window.rec.first:][
            :window.rec.n])
        moved = window.with_cart_positions(window.q[:, :2] - 2e-5 * lead[window.rec.first:][:window.rec.n])
        np.testing.assert_array_equal(moved.residual(P), whole_moved[span])
        inner, inner_span = window.window(np.arange(50, 120))
        np.testing.assert_array_equal(inner.residual(other), whole_other[span][inner_span])


class PushBelowStiction:
    """X driven back and forth, Y pushed with 60 % of its breakaway force: Y never moves."""

    def step(self, t, state, setpoint):
        return [3.0 * np.sin(2 * np.pi * 0.7 * t), 0.6 * P.cart["y"].friction.positive.stiction_n]


def test_a_stuck_cart_leaves_no_residual():
    stop = np.radians(P.pendulum.stop_angle_deg)
    scenario = Scenario(params=P, initial_state=(0, 0, stop, stop, 0, 0, 0, 0))
    result = simulate(PushBelowStiction(), scenario, 8.0, 1)
    ee = EquationError(simulated_recordings.recording_from_sim(result, P, cart_only=True), P)
    assert ee.stuck[:, 1].all() and not ee.stuck[:, 0].all()
    # the static friction takes the whole push: nothing is left on Y, and X is explained as well
    assert np.max(np.abs(ee.baseline[:, 1])) * ee.force_scale[1] < 1e-9
    moving = ee.friction_uncertainty[:, 0] == 0
    assert np.sqrt(np.mean(ee.baseline[moving, 0] ** 2)) < 0.01 * np.sqrt(np.mean(ee.measured[moving, 0] ** 2))


def test_residual_shows_a_dac_offset_as_the_force_it_makes():
    offset = 0.08
    truth = P.with_changes(imperfections=replace(P.imperfections, y=replace(P.imperfections.y, dac_offset_v=offset)))
    ee = EquationError(closed_loop(truth), P)
    moving = ee.moving("y")[ee.out] & (ee.friction_uncertainty[:, 1] == 0)
    mean_force = np.mean(ee.baseline[moving, 1]) * ee.force_scale[1]
    assert mean_force == pytest.approx(P.cart["y"].servo_gain_n_per_v * offset, rel=0.1)
    # and the model with the offset removes it
    fixed = ee.residual(truth)
    assert abs(np.mean(fixed[moving, 1]) * ee.force_scale[1]) < 0.1 * abs(mean_force)
