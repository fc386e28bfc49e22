"""The upright trim (hinf.angle_trim_s): an angle offset leaves the cart off its setpoint by the design's
DC ratio (lsdp.position_per_angle_at_dc), and the trim brings it back. Checked on the suite's simulator
with a tilted table, where the rod's upright is not the table's normal."""

import math

import numpy as np
import pytest

from ipcs_card.protocol import COMMAND_DELAY_SAMPLES
from ipcs_control.design import controller_config, design_hinf
from ipcs_control.hybrid_controller import HybridController
from ipcs_control.lsdp import position_per_angle_at_dc
from ipcs_model.params import load_rig_params

simulate_module = pytest.importorskip("ipcs_sim.simulate")
from ipcs_sim.scenario import Scenario  # noqa: E402

P = load_rig_params()
TILT_DEG = 0.2
START = (0.0, 0.0, math.radians(1.0), math.radians(-0.7), 0.0, 0.0, 0.0, 0.0)


def late_mean_positions_mm(config) -> np.ndarray:
    """Mean x, y over the last 10 s of 40 s on a table tilted TILT_DEG about both axes."""
    scenario = Scenario(params=P, initial_state=START, incline_x_rad=math.radians(TILT_DEG),
                        incline_y_rad=math.radians(-TILT_DEG))
    run = simulate_module.simulate(HybridController(P, config), scenario, 40.0,
                                   command_delay_samples=COMMAND_DELAY_SAMPLES)
    return 1e3 * run.true_state[-5000:, :2].mean(axis=0)


def test_the_dc_ratio_is_the_cart_offset_per_angle_offset_of_each_axis():
    config = controller_config()
    for axis in "xy":
        ratio = position_per_angle_at_dc(design_hinf(P, axis, config).discrete)
        # measured 2026-12-18: 66.5 / 65.9 mm per degree with W2 = diag(150, 90), 66.1 / 65.9 mm with the
        # default diag(400, 360); both DC gains are negative, so the ratio is positive
        assert 0.03 < ratio * math.radians(1.0) < 0.2


def test_a_tilted_table_offsets_the_cart_by_the_dc_ratio_and_the_trim_brings_it_back():
    config = controller_config()
    predicted_mm = [1e3 * position_per_angle_at_dc(design_hinf(P, a, config).discrete) * math.radians(TILT_DEG)
                    for a in "xy"]
    untrimmed = late_mean_positions_mm({"hinf": {"angle_trim_s": 0.0}})
    assert np.abs(untrimmed) == pytest.approx(predicted_mm, rel=0.1), (untrimmed, predicted_mm)
    trimmed = late_mean_positions_mm(None)          # the default: 5 s
    assert np.all(np.abs(trimmed) < 0.5), trimmed
