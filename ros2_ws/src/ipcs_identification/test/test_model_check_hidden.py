"""The model check must find an effect hidden in closed-loop recordings of the simulated rig.

Each recording plants one cause, on an axis and with a size drawn from a seed (simulated_recordings.plant_effect),
in the simulator's plant only; the check runs against the paper's nominal parameters and must name the
cause and axis, recover its main parameter within 25 % and cut the held-out residual by 30 % or more.
Clean recordings must give `none`.  Recordings are lockstep simulate() runs, no ROS: balancing with a
multisine cart setpoint, or (for the Stribeck term, which lives below a few mm/s) the Figure 4
velocity-loop friction experiment, cart-only.
"""

import pytest

from ipcs_control.hybrid_controller import HybridController
from ipcs_identification.model_check import simulated_recordings
from ipcs_identification.model_check.analysis import check
from ipcs_identification.model_check.causes import CAUSES
from ipcs_identification.model_check.check_report import report_dict
from ipcs_model.params import load_rig_params
from ipcs_sim.simulate import simulate

pytestmark = pytest.mark.slow

NOMINAL = load_rig_params()
# 20 s recordings (30 s until 2026-12-17, a third of this file's time). Measured at 20 s with the seeds
# below: every planted cause named on its axis, its main parameter within 11 % of the planted move (the
# tolerance is 25 %; joint_friction 10.1 %, backlash 6.1 %, the others <= 0.6 %), the held-out residual
# cut by 0.499 (joint_friction) to 0.98 (MIN_REDUCTION 0.30), and the clean recordings' best score below 0.
# With the joint sign read from the counts (2026-12-17 17:25): joint_friction jc 0.8815 N for 0.8808 planted
# (0.1 %, was 0.970), its held-out residual cut by 0.621.
BALANCING_S = 20.0
CART_ONLY_CAUSES = {"stribeck"}
# The parameters each cause is judged by; the ones marked as deviations are compared as the change
# from nominal (a ratio of 1.2 is within 25 % of the nominal 1.0, so the value alone would prove little).
MAIN = {"input_delay": ["delay_s"], "stribeck": ["stribeck_level_n"],
        "coulomb_asymmetry": ["tc_pos_n", "tc_neg_n"], "viscous": ["td_n_s_per_m"], "dac_offset": ["offset_v"],
        "dac_deadzone": ["width_v"], "servo_gain": ["gain_ratio"], "cart_mass": ["mass_kg"],
        "cable_spring": ["k_n_per_m"], "cogging": ["amplitude_n", "period_m"], "joint_friction": ["jc_n"],
        "backlash": ["width_m"]}
NOMINAL_VALUE = {"gain_ratio": lambda axis: 1.0, "mass_kg": lambda axis: NOMINAL.cart[axis].mass_kg}
TOLERANCE = 0.25
MIN_REDUCTION = 0.30


def record(truth, seed: int, cart_only: bool, controller=None):
    if cart_only:
        scenario, controller, seconds = simulated_recordings.friction_experiment(truth, seed, NOMINAL)
    else:
        scenario = simulated_recordings.balancing_scenario(truth, BALANCING_S, seed)
        controller, seconds = controller or simulated_recordings.LqrBalancer(NOMINAL), BALANCING_S
    result = simulate(controller, scenario, seconds, seed)
    return simulated_recordings.recording_from_sim(result, NOMINAL, cart_only=cart_only, source=f"seed {seed}")


def summary(report) -> str:
    top = ", ".join(f"{c['cause']}/{c['axis']}={c['score']:.3f}" for c in report["candidates"][:4])
    return f"found {report['cause']}/{report['axis']} {report['parameters']}; top: {top}"


def assert_found(cause: str, seed: int) -> None:
    truth, axis, true = simulated_recordings.plant_effect(NOMINAL, cause, seed)
    rec = record(truth, seed, cause in CART_ONLY_CAUSES)
    report = report_dict(check(rec, NOMINAL), rec.source)
    note = f"planted {cause}/{axis} {true}; {summary(report)}"
    assert report["cause"] == cause, note
    assert report["axis"] == axis, note
    keys = MAIN.get(cause, [f"{axis}_offset_rad"])
    for key in keys:
        fitted, planted = report["parameters"][key], true[key]
        if key in NOMINAL_VALUE:
            base = NOMINAL_VALUE[key](axis)
            fitted, planted = fitted - base, planted - base
        assert abs(fitted - planted) <= TOLERANCE * abs(planted), f"{key}: {note}"
    assert report["gain"]["reduction"] >= MIN_REDUCTION, f"gain {report['gain']}; {note}"
    # A named cause whose parameter interval contains its nominal value would be a bug.
    ci = report["parameters_ci"]
    assert ci and any(not (v["low"] <= v["nominal"] <= v["high"]) for v in ci.values()), f"{ci}; {note}"


@pytest.mark.parametrize("cause", CAUSES)
def test_hidden_cause_is_found(cause):
    assert_found(cause, 1000 + CAUSES.index(cause))


@pytest.mark.parametrize("cart_only,seed", [(False, 501), (True, 502)])
def test_clean_recording_raises_no_alarm(cart_only, seed):
    rec = record(NOMINAL, seed, cart_only)
    report = report_dict(check(rec, NOMINAL), rec.source)
    assert report["cause"] == "none", summary(report)
    assert report["axis"] is None and report["parameters"] == {}
    assert report["gain"]["reduction"] == 0.0


@pytest.mark.parametrize("cause", ["none", "dac_offset"])
def test_recordings_under_the_suites_hybrid_controller(cause):
    """The same check on data from the suite's own controller (H-inf + DOB + Tustin compensation)."""
    seed = 2
    truth, axis, true = simulated_recordings.plant_effect(NOMINAL, cause, seed)
    rec = record(truth, seed, False, HybridController(NOMINAL))
    report = report_dict(check(rec, NOMINAL), rec.source)
    assert (report["cause"], report["axis"]) == (cause, axis), summary(report)
    if cause != "none":
        assert report["parameters"]["offset_v"] == pytest.approx(true["offset_v"], rel=TOLERANCE)
        assert report["gain"]["reduction"] >= MIN_REDUCTION
