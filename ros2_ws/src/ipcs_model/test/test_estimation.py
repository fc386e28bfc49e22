"""Alpha-beta state estimation: design criterion, transient and noise behaviour, the counts -> SI map."""

import math

import numpy as np
import pytest

from ipcs_model.estimation import (
    CLOSED_LOOP_BANDWIDTH_RAD_S,
    RATE_PHASE_LAG_DEG,
    AlphaBetaFilter,
    StateEstimator,
    bandwidth_for_rate_lag,
    critically_damped_gains,
    noise_gains,
)
from ipcs_model.params import load_rig_params

PARAMS = load_rig_params()
T = PARAMS.sample_time_s
ALPHA, BETA = critically_damped_gains(bandwidth_for_rate_lag(), T)


def run(filt, measurements):
    return np.array([filt.update(z) for z in measurements])


def fresh(alpha=ALPHA, beta=BETA):
    f = AlphaBetaFilter(T, alpha, beta)
    f.reset(0.0)
    return f


def test_gains_put_a_double_pole_at_the_bandwidth():
    w = 150.0
    alpha, beta = critically_damped_gains(w, T)
    poles = np.roots([1.0, -(2.0 - alpha - beta), 1.0 - alpha])
    assert np.allclose(poles, math.exp(-w * T), atol=1e-6)


def test_bandwidth_gives_the_rate_phase_budget_in_continuous_time():
    w = bandwidth_for_rate_lag(CLOSED_LOOP_BANDWIDTH_RAD_S, RATE_PHASE_LAG_DEG)
    s = 1j * CLOSED_LOOP_BANDWIDTH_RAD_S
    lag = -math.degrees(np.angle(w ** 2 / (s + w) ** 2))
    assert lag == pytest.approx(RATE_PHASE_LAG_DEG, rel=1e-9)


def test_default_estimator_uses_the_documented_criterion():
    est = StateEstimator(PARAMS)
    assert (est.alpha, est.beta) == pytest.approx((ALPHA, BETA))


def test_discrete_filter_meets_the_rate_lag_at_the_loop_bandwidth():
    w = CLOSED_LOOP_BANDWIDTH_RAD_S
    t = np.arange(1, 8000) * T
    f = AlphaBetaFilter(T, ALPHA, BETA)
    f.reset(0.0, w)
    out = run(f, np.sin(w * t))[2000:]
    tt = t[2000:]
    rate = out[:, 1] / w
    lag = math.degrees(math.atan2(np.dot(rate, np.sin(w * tt)), np.dot(rate, np.cos(w * tt))))
    # The continuous design allows 10 deg; the discrete filter must not be worse by more than a degree.
    assert 0 < lag < RATE_PHASE_LAG_DEG + 1.0
    position_lag = -math.degrees(math.atan2(np.dot(out[:, 0], np.cos(w * tt)), np.dot(out[:, 0], np.sin(w * tt))))
    assert abs(position_lag) < 1.0


def test_ramp_is_tracked_without_steady_state_error():
    rate = 0.37
    out = run(fresh(), rate * T * np.arange(1, 300))
    assert out[-1, 0] == pytest.approx(rate * T * 299, abs=1e-12)
    assert out[-1, 1] == pytest.approx(rate, rel=1e-9)


def test_constant_acceleration_lags_match_theory():
    a = 2.5
    k = np.arange(1, 600)
    out = run(fresh(), 0.5 * a * (k * T) ** 2)
    assert 0.5 * a * (k[-1] * T) ** 2 - out[-1, 0] == pytest.approx((1 - ALPHA) * a * T ** 2 / BETA, rel=1e-6)
    assert a * k[-1] * T - out[-1, 1] == pytest.approx(a * T * (ALPHA / BETA - 0.5), rel=1e-6)


def test_step_response_rate_never_reverses_and_position_overshoots_once():
    out = run(fresh(), np.ones(80))
    assert np.all(out[:, 1] >= 0.0)
    turns = np.sum(np.diff(np.sign(np.diff(out[:, 0]))) != 0)
    assert turns == 1 and abs(out[-1, 0] - 1.0) < 1e-3


def test_benedict_bordner_gains_would_ring():
    """The contrast that justifies critical damping: with beta = alpha^2/(2 - alpha) the rate reverses."""
    out = run(fresh(ALPHA, ALPHA ** 2 / (2 - ALPHA)), np.ones(80))
    assert np.any(out[:, 1] < 0.0)


def test_white_noise_gains_match_theory():
    rng = np.random.default_rng(7)
    out = run(fresh(), rng.standard_normal(60000))[200:]
    position_gain, rate_gain = noise_gains(ALPHA, BETA, T)
    assert np.std(out[:, 0]) == pytest.approx(position_gain, rel=0.03)
    assert np.std(out[:, 1]) == pytest.approx(rate_gain, rel=0.03)


def test_lost_samples_are_bridged_by_prediction():
    rate = -0.2
    f = fresh()
    run(f, rate * T * np.arange(1, 200))
    position, estimated_rate = f.update(rate * T * 204, steps=5)
    assert position == pytest.approx(rate * T * 204, abs=1e-12) and estimated_rate == pytest.approx(rate)


def test_first_update_initialises_at_rest():
    f = AlphaBetaFilter(T, ALPHA, BETA)
    assert f.update(3.0) == (3.0, 0.0)


def test_counts_scale_to_the_papers_resolution():
    est = StateEstimator(PARAMS)
    # Paper: 1.25 um per cart count, 0.05 deg per pendulum count.
    state = est.reset([800, -800, 20, -3600])
    assert state[:4] == pytest.approx([1.0e-3, -1.0e-3, math.radians(1.0), -math.pi])
    assert np.all(state[4:] == 0.0)


def test_state_order_follows_the_convention():
    est = StateEstimator(PARAMS)
    est.reset([0, 0, 0, 0])
    for k in range(1, 200):
        state = est.update([0, 0, 0, k])      # phi only, one count per sample
    assert np.count_nonzero(state) == 2 and state[3] != 0 and state[7] > 0
    assert state[7] == pytest.approx(2 * math.pi / PARAMS.hardware.angle_counts_per_rev / T)


def test_alpha_alone_gets_a_critically_damped_beta():
    est = StateEstimator(PARAMS, alpha=0.3)
    poles = np.roots([1.0, -(2.0 - est.alpha - est.beta), 1.0 - est.alpha])
    assert poles[0] == pytest.approx(poles[1], abs=1e-6)


@pytest.mark.parametrize("dt, alpha, beta, match", [
    (0.0, 0.5, 0.1, "dt"),
    (T, 0.0, 0.1, "alpha"),
    (T, 2.0, 0.1, "alpha"),
    (T, 1.5, 1.0, "beta"),
    (T, 0.5, 0.0, "beta"),
])
def test_unstable_or_meaningless_gains_are_refused(dt, alpha, beta, match):
    with pytest.raises(ValueError, match=match):
        AlphaBetaFilter(dt, alpha, beta)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="0 < alpha < 1"):
        StateEstimator(PARAMS, alpha=1.2)
    with pytest.raises(ValueError, match="4 encoder counts"):
        StateEstimator(PARAMS).update([1, 2, 3])
    with pytest.raises(ValueError, match="bandwidth"):
        critically_damped_gains(-1.0, T)
