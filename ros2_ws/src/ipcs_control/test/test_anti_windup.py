"""Observer-form anti-windup of the H-inf law (ipcs_control.lsdp.DiscreteController, hinf.anti_windup)."""

import math

import numpy as np
import pytest

from ipcs_control.design import controller_config, design_hinf
from ipcs_control.lsdp import DiscreteController, observer_anti_windup_gain
from ipcs_model.params import load_rig_params

P = load_rig_params()
LIMIT_N = 2.0


# The design these figures were first measured on (issue 12's W2 before the angle weight went to 360).
W2_150_90 = {"hinf": {"w2_position": 150.0, "w2_angle": 90.0}}


def samples_still_clipped_after_release(axis: str, anti_windup: bool, clipped_s: float = 2.0,
                                        config=None) -> int:
    """A 1 deg angle error held while the force is clipped at +-LIMIT_N for `clipped_s`, then the error goes
    to zero: the number of samples the controller's output still asks for more than the limit."""
    design = design_hinf(P, axis, controller_config(config)).discrete
    k = DiscreteController(design, observer_anti_windup_gain(design) if anti_windup else None)
    held = (0.0, -math.radians(1.0))
    for _ in range(int(clipped_s * P.hardware.sample_rate_hz)):
        applied = max(-LIMIT_N, min(LIMIT_N, k.output(held)))
        k.advance(held, applied)
    clipped = 0
    for _ in range(int(5.0 * P.hardware.sample_rate_hz)):
        out = k.output((0.0, 0.0))
        clipped += abs(out) > LIMIT_N
        k.advance((0.0, 0.0), max(-LIMIT_N, min(LIMIT_N, out)))
    return clipped


@pytest.mark.parametrize("axis", ["x", "y"])
def test_after_a_long_saturation_the_law_leaves_the_limit_sooner_with_anti_windup(axis):
    with_observer = samples_still_clipped_after_release(axis, True, config=W2_150_90)
    without = samples_still_clipped_after_release(axis, False, config=W2_150_90)
    # Measured: 507 / 1179 samples on X, 804 / 1069 on Y.
    assert with_observer < 0.8 * without, (with_observer, without)
    # And the observer's state does not grow with the length of the saturation.
    assert samples_still_clipped_after_release(axis, True, clipped_s=4.0, config=W2_150_90) <= with_observer + 5


@pytest.mark.parametrize("axis", ["x", "y"])
def test_the_default_design_also_leaves_the_limit_sooner_with_anti_windup(axis):
    # The default's angle weight is 4 times larger, so 1 deg asks 4 times the force and both stay clipped
    # longer: measured with W2 = diag(400, 360) 557 / 591 samples on X, 851 / 1249 on Y (2026-12-18).
    with_observer = samples_still_clipped_after_release(axis, True)
    without = samples_still_clipped_after_release(axis, False)
    assert with_observer < without, (with_observer, without)
    assert samples_still_clipped_after_release(axis, True, clipped_s=4.0) <= with_observer + 5


@pytest.mark.parametrize("axis", ["x", "y"])
def test_unclipped_the_observer_form_is_the_controller_itself(axis):
    design = design_hinf(P, axis).discrete
    plain, observer = DiscreteController(design), DiscreteController(design, observer_anti_windup_gain(design))
    rng = np.random.default_rng(1)
    for e in rng.normal(0.0, 0.01, (200, 2)):
        assert observer.output(e) == pytest.approx(plain.output(e), rel=1e-12, abs=1e-12)
        plain.advance(e)
        observer.advance(e, observer.output(e))


def test_the_observer_gain_is_stabilising():
    for axis in ("x", "y"):
        design = design_hinf(P, axis).discrete
        gain = observer_anti_windup_gain(design)
        assert max(abs(np.linalg.eigvals(design.A - np.outer(gain, design.C[0])))) < 0.999
