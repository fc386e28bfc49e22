"""The DOB with a command delay (delays > 0), against an independent discretisation, and its input bounds.

Contract (ipcs_control.dob): compensation() at step k is Ka [Q(z) u* - Q/Pn(z) xdot] from the inputs of
earlier samples, where u* is the force input of the nominal plant in volts, delayed by
`command_delay_samples` samples (the card applies a command a sample after it is sent). The expected values
here come from scipy's ZOH of eq. (9)'s Butterworth and of Q/Pn, run through scipy.signal.lfilter, not
from the module's filters.
"""

import math

import numpy as np
import pytest
from scipy import signal

from ipcs_control.dob import DisturbanceObserver

DT = 0.002
KA, MASS, VISCOUS, CUTOFF = 2.3, 3.4, 12.0, 100.0


def reference_filters():
    wc = 2 * math.pi * CUTOFF
    den = [1.0, math.sqrt(2) * wc, wc * wc]
    q_b, q_a, _ = signal.cont2discrete(([wc * wc], den), DT, method="zoh")
    qpn_b, qpn_a, _ = signal.cont2discrete((np.polymul([wc * wc], [MASS, VISCOUS]) / KA, den), DT, method="zoh")
    return (np.ravel(q_b), q_a), (np.ravel(qpn_b), qpn_a)


def expected_compensation(forces, velocities, delay):
    (q_b, q_a), (qpn_b, qpn_a) = reference_filters()
    volts = np.concatenate([np.zeros(delay), np.asarray(forces) / KA])[:len(forces)]
    # b0 = 0: lfilter's y[k] depends on inputs up to k-1 only, as compensation() before update() does.
    return KA * (signal.lfilter(q_b, q_a, volts) - signal.lfilter(qpn_b, qpn_a, velocities))


def run(dob, forces, velocities):
    out = []
    for f, v in zip(forces, velocities):
        out.append(dob.compensation())
        dob.update(f, v)
    return np.array(out)


@pytest.mark.parametrize("delay", [0, 1, 2, 5])
def test_compensation_matches_an_independent_zoh_filter_with_the_delayed_force(delay):
    rng = np.random.default_rng(17 + delay)
    forces = rng.normal(0.0, 10.0, 60)
    velocities = rng.normal(0.0, 0.1, 60)
    got = run(DisturbanceObserver(KA, MASS, VISCOUS, CUTOFF, DT, command_delay_samples=delay), forces, velocities)
    assert np.allclose(got, expected_compensation(forces, velocities, delay), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("delay", [1, 3])
def test_a_force_reaches_q_exactly_delay_plus_one_samples_later(delay):
    dob = DisturbanceObserver(KA, MASS, VISCOUS, CUTOFF, DT, command_delay_samples=delay)
    outputs = run(dob, [5.0] + [0.0] * (delay + 2), [0.0] * (delay + 3))
    assert np.all(outputs[:delay + 1] == 0.0)
    assert outputs[delay + 1] == pytest.approx(KA * reference_filters()[0][0][1] * 5.0 / KA, rel=1e-9)


def test_reset_forgets_the_forces_still_in_the_delay_line():
    dob = DisturbanceObserver(KA, MASS, VISCOUS, CUTOFF, DT, command_delay_samples=2)
    dob.update(5.0, 0.0)
    dob.update(5.0, 0.0)
    dob.reset()
    assert run(dob, [0.0] * 4, [0.0] * 4).tolist() == [0.0] * 4


@pytest.mark.parametrize("delay, ok", [(0, True), (10, True), (11, False), (-1, False), (True, False), (1.0, False)])
def test_command_delay_is_an_integer_in_0_to_10(delay, ok):
    if ok:
        assert DisturbanceObserver(KA, MASS, VISCOUS, CUTOFF, DT, command_delay_samples=delay).command_delay_samples \
            == delay
    else:
        with pytest.raises(ValueError, match="command delay"):
            DisturbanceObserver(KA, MASS, VISCOUS, CUTOFF, DT, command_delay_samples=delay)


def test_cutoff_must_be_strictly_below_nyquist():
    assert DisturbanceObserver(KA, MASS, VISCOUS, 249.0, DT).q.b[0] == 0.0
    with pytest.raises(ValueError, match="Nyquist"):
        DisturbanceObserver(KA, MASS, VISCOUS, 250.0, DT)


@pytest.mark.parametrize("args, what", [
    ((0.0, MASS, VISCOUS, CUTOFF, DT), "servo gain"),
    ((math.nan, MASS, VISCOUS, CUTOFF, DT), "servo gain"),
    ((KA, 0.0, VISCOUS, CUTOFF, DT), "nominal mass"),
    ((KA, MASS, VISCOUS, -1.0, DT), "cutoff"),
    ((KA, MASS, VISCOUS, CUTOFF, 0.0), "sample time"),
    ((KA, MASS, VISCOUS, CUTOFF, math.inf), "sample time"),
    ((KA, MASS, -1e-9, CUTOFF, DT), "viscous"),
    ((KA, MASS, math.inf, CUTOFF, DT), "viscous"),
])
def test_bad_dob_arguments_are_refused_by_name(args, what):
    with pytest.raises(ValueError, match=what):
        DisturbanceObserver(*args)


def test_zero_viscous_coefficient_is_allowed():
    assert DisturbanceObserver(KA, MASS, 0.0, CUTOFF, DT).q_over_pn.b[0] == 0.0


def test_only_second_order_filters_are_discretised():
    from ipcs_control.dob import zoh
    with pytest.raises(ValueError, match=r"^DOB filters must be 2nd order$"):
        zoh([1.0], [1.0, 1.0], DT)
    f = zoh([4.0], [1.0, 2.0, 4.0], DT)
    assert len(f.b) == 3 and f.a[0] == 1.0


def test_a_filter_with_direct_feedthrough_is_refused():
    from ipcs_control.dob import DiscreteFilter, _Biquad
    with pytest.raises(ValueError, match=r"^DOB filter must be strictly proper$"):
        _Biquad(DiscreteFilter((0.1, 0.2, 0.3), (1.0, 0.5, 0.25)))


@pytest.mark.parametrize("args, message", [
    ((0.0, MASS, VISCOUS, CUTOFF, DT), "DOB: servo gain must be finite and > 0, got 0.0"),
    ((KA, -1.0, VISCOUS, CUTOFF, DT), "DOB: nominal mass must be finite and > 0, got -1.0"),
    ((KA, MASS, VISCOUS, 0.0, DT), "DOB: cutoff must be finite and > 0, got 0.0"),
    ((KA, MASS, VISCOUS, CUTOFF, -0.002), "DOB: sample time must be finite and > 0, got -0.002"),
    ((KA, MASS, VISCOUS, 300.0, DT), "DOB: cutoff 300.0 Hz must be below the Nyquist frequency 250.0 Hz"),
])
def test_dob_argument_messages_are_exact(args, message):
    with pytest.raises(ValueError) as info:
        DisturbanceObserver(*args)
    assert str(info.value) == message


def test_the_default_command_delay_is_zero():
    rng = np.random.default_rng(5)
    forces, velocities = rng.normal(0.0, 10.0, 20), rng.normal(0.0, 0.1, 20)
    dob = DisturbanceObserver(KA, MASS, VISCOUS, CUTOFF, DT)
    assert dob.command_delay_samples == 0
    assert np.allclose(run(dob, forces, velocities), expected_compensation(forces, velocities, 0), atol=1e-9)
