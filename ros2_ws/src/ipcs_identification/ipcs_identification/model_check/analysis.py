"""The model check itself: residuals, every candidate cause fitted, the choice made on held-out data.

Samples are cut into alternating time blocks, training and held-out, with a guard of one kernel
width dropped on either side of every boundary so that no held-out residual shares a measurement
with a training one.  Candidates are fitted on the training blocks and judged on the held-out ones:

  weights = 1 / (s0^2 + u^2) per sample and channel (`residual_weights`); zero where the rod
            touches its stop
  score   = 1 - J(candidate) / J(nominal) - 2 k / n_eff
            J = sum over channels of the held-out weighted mean square residual, each channel
            divided by its nominal training value; k the candidate's parameter count; n_eff the
            number of independent held-out samples (held-out time over the cart kernel's width)
  chosen  = the best score, if it passes all of: score >= MIN_SCORE, the held-out RMS residual on
            the cause's own channels falls by >= MIN_OWN_REDUCTION, and the held-out blocks it
            improves hold at least MIN_BLOCK_WINS of the nominal error (two blocks at least).
            Otherwise the answer is `none`.
  close   = other candidates within TIE_FRACTION of the chosen score: reported as near-equivalent.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
from scipy.special import stdtrit

from ipcs_model.actuator import volts_per_code
from ipcs_model.params import AXES, RigParams

from .causes import Candidate, Fitter, fit_candidates, judged_parameters, nominal_values, refit
from .data import ModelCheckInputError, Recording
from .residuals import EquationError

MIN_SCORE = 0.02
MIN_OWN_REDUCTION = 0.10
MIN_BLOCK_WINS = 0.75
TIE_FRACTION = 0.25
# Residuals below these are taken as exact (a cart that never moves has an exactly zero residual).
CART_FLOOR_N = 1e-3
ANGLE_FLOOR_NM = 1e-4
# Alternating blocks: at least this many of each kind, each at least this long.
MIN_BLOCKS_EACH = 3
MIN_BLOCK_S = 0.6
MAX_BLOCK_S = 5.0


@dataclass
class Split:
    """Training and held-out samples of one recording.

    Attributes
    ----------
    train, held : numpy.ndarray
        Boolean masks over the output samples.
    block : numpy.ndarray
        Block index of every output sample (-1 in the guards).
    held_blocks : list of int
        Indices of the held-out blocks.
    """

    train: np.ndarray
    held: np.ndarray
    block: np.ndarray          # block index of every output sample (-1 in the guards)
    held_blocks: list[int]
    _spans: dict[int, slice] = field(default_factory=dict, init=False, repr=False, compare=False)

    def span(self, b: int) -> slice:
        """The output samples from the first to the last of block `b` (a block is one run of samples).

        Parameters
        ----------
        b : int
            Block index.

        Returns
        -------
        slice
            Index the (n_out, ...) arrays with it; `block[span] == b` selects the block inside it.
        """
        if b not in self._spans:
            rows = np.flatnonzero(self.block == b)
            self._spans[b] = slice(int(rows[0]), int(rows[-1]) + 1) if rows.size else slice(0, 0)
        return self._spans[b]


def split_blocks(t: np.ndarray, guard_s: float) -> Split:
    """Cut the samples into alternating training and held-out blocks with guards.

    Parameters
    ----------
    t : numpy.ndarray
        Output sample times, in s.
    guard_s : float
        Width dropped on either side of every block boundary, in s.

    Returns
    -------
    Split
        The masks.

    Raises
    ------
    ModelCheckInputError
        If the recording is too short for enough blocks.
    """
    duration = float(t[-1] - t[0])
    length = float(np.clip(duration / (2 * MIN_BLOCKS_EACH * 2), MIN_BLOCK_S, MAX_BLOCK_S))
    n_blocks = int(duration // length)
    if n_blocks < 2 * MIN_BLOCKS_EACH:
        raise ModelCheckInputError(
            f"recording too short to analyse: {duration + 2 * guard_s:.3g} s leaves {n_blocks} blocks of "
            f"{length:.2g} s, need {2 * MIN_BLOCKS_EACH}")
    length = duration / n_blocks
    rel = t - t[0]
    block = np.minimum((rel // length).astype(int), n_blocks - 1)
    edge_distance = np.minimum(rel - block * length, (block + 1) * length - rel)
    inner = (edge_distance > guard_s) | ((block == 0) & (rel < length / 2)) | \
            ((block == n_blocks - 1) & (rel > duration - length / 2))
    block = np.where(inner, block, -1)
    train = (block >= 0) & (block % 2 == 0)
    held = (block >= 0) & (block % 2 == 1)
    return Split(train, held, block, sorted({int(b) for b in block[held]}))


CONFIDENCE = 0.95
# A second cause is looked for on top of the first; more than two are not searched.
MAX_CAUSES = 2


@dataclass
class CheckResult:
    """The outcome of `check` on one recording.

    Attributes
    ----------
    ee : EquationError
        The analysis of the recording.
    split : Split
        Training and held-out samples.
    weights : numpy.ndarray
        Residual weights (n_out, channels).
    candidates : list of Candidate
        Every fitted cause, sorted by score, best first.
    chosen : Candidate or None
        The significant best one; None for `none`.
    close : list of Candidate
        Candidates within TIE_FRACTION of the chosen score.
    baseline_rms : dict of str to float
        Held-out RMS of the nominal model per channel, in N or N m.
    """

    ee: EquationError
    split: Split
    weights: np.ndarray
    candidates: list[Candidate]                 # sorted by score, best first
    chosen: Candidate | None
    close: list[Candidate] = field(default_factory=list)
    baseline_rms: dict[str, float] = field(default_factory=dict)
    # A further cause fitted on top of the chosen one (its check against chosen.params), if any.
    further: CheckResult | None = None

    @property
    def cause(self) -> str:
        """The chosen cause's name, or "none"."""
        return self.chosen.cause if self.chosen else "none"

    @property
    def named(self) -> list[Candidate]:
        """Every cause named, the strongest first (the chosen one, then those found on top of it)."""
        out = [self.chosen] if self.chosen else []
        return out + (self.further.named if self.further else [])

    @property
    def final_params(self) -> RigParams:
        """The extended model with every named cause."""
        if self.further is not None and self.further.chosen is not None:
            return self.further.final_params
        return self.chosen.params if self.chosen else self.ee.params


