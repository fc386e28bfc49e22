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
