"""Friction models against the printed eq. (7) and eq. (8) (the constants typed here from the paper)."""

import math

import numpy as np
import pytest

from ipcs_model import friction
from ipcs_model.params import load_rig_params


@pytest.fixture(scope="module")
def params():
    return load_rig_params()


def printed_eq7(axis, v):
    """Eq. (7a)/(7b) exactly as printed."""
    if axis == "x":
        if v > 0:
            return 0.4151 + (0.54 - 0.4151) * math.exp(-(v / 7.389e-4)) + 11.1871 * v
        return -(0.4701 + (0.55 - 0.4701) * math.exp(-(abs(v) / 8.392e-4)) + 12.976 * abs(v))
    if v > 0:
        return 1.7789 + (2.4311 - 1.7789) * math.exp(-(v / 3.662e-3)) + 54.7558 * v
    return -(2.116 + (2.9596 - 2.116) * math.exp(-(abs(v) / 4.094e-3)) + 68.5919 * abs(v))


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("v", [1e-5, 3e-4, 8e-4, 1.7e-3, 5e-3, 0.02, 0.1, 0.4])
def test_cart_friction_is_eq_7(params, axis, v):
    assert friction.cart_friction(params, axis, v) == pytest.approx(printed_eq7(axis, v), rel=1e-12)
    assert friction.cart_friction(params, axis, -v) == pytest.approx(printed_eq7(axis, -v), rel=1e-12)


def test_array_form_matches_the_scalar_form(params):
    v = np.array([-0.2, -1e-3, 0.0, 2e-4, 0.05])
    for axis in ("x", "y"):
        expected = [friction.cart_friction(params, axis, float(u)) for u in v]
        np.testing.assert_allclose(friction.cart_friction(params, axis, v), expected, rtol=1e-14)
    rates = np.array([-1.0, 0.0, 0.3])
    np.testing.assert_allclose(friction.joint_friction_torque(params, "phi", rates),
                               [friction.joint_friction_torque(params, "phi", float(r)) for r in rates])


def test_stiction_is_the_limit_at_zero_speed_and_zero_is_left_to_the_plant(params):
    for axis in ("x", "y"):
        for direction, branch in ((1, params.cart[axis].friction.positive), (-1, params.cart[axis].friction.negative)):
            level = friction.stiction_level(params, axis, direction)
            assert level == branch.stiction_n
            assert abs(friction.cart_friction(params, axis, direction * 1e-12)) == pytest.approx(level, rel=1e-8)
        assert friction.cart_friction(params, axis, 0.0) == 0.0
    assert friction.stiction_level(params, "x", 1) == 0.54 and friction.stiction_level(params, "y", -1) == 2.9596


def test_tustin_has_its_stribeck_dip(params):
    """Below the Stribeck region friction falls from Ts toward Tc before the viscous rise (eq. (2))."""
    b = params.cart["x"].friction.positive
    assert friction.tustin_friction(b, 0.0) == pytest.approx(b.stiction_n)
    dip = friction.tustin_friction(b, 3e-3)
    assert b.coulomb_n < dip < b.stiction_n


def test_joint_friction_is_eq_8_with_the_sign_of_the_rate(params):
    r = params.pendulum.joint_radius_m
    for angle, jd in (("theta", 45.0), ("phi", 30.0)):
        for rate in (-2.0, -1e-3, 0.5):
            expected = jd * r ** 2 * rate + r * 0.168 * math.copysign(1.0, rate)
            assert friction.joint_friction_torque(params, angle, rate) == pytest.approx(expected, rel=1e-12)
            assert friction.joint_friction_torque(params, angle, rate) * rate > 0  # -tau opposes the motion
        assert friction.joint_friction_torque(params, angle, 0.0) == 0.0


def test_joint_coulomb_matches_the_papers_identification(params):
    """jc was read off where the hanging pendulum stopped at 1 count: r jc = m_eq g l_eq sin(0.05 deg)."""
    m_eq = params.pendulum_mass_kg
    l_eq = params.k1 / m_eq
    at_one_count = m_eq * params.gravity_m_s2 * l_eq * math.sin(math.radians(0.05))
    assert friction.joint_coulomb_torque(params, "theta") == pytest.approx(at_one_count, rel=2e-3)


def test_bad_names_are_rejected(params):
    with pytest.raises(ValueError, match="axis"):
        friction.cart_friction(params, "z", 0.1)
    with pytest.raises(ValueError, match="angle"):
        friction.joint_friction_torque(params, "psi", 0.1)
    with pytest.raises(ValueError, match="direction"):
        friction.stiction_level(params, "x", 0)
