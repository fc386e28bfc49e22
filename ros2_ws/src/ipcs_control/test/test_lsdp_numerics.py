"""The LSDP module's numerical helpers against independent values: peak_gain against closed-form resonance
peaks and a dense scipy frequency response, the inverse of a sampled system, and the observer anti-windup
(DiscreteController with a gain, observer_anti_windup_gain) against the update written out in numpy and a
Riccati difference equation iterated to its steady state."""

import numpy as np
import pytest
from scipy import linalg, signal

from ipcs_control import lsdp


def second_order(wn_rad_s: float, zeta: float) -> lsdp.StateSpace:
    """wn^2 / (s^2 + 2 zeta wn s + wn^2), whose peak is 1 / (2 zeta sqrt(1 - zeta^2))."""
    return lsdp.from_transfer_function([wn_rad_s ** 2], [1.0, 2.0 * zeta * wn_rad_s, wn_rad_s ** 2])


def resonance_peak(zeta: float) -> float:
    return 1.0 / (2.0 * zeta * np.sqrt(1.0 - zeta ** 2))


def resonator_poles(theta0: float, radius: float) -> np.ndarray:
    return radius * np.exp(1j * theta0 * np.array([1.0, -1.0]))


def resonator(theta0: float, radius: float, dt: float) -> lsdp.StateSpace:
    """1 / ((z - p) (z - conj p)) with p = radius exp(j theta0), realised by scipy."""
    A, B, C, D = signal.tf2ss([1.0], np.real(np.poly(resonator_poles(theta0, radius))))
    return lsdp.StateSpace(A, B, C, D, dt)


def resonator_dense_peak(theta0: float, radius: float, theta_lo: float, theta_hi: float) -> float:
    """max |1 / ((z - p) (z - conj p))| on 100001 points z = exp(j theta), theta in [theta_lo, theta_hi]."""
    z = np.exp(1j * np.linspace(theta_lo, theta_hi, 100001))
    p, q = resonator_poles(theta0, radius)
    return float(np.max(1.0 / np.abs((z - p) * (z - q))))


# -- peak_gain --------------------------------------------------------------------------------------------------

def test_peak_gain_finds_a_sharp_resonance_between_coarse_grid_points_to_the_closed_form():
    # 100 log points over 8 decades: neighbours 20 % apart, the peak 1 % wide; the refinement must find it
    sys = second_order(10.0, 0.01)
    grid_only = float(np.max(np.abs(sys.freqresp(np.logspace(-4, 4, 100))[:, 0, 0])))
    assert grid_only < 0.5 * resonance_peak(0.01)               # the coarse grid alone misses it
    assert lsdp.peak_gain(sys, points=100) == pytest.approx(resonance_peak(0.01), rel=0.02)


def test_peak_gain_finds_a_resonance_below_the_first_log_grid_frequency():
    # wn = 0.9e-4 rad/s: the peak lies between DC and 1e-4 rad/s
    assert lsdp.peak_gain(second_order(0.9e-4, 0.05), points=100) == pytest.approx(resonance_peak(0.05), rel=2e-3)


def test_peak_gain_of_a_first_order_lag_is_exactly_its_dc_gain():
    lag = lsdp.StateSpace(A=[[-2.0]], B=[[2.0]], C=[[1.5]], D=[[0.0]])       # 3 / (s + 2), peak 1.5 at DC
    assert lsdp.peak_gain(lag, points=100) == pytest.approx(1.5, rel=1e-12)


def test_peak_gain_of_a_sampled_system_peaking_at_nyquist_is_its_value_there():
    # 1 / (z + 0.9): |H(e^{j pi})| = 1 / 0.1 = 10, the largest gain on the unit circle
    sampled = lsdp.StateSpace(A=[[-0.9]], B=[[1.0]], C=[[1.0]], D=[[0.0]], dt=0.01)
    assert lsdp.peak_gain(sampled, points=100) == pytest.approx(10.0, rel=1e-9)


def test_peak_gain_finds_a_sampled_resonance_between_the_last_two_grid_points():
    # 50 log points up to Nyquist: the last two are 36 % apart (theta ~2.3 and pi); the resonance at
    # theta 2.4 lies between them, nearer the lower one
    sampled = resonator(2.4, 0.98, 0.01)
    assert lsdp.peak_gain(sampled, points=50) == pytest.approx(resonator_dense_peak(2.4, 0.98, 2.2, np.pi),
                                                               rel=0.03)


# -- inverse of a sampled system ------------------------------------------------------------------------------

