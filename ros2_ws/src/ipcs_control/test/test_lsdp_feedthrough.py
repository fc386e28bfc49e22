"""LSDP pieces with a direct feed-through (D != 0), checked against python-control, scipy and the
frequency-domain formulas they implement (evaluated point by point from each system's own response).

Every plant in test_lsdp.py is strictly proper; a biproper plant exercises every D term of eqs. (16)-(18),
the series connection and the four-block closed loop.
"""

import numpy as np
import pytest
from scipy import signal

from ipcs_control import lsdp

control = pytest.importorskip("control")

# A stable-unstable biproper SISO plant and a two-input two-output one, both with D != 0.
SISO = lsdp.StateSpace(A=[[0.0, 1.0], [3.0, -1.0]], B=[[0.0], [1.0]], C=[[2.0, 0.5]], D=[[0.4]])
MIMO = lsdp.StateSpace(A=[[-1.0, 0.5, 0.0], [0.0, 2.0, 1.0], [0.0, 0.0, -3.0]],
                       B=[[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]],
                       C=[[1.0, 0.0, 1.0], [0.0, 1.0, 0.0]], D=[[0.3, -0.2], [0.1, 0.5]])
W = np.array([0.0, 0.3, 1.0, 4.0, 20.0])


def response(sys, w=W):
    return sys.freqresp(w)


def theirs(sys):
    return control.ss(sys.A, sys.B, sys.C, sys.D, sys.dt or 0)


def their_response(sys, w=W):
    out = control.ss(sys.A, sys.B, sys.C, sys.D)(1j * w)          # shape (outputs, inputs, len(w))
    return np.moveaxis(np.atleast_3d(out), -1, 0)


def test_frequency_response_with_feedthrough_matches_python_control():
    assert np.allclose(response(MIMO), their_response(MIMO), rtol=1e-12, atol=1e-12)


def test_series_with_feedthrough_matches_python_control():
    second = lsdp.StateSpace(A=[[-2.0]], B=[[1.0, -1.0]], C=[[1.0], [0.5]], D=[[0.7, 0.1], [-0.3, 0.2]])
    ours = lsdp.series(MIMO, second)
    assert np.allclose(response(ours), their_response(lsdp.StateSpace(*control.ssdata(
        control.series(theirs(MIMO), theirs(second))))), rtol=1e-10, atol=1e-12)


def test_negate_and_inverse_with_feedthrough():
    g = response(MIMO)
    assert np.allclose(response(lsdp.negate(MIMO)), -g)
    inv = response(lsdp.inverse(MIMO))
    for gi, ii in zip(g, inv):
        assert np.allclose(gi @ ii, np.eye(2), atol=1e-10)


