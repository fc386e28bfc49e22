"""Experiment 2c (table_vi_mismatch): the plant's friction is scaled, the controller's is not; the JSON holds
the documented keys; the ordering verdict names the row with the smallest RMS."""

import json
import math

import pytest

from ipcs_experiments.paper import table_vi_mismatch as tvm
from ipcs_model.params import load_rig_params


def test_the_scaled_plant_has_every_cart_friction_force_scaled_and_the_stribeck_velocity_kept():
    paper, plant = load_rig_params(), tvm.scaled_friction(1.3)
    for axis in ("x", "y"):
        for direction in ("positive", "negative"):
            p = getattr(paper.cart[axis].friction, direction)
            q = getattr(plant.cart[axis].friction, direction)
            assert q.coulomb_n == pytest.approx(1.3 * p.coulomb_n)
            assert q.stiction_n == pytest.approx(1.3 * p.stiction_n)
            assert q.viscous_n_s_per_m == pytest.approx(1.3 * p.viscous_n_s_per_m)
            assert q.stribeck_velocity_m_s == p.stribeck_velocity_m_s
    assert plant.pendulum == paper.pendulum
    with pytest.raises(ValueError, match="friction scale"):
        tvm.scaled_friction(0.0)


def test_the_ordering_verdict_names_the_smallest_rms_per_quantity():
    def row(x, y, theta, phi):
        return {"x_rms_mm": x, "y_rms_mm": y, "theta_rms_deg": theta, "phi_rms_deg": phi}

    rows = {tvm.FULL: row(1.0, 2.0, 0.02, 0.02), "hinf": row(3.0, 1.5, 0.05, 0.01)}
    verdict = tvm.full_is_best(rows)
    assert verdict["x_rms_mm"] == {"best": tvm.FULL, "full_is_best": True}
    assert verdict["y_rms_mm"]["best"] == "hinf" and not verdict["position"] and not verdict["all"]
    rows["hinf"] = row(3.0, 2.5, 0.05, 0.05)
    assert tvm.full_is_best(rows)["all"]


def test_a_short_run_writes_the_documented_keys(tmp_path):
    result = tvm.run(tmp_path, scales=(1.3,), seeds=(0,), duration_s=2.0, window_s=1.0, strategies=(tvm.FULL,))
    data = json.loads((tmp_path / "table_vi_mismatch.json").read_text())
    assert data == json.loads(json.dumps(result.data))
    assert {"duration_s", "window_s", "seeds", "friction_scales", "strategies", "rows", "ordering",
            "runs"} <= set(data)
    row = data["rows"]["1.3"][tvm.FULL]
    for key in ("x_rms_mm", "x_max_mm", "theta_rms_deg", "phi_max_deg", "faults"):
        assert math.isfinite(row[key])
    assert row["x_rms_mm"] <= row["x_max_mm"] and row["faults"] == 0
    assert data["runs"][0]["friction_scale"] == 1.3 and data["runs"][0]["seed"] == 0
    with pytest.raises(ValueError, match="in process only"):
        tvm.run(tmp_path, backend="full stack")