def test_inverse_of_a_sampled_system_is_sampled_and_inverts_its_response():
    g = lsdp.discretize(lsdp.StateSpace(A=[[-1.0, 0.5], [0.0, -3.0]], B=[[1.0], [1.0]], C=[[1.0, 2.0]],
                                        D=[[0.8]]), 0.01)
    inv = lsdp.inverse(g)
    assert inv.dt == 0.01
    w = np.array([0.0, 1.0, 30.0, 200.0])
    assert np.allclose(g.freqresp(w)[:, 0, 0] * inv.freqresp(w)[:, 0, 0], 1.0, atol=1e-12)


# -- observer anti-windup ----------------------------------------------------------------------------------

SAMPLED = lsdp.StateSpace(A=[[0.9, 0.2], [-0.1, 0.7]], B=[[1.0], [0.5]], C=[[1.0, -1.0]], D=[[0.5]], dt=0.002)
GAIN = np.array([0.3, -0.2])


def observer_run(sys, gain, e_seq, applied_seq):
    """x+ = A x + B e + L (applied - (C x + D e)), the documented update, in numpy."""
    x = np.zeros(sys.order)
    outputs = []
    for e, applied in zip(e_seq, applied_seq, strict=True):
        y = float(sys.C[0] @ x + sys.D[0] @ e)
        outputs.append(y)
        x = sys.A @ x + sys.B @ e + (0.0 if applied is None or gain is None else gain * (applied - y))
    return outputs, x


def controller_run(run, e_seq, applied_seq):
    outputs = []
    for e, applied in zip(e_seq, applied_seq, strict=True):
        outputs.append(run.output(e))
        run.advance(e, applied)
    return outputs, np.array(run.x)


def test_anti_windup_update_is_the_observer_driven_by_the_applied_force():
    # first sample: x = 0, y = D e = 1.0 exactly, applied 2.0: a shortfall of exactly 1
    e_seq = [np.array([2.0]), np.array([1.0]), np.array([-0.5]), np.array([0.25]), np.array([3.0])]
    applied_seq = [2.0, -1.0, None, 0.0, 5.0]
    theirs, their_x = observer_run(SAMPLED, GAIN, e_seq, applied_seq)
    ours, our_x = controller_run(lsdp.DiscreteController(SAMPLED, GAIN), e_seq, applied_seq)
    assert np.allclose(ours, theirs, rtol=1e-12, atol=1e-12) and np.allclose(our_x, their_x, rtol=1e-12)
    assert not np.allclose(our_x, observer_run(SAMPLED, None, e_seq, applied_seq)[1])   # the gain acted


def test_unclipped_anti_windup_is_the_plain_controller():
    e_seq = [np.array([v]) for v in (1.0, -2.0, 0.5, 0.75)]
    run = lsdp.DiscreteController(SAMPLED, GAIN)
    plain = lsdp.DiscreteController(SAMPLED)
    for e in e_seq:
        applied = run.output(e)          # nothing clipped: applied equals the law's output
        run.advance(e, applied)
        plain.advance(e)
    assert run.x == pytest.approx(plain.x, rel=1e-12)


def test_without_a_gain_the_applied_force_is_ignored():
    e_seq = [np.array([v]) for v in (1.0, -2.0, 0.5)]
    applied_seq = [10.0, -10.0, 3.0]
    theirs, their_x = observer_run(SAMPLED, None, e_seq, applied_seq)
    ours, our_x = controller_run(lsdp.DiscreteController(SAMPLED), e_seq, applied_seq)
    assert np.allclose(ours, theirs, rtol=1e-12) and np.allclose(our_x, their_x, rtol=1e-12)


def test_an_anti_windup_gain_of_the_wrong_length_is_refused_exactly():
    with pytest.raises(ValueError, match=r"^DiscreteController: anti-windup gain needs 2 values, got 3$"):
        lsdp.DiscreteController(SAMPLED, np.array([0.1, 0.2, 0.3]))


def riccati_predictor_gain(a, c, max_iterations=10000):
    """Steady-state Kalman predictor gain, Q = I and R = C C^T, from the Riccati difference equation."""
    q, r = np.eye(a.shape[0]), c @ c.T
    p = q.copy()
    for _ in range(max_iterations):
        k = a @ p @ c.T @ np.linalg.inv(c @ p @ c.T + r)
        p_next = a @ p @ a.T + q - k @ c @ p @ a.T
        if np.max(np.abs(p_next - p)) < 1e-13 * np.max(np.abs(p)):
            break
        p = p_next
    return (a @ p @ c.T @ np.linalg.inv(c @ p @ c.T + r)).ravel()


