"""The model check's decision rule, against its documented contract (module docstring of
ipcs_identification.model_check.analysis), on a real EquationError of a short synthetic cart-only recording:

  score  = 1 - J(candidate) / J(nominal) - 2 k / n_eff, n_eff = held-out time / cart kernel width (>= 10)
  chosen = the best score that passes score >= MIN_SCORE, own reduction >= MIN_OWN_REDUCTION,
           block wins >= MIN_BLOCK_WINS (two improved blocks at least) and a held-out drop on its own
           channels of at least one DAC step's force (own_drop_n >= resolution_n); otherwise none
  close  = the others within TIE_FRACTION of the chosen score

Candidate residuals here are the nominal residual scaled by hand, so every expected score is a closed form;
the thresholds are probed one step either side with the module's own constants (so a retuned threshold
keeps these tests valid).
"""

import math

import numpy as np
import pytest

from ipcs_identification.model_check import analysis
from ipcs_identification.model_check.causes import Candidate
from ipcs_identification.model_check.data import Recording
from ipcs_identification.model_check.residuals import EquationError
from ipcs_model.params import load_rig_params

P = load_rig_params()
DT = 0.002


def synthetic_recording(seconds=12.0):
    t = np.arange(0.0, seconds, DT)
    metres_per_count = P.hardware.ball_screw_pitch_m / P.hardware.cart_counts_per_rev
    x = 0.02 * np.sin(2 * np.pi * 0.7 * t) + 0.005 * np.sin(2 * np.pi * 2.3 * t)
    y = 0.015 * np.sin(2 * np.pi * 0.4 * t + 1.0)
    x, y = (np.round(v / metres_per_count) * metres_per_count for v in (x, y))
    return Recording(t, x, y, None, None, 2.0 * np.sin(2 * np.pi * 0.7 * t + 0.3), 1.5 * np.sin(2 * np.pi * 0.4 * t),
                     source="synthetic")


@pytest.fixture(scope="module")
def setting():
    ee = EquationError(synthetic_recording(), P)
    split = analysis.split_blocks(ee.t, max(k.h for k in ee.kernels.values()))
    weights = analysis.residual_weights(ee, split.train)
    norm = analysis.weighted_ms(ee.baseline, weights, split.train)
    base_cost = analysis.held_cost(ee.baseline, split, weights, norm)
    n_eff = max(float(np.sum(split.held)) * DT / (2.0 * ee.cart_half_width_s), 10.0)
    return ee, split, weights, norm, base_cost, n_eff


@pytest.fixture(scope="module")
def checked():
    return analysis.check(synthetic_recording(), P)


def candidate(residual, n_params=1, channels=("x", "y")):
    return Candidate(cause="test", axis="x", values={}, n_params=n_params, params=P, residual=residual,
                     channels=channels)


def scored(setting, residual, n_params=1, channels=("x", "y")):
    ee, split, weights, norm, base_cost, n_eff = setting
    c = candidate(residual, n_params, channels)
    analysis._score(c, ee, split, weights, norm, base_cost, n_eff)
    return c


def weighted_ms(r, w, mask):
    return np.sum(w[mask] * r[mask] ** 2, axis=0) / np.sum(w[mask], axis=0)


# -- the score ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("reduction", [0.1, 0.5])
@pytest.mark.parametrize("n_params", [1, 4])
def test_score_is_the_held_out_cost_reduction_less_the_parameter_penalty(setting, reduction, n_params):
    ee, *_, n_eff = setting
    c = scored(setting, ee.baseline * math.sqrt(1.0 - reduction), n_params)
    assert c.score == pytest.approx(reduction - 2.0 * n_params / n_eff, abs=1e-12)
    assert c.own_reduction == pytest.approx(1.0 - math.sqrt(1.0 - reduction), abs=1e-12)
    assert c.block_wins == 1.0


def test_the_penalty_is_two_per_parameter_per_independent_sample(setting):
    ee, *_, n_eff = setting
    one, three = (scored(setting, 0.8 * ee.baseline, k) for k in (1, 3))
    assert one.score - three.score == pytest.approx(4.0 / n_eff, rel=1e-12)
    assert 10.0 < n_eff < 1e4


