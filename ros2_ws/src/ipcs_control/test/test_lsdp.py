"""H-infinity loop shaping (eqs. (14)-(18)): gamma_min, the achieved gamma, reduction, discretisation,
and the paper's printed eq. (19)."""

from functools import cache

import numpy as np
import pytest
from scipy import linalg, signal

from ipcs_control import lsdp
from ipcs_control.design import PAPER_DESIGN, axis_plant, controller_config, design_hinf
from ipcs_model.params import load_rig_params

P = load_rig_params()


def paper_with(**hinf):
    return controller_config({**PAPER_DESIGN, "hinf": {**PAPER_DESIGN["hinf"], **hinf}})


DT = P.sample_time_s


@cache
def paper_design(axis, gamma_factor=1.0):
    """The paper's design (W2 = diag(30, 90)) of one axis at gamma_factor * gamma_min, computed once per module
    (the tests only read it): these tests check it against the printed figures."""
    return design_hinf(P, axis, paper_with(gamma_factor=gamma_factor))


def peer_design(gamma_factor=1.0):
    g = lsdp.from_transfer_function([200.0], np.polymul([10.0, 1.0], np.polymul([0.05, 1.0], [0.05, 1.0])))
    w1 = lsdp.from_transfer_function([1.0, 2.0], [1.0, 1e-6])
    return lsdp.loop_shaping_design(g, w1, lsdp.static_gain(1.0), gamma_factor)


def hankel_gamma_min(gs: lsdp.StateSpace) -> float:
    """Eq. (15) the other way: (1 - ||[N M]||_H^2)^(-1/2) from a normalised left coprime factorisation."""
    A, B, C = gs.A, gs.B, gs.C
    Z = linalg.solve_continuous_are(A.T, C.T, B @ B.T, np.eye(C.shape[0]))
    H = -Z @ C.T
    nm = lsdp.StateSpace(A + H @ C, np.hstack([B, H]), C, np.hstack([np.zeros((C.shape[0], B.shape[1])),
                                                                      np.eye(C.shape[0])]))
    Pc = linalg.solve_continuous_lyapunov(nm.A, -nm.B @ nm.B.T)
    Qo = linalg.solve_continuous_lyapunov(nm.A.T, -nm.C.T @ nm.C)
    hankel = np.sqrt(np.max(np.linalg.eigvals(Pc @ Qo).real))
    return float((1.0 - hankel ** 2) ** -0.5)


def test_peer_example_gamma_min():
    d = peer_design()
    assert d.gamma_min == pytest.approx(2.34, abs=0.01)
    assert d.gamma_min == pytest.approx(hankel_gamma_min(d.shaped_plant), rel=1e-6)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_stated_plant_gamma_min(axis):
    d = paper_design(axis)
    assert d.gamma_min == pytest.approx(hankel_gamma_min(d.loop.shaped_plant), rel=1e-6)
    if axis == "x":
        assert d.gamma_min == pytest.approx(3.962, abs=0.001)   # not the paper's 4.01


@pytest.mark.parametrize("factor", [1.0, 1.1])
@pytest.mark.parametrize("axis", ["x", "y"])
def test_full_order_controller_achieves_the_design_gamma(axis, factor):
    d = paper_design(axis, factor)
    loop = lsdp.four_block(d.loop.shaped_plant, d.loop.shaped_controller)
    assert lsdp.is_stable(loop)
    achieved = lsdp.hinf_norm(loop)
    assert d.gamma_min * (1 - 1e-6) <= achieved <= d.gamma * (1 + 1e-6)
    if factor == 1.0:
        assert achieved == pytest.approx(d.gamma_min, rel=1e-6)
    # K = W1 Ks W2 on the plant itself gives the same closed loop poles
    plant_loop = lsdp.four_block(axis_plant(P, axis), d.loop.controller)
    assert lsdp.is_stable(plant_loop)


def test_hinf_norm_agrees_with_python_control():
    control = pytest.importorskip("control")
    d = peer_design(1.1)
    loop = lsdp.four_block(d.shaped_plant, d.shaped_controller)
    theirs = control.norm(control.ss(loop.A, loop.B, loop.C, loop.D), p="inf", print_warning=False)
    assert lsdp.hinf_norm(loop) == pytest.approx(theirs, rel=1e-4)