@pytest.mark.parametrize("a", [[[0.9, 0.2], [-0.1, 0.7]], [[1.01, 0.5], [0.0, 0.95]]], ids=["stable", "unstable"])
def test_observer_gain_is_the_steady_state_riccati_predictor_gain(a):
    sys = lsdp.StateSpace(A=a, B=[[1.0], [0.5]], C=[[2.0, -1.0]], D=[[0.5]], dt=0.002)
    gain = lsdp.observer_anti_windup_gain(sys)
    assert gain.shape == (2,)
    assert np.allclose(gain, riccati_predictor_gain(sys.A, sys.C), rtol=1e-8, atol=1e-12)
    assert np.max(np.abs(np.linalg.eigvals(sys.A - np.outer(gain, sys.C[0])))) < 1.0


# -- hinf_norm -------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("gain", [0.5, 1e-13], ids=["below-one", "tiny"])
def test_hinf_norm_of_a_small_first_order_lag_is_its_dc_gain(gain):
    lag = lsdp.StateSpace(A=[[-1.0]], B=[[1.0]], C=[[gain]], D=[[0.0]])     # gain / (s + 1)
    assert lsdp.hinf_norm(lag) == pytest.approx(gain, rel=1e-6)


def test_hinf_norm_of_a_static_gain_is_its_largest_singular_value():
    # three outputs, two inputs, singular values 4 and 3 (the Frobenius norm would be 5)
    assert lsdp.hinf_norm(lsdp.static_gain([[3.0, 0.0], [0.0, 4.0], [0.0, 0.0]])) == pytest.approx(4.0, rel=1e-6)


def test_hinf_norm_of_a_resonance_the_sweep_misses_is_the_closed_form_peak():
    # zeta 1e-4: the peak (5000) is 2 mrad/s wide, far below the sweep's spacing, so the bracket must grow
    assert lsdp.hinf_norm(second_order(10.0, 1e-4)) == pytest.approx(resonance_peak(1e-4), rel=1e-6)


def test_hinf_norm_of_a_fast_resonance_is_the_closed_form_peak():
    # poles at 1e5 rad/s: the Hamiltonian's eigenvalues are large, its imaginary-axis test must scale with them
    assert lsdp.hinf_norm(second_order(1e5, 0.1)) == pytest.approx(resonance_peak(0.1), rel=1e-6)


def test_hinf_norm_of_a_two_output_one_input_system_with_feedthrough_is_its_dc_gain():
    # [1/(s+1) + 0.5; 6/(s+4) - 0.2]: both magnitudes fall with frequency, so the norm is
    # sqrt(1.5^2 + 1.3^2) at DC
    tall = lsdp.StateSpace(A=[[-1.0, 0.0], [0.0, -4.0]], B=[[1.0], [2.0]], C=[[1.0, 0.0], [0.0, 3.0]],
                           D=[[0.5], [-0.2]])
    assert lsdp.hinf_norm(tall) == pytest.approx(np.hypot(1.5, 1.3), rel=1e-6)


# -- sample times carried through -------------------------------------------------------------------------------

def test_series_of_a_sampled_system_and_a_static_gain_is_sampled():
    plant = lsdp.StateSpace(A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]], dt=0.01)
    assert lsdp.series(plant, lsdp.static_gain(2.0)).dt == 0.01
    assert lsdp.series(lsdp.static_gain(2.0), plant).dt == 0.01


def test_negate_and_four_block_keep_the_sample_time():
    plant = lsdp.StateSpace(A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]], dt=0.01)
    assert lsdp.negate(plant).dt == 0.01
    assert lsdp.four_block(plant, lsdp.static_gain(-0.2)).dt == 0.01        # a static controller has no dt
    assert lsdp.four_block(lsdp.static_gain(1.0), plant).dt == 0.01


# -- reduce_order with unstable modes -------------------------------------------------------------------------

def modal_plant():
    """A coupled 5-state system with poles -1, -3, -8, -20 and +0.7 (one unstable)."""
    rng = np.random.default_rng(11)
    eigenvalues = np.array([-1.0, -3.0, -8.0, -20.0, 0.7])
    V = rng.normal(size=(5, 5)) + 2 * np.eye(5)
    A = V @ np.diag(eigenvalues) @ np.linalg.inv(V)
    return lsdp.StateSpace(A, rng.normal(size=(5, 1)), rng.normal(size=(1, 5)), [[0.3]])