def test_four_block_with_feedthrough_is_the_positive_feedback_formula_at_every_frequency():
    k = lsdp.StateSpace(A=[[-5.0]], B=[[1.0]], C=[[-2.0]], D=[[-0.8]])
    closed = lsdp.four_block(SISO, k)
    g, kk, cl = response(SISO), response(k), response(closed)
    for gi, ki, ci in zip(g, kk, cl):
        s = np.linalg.inv(np.eye(1) - gi @ ki)
        expected = np.block([[ki @ s, ki @ s @ gi], [s, s @ gi]])       # [K; I] (I - G K)^-1 [I, G]
        assert np.allclose(ci, expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("plant", [SISO, MIMO], ids=["siso", "mimo"])
@pytest.mark.parametrize("factor", [1.05, 1.5])
def test_central_controller_with_feedthrough_stabilises_and_achieves_gamma(plant, factor):
    ric = lsdp.riccati_solutions(plant)
    gamma = factor * ric.gamma_min
    k = lsdp.central_controller(plant, gamma, ric)
    loop = lsdp.four_block(plant, k)
    assert lsdp.is_stable(loop)
    norm = control.norm(theirs(loop), p="inf", print_warning=False)
    assert ric.gamma_min <= norm <= gamma * (1 + 1e-6)


def test_central_controller_feedthrough_is_minus_d_transpose_at_high_frequency():
    """Eq. (18) with D: the controller's own feed-through is -D^T when L is invertible."""
    ric = lsdp.riccati_solutions(MIMO)
    k = lsdp.central_controller(MIMO, 1.5 * ric.gamma_min, ric)
    assert np.allclose(k.D, -MIMO.D.T)


def test_descriptor_controller_at_gamma_min_with_feedthrough_reaches_gamma_min():
    ric = lsdp.riccati_solutions(SISO)
    k = lsdp.central_controller(SISO, ric.gamma_min, ric)
    loop = lsdp.four_block(SISO, k)
    assert k.order < SISO.order and lsdp.is_stable(loop)
    assert control.norm(theirs(loop), p="inf", print_warning=False) == pytest.approx(ric.gamma_min, rel=1e-3)


def test_gamma_below_gamma_min_with_feedthrough_is_refused():
    ric = lsdp.riccati_solutions(SISO)
    with pytest.raises(ValueError, match="below gamma_min"):
        lsdp.central_controller(SISO, 0.999 * ric.gamma_min, ric)


def test_hinf_norm_with_feedthrough_matches_python_control():
    stable = lsdp.StateSpace(A=[[-1.0, 2.0], [-2.0, -0.3]], B=[[1.0], [0.0]], C=[[0.0, 3.0]], D=[[0.9]])
    assert lsdp.hinf_norm(stable) == pytest.approx(
        control.norm(theirs(stable), p="inf", print_warning=False), rel=1e-5)
    static = lsdp.StateSpace(A=[[-1e3]], B=[[0.0]], C=[[0.0]], D=[[-2.5]])
    assert lsdp.hinf_norm(static) == pytest.approx(2.5, rel=1e-6)


def test_discrete_controller_with_feedthrough_matches_scipy_dlsim():
    ks = lsdp.discretize(lsdp.StateSpace(A=[[-3.0, 1.0], [0.0, -1.0]], B=[[1.0, 0.0], [0.5, 1.0]],
                                         C=[[1.0, -2.0]], D=[[0.6, -0.4]]), 0.002)
    rng = np.random.default_rng(3)
    e = rng.normal(size=(40, 2))
    _, expected, _ = signal.dlsim((ks.A, ks.B, ks.C, ks.D, ks.dt), e)
    run = lsdp.DiscreteController(ks)
    got = []
    for ek in e:
        got.append(run.output(ek))
        run.advance(ek)
    assert np.allclose(got, expected[:, 0], rtol=1e-10, atol=1e-12)


def test_discretize_is_tustin_as_python_control_does_it():
    ours = lsdp.discretize(SISO, 0.01)
    ref = control.c2d(theirs(SISO), 0.01, method="tustin")
    z = np.exp(1j * W * 0.01)
    assert np.allclose([ours.freqresp(w)[0, 0, 0] for w in W], [ref(zi) for zi in z], rtol=1e-10)


def test_match_output_with_feedthrough_gives_the_asked_output():
    ks = lsdp.discretize(lsdp.StateSpace(A=[[-3.0, 1.0], [0.0, -1.0]], B=[[1.0], [0.5]], C=[[1.0, -2.0]],
                                         D=[[0.6]]), 0.002)
    run = lsdp.DiscreteController(ks)
    run.match_output([0.5], 4.0)
    assert run.output([0.5]) == pytest.approx(4.0, rel=1e-12)


def test_siso_transfer_function_with_feedthrough_matches_python_control():
    num, den = lsdp.siso_transfer_function(SISO)
    tf = control.ss2tf(theirs(SISO))
    their_num, their_den = np.ravel(tf.num[0][0]), np.ravel(tf.den[0][0])
    assert np.allclose(num, their_num / their_den[0]) and np.allclose(den, their_den / their_den[0])


# -- refusals, exactly --------------------------------------------------------------------------------------

STABLE = lsdp.StateSpace(A=[[-1.0, 0.0], [0.0, -2.0]], B=[[1.0], [1.0]], C=[[1.0, 1.0]], D=[[0.5]])


@pytest.mark.parametrize("make, message", [
    (lambda: lsdp.StateSpace(A=[[1.0, 0.0]], B=[[1.0]], C=[[1.0]], D=[[0.0]]),
     r"^state-space shapes do not fit: A\(1, 2\) B\(1, 1\) C\(1, 1\) D\(1, 1\)$"),
    (lambda: lsdp.StateSpace(A=[[1.0]], B=[[1.0]], C=[[1.0]], D=[[0.0, 1.0]]), r"^state-space shapes do not fit"),
    (lambda: lsdp.StateSpace(A=[[1.0]], B=[[1.0], [2.0]], C=[[1.0]], D=[[0.0]]), r"^state-space shapes do not fit"),
    (lambda: lsdp.StateSpace(A=[[1.0]], B=[[1.0]], C=[[1.0, 2.0]], D=[[0.0]]), r"^state-space shapes do not fit"),
    (lambda: lsdp.series(lsdp.discretize(STABLE, 0.01), lsdp.discretize(STABLE, 0.02)),
     r"^series: sample times differ \(0.01 and 0.02\)$"),
    (lambda: lsdp.loop_shaping_design(SISO, lsdp.static_gain(1.0), lsdp.static_gain(1.0), 0.99),
     r"^gamma_factor must be >= 1, got 0.99$"),
    (lambda: lsdp.hinf_norm(lsdp.discretize(STABLE, 0.01)),
     r"^hinf_norm is for continuous systems; use peak_gain for sampled ones$"),
    (lambda: lsdp.balanced_truncation(SISO, 1),
     r"^balanced truncation needs a stable system \(the controller has unstable poles\)$"),
    (lambda: lsdp.balanced_truncation(STABLE, 3), r"^order must be in 1..2, got 3$"),
    (lambda: lsdp.balanced_truncation(STABLE, 0), r"^order must be in 1..2, got 0$"),
    (lambda: lsdp.reduce_order(lsdp.StateSpace(A=[[1.0, 0.0], [0.0, 2.0]], B=[[1.0], [1.0]], C=[[1.0, 1.0]],
                                               D=[[0.0]]), 1),
     r"^cannot reduce to order 1: the system has 2 unstable poles$"),
    (lambda: lsdp.DiscreteController(STABLE), r"^DiscreteController needs a sampled single-output system$"),
    (lambda: lsdp.DiscreteController(lsdp.discretize(MIMO, 0.01)),
     r"^DiscreteController needs a sampled single-output system$"),
])
def test_lsdp_refusals_are_exact(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_a_gamma_factor_of_one_designs_at_gamma_min():
    design = lsdp.loop_shaping_design(SISO, lsdp.static_gain(2.0), lsdp.static_gain(1.0), 1.0)
    assert design.gamma == design.gamma_min
    assert design.shaped_plant.order == SISO.order and lsdp.is_stable(lsdp.four_block(design.shaped_plant,
                                                                                       design.shaped_controller))


def test_static_gain_and_transfer_function_pieces():
    g = lsdp.static_gain([[1.0, 2.0], [3.0, 4.0]])
    assert g.order == 0 and np.array_equal(g.freqresp([1.0])[0], [[1.0, 2.0], [3.0, 4.0]])
    assert len(g.poles()) == 0
    tf = lsdp.from_transfer_function([1.0, 3.0], [1.0, 2.0, 5.0])
    s = 2.0j
    assert tf.freqresp([2.0])[0, 0, 0] == pytest.approx((s + 3.0) / (s * s + 2.0 * s + 5.0), rel=1e-12)


def test_stability_test_is_strict_at_the_boundary():
    assert not lsdp.is_stable(lsdp.StateSpace(A=[[0.0]], B=[[1.0]], C=[[1.0]], D=[[0.0]]))
    assert lsdp.is_stable(lsdp.StateSpace(A=[[-1e-9]], B=[[1.0]], C=[[1.0]], D=[[0.0]]))
    assert not lsdp.is_stable(lsdp.StateSpace(A=[[1.0]], B=[[1.0]], C=[[1.0]], D=[[0.0]], dt=0.01))
    assert lsdp.is_stable(lsdp.StateSpace(A=[[0.999]], B=[[1.0]], C=[[1.0]], D=[[0.0]], dt=0.01))
    assert lsdp.hinf_norm(lsdp.StateSpace(A=[[1.0]], B=[[1.0]], C=[[1.0]], D=[[0.0]])) == float("inf")


def test_peak_gain_of_a_sampled_system_matches_its_frequency_response_maximum():
    sampled = lsdp.discretize(lsdp.StateSpace(A=[[-0.2, 5.0], [-5.0, -0.2]], B=[[1.0], [0.0]], C=[[0.0, 1.0]],
                                              D=[[0.1]]), 0.01)
    w = np.linspace(0.0, np.pi, 200001)            # rad/sample, as scipy's dfreqresp takes it
    _, h = signal.dfreqresp(signal.dlti(sampled.A, sampled.B, sampled.C, sampled.D, dt=0.01), w)
    dense = np.max(np.abs(h))
    assert lsdp.peak_gain(sampled) == pytest.approx(dense, rel=1e-4)


def test_discrete_controller_reset_and_match_output_without_state_gain():
    run = lsdp.DiscreteController(lsdp.discretize(STABLE, 0.01))
    run.advance([1.0])
    assert any(run.x)
    run.reset()
    assert run.x == [0.0, 0.0]
    static = lsdp.DiscreteController(lsdp.StateSpace(A=[[0.5]], B=[[1.0]], C=[[0.0]], D=[[2.0]], dt=0.01))
    static.match_output([1.0], 7.0)                 # no state reaches the output: nothing to move
    assert static.x == [0.0] and static.output([1.0]) == 2.0
