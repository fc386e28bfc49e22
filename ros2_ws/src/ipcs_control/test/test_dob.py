"""DOB (eqs. (9)-(10), Table IV): the discretisation reproduces the printed digits, and the
observer estimates an input disturbance with the sign and units of eq. (10)."""

import math

import numpy as np
import pytest
from scipy import signal

from ipcs_control.dob import DisturbanceObserver
from ipcs_model.params import load_rig_params

DT = 0.002


def printed(value: float, text: str) -> bool:
    """value rounds to the printed number `text` (same count of decimals)."""
    decimals = len(text.split(".")[1]) if "." in text else 0
    return round(value, decimals) == float(text)


def table_iv_dob(servo_gain, mass, viscous):
    return DisturbanceObserver(servo_gain, mass, viscous, cutoff_hz=100.0, dt=DT)


def test_q_of_z_matches_table_iv():
    q = table_iv_dob(2.3, 3.4, 12.0).q
    assert q.b[0] == 0.0
    assert printed(q.b[1], "0.4215") and printed(q.b[2], "0.229")
    assert printed(q.a[1], "-0.5186") and printed(q.a[2], "0.1691")


@pytest.mark.parametrize("pn, b1, b2", [((2.3, 3.4, 12.0), "421.4768", "-418.083"),
                                        ((10.57, 14.5, 61.68), "391.54", "-387.75")])
def test_q_over_pn_matches_table_iv(pn, b1, b2):
    f = table_iv_dob(*pn).q_over_pn
    assert f.b[0] == 0.0
    assert printed(f.b[1], b1) and printed(f.b[2], b2)
    assert printed(f.a[1], "-0.5186") and printed(f.a[2], "0.1691")


def test_nominal_plants_from_the_parameters_are_table_iv():
    """Pn = Ka / (k0 s + mean viscous): masses exactly, damping as Table IV rounds it (12.08 -> 12)."""
    p = load_rig_params()
    assert p.k0("x") == pytest.approx(3.4) and p.k0("y") == pytest.approx(14.5)
    assert round(p.nominal_viscous("y"), 2) == 61.67 or round(p.nominal_viscous("y"), 2) == 61.68
    assert round(p.nominal_viscous("x")) == 12
    y = DisturbanceObserver(10.57, p.k0("y"), p.nominal_viscous("y"), 100.0, DT).q_over_pn
    assert printed(y.b[1], "391.54") and printed(y.b[2], "-387.75")


def test_estimates_a_constant_input_disturbance():
    """Cart = the nominal plant plus d: the DOB's compensation converges to -d (eq. (10), N = Ka)."""
    ka, m, td, d = 2.3, 3.4, 12.0, 1.7
    dob = table_iv_dob(ka, m, td)
    # exact ZOH model of M v' + Td v = F + d
    ad, bd = math.exp(-td / m * DT), (1.0 - math.exp(-td / m * DT)) / td
    v, force = 0.0, 0.5
    for _ in range(2000):
        comp = dob.compensation()
        dob.update(force, v)
        v = ad * v + bd * (force + d)
    assert comp == pytest.approx(-d, rel=1e-6)


def test_compensated_cart_follows_the_nominal_plant():
    """With the compensation added, a disturbed cart under a slow command tracks the undisturbed
    nominal response at least 10 times better than without it (after the first second)."""
    ka, m, td, d = 10.57, 14.5, 61.68, -3.0
    dob = table_iv_dob(ka, m, td)
    ad, bd = math.exp(-td / m * DT), (1.0 - math.exp(-td / m * DT)) / td
    v = v_plain = v_nominal = 0.0
    worst = worst_plain = 0.0
    for k in range(10000):
        command = 20.0 * math.sin(2 * math.pi * 0.05 * k * DT)
        applied = command + dob.compensation()
        dob.update(applied, v)
        v = ad * v + bd * (applied + d)
        v_plain = ad * v_plain + bd * (command + d)
        v_nominal = ad * v_nominal + bd * command
        if k > 500:
            worst, worst_plain = max(worst, abs(v - v_nominal)), max(worst_plain, abs(v_plain - v_nominal))
    assert worst < worst_plain / 10.0


def test_zoh_of_q_over_pn_sees_a_lighter_cart():
    """ZOH is exact for staircase inputs only: for a smooth velocity the derivative gain of Q/Pn(z)
    is that of a cart about 13 % lighter than M (documented in docs/control.md)."""
    ka, m, td = 2.3, 3.4, 12.0
    f = table_iv_dob(ka, m, td).q_over_pn
    w = 2 * math.pi * 0.1
    z = complex(math.cos(w * DT), math.sin(w * DT))
    h = (f.b[1] / z + f.b[2] / z ** 2) / (1 + f.a[1] / z + f.a[2] / z ** 2)
    effective_mass = h.imag / w * ka
    assert 0.80 * m < effective_mass < 0.92 * m
    assert h.real * ka == pytest.approx(td, rel=1e-3)


def test_q_is_the_zoh_of_a_100_hz_butterworth():
    wc = 2 * math.pi * 100.0
    num, den = [wc * wc], [1.0, math.sqrt(2.0) * wc, wc * wc]
    b, a, _ = signal.cont2discrete((num, den), DT, method="zoh")
    q = table_iv_dob(2.3, 3.4, 12.0).q
    assert np.allclose(q.b, np.ravel(b)) and np.allclose(q.a, a)


@pytest.mark.parametrize("kwargs, word", [({"cutoff_hz": 250.0}, "Nyquist"), ({"cutoff_hz": -1.0}, "cutoff"),
                                          ({"servo_gain_n_per_v": 0.0}, "servo gain"),
                                          ({"command_delay_samples": -1}, "delay"),
                                          ({"command_delay_samples": 1.5}, "delay")])
def test_bad_arguments_are_rejected(kwargs, word):
    args = {"servo_gain_n_per_v": 2.3, "nominal_mass_kg": 3.4, "nominal_viscous_n_s_per_m": 12.0,
            "cutoff_hz": 100.0, "dt": DT, **kwargs}
    with pytest.raises(ValueError, match=word):
        DisturbanceObserver(**args)