def residual_weights(ee: EquationError, train: np.ndarray) -> np.ndarray:
    """Inverse variances (n_out, channels) from the error model var = s0^2 + u^2.

    u is the friction-sign uncertainty of the sample (a worst case: the full 2 Ts jump over the
    unsure samples), s0 the channel's floor, the nominal model's mean square training residual where
    u is zero. Taking the worst case keeps the few reversals that the quantised position cannot time
    from steering a fit (on clean data they would otherwise favour small delays, masses or plays).

    Parameters
    ----------
    ee : EquationError
        The analysis.
    train : numpy.ndarray
        Training mask.

    Returns
    -------
    numpy.ndarray
        Weights (n_out, channels); zero where the rod touches its stop.
    """
    r2 = ee.baseline ** 2
    u2 = ee.friction_uncertainty ** 2
    w = np.empty_like(r2)
    train = train & ~ee.on_stop
    for ch in range(r2.shape[1]):
        sure = train & (u2[:, ch] == 0)
        base = r2[sure, ch] if sure.sum() >= 0.1 * train.sum() else r2[train, ch]
        floor = (CART_FLOOR_N if ch < 2 else ANGLE_FLOOR_NM) / ee.force_scale[ch]
        s0 = max(float(np.mean(base)), floor ** 2)
        w[:, ch] = 1.0 / (s0 + u2[:, ch])
    w[ee.on_stop] = 0.0
    return w


