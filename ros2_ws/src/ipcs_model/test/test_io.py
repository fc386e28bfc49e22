"""Actuator (force <-> volts <-> DAC codes) and sensor (counts <-> SI) conversions."""

import math
from dataclasses import replace

import numpy as np
import pytest

from ipcs_model import actuator, sensors
from ipcs_model.params import AxisImperfections, load_rig_params


@pytest.fixture(scope="module")
def params():
    return load_rig_params()


def test_dac_code_is_round_v_over_10_times_32767_saturating(params):
    for v in (0.0, 1e-4, 0.00016, -0.00016, 1.0, -3.3, 9.9999, -9.9999):
        expected = int(math.copysign(math.floor(abs(v) / 10 * 32767 + 0.5), v))
        assert actuator.volts_to_code(params, v) == expected
    assert actuator.volts_to_code(params, 10.0) == 32767
    assert actuator.volts_to_code(params, 25.0) == 32767
    assert actuator.volts_to_code(params, -25.0) == -32768
    assert actuator.dac_code_limits(params) == (-32768, 32767)


def test_code_to_volts_inverts_within_half_a_code(params):
    step = 10.0 / 32767
    assert actuator.volts_per_code(params) == pytest.approx(step)
    for v in np.linspace(-9.99, 9.99, 41):
        back = actuator.code_to_volts(params, actuator.volts_to_code(params, float(v)))
        assert abs(back - v) <= 0.5 * step + 1e-12
    for code in (-32768, -1, 0, 1, 12345, 32767):
        assert actuator.volts_to_code(params, actuator.code_to_volts(params, code)) == code


def test_bad_codes_and_voltages_are_rejected(params):
    for bad in (32768, -32769, 1.5, True, "3"):
        with pytest.raises(ValueError, match="DAC code"):
            actuator.code_to_volts(params, bad)
    with pytest.raises(ValueError, match="finite"):
        actuator.volts_to_code(params, math.nan)
    with pytest.raises(ValueError, match="axis"):
        actuator.force_to_volts(params, "z", 1.0)


def test_force_and_volts_use_the_servo_gain(params):
    assert actuator.force_to_volts(params, "x", 2.3) == pytest.approx(1.0)
    assert actuator.force_to_volts(params, "y", 10.57) == pytest.approx(1.0)
    assert actuator.volts_to_force(params, "y", -2.0) == pytest.approx(-21.14)
    assert actuator.force_to_code(params, "x", 2.3) == round(32767 / 10)


def test_plant_side_imperfections(params):
    imp = AxisImperfections(dac_offset_v=0.01, dac_deadzone_v=0.05, servo_gain_ratio=1.2)
    assert actuator.driver_input_volts(imp, 0.0) == 0.0  # the offset sits inside the dead zone
    assert actuator.driver_input_volts(imp, 0.03) == 0.0
    assert actuator.driver_input_volts(imp, 1.0) == pytest.approx(1.0 + 0.01 - 0.05)
    assert actuator.driver_input_volts(imp, -1.0) == pytest.approx(-1.0 + 0.01 + 0.05)
    volts = [-1.0, -0.06, -0.04, 0.0, 0.03, 0.04, 0.05, 1.0]
    assert actuator.driver_input_volts_array(imp, volts).tolist() == [actuator.driver_input_volts(imp, v)
                                                                       for v in volts]
    p = params.with_changes(imperfections=replace(params.imperfections, x=imp))
    assert actuator.plant_drive_force(p, "x", 1.0) == pytest.approx(2.3 * 1.2 * 0.96)
    assert actuator.plant_drive_force(p, "y", 1.0) == pytest.approx(10.57)  # Y untouched
    assert actuator.plant_drive_force(params, "x", 1.0) == pytest.approx(2.3)


def test_encoder_resolutions(params):
    assert sensors.cart_metres_per_count(params) == pytest.approx(1.25e-6)
    assert math.degrees(sensors.angle_rad_per_count(params)) == pytest.approx(0.05)


def test_counts_to_si_and_back_is_exact(params):
    rng = np.random.default_rng(5)
    for counts in [(0, 0, 0, 0), (1, -1, 1, -1), (128000, -128000, 360, -360)] + \
            [tuple(int(c) for c in rng.integers(-2 ** 31, 2 ** 31, 4)) for _ in range(20)]:
        assert sensors.si_to_counts(params, sensors.counts_to_si(params, counts)) == counts


def test_si_to_counts_is_within_half_a_count(params):
    rng = np.random.default_rng(6)
    res = np.array(sensors.resolutions(params))
    for _ in range(50):
        q = rng.uniform(-1, 1, 4) * np.array([0.16, 0.16, 0.32, 0.32])
        back = sensors.counts_to_si(params, sensors.si_to_counts(params, q))
        assert np.all(np.abs(back - q) <= 0.5 * res + 1e-15)


def test_counts_are_int32_like(params):
    assert sensors.wrap_int32(2 ** 31) == -2 ** 31
    assert sensors.wrap_int32(-2 ** 31 - 1) == 2 ** 31 - 1
    per = sensors.cart_metres_per_count(params)
    assert sensors.cart_counts(params, (2 ** 31 + 5) * per) == -2 ** 31 + 5
    assert sensors.cart_counts(params, -per * 0.5) == -1  # half away from zero
    with pytest.raises(ValueError, match="int32"):
        sensors.cart_metres(params, 2 ** 31)
    with pytest.raises(ValueError, match="integers"):
        sensors.angle_radians(params, 1.0)
    with pytest.raises(ValueError, match="4 encoder counts"):
        sensors.counts_to_si(params, (1, 2, 3))
    with pytest.raises(ValueError, match="non-finite"):
        sensors.angle_counts(params, math.inf)