def partial_fractions(sys):
    """(poles, residues) of a SISO system with distinct poles, from numpy's eigen-decomposition."""
    lam, V = np.linalg.eig(sys.A)
    W = np.linalg.inv(V)
    return lam, np.array([(sys.C @ V[:, i]).item() * (W[i] @ sys.B).item() for i in range(len(lam))])


def response_of(poles, residues, d, w):
    s = 1j * np.asarray(w)[:, None]
    return d + np.sum(residues / (s - poles), axis=1)


W_CHECK = np.logspace(-2, 2, 60)


def test_reducing_to_the_unstable_count_keeps_exactly_the_unstable_partial_fractions():
    g = modal_plant()
    reduced, hsv = lsdp.reduce_order(g, 1)
    poles, residues = partial_fractions(g)
    unstable = poles.real > 0
    assert reduced.order == 1 and len(hsv) == 0
    assert np.allclose(reduced.freqresp(W_CHECK)[:, 0, 0],
                       response_of(poles[unstable], residues[unstable], 0.3, W_CHECK), rtol=1e-9, atol=1e-12)


def test_reduced_order_keeps_the_unstable_pole_and_meets_the_stable_parts_error_bound():
    g = modal_plant()
    reduced, hsv = lsdp.reduce_order(g, 3)
    poles, residues = partial_fractions(g)
    stable = poles.real < 0
    # the stable part's Hankel singular values, from its own modal realisation and scipy's Lyapunov solver
    modal = lsdp.StateSpace(np.diag(poles[stable].real), residues[stable].real[:, None], np.ones((1, 4)), [[0.0]])
    P = linalg.solve_continuous_lyapunov(modal.A, -modal.B @ modal.B.T)
    Q = linalg.solve_continuous_lyapunov(modal.A.T, -modal.C.T @ modal.C)
    their_hsv = np.sort(np.sqrt(np.linalg.eigvals(P @ Q).real))[::-1]
    assert np.allclose(hsv, their_hsv, rtol=1e-6)
    assert reduced.order == 3 and np.sum(reduced.poles().real > 0) == 1
    assert np.min(np.abs(reduced.poles() - 0.7)) < 1e-9
    error = np.abs(g.freqresp(W_CHECK)[:, 0, 0] - reduced.freqresp(W_CHECK)[:, 0, 0])
    assert np.max(error) <= 2 * np.sum(their_hsv[2:]) * (1 + 1e-9)


# -- balanced truncation of a non-minimal system, the design's pieces ----------------------------------------------

def test_balanced_truncation_of_a_non_minimal_system_to_its_minimal_order_is_exact():
    # the third mode is uncontrollable: the controllability gramian is singular (no Cholesky factor)
    g = lsdp.StateSpace(A=np.diag([-1.0, -2.0, -3.0]), B=[[1.0], [1.0], [0.0]], C=[[1.0, 1.0, 1.0]], D=[[0.0]])
    reduced, hsv = lsdp.balanced_truncation(g, 2)
    expected = 1.0 / (1j * W_CHECK + 1.0) + 1.0 / (1j * W_CHECK + 2.0)
    assert abs(hsv[2]) < 1e-8 * hsv[0]
    assert np.allclose(reduced.freqresp(W_CHECK)[:, 0, 0], expected, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("order", [1, 3])
def test_balanced_truncation_accepts_orders_from_one_to_the_full_order(order):
    g = lsdp.StateSpace(A=np.diag([-1.0, -2.0, -5.0]), B=[[1.0], [1.0], [1.0]], C=[[1.0, -1.0, 2.0]], D=[[0.0]])
    reduced, _ = lsdp.balanced_truncation(g, order)
    assert reduced.order == order


def test_a_design_keeps_its_pieces_and_its_controller_is_w1_ks_w2():
    plant = lsdp.StateSpace(A=[[0.0, 1.0], [3.0, -1.0]], B=[[0.0], [1.0]], C=[[2.0, 0.5]], D=[[0.4]])
    w1, w2 = lsdp.from_transfer_function([1.0, 2.0], [1.0, 0.1]), lsdp.static_gain(3.0)
    design = lsdp.loop_shaping_design(plant, w1, w2)
    assert design.plant is plant and design.w1 is w1 and design.w2 is w2
    assert design.gamma == design.gamma_min                                 # the default factor is 1
    s = 1j * W_CHECK
    w1_s = (s + 2.0) / (s + 0.1)
    expected = w1_s * design.shaped_controller.freqresp(W_CHECK)[:, 0, 0] * 3.0
    assert np.allclose(design.controller.freqresp(W_CHECK)[:, 0, 0], expected, rtol=1e-9, atol=1e-12)