def weighted_ms(r: np.ndarray, w: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Per channel: the weighted mean square sum(w r^2) / sum(w) over `mask`.

    Parameters
    ----------
    r : numpy.ndarray
        Residuals (n_out, channels).
    w : numpy.ndarray
        Weights, same shape.
    mask : numpy.ndarray
        Samples to use.

    Returns
    -------
    numpy.ndarray
        One value per channel.
    """
    total = np.sum(w[mask], axis=0)
    return np.sum(w[mask] * r[mask] ** 2, axis=0) / np.where(total > 0, total, np.inf)


def held_cost(r: np.ndarray, split: Split, weights: np.ndarray, norm: np.ndarray) -> float:
    """J: the held-out weighted mean square residual, each channel divided by `norm`, summed.

    Parameters
    ----------
    r : numpy.ndarray
        Residuals (n_out, channels).
    split : Split
        Which samples are held out.
    weights : numpy.ndarray
        Residual weights.
    norm : numpy.ndarray
        Per-channel normalisation (the nominal training value).

    Returns
    -------
    float
        The cost.
    """
    return float(np.sum(weighted_ms(r, weights, split.held) / norm))


def own_rms(ee: EquationError, r: np.ndarray, w: np.ndarray, mask: np.ndarray, channels) -> float:
    """Weighted RMS in force units (N or N m) over the given channels.

    Parameters
    ----------
    ee : EquationError
        The analysis (for the force scale).
    r : numpy.ndarray
        Residuals (n_out, channels).
    w : numpy.ndarray
        Weights.
    mask : numpy.ndarray
        Samples to use.
    channels : Iterable of str
        Channel names.

    Returns
    -------
    float
        The RMS, in N or N m.
    """
    cols = [ee.channels.index(c) for c in channels]
    return float(np.sqrt(np.mean(weighted_ms(r, w, mask)[cols] * ee.force_scale[cols] ** 2)))


def _score(c: Candidate, ee: EquationError, split: Split, weights: np.ndarray, norm: np.ndarray,
           base_cost: float, n_eff: float) -> None:
    c.held_cost = held_cost(c.residual, split, weights, norm)
    c.score = 1.0 - c.held_cost / base_cost - 2.0 * c.n_params / n_eff
    before = own_rms(ee, ee.baseline, weights, split.held, c.channels)
    after = own_rms(ee, c.residual, weights, split.held, c.channels)
    c.own_reduction = 1.0 - after / before
    c.own_drop_n = before - after
    c.resolution_n = force_resolution_n(ee.params, c.channels)
    cols = [ee.channels.index(ch) for ch in c.channels]
    # Blocks vote with the nominal error they hold; blocks where the candidate changes nothing
    # (an idle axis) do not vote.  A cause needs two improved blocks at least.
    improved, total, count = 0.0, 0.0, 0
    for b in split.held_blocks:
        span = split.span(b)
        inside, w = split.block[span] == b, weights[span]
        after = np.sum(weighted_ms(c.residual[span], w, inside)[cols])
        before = np.sum(weighted_ms(ee.baseline[span], w, inside)[cols])
        if abs(after - before) > 1e-9 * max(before, 1e-300):
            total += before
            if after < before:
                improved += before
                count += 1
    c.block_wins = improved / total if total > 0 and count >= 2 else 0.0


def significant(c: Candidate) -> bool:
    """Whether a candidate passes every test for being chosen.

    The tests: score, own reduction, held-out block wins, and a held-out drop on its own channels
    of at least one DAC step's force (`resolution_n`).

    Parameters
    ----------
    c : Candidate
        A scored candidate.

    Returns
    -------
    bool
        True if it may be chosen.
    """
    return (c.score >= MIN_SCORE and c.own_reduction >= MIN_OWN_REDUCTION and c.block_wins >= MIN_BLOCK_WINS
            and c.own_drop_n >= c.resolution_n)


def force_resolution_n(params: RigParams, channels: Iterable[str]) -> float:
    """RMS of one DAC step's force (Ka x volts per code) over the cart channels among `channels`.

    Angle channels count 0: their measurement resolution enters through the residual's floor.

    Parameters
    ----------
    params : RigParams
        The rig (servo gains, DAC resolution).
    channels : Iterable of str
        Channel names; only the cart axes among them count.

    Returns
    -------
    float
        The force resolution in N (0.0 if no cart channel is given).
    """
    steps = [params.cart[c].servo_gain_n_per_v * volts_per_code(params) for c in channels if c in AXES]
    return float(np.sqrt(np.mean(np.square(steps)))) if steps else 0.0


def parameter_intervals(c: Candidate, ee: EquationError, split: Split, weights: np.ndarray,
                        norm: np.ndarray) -> None:
    """Interval of each judged parameter, and whether it excludes the nominal value (`c.moved`).

    The candidate is fitted again on every block alone (training and held-out); the spread of the
    block estimates, scaled to the training half the reported value is fitted on, gives a Student
    t interval.  It is widened by the parameter's resolution: the change of the parameter whose
    predicted force correction is one DAC step RMS on the cause's cart channels (a correction
    smaller than the actuator's resolution names nothing).

    Parameters
    ----------
    c : Candidate
        The fitted candidate; its `intervals` and `moved` are set.
    ee : EquationError
        The check's residual.
    split : Split
        The training and held-out blocks.
    weights : numpy.ndarray
        Sample weights (n_out, channels).
    norm : numpy.ndarray
        Channel norms.
    """
    nominal = nominal_values(c.cause, c.axis, ee.params)
    names = judged_parameters(c.cause, c.axis)
    blocks = sorted({int(b) for b in split.block if b >= 0})
    estimates: dict[str, list[float]] = {n: [] for n in names}
    scaled = weights / norm
    for b in blocks:
        inside = split.block == b
        # The block's own samples only: its window's residual is the whole recording's there.
        window, span = ee.window(np.flatnonzero(inside))
        fit = refit(Fitter(window, inside[span], scaled[span]), c)
        for n in names:
            estimates[n].append(fit.values[n])
    cols = [ee.channels.index(ch) for ch in c.channels]
    correction = ee.baseline - c.residual
    correction_rms = float(np.sqrt(np.mean(weighted_ms(correction, weights, split.held)[cols] *
                                           ee.force_scale[cols] ** 2)))
    f_res = force_resolution_n(ee.params, c.channels)
    t_factor = float(stdtrit(len(blocks) - 1, 0.5 + CONFIDENCE / 2))
    c.intervals, c.moved = {}, False
    for n in names:
        value, p0 = float(c.values[n]), float(nominal[n])
        spread = float(np.std(estimates[n], ddof=1)) / np.sqrt(len(blocks) / 2)
        resolution = abs(value - p0) * f_res / correction_rms if correction_rms > 0 else np.inf
        half = t_factor * spread + resolution
        excludes = bool(abs(value - p0) > half)
        c.intervals[n] = {"value": value, "low": value - half, "high": value + half, "nominal": p0,
                          "block_spread": spread, "resolution": resolution, "excludes_nominal": excludes}
        c.moved = c.moved or excludes


MAX_ON_STOP = 0.8


def check_usable(rec: Recording, params: RigParams) -> None:
    """Refuse a recording whose rod lies on its mechanical stop most of the time (fallen).

    Parameters
    ----------
    rec : Recording
        The recording.
    params : RigParams
        The rig.

    Raises
    ------
    ModelCheckInputError
        If the rod is on its stop for more than MAX_ON_STOP of the samples.
    """
    if not rec.has_angles:
        return
    limit = np.radians(params.pendulum.stop_angle_deg - 0.1)
    on_stop = float(np.mean((np.abs(rec.theta) >= limit) | (np.abs(rec.phi) >= limit)))  # type: ignore[arg-type]
    if on_stop > MAX_ON_STOP:
        raise ModelCheckInputError(
            f"{rec.source}: the rod rests on its mechanical stop for {100 * on_stop:.0f} % of the recording; "
            "the model check needs the pendulum balancing (or a cart-only recording without angles)")


def check(rec: Recording, params: RigParams, progress: Callable[[str], None] = lambda s: None,
          max_causes: int = MAX_CAUSES, previous: EquationError | None = None) -> CheckResult:
    """Run the whole model check on one recording against `params` (the model to test).

    Parameters
    ----------
    rec : Recording
        The recording.
    params : RigParams
        The model to test.
    progress : Callable[[str], None]
        Receives one line per stage.
    max_causes : int
        How many causes to look for, each on top of the ones before.
    previous : EquationError or None
        The residual of an earlier pass on the same recording (its per-sample terms are reused).

    Returns
    -------
    CheckResult
        The first cause in `chosen`, a further one (checked against the first's extended model) in
        `further`; the candidates and the evidence.

    Raises
    ------
    ModelCheckInputError
        If the recording cannot be analysed (too short, rod on its stop).
    """
    check_usable(rec, params)
    ee = EquationError(rec, params) if previous is None else previous.with_params(params)
    guard = max(k.h for k in ee.kernels.values())
    split = split_blocks(ee.t, guard)
    on_stop = float(np.mean(ee.on_stop))
    if on_stop > 0:
        progress(f"the rod is on its stop around {100 * on_stop:.0f} % of the samples: those are left out")
    if np.sum(split.held & ~ee.on_stop) < 0.1 * np.sum(split.held):
        raise ModelCheckInputError(
            f"{rec.source}: the rod rests on its mechanical stop for {100 * on_stop:.0f} % of the recording; "
            "the model check needs the pendulum balancing (or a cart-only recording without angles)")
    progress(f"residuals of the nominal model on {len(ee.t)} samples ({rec.duration_s:.1f} s), "
             f"{len(split.held_blocks)} held-out blocks")
    r0 = ee.baseline
    weights = residual_weights(ee, split.train)
    norm = weighted_ms(r0, weights, split.train)
    fitter = Fitter(ee, split.train, weights / norm)
    candidates = fit_candidates(fitter, lambda name: progress(f"fitting {name}"))
    base_cost = held_cost(r0, split, weights, norm)
    n_eff = max(float(np.sum(split.held)) * rec.dt / (2.0 * ee.cart_half_width_s), 10.0)
    for c in candidates:
        _score(c, ee, split, weights, norm, base_cost, n_eff)
    candidates.sort(key=lambda c: -c.score)
    chosen = None
    for c in candidates:
        if not significant(c):
            continue
        parameter_intervals(c, ee, split, weights, norm)
        if c.moved:
            chosen = c
            break
        progress(f"{c.label}: gain {100 * c.own_reduction:.0f} % but its parameter stays within its interval "
                 "of nominal: not named")
    close = []
    if chosen is not None:
        close = [c for c in candidates if c is not chosen and c.score >= (1.0 - TIE_FRACTION) * chosen.score]
    baseline_rms = {ch: own_rms(ee, r0, weights, split.held, (ch,)) for ch in ee.channels}
    result = CheckResult(ee, split, weights, candidates, chosen, close, baseline_rms)
    if chosen is not None and max_causes > 1:
        progress(f"{chosen.label} named; looking for a further cause on top of it")
        further = check(rec, chosen.params, progress, max_causes - 1, previous=ee)
        if further.chosen is not None and further.chosen.label != chosen.label:
            result.further = further
    return result
