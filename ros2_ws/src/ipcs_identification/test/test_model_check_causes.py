"""Candidate causes: the fitted residual must be what the written extended model really gives."""

from dataclasses import replace

import numpy as np
import pytest

from ipcs_identification.model_check import analysis, causes, simulated_recordings
from ipcs_identification.model_check.residuals import EquationError
from ipcs_model.params import load_rig_params, rig_params_from_mapping, rig_params_to_mapping
from ipcs_sim.simulate import simulate

P = load_rig_params()


@pytest.fixture(scope="module")
def fitted():
    """A 16 s balancing run with a Y cable spring, every candidate fitted to it."""
    truth = P.with_changes(imperfections=replace(P.imperfections, y=replace(P.imperfections.y,
                                                                            cable_spring_n_per_m=40.0)))
    scenario = simulated_recordings.balancing_scenario(truth, 16.0, 9)
    rec = simulated_recordings.recording_from_sim(simulate(simulated_recordings.LqrBalancer(P), scenario, 16.0, 9), P)
    ee = EquationError(rec, P)
    split = analysis.split_blocks(ee.t, max(k.h for k in ee.kernels.values()))
    weights = analysis.residual_weights(ee, split.train)
    fitter = causes.Fitter(ee, split.train, weights / analysis.weighted_ms(ee.baseline, weights, split.train))
    return ee, causes.fit_candidates(fitter)


def test_every_cause_on_every_axis_is_tried(fitted):
    _, cands = fitted
    labels = {c.label for c in cands}
    for cause in causes.CART_CAUSES:
        assert {f"{cause}/x", f"{cause}/y"} <= labels
    assert {"input_delay", "encoder_offset/theta", "encoder_offset/phi", "joint_friction/theta",
            "joint_friction/phi"} <= labels


def test_fitted_residual_is_the_extended_models(fitted):
    """The fast (regressor) residuals must equal a fresh evaluation of the written parameters."""
    ee, cands = fitted
    for c in cands:
        if c.cause == "encoder_offset" and c.axis == "both":
            continue                                    # first order in two offsets at once
        source = c.ee or EquationError(ee.rec, c.params)
        if c.ee is None:
            source.__dict__.update(qd=ee.qd, stuck=ee.stuck)
        if c.cause == "cogging":
            # The parameter file has no phase: evaluate the fitted law, with its phase, as an extra force.
            x = ee.q[:, "xy".index(c.axis)]
            law = -c.values["amplitude_n"] * np.sin(2 * np.pi * x / c.values["period_m"] + c.values["phase_rad"])
            without = c.params.with_changes(imperfections=replace(c.params.imperfections, **{c.axis: replace(
                getattr(c.params.imperfections, c.axis), cogging_amplitude_n=0.0)}))
            exact = source.residual(without, extra={c.axis: law})
        else:
            exact = source.residual(c.params)
        rms = np.sqrt(np.mean(c.residual ** 2, axis=0))
        # static friction balances a held force but a sampled one only to half a sample: a few % at most,
        # at the few samples where a cart sticks or breaks away
        assert np.all(np.sqrt(np.mean((exact - c.residual) ** 2, axis=0)) <= 0.01 * rms + 1e-12), c.label


def test_extended_parameters_are_a_valid_rig(fitted):
    _, cands = fitted
    for c in cands:
        again = rig_params_from_mapping(rig_params_to_mapping(c.params))
        assert again == c.params, c.label


def test_the_planted_spring_is_the_best_fit(fitted):
    ee, cands = fitted
    spring = next(c for c in cands if c.label == "cable_spring/y")
    assert spring.values["k_n_per_m"] == pytest.approx(40.0, rel=0.1)


def test_fitter_respects_bounds():
    ee = type("E", (), {"baseline": np.zeros((5, 1))})()
    f = causes.Fitter(ee, np.ones(5, bool), np.ones((5, 1)))
    g = np.arange(5.0)[:, None]
    assert f.linear(3.0 * g, [g])[0] == pytest.approx(3.0)
    assert f.linear(3.0 * g, [g], upper=[1.0])[0] == pytest.approx(1.0)
    two = f.linear(2.0 * g + g ** 2, [g, g ** 2], lower=[0.0, 1.5])
    assert two[1] == pytest.approx(1.5) and two[0] > 0


def _differences(a: dict, b: dict, prefix: str = "") -> set[str]:
    """Dotted keys whose values differ between two parameter mappings of the same shape."""
    keys = set()
    for key in a:
        if isinstance(a[key], dict):
            keys |= _differences(a[key], b[key], f"{prefix}{key}.")
        elif a[key] != b[key]:
            keys.add(prefix + key)
    return keys


# What each cause may change in the parameter file (docs/model_check.md, section 5); {a} is its axis.
OWN_KEYS = {"input_delay": {"imperfections.input_delay_s"},
            "encoder_offset": {"imperfections.encoder_offset_rad.theta", "imperfections.encoder_offset_rad.phi"},
            "joint_friction": {"pendulum.joint_coulomb_n.{a}"},
            "stribeck": {f"cart.{{a}}.friction.{d}.{k}" for d in ("positive", "negative")
                         for k in ("stiction_n", "stribeck_velocity_m_s")},
            "coulomb_asymmetry": {f"cart.{{a}}.friction.{d}.{k}" for d in ("positive", "negative")
                                  for k in ("coulomb_n", "stiction_n")},
            "viscous": {"cart.{a}.friction.positive.viscous_n_s_per_m", "cart.{a}.friction.negative.viscous_n_s_per_m"},
            "dac_offset": {"imperfections.{a}.dac_offset_v"}, "dac_deadzone": {"imperfections.{a}.dac_deadzone_v"},
            "servo_gain": {"imperfections.{a}.servo_gain_ratio"}, "cart_mass": {"cart.{a}.mass_kg"},
            "cable_spring": {"imperfections.{a}.cable_spring_n_per_m"},
            "cogging": {"imperfections.{a}.cogging_amplitude_n", "imperfections.{a}.cogging_period_m"},
            "backlash": {"imperfections.{a}.backlash_m"}}


def test_no_candidate_fits_a_nuisance_term_that_the_none_model_lacks(fitted):
    """The `none` model and every candidate have the same freedom besides the cause's own parameters.

    Each candidate's extended model differs from the nominal one only in the cause's own entries of the
    parameter file: no offset, bias or estimator term is fitted along with a cause, so no candidate can
    win on nuisance fitting alone (issue 16, item 2): with those entries pinned at nominal the candidate
    is the nominal model.
    """
    ee, cands = fitted
    nominal = rig_params_to_mapping(P)
    for c in cands:
        changed = _differences(rig_params_to_mapping(c.params), nominal)
        own = {k.format(a=c.axis) for k in OWN_KEYS[c.cause]}
        assert changed <= own, f"{c.label} also changes {sorted(changed - own)}"
