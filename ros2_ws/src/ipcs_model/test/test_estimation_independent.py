"""The alpha-beta estimator against values that do not come from the module: the figures documented in
ros2_ws/src/ipcs_card/docs/card_protocol.md, closed forms worked by hand, a discrete Lyapunov equation
solved by scipy, and the filter's arithmetic after lost samples with a non-zero residual."""

import math

import numpy as np
import pytest
from scipy import linalg

from ipcs_model import estimation
from ipcs_model.params import load_rig_params

# Every name taken from the module under test is spelled estimation.NAME: the expected values here come from elsewhere.
PARAMS = load_rig_params()
T = PARAMS.sample_time_s


def test_default_gains_are_the_documented_figures():
    estimator = estimation.StateEstimator(PARAMS)
    assert estimator.alpha == pytest.approx(0.5992, abs=1e-4)     # card_protocol.md: alpha = 0.5992
    assert estimator.beta == pytest.approx(0.1347, abs=1e-4)      # beta = 0.1347
    assert estimation.bandwidth_for_rate_lag() == pytest.approx(228.6, abs=0.05)   # w = 20 / tan(5 deg)


def test_bandwidth_gives_the_asked_rate_phase_lag():
    w = estimation.bandwidth_for_rate_lag(closed_loop_rad_s=15.0, lag_deg=6.0)
    # phase of w^2 / (s + w)^2 at s = 15j is -2 atan(15 / w)
    assert math.degrees(2 * math.atan(15.0 / w)) == pytest.approx(6.0, rel=1e-12)


@pytest.mark.parametrize("bandwidth, dt", [(228.6, 0.002), (50.0, 0.01)])
def test_critically_damped_gains_put_a_double_pole_at_exp_minus_w_t(bandwidth, dt):
    alpha, beta = estimation.critically_damped_gains(bandwidth, dt)
    poles = np.roots([1.0, -(2.0 - alpha - beta), 1.0 - alpha])
    assert np.allclose(poles, math.exp(-bandwidth * dt), atol=1e-6)


@pytest.mark.parametrize("bandwidth, dt", [(0.0, 0.002), (100.0, 0.0), (-1.0, 0.002), (math.inf, 0.002)])
def test_critically_damped_gains_refuse_non_positive_or_infinite_inputs(bandwidth, dt):
    with pytest.raises(ValueError, match="alpha-beta gains"):
        estimation.critically_damped_gains(bandwidth, dt)


@pytest.mark.parametrize("alpha, beta", [(0.5992, 0.1347), (0.3, 0.05), (1.2, 0.6)])
def test_noise_gains_match_the_steady_state_covariance_from_a_lyapunov_equation(alpha, beta):
    dt = 0.002
    predict = np.array([[1.0, dt], [0.0, 1.0]])
    gain = np.array([[alpha], [beta / dt]])
    error_map = (np.eye(2) - gain @ np.array([[1.0, 0.0]])) @ predict
    covariance = linalg.solve_discrete_lyapunov(error_map, gain @ gain.T)
    position_std, rate_std = estimation.noise_gains(alpha, beta, dt)
    assert position_std == pytest.approx(math.sqrt(covariance[0, 0]), rel=1e-9)
    assert rate_std == pytest.approx(math.sqrt(covariance[1, 1]), rel=1e-9)


def test_documented_white_noise_figures():
    position_std, rate_std = estimation.noise_gains(0.5992, 0.1347, T)
    assert position_std == pytest.approx(0.68, abs=0.005) and rate_std == pytest.approx(75.3, abs=0.05)


def test_lost_samples_with_a_residual_follow_the_predict_correct_arithmetic():
    f = estimation.AlphaBetaFilter(0.002, alpha=0.5, beta=0.25)
    f.reset(1.0, rate=10.0)
    # predicted = 1 + 3 * 0.002 * 10 = 1.06; residual = 0.04; position = 1.06 + 0.5 * 0.04; rate = 10 + 125 * 0.04
    position, rate = f.update(1.1, steps=3)
    assert position == pytest.approx(1.08, abs=1e-12) and rate == pytest.approx(15.0, abs=1e-9)
    position, rate = f.update(1.1, steps=1)
    # predicted = 1.08 + 0.002 * 15 = 1.11; residual = -0.01
    assert position == pytest.approx(1.105, abs=1e-12) and rate == pytest.approx(13.75, abs=1e-9)


def test_the_first_update_takes_the_measurement_at_rest_whatever_the_steps():
    f = estimation.AlphaBetaFilter(0.002, alpha=0.5, beta=0.25)
    assert f.update(0.3, steps=5) == (0.3, 0.0)


def test_estimator_bridges_lost_samples_per_channel_with_a_residual():
    alpha, beta = 0.5, 0.25
    estimator = estimation.StateEstimator(PARAMS, alpha=alpha, beta=beta)
    metres_per_count = PARAMS.hardware.ball_screw_pitch_m / PARAMS.hardware.cart_counts_per_rev
    rad_per_count = 2 * math.pi / PARAMS.hardware.angle_counts_per_rev
    estimator.reset([0, 0, 0, 0])
    estimator.update([100, -100, 10, -10])               # residual r0 = z, position a z, rate b/T z
    state = estimator.update([400, -400, 40, -40], steps=3)
    for i, per_count in enumerate([metres_per_count, metres_per_count, rad_per_count, rad_per_count]):
        sign = 1 if i % 2 == 0 else -1
        z1, z2 = sign * (100 if i < 2 else 10) * per_count, sign * (400 if i < 2 else 40) * per_count
        p1, v1 = alpha * z1, beta / T * z1
        predicted = p1 + 3 * T * v1
        residual = z2 - predicted
        assert state[i] == pytest.approx(predicted + alpha * residual, rel=1e-12)
        assert state[4 + i] == pytest.approx(v1 + beta / T * residual, rel=1e-12)