def test_the_held_out_cost_weighs_each_channel_by_its_nominal_training_value(setting):
    ee, split, weights, norm, base_cost, n_eff = setting
    residual = ee.baseline.copy()
    residual[:, 0] *= math.sqrt(0.5)            # only x improves, by half its cost
    c = scored(setting, residual, 1, channels=("x",))
    expected_cost = np.sum(weighted_ms(residual, weights, split.held) / norm)
    assert c.held_cost == pytest.approx(expected_cost, rel=1e-12)
    assert c.score == pytest.approx(1.0 - expected_cost / base_cost - 2.0 / n_eff, rel=1e-12)
    assert c.own_reduction == pytest.approx(1.0 - math.sqrt(0.5), abs=1e-12)


def test_own_reduction_is_measured_on_the_cause_channels_only(setting):
    ee, *_ = setting
    residual = ee.baseline.copy()
    residual[:, 1] *= 0.5                       # y improves, x does not
    assert scored(setting, residual, channels=("x",)).own_reduction == pytest.approx(0.0, abs=1e-12)
    assert scored(setting, residual, channels=("y",)).own_reduction == pytest.approx(0.5, abs=1e-12)


def in_blocks(setting, blocks):
    ee, split, *_ = setting
    return np.isin(split.block, blocks)


def block_error(setting, b):
    ee, split, weights, *_ = setting
    return float(np.sum(weighted_ms(ee.baseline, weights, split.block == b)))


def test_block_wins_are_the_share_of_nominal_error_in_the_improved_blocks(setting):
    ee, split, *_ = setting
    b1, b2, b3 = split.held_blocks[:3]
    residual = ee.baseline.copy()
    residual[in_blocks(setting, [b1, b2])] *= 0.5
    residual[in_blocks(setting, [b3])] *= 2.0                        # one held-out block gets worse
    c = scored(setting, residual)
    e1, e2, e3 = (block_error(setting, b) for b in (b1, b2, b3))
    assert c.block_wins == pytest.approx((e1 + e2) / (e1 + e2 + e3), rel=1e-9)


def test_one_improved_block_is_no_win_and_two_are(setting):
    ee, split, *_ = setting
    one = ee.baseline.copy()
    one[in_blocks(setting, split.held_blocks[:1])] *= 0.5
    assert scored(setting, one).block_wins == 0.0
    two = ee.baseline.copy()
    two[in_blocks(setting, split.held_blocks[:2])] *= 0.5
    assert scored(setting, two).block_wins == 1.0


def test_unchanged_blocks_do_not_vote(setting):
    ee, split, *_ = setting
    residual = ee.baseline.copy()
    residual[in_blocks(setting, split.held_blocks[:2])] *= 0.5
    residual[in_blocks(setting, split.held_blocks[2:3])] *= 1.0 + 1e-12     # below the change tolerance
    assert scored(setting, residual).block_wins == 1.0


# -- the significance test, one step either side of each threshold --------------------------------------

RESOLUTION_N = 0.0032     # one DAC step's force on Y (Ka_y x 20 V / 2^16), the order the rule compares with


def passing(score=None, own=None, wins=None, drop=None):
    c = candidate(np.zeros((1, 2)))
    c.score = analysis.MIN_SCORE + 0.5 if score is None else score
    c.own_reduction = analysis.MIN_OWN_REDUCTION + 0.5 if own is None else own
    c.block_wins = min(1.0, analysis.MIN_BLOCK_WINS + 0.2) if wins is None else wins
    c.resolution_n = RESOLUTION_N
    c.own_drop_n = 2.0 * RESOLUTION_N if drop is None else drop
    return c


@pytest.mark.parametrize("field", ["score", "own", "wins", "drop"])
def test_each_threshold_is_inclusive_and_the_next_value_below_fails(field):
    limit = {"score": analysis.MIN_SCORE, "own": analysis.MIN_OWN_REDUCTION, "wins": analysis.MIN_BLOCK_WINS,
             "drop": RESOLUTION_N}[field]
    assert analysis.significant(passing(**{field: limit}))
    assert not analysis.significant(passing(**{field: math.nextafter(limit, -math.inf)}))


def test_a_candidate_clear_of_every_threshold_is_significant():
    assert analysis.significant(passing())
    assert not analysis.significant(passing(score=-1.0, own=-1.0, wins=0.0, drop=0.0))


def test_a_drop_that_is_not_a_number_is_not_significant():
    assert not analysis.significant(passing(drop=float("nan")))