def test_descriptor_controller_is_the_limit_of_the_suboptimal_ones():
    """At gamma_min L is singular; the descriptor reduction must equal gamma -> gamma_min."""
    d0 = paper_design("x")
    near = paper_design("x", 1.0 + 1e-7)
    assert d0.full.order == 5 and near.full.order == 6
    w = np.logspace(-2, 3, 40)
    a, b = d0.full.freqresp(w), near.full.freqresp(w)
    assert np.max(np.abs(a - b)) < 1e-3 * np.max(np.abs(a))


@pytest.mark.parametrize("factor", [1.0, 1.1])
@pytest.mark.parametrize("axis", ["x", "y"])
def test_reduced_discrete_controller_stabilises_and_keeps_gamma(axis, factor):
    d = paper_design(axis, factor)
    assert d.reduced.order == 4 and d.discrete.dt == DT
    w1, w2 = d.loop.w1, d.loop.w2
    # continuous, reduced
    ks = lsdp.series(lsdp.series(lsdp.inverse(w2), lsdp.negate(d.reduced)), lsdp.inverse(w1))
    loop = lsdp.four_block(d.loop.shaped_plant, ks)
    assert lsdp.is_stable(loop)
    reduced_gamma = lsdp.hinf_norm(loop)
    assert d.gamma <= reduced_gamma * (1 + 1e-6) and reduced_gamma < 1.10 * d.gamma
    # sampled: ZOH plant, Tustin controller and weights
    w1d, w2d = lsdp.discretize(w1, DT), lsdp.discretize(w2, DT)
    gsd = lsdp.series(lsdp.series(w1d, lsdp.discretize(axis_plant(P, axis), DT, "zoh")), w2d)
    ksd = lsdp.series(lsdp.series(lsdp.inverse(w2d), lsdp.negate(d.discrete)), lsdp.inverse(w1d))
    loop_d = lsdp.four_block(gsd, ksd)
    assert lsdp.is_stable(loop_d)
    assert lsdp.peak_gain(loop_d) == pytest.approx(reduced_gamma, rel=0.05)


def test_balanced_truncation_meets_the_error_bound():
    """||G - Gr||_inf <= 2 * sum of the discarded Hankel singular values."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(6)
    g = lsdp.StateSpace(A, rng.normal(size=(6, 2)), rng.normal(size=(1, 6)), np.zeros((1, 2)))
    gr, hsv = lsdp.balanced_truncation(g, 3)
    w = np.logspace(-3, 3, 2000)
    error = np.max(np.linalg.svd(g.freqresp(w) - gr.freqresp(w), compute_uv=False))
    assert error <= 2 * np.sum(hsv[3:]) * (1 + 1e-9)
    assert error >= hsv[3] * (1 - 1e-3)   # and no better than the first discarded value allows


def printed_eq19():
    den = [1.0, 55.38, 764.2, 3173.9, 2991.0, 32.45]
    num_x = [-61.6, -2254.5, -33626.4, -208642.0, -492628.0, -233563.0]
    num_theta = [-802.2, -21746.0, -216109.0, -1039525.0, -2556007.0, -2720982.0]
    return num_x, num_theta, den


def test_printed_eq19_stabilises_the_linear_x_plant():
    num_x, num_theta, den = printed_eq19()
    A, B, C, D = signal.tf2ss(np.array([num_x, num_theta]), den)      # SIMO, transposed below
    k_error_form = lsdp.StateSpace(A.T, C.T, B.T, D.T)                  # inputs [x_e, theta_e]
    loop = lsdp.four_block(axis_plant(P, "x"), lsdp.negate(k_error_form))
    assert lsdp.is_stable(loop)


def test_optimal_controller_is_close_to_printed_eq19():
    """Every coefficient within 4 %, except the denominator's constant: the paper has a pole at
    -0.011 rad/s, the stated set-up one at +0.028 rad/s (both within 0.05 of the origin)."""
    num_x, num_theta, den = printed_eq19()
    d = paper_design("x")
    for channel, printed in ((1, num_theta), (0, num_x)):
        num, ours_den = lsdp.siso_transfer_function(d.full, channel)
        assert np.all(np.abs(num / np.array(printed) - 1) < 0.04)
        assert np.all(np.abs(ours_den[:5] / np.array(den[:5]) - 1) < 0.04)
    slow = [p for p in d.full.poles() if abs(p) < 0.1]
    assert len(slow) == 1 and abs(slow[0]) < 0.05
    assert np.min(np.abs(np.roots(den))) < 0.05


def test_gamma_below_gamma_min_is_refused():
    d = peer_design()
    with pytest.raises(ValueError, match="gamma_min"):
        lsdp.central_controller(d.shaped_plant, 0.99 * d.gamma_min)
