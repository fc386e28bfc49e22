"""Tustin compensation: eq. (7) per axis and direction outside the zero band, a continuous ramp inside."""

import math

import pytest

from ipcs_control.friction_compensation import FrictionCompensator, TustinTerms, velocity_quantum
from ipcs_model.params import load_rig_params

P = load_rig_params()

# Eq. (7) as printed: (axis, Tc+, Ts+, vs+, Td+, Tc-, Ts-, vs-, Td-)
EQ7 = {"x": (0.4151, 0.54, 7.389e-4, 11.1871, 0.4701, 0.55, 8.392e-4, 12.976),
       "y": (1.7789, 2.4311, 3.662e-3, 54.7558, 2.116, 2.9596, 4.094e-3, 68.5919)}


def eq7(axis, v):
    tc, ts, vs, td, tcn, tsn, vsn, tdn = EQ7[axis]
    if v > 0:
        return tc + (ts - tc) * math.exp(-v / vs) + td * v
    return -(tcn + (tsn - tcn) * math.exp(-abs(v) / vsn) + tdn * abs(v))


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("v", [0.002, 0.01, 0.1, -0.002, -0.01, -0.3])
def test_matches_eq7_outside_the_band(axis, v):
    assert FrictionCompensator(P, axis)(v) == pytest.approx(eq7(axis, v), rel=1e-12)


def test_band_is_one_count_per_sample_by_default():
    comp = FrictionCompensator(P, "x")
    assert comp.band_m_s == pytest.approx(0.005 / 4000 * 500)
    assert velocity_quantum(P) == pytest.approx(6.25e-4)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_ramp_inside_the_band_is_continuous_and_zero_at_rest(axis):
    comp = FrictionCompensator(P, axis)
    band = comp.band_m_s
    assert comp(0.0) == 0.0
    assert comp(band * 1.000001) == pytest.approx(comp(band * 0.999999), rel=1e-5)
    assert comp(-band * 1.000001) == pytest.approx(comp(-band * 0.999999), rel=1e-5)
    inside = [comp(band * k / 10) for k in range(1, 10)]
    assert all(a < b for a, b in zip(inside, inside[1:]))
    assert abs(comp(band / 2)) < abs(eq7(axis, band / 2))


def test_no_band_gives_the_full_jump():
    comp = FrictionCompensator(P, "x", zero_band_counts_per_sample=0.0)
    assert comp(1e-9) == pytest.approx(0.54, rel=1e-4)
    assert comp(-1e-9) == pytest.approx(-0.55, rel=1e-4)


@pytest.mark.parametrize("terms, removed", [
    (TustinTerms(coulomb=False), lambda v: 0.4151),
    (TustinTerms(viscous=False), lambda v: 11.1871 * v),
    (TustinTerms(stribeck=False), lambda v: (0.54 - 0.4151) * math.exp(-v / 7.389e-4)),
])
def test_each_term_can_be_dropped(terms, removed):
    v = 0.0015
    full = FrictionCompensator(P, "x")(v)
    assert FrictionCompensator(P, "x", terms)(v) == pytest.approx(full - removed(v), rel=1e-12)


def test_bad_arguments():
    with pytest.raises(ValueError, match="axis"):
        FrictionCompensator(P, "z")
    with pytest.raises(ValueError, match="zero_band"):
        FrictionCompensator(P, "x", zero_band_counts_per_sample=-1.0)