def test_an_estimator_reset_is_at_rest_at_the_counts():
    estimator = estimation.StateEstimator(PARAMS)
    estimator.update([0, 0, 0, 0])
    estimator.update([50, 0, 0, 0])
    state = estimator.reset([8, -8, 72, -72])
    metres_per_count = PARAMS.hardware.ball_screw_pitch_m / PARAMS.hardware.cart_counts_per_rev
    assert state[0] == pytest.approx(8 * metres_per_count) and state[1] == pytest.approx(-8 * metres_per_count)
    assert state[2] == pytest.approx(math.radians(3.6)) and state[3] == pytest.approx(-math.radians(3.6))
    assert np.all(state[4:] == 0.0)


def test_alpha_alone_gives_the_critically_damped_beta():
    estimator = estimation.StateEstimator(PARAMS, alpha=0.75)
    assert estimator.beta == pytest.approx(0.25, rel=1e-12)     # (1 - sqrt(1 - 0.75))^2
    assert estimation.StateEstimator(PARAMS, alpha=0.75, beta=0.1).beta == 0.1


@pytest.mark.parametrize("alpha", [0.0, 1.0, -0.1])
def test_alpha_alone_outside_0_1_is_refused(alpha):
    with pytest.raises(ValueError, match="0 < alpha < 1"):
        estimation.StateEstimator(PARAMS, alpha=alpha)


@pytest.mark.parametrize("alpha, beta, ok", [
    (1.999, 0.001, True), (2.0, 0.001, False), (1e-9, 1e-9, True), (0.0, 0.1, False),
    (1.0, 1.999, True), (1.0, 2.0, False), (0.5, 0.0, False), (0.5, 2.9999, True), (0.5, 3.0, False),
])
def test_filter_gains_are_refused_exactly_outside_the_jury_conditions(alpha, beta, ok):
    if ok:
        assert estimation.AlphaBetaFilter(0.002, alpha, beta).alpha == alpha
    else:
        with pytest.raises(ValueError, match="0 < alpha < 2"):
            estimation.AlphaBetaFilter(0.002, alpha, beta)


@pytest.mark.parametrize("dt", [0.0, -0.002, math.nan, math.inf])
def test_filter_refuses_a_bad_sample_time(dt):
    with pytest.raises(ValueError, match="dt must be finite"):
        estimation.AlphaBetaFilter(dt, 0.5, 0.25)


@pytest.mark.parametrize("counts", [[1, 2, 3], [1, 2, 3, 4, 5], [[1, 2], [3, 4]]])
def test_counts_of_the_wrong_shape_are_refused(counts):
    with pytest.raises(ValueError, match="expected 4 encoder counts"):
        estimation.StateEstimator(PARAMS).update(counts)


def test_estimation_messages_are_exact():
    cases = [
        (lambda: estimation.critically_damped_gains(0.0, 0.002),
         "alpha-beta gains: bandwidth and dt must be finite and > 0, got 0.0, 0.002"),
        (lambda: estimation.AlphaBetaFilter(0.0, 0.5, 0.25), "alpha-beta filter: dt must be finite and > 0, got 0.0"),
        (lambda: estimation.AlphaBetaFilter(0.002, 2.5, 0.25),
         "alpha-beta filter: need 0 < alpha < 2 and 0 < beta < 4 - 2 alpha, got alpha=2.5, beta=0.25"),
        (lambda: estimation.StateEstimator(PARAMS, alpha=1.5),
         "state estimator: a critically damped beta needs 0 < alpha < 1, got 1.5"),
        (lambda: estimation.StateEstimator(PARAMS).counts_to_si([1, 2, 3]),
         "state estimator: expected 4 encoder counts, got shape (3,)"),
    ]
    for make, message in cases:
        with pytest.raises(ValueError) as info:
            make()
        assert str(info.value) == message


def test_a_new_filter_is_uninitialised_at_zero_and_reset_defaults_to_rest():
    f = estimation.AlphaBetaFilter(0.002, 0.5, 0.25)
    assert (f.position, f.rate, f.initialised) == (0.0, 0.0, False)
    f.reset(2.0)
    assert (f.position, f.rate, f.initialised) == (2.0, 0.0, True)
    assert f.update(2.1) == pytest.approx((2.05, 12.5))      # one step by default: residual 0.1


def test_estimator_update_defaults_to_one_step():
    a, b = estimation.StateEstimator(PARAMS), estimation.StateEstimator(PARAMS)
    for est in (a, b):
        est.update([0, 0, 0, 0])
        est.reset([0, 0, 0, 0])
    a.update([10, 10, 10, 10])
    b.update([10, 10, 10, 10], steps=1)
    assert np.array_equal(a.state, b.state)
    assert np.array_equal(estimation.StateEstimator(PARAMS, alpha=0.4, beta=0.1).state, np.zeros(8))


def test_gains_for_a_slow_bandwidth_below_one_rad_s():
    alpha, beta = estimation.critically_damped_gains(0.5, 0.002)
    r = math.exp(-0.001)
    assert alpha == pytest.approx(1 - r * r, rel=1e-12) and beta == pytest.approx((1 - r) ** 2, rel=1e-12)


def test_gains_refuse_a_pole_that_underflows():
    with pytest.raises(ValueError, match="alpha-beta gains"):
        estimation.critically_damped_gains(1e300, 1e10)          # w T overflows to inf
