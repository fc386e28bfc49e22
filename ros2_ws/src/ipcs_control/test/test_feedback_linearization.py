"""Feedback linearization: on the frictionless re-derived model the angles follow eq. (12)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from ipcs_control.design import controller_config
from ipcs_control.feedback_linearization import FeedbackLinearization
from ipcs_model.dynamics import accelerations
from ipcs_model.params import load_rig_params

_PAPER = load_rig_params()
FRICTIONLESS = _PAPER.with_changes(pendulum=replace(
    _PAPER.pendulum, joint_coulomb_n={"theta": 0.0, "phi": 0.0}, joint_viscous_kg_per_s={"theta": 0.0, "phi": 0.0}))
GAINS = controller_config()["feedback_linearization"]
K_ANGLE = (GAINS["k_angle"]["x"], GAINS["k_angle"]["y"])
K_RATE = (GAINS["k_rate"]["x"], GAINS["k_rate"]["y"])


def test_paper_gains_give_the_printed_poles():
    """s^2 + k_rate s + k_angle: (-17.3, -14.7) on X and (-13.5, -10.8) on Y, to the printed 0.1."""
    x = np.sort(np.roots([1.0, K_RATE[0], K_ANGLE[0]]).real)
    y = np.sort(np.roots([1.0, K_RATE[1], K_ANGLE[1]]).real)
    assert np.allclose(x, [-17.3, -14.7], atol=0.1)
    assert np.allclose(y, [-13.5, -10.8], atol=0.1)


def closed_loop(state, active, other=(0.0, 0.0), seconds=0.4, h=5e-4):
    fl = FeedbackLinearization(FRICTIONLESS, K_ANGLE, K_RATE)

    def f(s):
        force = fl.forces(s, active, other)
        return np.concatenate([s[4:], accelerations(FRICTIONLESS, s, force)])

    s = np.array(state, dtype=float)
    out = [s.copy()]
    for _ in range(int(round(seconds / h))):
        k1 = f(s)
        k2 = f(s + h / 2 * k1)
        k3 = f(s + h / 2 * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(s.copy())
    return np.arange(len(out)) * h, np.array(out)


def eq12(t, angle0, rate0, k_angle, k_rate):
    l1, l2 = np.roots([1.0, k_rate, k_angle]).real
    a = (rate0 - l2 * angle0) / (l1 - l2)
    return a * np.exp(l1 * t) + (angle0 - a) * np.exp(l2 * t)


def test_both_angles_follow_eq12_together():
    th0, ph0 = math.radians(10.0), math.radians(-8.0)
    t, s = closed_loop([0.02, -0.01, th0, ph0, 0.1, 0.0, 0.3, -0.2], (True, True))
    assert np.max(np.abs(s[:, 2] - eq12(t, th0, 0.3, K_ANGLE[0], K_RATE[0]))) < 1e-6
    assert np.max(np.abs(s[:, 3] - eq12(t, ph0, -0.2, K_ANGLE[1], K_RATE[1]))) < 1e-6


def test_one_axis_follows_eq12_while_the_other_has_its_own_force():
    th0, ph0 = math.radians(6.0), math.radians(1.0)
    t, s = closed_loop([0.0, 0.0, th0, ph0, 0.0, 0.0, 0.0, 0.0], (True, False), other=(0.0, 3.0), seconds=0.3)
    assert np.max(np.abs(s[:, 2] - eq12(t, th0, 0.0, K_ANGLE[0], K_RATE[0]))) < 1e-6
    assert abs(s[-1, 5]) > 0.01   # the Y cart did move under its own 3 N


def test_inactive_axes_pass_their_forces_through():
    fl = FeedbackLinearization(FRICTIONLESS, K_ANGLE, K_RATE)
    assert fl.forces([0.0] * 8, (False, False), (1.5, -2.0)) == (1.5, -2.0)


def test_gains_must_be_positive():
    with pytest.raises(ValueError, match="k_angle"):
        FeedbackLinearization(FRICTIONLESS, (0.0, 1.0), K_RATE)