# -- the choice in check() ----------------------------------------------------------------------------------

def test_the_choice_in_check_follows_the_documented_rule(checked):
    """One test on purpose: the module-scoped check() runs in its setup, and mutation testing maps a
    fixture's calls to the first test that uses it only."""
    scores = [c.score for c in checked.candidates]
    assert scores == sorted(scores, reverse=True)
    first_passing = next((c for c in checked.candidates if analysis.significant(c)), None)
    assert checked.chosen is first_passing and first_passing is not None
    assert checked.cause == first_passing.cause
    # the chosen score is the documented formula
    c = checked.chosen
    ee, split, weights = checked.ee, checked.split, checked.weights
    norm = weighted_ms(ee.baseline, weights, split.train)
    cost = lambda r: float(np.sum(weighted_ms(r, weights, split.held) / norm))  # noqa: E731
    n_eff = max(float(np.sum(split.held)) * DT / (2.0 * ee.cart_half_width_s), 10.0)
    assert c.score == pytest.approx(1.0 - cost(c.residual) / cost(ee.baseline) - 2.0 * c.n_params / n_eff, rel=1e-9)
    # close: the others within the tie fraction of the chosen score
    expected = [o for o in checked.candidates if o is not c and o.score >= (1.0 - analysis.TIE_FRACTION) * c.score]
    assert checked.close == expected and len(expected) >= 1
    assert all(o.score < (1.0 - analysis.TIE_FRACTION) * c.score
               for o in checked.candidates if o is not c and o not in checked.close)
    # the baseline RMS per channel
    for i, ch in enumerate(ee.channels):
        rms = math.sqrt(weighted_ms(ee.baseline, weights, split.held)[i]) * ee.force_scale[i]
        assert checked.baseline_rms[ch] == pytest.approx(rms, rel=1e-9)


def test_nothing_significant_means_none_and_no_close_list(checked, monkeypatch):
    best = checked.candidates[0].score
    monkeypatch.setattr(analysis, "MIN_SCORE", math.nextafter(best, math.inf))
    result = analysis.check(synthetic_recording(), P)
    assert result.chosen is None and result.cause == "none" and result.close == []
    assert [c.label for c in result.candidates] == [c.label for c in checked.candidates]


# -- the blocks ---------------------------------------------------------------------------------------------

def test_blocks_alternate_training_and_held_out_with_guards(setting):
    ee, split, *_ = setting
    assert not np.any(split.train & split.held)
    assert set(np.unique(split.block[split.train])) == set(range(0, int(split.block.max()) + 1, 2))
    assert split.held_blocks == list(range(1, int(split.block.max()) + 1, 2))
    guard = max(k.h for k in ee.kernels.values())
    assert np.all(split.block[np.abs(ee.t - ee.t[0] - (ee.t[-1] - ee.t[0]) / (split.block.max() + 1)) < guard] == -1)


def test_a_recording_too_short_for_six_blocks_is_refused():
    t = np.arange(0.0, 3.0, DT)
    with pytest.raises(analysis.ModelCheckInputError, match="recording too short to analyse"):
        analysis.split_blocks(t, 0.05)


def test_weighted_mean_square_with_small_and_with_zero_weights():
    r = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    w = np.array([[0.25, 0.5], [0.25, 0.5], [0.5, 0.0]])
    mask = np.array([True, True, True])
    expected = [(0.25 * 1 + 0.25 * 9 + 0.5 * 25) / 1.0, (0.5 * 4 + 0.5 * 16) / 1.0]
    assert analysis.weighted_ms(r, w, mask) == pytest.approx(expected, rel=1e-12)
    none = np.zeros_like(w)
    assert np.array_equal(analysis.weighted_ms(r, none, mask), [0.0, 0.0])        # no weight: no error, not nan
    assert np.array_equal(analysis.weighted_ms(r, w, np.zeros(3, bool)), [0.0, 0.0])


def test_blocks_vote_on_the_cause_channels_only(setting):
    ee, split, *_ = setting
    residual = ee.baseline.copy()
    rows = in_blocks(setting, split.held_blocks[:2])
    residual[rows, 1] *= 0.5                        # y improves in two blocks, x never changes
    assert scored(setting, residual, channels=("x",)).block_wins == 0.0
    assert scored(setting, residual, channels=("y",)).block_wins == 1.0
