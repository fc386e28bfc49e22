"""Friction-velocity maps from force and velocity data, and what a Stribeck term adds.

Two static maps are compared on the same samples, per direction of motion:
  Coulomb + viscous   f = Tc + Td |v|
  Tustin (eq. (2))    f = Tc + (Ts - Tc) exp(-|v|/vs) + Td |v|
Every coefficient is kept physical (non-negative, Ts >= Tc, vs within the velocity range
the data covers), and the comparison is a blocked cross-validation over time: samples are
cut into short time blocks dealt round-robin to the folds, so each fold predicts blocks it
never saw.  Samples near standstill are left out (there the force is stiction, not a map).

Input: the rack-and-pinion pair of recorders (a data-acquisition card with the load-cell
force, a servo recorder with the motor speed; calibration as documented with the data), or
a generic CSV with columns t, v (m/s) and force (N, the drive force; the inertial force
m dv/dt is removed with `mass_kg`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import nnls
from scipy.signal import butter, filtfilt

from .data import ModelCheckInputError, _first_line, _head, is_force_card, is_servo_recorder

# Fewest moving samples per direction for a fit with cross-validation.
MIN_MOVING_SAMPLES = 50
CV_FOLDS = 5
CV_BLOCK_S = 0.02
STRIBECK_VELOCITY_GRID = 80


@dataclass(frozen=True)
class FrictionSamples:
    """Friction force f (N) against velocity v (m/s) at times t (s).

    Attributes
    ----------
    t, v, f : numpy.ndarray
        Times (s), velocities (m/s) and friction forces (N).
    source : str
        The data's name.
    retime : Callable[[float], FrictionSamples] or None
        Rebuilds the samples with another clock offset between the two recorders.
    clock_offset_s : float or None
        The offset used, in s (None when both come from one clock).
    """

    t: np.ndarray
    v: np.ndarray
    f: np.ndarray
    source: str
    # Rebuilds the samples with a different clock offset between the force and velocity
    # recorders (None when both come from one clock).
    retime: Callable[[float], FrictionSamples] | None = field(default=None, repr=False, compare=False)
    clock_offset_s: float | None = None
    # The inertia force m dv/dt subtracted from the measured force (zero when no mass was given).
    inertia_n: np.ndarray | None = field(default=None, repr=False, compare=False)


@dataclass(frozen=True)
class RackPinionCalibration:
    """The calibration of a rack-and-pinion recorder pair (`PUBLISHED_CALIBRATION`: the data set's README).

    Attributes
    ----------
    newton_per_volt : float
        Load-cell gain on the force card's voltage, in N/V.
    metres_per_rev : float
        Pinion travel per motor revolution (the servo recorder logs rev/min), in m.
    clock_offset_s : float
        Added to the force recorder's time, in s.
    moving_mass_kg : float
        Mass moved by the drive, in kg.
    lowpass_hz : float
        Cutoff of the low-pass applied to both signals, in Hz.
    zero_samples : int
        Leading samples that define the load cell's zero.
    """

    newton_per_volt: float
    metres_per_rev: float
    clock_offset_s: float
    moving_mass_kg: float
    lowpass_hz: float
    zero_samples: int


PUBLISHED_CALIBRATION = RackPinionCalibration(newton_per_volt=200.0, metres_per_rev=0.020, clock_offset_s=0.004,
                                              moving_mass_kg=24.7, lowpass_hz=30.0, zero_samples=10)


# ----------------------------------------------------------------------------
# Loading

def _read_rows(path: Path, skip: int) -> np.ndarray:
    try:
        rows = np.genfromtxt(path, delimiter=",", skip_header=skip, encoding="utf-8-sig")
    except (OSError, ValueError) as exc:
        raise ModelCheckInputError(f"{path}: cannot read a numeric table: {_first_line(exc)}") from None
    rows = np.atleast_2d(rows)
    rows = rows[np.all(np.isfinite(rows[:, :2]), axis=1)] if rows.size else rows
    if rows.shape[0] < 10:
        raise ModelCheckInputError(f"{path}: only {rows.shape[0]} data rows")
    return rows


def _lowpass(x: np.ndarray, dt: float, hz: float) -> np.ndarray:
    b, a = butter(2, hz / (0.5 / dt))
    return filtfilt(b, a, x)


def load_rack_pinion(force_csv: Path, speed_csv: Path, cal: RackPinionCalibration = PUBLISHED_CALIBRATION,
                     clock_offset_s: float | None = None) -> FrictionSamples:
    """Friction F - m dv/dt on the servo recorder's time base, both signals low-passed.

    Parameters
    ----------
    force_csv, speed_csv : Path
        The force-card and servo-recorder CSV files.
    cal : RackPinionCalibration
        The calibration.
    clock_offset_s : float or None
        Clock offset, in s; None for the calibration's.

    Returns
    -------
    FrictionSamples
        The samples (retimeable).

    Raises
    ------
    ModelCheckInputError
        One line saying what is wrong with the input.
    """
    offset = cal.clock_offset_s if clock_offset_s is None else clock_offset_s
    ni = _read_rows(force_csv, 4)
    mr = _read_rows(speed_csv, 5)
    t_force = ni[:, 0] + offset
    force = -(ni[:, 1] - ni[:cal.zero_samples, 1].mean()) * cal.newton_per_volt
    t_speed = mr[:, 0] / 1000.0
    velocity = -mr[:, 1] * cal.metres_per_rev / 60.0
    force = _lowpass(force, float(np.median(np.diff(t_force))), cal.lowpass_hz)
    velocity = _lowpass(velocity, float(np.median(np.diff(t_speed))), cal.lowpass_hz)
    accel = np.gradient(velocity, t_speed)
    inside = (t_speed >= t_force[0]) & (t_speed <= t_force[-1])
    t = t_speed[inside]
    friction = np.interp(t, t_force, force) - cal.moving_mass_kg * accel[inside]
    return FrictionSamples(t=t, v=velocity[inside], f=friction, source=f"{force_csv.name} + {speed_csv.name}",
                           retime=lambda s: load_rack_pinion(force_csv, speed_csv, cal, s), clock_offset_s=offset,
                           inertia_n=cal.moving_mass_kg * accel[inside])


def load_generic(path: Path, mass_kg: float = 0.0) -> FrictionSamples:
    """Read a CSV with header t,v,force: friction = force - mass dv/dt.

    Parameters
    ----------
    path : Path
        The CSV: a header naming t (s), v (m/s) and force (N) among its columns, then one row per sample.
    mass_kg : float
        Moving mass, in kg (0: the force is the friction).

    Returns
    -------
    FrictionSamples
        The samples; errors as `load_friction_data`.
    """
    header = [h.strip() for h in _head(path, 1).strip().split(",")]
    missing = [c for c in ("t", "v", "force") if c not in header]
    if missing:
        raise ModelCheckInputError(
            f"{path}: friction-map CSV is missing column(s) {', '.join(missing)} (header has: {', '.join(header)})")
    rows = _read_rows(path, 1)
    t, v, force = (rows[:, header.index(c)] for c in ("t", "v", "force"))
    if not np.all(np.isfinite(rows)):
        raise ModelCheckInputError(f"{path}: NaN or non-numeric values in the friction-map data")
    if np.any(np.diff(t) <= 0):
        raise ModelCheckInputError(f"{path}: time is not increasing")
    accel = np.gradient(v, t) if mass_kg else np.zeros_like(v)
    return FrictionSamples(t=t, v=v, f=force - mass_kg * accel, source=path.name, inertia_n=mass_kg * accel)


def load_friction_data(paths: list[str | Path], mass_kg: float = 0.0) -> FrictionSamples:
    """Read a directory or files: the rack-and-pinion recorder pair, or one generic t,v,force CSV.

    Parameters
    ----------
    paths : list of str or Path
        Files or directories.
    mass_kg : float
        Moving mass for a generic CSV, in kg.

    Returns
    -------
    FrictionSamples
        The samples.

    Raises
    ------
    ModelCheckInputError
        One line saying what is wrong with the input.
    """
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files.extend(sorted(p.glob("*.csv")))
        elif p.is_file():
            files.append(p)
        else:
            raise ModelCheckInputError(f"{p}: no such file or directory")
    if not files:
        raise ModelCheckInputError(f"{', '.join(map(str, paths))}: no CSV files for the friction map")
    force_cards = [f for f in files if is_force_card(f)]
    recorders = [f for f in files if is_servo_recorder(f)]
    if force_cards or recorders:
        if len(force_cards) != 1 or len(recorders) != 1:
            raise ModelCheckInputError(
                "friction map: need exactly one force-card CSV and one servo-recorder CSV, got "
                f"{len(force_cards)} and {len(recorders)}")
        return load_rack_pinion(force_cards[0], recorders[0])
    if len(files) != 1:
        raise ModelCheckInputError(f"friction map: expected one t,v,force CSV, got {len(files)} files")
    return load_generic(files[0], mass_kg)


# ----------------------------------------------------------------------------
# Fitting

@dataclass(frozen=True)
class MapFit:
    """A fitted friction map f(speed) = Tc + Td v + (Ts - Tc) exp(-v / vs).

    Attributes
    ----------
    coulomb_n : float
        Tc, in N.
    viscous_n_s_per_m : float
        Td, in N s/m.
    stribeck_level_n : float
        Ts - Tc, in N.
    stribeck_velocity_m_s : float or None
        vs, in m/s; None for a Coulomb + viscous map.
    """

    coulomb_n: float
    viscous_n_s_per_m: float
    stribeck_level_n: float = 0.0       # Ts - Tc
    stribeck_velocity_m_s: float | None = None

    def predict(self, speed: np.ndarray) -> np.ndarray:
        """The map's friction (N) at these speeds (m/s)."""
        f = self.coulomb_n + self.viscous_n_s_per_m * speed
        if self.stribeck_velocity_m_s:
            f = f + self.stribeck_level_n * np.exp(-speed / self.stribeck_velocity_m_s)
        return f


def fit_coulomb_viscous(speed: np.ndarray, f: np.ndarray) -> MapFit:
    """Non-negative least-squares Coulomb + viscous map.

    Parameters
    ----------
    speed : numpy.ndarray
        Speeds, in m/s.
    f : numpy.ndarray
        Friction magnitudes, in N.

    Returns
    -------
    MapFit
        Tc and Td.
    """
    (tc, td), _ = nnls(np.column_stack([np.ones_like(speed), speed]), f)
    return MapFit(float(tc), float(td))


def stribeck_velocity_grid(speed: np.ndarray) -> np.ndarray:
    """Candidate vs (m/s) the data can resolve: from the slowest `speed` (m/s) to a third of the fastest."""
    lo = max(float(np.min(speed)), 1e-5)
    hi = max(float(np.max(speed)) / 3.0, 2.0 * lo)
    return np.geomspace(lo, hi, STRIBECK_VELOCITY_GRID)


def fit_stribeck(speed: np.ndarray, f: np.ndarray, grid: np.ndarray | None = None) -> MapFit:
    """Coulomb + viscous + Stribeck map: non-negative least squares for each vs of a grid, the best kept.

    `speed` and `f` as in `fit_coulomb_viscous`.

    Parameters
    ----------
    grid : numpy.ndarray or None
        Candidate vs, in m/s; None for `stribeck_velocity_grid(speed)`.

    Returns
    -------
    MapFit
        The best map.
    """
    grid = stribeck_velocity_grid(speed) if grid is None else grid
    best = None
    for vs in grid:
        a = np.column_stack([np.ones_like(speed), np.exp(-speed / vs), speed])
        coef, rnorm = nnls(a, f)
        if best is None or rnorm < best[0]:
            best = (rnorm, coef, vs)
    assert best is not None  # the grid is not empty
    _, (tc, level, td), vs = best
    return MapFit(float(tc), float(td), float(level), float(vs))


def _folds(t: np.ndarray, folds: int, block_s: float) -> np.ndarray:
    return (np.floor((t - t[0]) / block_s).astype(int)) % folds


def cross_validated_residuals(t, speed, f, fit, folds=CV_FOLDS, block_s=CV_BLOCK_S, grid=None) -> np.ndarray:
    """Each sample predicted by the map fitted to the other folds.

    Parameters
    ----------
    t : numpy.ndarray
        Times, in s (folds are time blocks).
    speed : numpy.ndarray
        Speeds, in m/s.
    f : numpy.ndarray
        Friction magnitudes, in N.
    fit : Callable
        `fit_coulomb_viscous` or `fit_stribeck`.
    folds : int
        Number of folds.
    block_s : float
        Block length, in s.
    grid : numpy.ndarray or None
        Passed to `fit` when given.

    Returns
    -------
    numpy.ndarray
        Residuals f - prediction, in N.
    """
    fold = _folds(t, folds, block_s)
    res = np.empty_like(f)
    for k in range(folds):
        train, test = fold != k, fold == k
        if not test.any():
            continue
        model = fit(speed[train], f[train]) if grid is None else fit(speed[train], f[train], grid)
        res[test] = f[test] - model.predict(speed[test])
    return res


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x ** 2))) if x.size else float("nan")


@dataclass(frozen=True)
class DirectionResult:
    """Both maps fitted to one direction of motion, with their cross-validated errors.

    Attributes
    ----------
    direction : str
        "positive" (v > 0) or "negative"; speeds and friction are magnitudes either way.
    n_samples : int
        Moving samples used.
    speed_range : tuple of float
        Slowest and fastest speed, in m/s.
    coulomb_viscous, stribeck : MapFit
        The two fitted maps.
    cv_rms_coulomb_viscous, cv_rms_stribeck : float
        Their cross-validated RMS errors, in N.
    low_speed_limit : float
        Upper end of the low-speed band, in m/s.
    low_cv_rms_coulomb_viscous, low_cv_rms_stribeck : float
        The same in the low-speed band, in N.
    low_mean_residual_coulomb_viscous : float
        Mean Coulomb + viscous residual in the band, in N.
    phase_gap_n : float or None
        Accelerating minus decelerating friction at the same speeds, in N.
    speeding_up_cv_rms : tuple of float or None
        (C+V, Stribeck) fitted and tested on speeding-up samples only, in N.
    speed, friction, accelerating : numpy.ndarray
        The samples used.
    """

    direction: str
    n_samples: int
    speed_range: tuple[float, float]
    coulomb_viscous: MapFit
    stribeck: MapFit
    cv_rms_coulomb_viscous: float
    cv_rms_stribeck: float
    low_speed_limit: float              # speeds below this are the "low-speed band"
    low_cv_rms_coulomb_viscous: float
    low_cv_rms_stribeck: float
    low_mean_residual_coulomb_viscous: float
    phase_gap_n: float | None           # accelerating minus decelerating friction, same speeds
    speeding_up_cv_rms: tuple[float, float] | None   # (C+V, Stribeck) fitted and tested on speeding-up samples
    speed: np.ndarray = field(repr=False)
    friction: np.ndarray = field(repr=False)
    accelerating: np.ndarray = field(repr=False)

    @property
    def reduction(self) -> float:
        """The fraction of the Coulomb + viscous CV error the Stribeck map removes."""
        return 1.0 - self.cv_rms_stribeck / self.cv_rms_coulomb_viscous

    @property
    def low_reduction(self) -> float:
        """The same fraction in the low-speed band."""
        return 1.0 - self.low_cv_rms_stribeck / self.low_cv_rms_coulomb_viscous


def moving_threshold(samples: FrictionSamples) -> float:
    """The speed (m/s) below which `samples` stand still or preslide: 1 % of their largest."""
    return 0.01 * float(np.max(np.abs(samples.v)))


def analyse_direction(samples: FrictionSamples, sign: int) -> DirectionResult | None:
    """Fit and cross-validate both maps on one direction of motion.

    Parameters
    ----------
    samples : FrictionSamples
        The data.
    sign : int
        +1 or -1.

    Returns
    -------
    DirectionResult or None
        None when too few samples move that way.
    """
    vmin = moving_threshold(samples)
    sel = sign * samples.v > vmin
    if sel.sum() < MIN_MOVING_SAMPLES:
        return None
    t, speed, f = samples.t[sel], np.abs(samples.v[sel]), sign * samples.f[sel]
    grid = stribeck_velocity_grid(speed)
    cv = fit_coulomb_viscous(speed, f)
    st = fit_stribeck(speed, f, grid)
    res_cv = cross_validated_residuals(t, speed, f, fit_coulomb_viscous)
    res_st = cross_validated_residuals(t, speed, f, fit_stribeck, grid=grid)
    low_limit = 0.2 * float(speed.max())
    low = speed < low_limit
    accel = np.gradient(speed, t) > 0
    up = None
    if accel.sum() >= MIN_MOVING_SAMPLES:     # Tustin's map describes breakaway: the run up from rest alone
        ta, sa, fa = t[accel], speed[accel], f[accel]
        up = (_rms(cross_validated_residuals(ta, sa, fa, fit_coulomb_viscous)),
              _rms(cross_validated_residuals(ta, sa, fa, fit_stribeck, grid=grid)))
    return DirectionResult(
        direction="positive" if sign > 0 else "negative", n_samples=int(sel.sum()),
        speed_range=(float(speed.min()), float(speed.max())), coulomb_viscous=cv, stribeck=st,
        cv_rms_coulomb_viscous=_rms(res_cv), cv_rms_stribeck=_rms(res_st), low_speed_limit=low_limit,
        low_cv_rms_coulomb_viscous=_rms(res_cv[low]), low_cv_rms_stribeck=_rms(res_st[low]),
        low_mean_residual_coulomb_viscous=float(np.mean(res_cv[low])) if low.any() else float("nan"),
        phase_gap_n=_phase_gap(speed, f, accel), speeding_up_cv_rms=up, speed=speed, friction=f,
        accelerating=accel)


def _phase_gap(speed, f, accel, bins=10) -> float | None:
    """Mean friction while speeding up minus while slowing down, over shared speed bins."""
    edges = np.linspace(speed.min(), speed.max(), bins + 1)
    gaps = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        inside = (speed >= lo) & (speed <= hi)
        up, down = inside & accel, inside & ~accel
        if up.sum() >= 5 and down.sum() >= 5:
            gaps.append(f[up].mean() - f[down].mean())
    return float(np.mean(gaps)) if gaps else None


@dataclass(frozen=True)
class FrictionMapResult:
    """The friction map's outcome.

    Attributes
    ----------
    samples : FrictionSamples
        The data.
    directions : list of DirectionResult
        One per direction with enough samples.
    clock_scan : list of tuple of float
        (offset s, CV RMS C+V, CV RMS Stribeck) per clock offset tried.
    """

    samples: FrictionSamples
    directions: list[DirectionResult]
    clock_scan: list[tuple[float, float, float]]   # (offset s, cv rms C+V, cv rms Stribeck)
    dynamics: DynamicModels | None = None

    @property
    def main(self) -> DirectionResult:
        """The direction with the most samples."""
        return max(self.directions, key=lambda d: d.n_samples)


def clock_offset_scan(samples: FrictionSamples, offsets: np.ndarray) -> list[tuple[float, float, float]]:
    """Cross-validated RMS of both maps when the two recorders' clock offset is varied.

    Parameters
    ----------
    samples : FrictionSamples
        Retimeable data.
    offsets : numpy.ndarray
        Offsets to try, in s.

    Returns
    -------
    list of tuple of float
        (offset s, CV RMS C+V N, CV RMS Stribeck N); empty if the samples cannot be retimed.
    """
    if samples.retime is None:
        return []
    out = []
    for s in offsets:
        d = analyse_direction(samples.retime(float(s)), _main_sign(samples))
        if d is not None:
            out.append((float(s), d.cv_rms_coulomb_viscous, d.cv_rms_stribeck))
    return out


def _main_sign(samples: FrictionSamples) -> int:
    vmin = moving_threshold(samples)
    return 1 if np.sum(samples.v > vmin) >= np.sum(samples.v < -vmin) else -1


def analyse_friction_map(samples: FrictionSamples, scan_clock: bool = True) -> FrictionMapResult:
    """Fit both maps per direction and, for two-clock data, scan the clock offset.

    Parameters
    ----------
    samples : FrictionSamples
        The data.
    scan_clock : bool
        Scan +-4 ms around the offset used.

    Returns
    -------
    FrictionMapResult
        The outcome.

    Raises
    ------
    ModelCheckInputError
        If neither direction has enough moving samples.
    """
    directions = [d for d in (analyse_direction(samples, 1), analyse_direction(samples, -1)) if d is not None]
    if not directions:
        raise ModelCheckInputError(
            f"{samples.source}: fewer than {MIN_MOVING_SAMPLES} moving samples in either direction")
    scan = []
    if scan_clock and samples.retime is not None and samples.clock_offset_s is not None:
        offsets = samples.clock_offset_s + np.arange(-4, 5) * 0.001
        scan = clock_offset_scan(samples, offsets)
    main = max(directions, key=lambda d: d.n_samples)
    dynamics = analyse_dynamics(samples, 1 if main.direction == "positive" else -1)
    return FrictionMapResult(samples=samples, directions=directions, clock_scan=scan, dynamics=dynamics)


def result_to_json(result: FrictionMapResult) -> dict:
    """The friction map's outcome as plain JSON-ready data (the report.json schema).

    Parameters
    ----------
    result : FrictionMapResult
        The friction map's outcome.

    Returns
    -------
    dict
        The report.
    """
    main = result.main

    def fit_dict(m: MapFit) -> dict:
        d = {"tc_n": m.coulomb_n, "td_n_s_per_m": m.viscous_n_s_per_m}
        if m.stribeck_velocity_m_s is not None:
            d.update(ts_n=m.coulomb_n + m.stribeck_level_n, stribeck_level_n=m.stribeck_level_n,
                     stribeck_velocity_m_s=m.stribeck_velocity_m_s)
        return d

    best_clock = min(result.clock_scan, key=lambda r: r[1]) if result.clock_scan else None
    return {
        "mode": "friction_map",
        "source": result.samples.source,
        "cause": "stribeck" if main.reduction > 0.05 else "none",
        "axis": None,
        "parameters": fit_dict(main.stribeck),
        "gain": {"metric": f"cross-validated RMS friction error, {main.direction} motion (N), "
                           f"{CV_FOLDS} folds of {CV_BLOCK_S * 1000:.0f} ms blocks",
                 "before": main.cv_rms_coulomb_viscous, "after": main.cv_rms_stribeck,
                 "reduction": main.reduction},
        "candidates": [{"cause": "coulomb_viscous", "score": 0.0},
                       {"cause": "stribeck", "score": main.reduction}],
        "directions": [{
            "direction": d.direction, "samples": d.n_samples, "speed_range_m_s": list(d.speed_range),
            "coulomb_viscous": fit_dict(d.coulomb_viscous), "stribeck": fit_dict(d.stribeck),
            "cv_rms_n": {"coulomb_viscous": d.cv_rms_coulomb_viscous, "stribeck": d.cv_rms_stribeck},
            "low_speed_band_m_s": [0.0, d.low_speed_limit],
            "low_speed_cv_rms_n": {"coulomb_viscous": d.low_cv_rms_coulomb_viscous, "stribeck": d.low_cv_rms_stribeck},
            "low_speed_mean_residual_coulomb_viscous_n": d.low_mean_residual_coulomb_viscous,
            "accelerating_minus_decelerating_n": d.phase_gap_n,
            "speeding_up_only_cv_rms_n": None if d.speeding_up_cv_rms is None else
            {"coulomb_viscous": d.speeding_up_cv_rms[0], "stribeck": d.speeding_up_cv_rms[1]},
        } for d in result.directions],
        "clock_offset_scan": [{"offset_s": s, "cv_rms_coulomb_viscous_n": a, "cv_rms_stribeck_n": b}
                              for s, a, b in result.clock_scan],
        "best_clock_offset_s": best_clock[0] if best_clock else None,
        "clock_offset_used_s": result.samples.clock_offset_s,
        "dynamic_models": None if result.dynamics is None else {
            "published_fit": {"tc_n": PUBLISHED_FIT.coulomb_n, "td_n_s_per_m": PUBLISHED_FIT.viscous_n_s_per_m,
                              "f_max_n": PUBLISHED_FIT.coulomb_n + PUBLISHED_FIT.stribeck_level_n,
                              "stribeck_velocity_m_s": PUBLISHED_FIT.stribeck_velocity_m_s,
                              "rms_n": result.dynamics.published_rms_n,
                              "rms_n_gaussian_stribeck": result.dynamics.published_gauss_rms_n},
            "inertia_error": {"dm_kg": result.dynamics.inertia_dm_kg, "cv_rms_n": result.dynamics.inertia_rms_n},
            "load_cell_lag": {"lag_s": result.dynamics.lag_s, "tc_n": result.dynamics.lag_fit.coulomb_n,
                              "td_n_s_per_m": result.dynamics.lag_fit.viscous_n_s_per_m,
                              "cv_rms_n": result.dynamics.lag_rms_n},
            "accelerating_minus_decelerating_residual_n": {"coulomb_viscous": result.dynamics.gap_cv_n,
                                                            "load_cell_lag": result.dynamics.gap_lag_n,
                                                            "inertia_error": result.dynamics.gap_inertia_n}},
    }


# ----------------------------------------------------------------------------
# The original authors' published fit, and two models with a speeding-up / slowing-down difference

# KonradMnich/friction-identification, the fit published for this run: dry friction, viscous
# coefficient, breakaway force F_max and Stribeck velocity of eq. (2).
PUBLISHED_FIT = MapFit(coulomb_n=10.0, viscous_n_s_per_m=67.4, stribeck_level_n=29.6 - 10.0,
                       stribeck_velocity_m_s=0.0135)
LAG_GRID_S = np.arange(0.0, 0.0301, 0.0005)


@dataclass(frozen=True)
class DynamicModels:
    """Models scored on the main direction's moving samples, cross-validated like the maps."""

    published_rms_n: float                    # the published fit, not refitted
    inertia_rms_n: float                      # Tc + Td v + dm dv/dt (a moving-mass error)
    inertia_dm_kg: float
    lag_rms_n: float                          # Coulomb + viscous seen through a first-order load-cell lag
    lag_s: float
    lag_fit: MapFit
    gap_cv_n: float | None                    # accelerating minus decelerating residual, Coulomb + viscous
    gap_lag_n: float | None                   # the same for the lag model
    gap_inertia_n: float | None               # the same for the moving-mass error
    published_gauss_rms_n: float              # the published fit with exp(-(v/vs)^2) instead


def _first_order_lag(x: np.ndarray, t: np.ndarray, tau_s: float) -> np.ndarray:
    """Filter `x` through the first-order lag dy/dt = (x - y) / tau.

    Exact for x held over each sample step; y starts at x[0].
    """
    if tau_s <= 0:
        return x.copy()
    decay = np.exp(-np.diff(t) / tau_s)
    y = np.empty_like(x)
    y[0] = x[0]
    for k in range(1, len(x)):
        y[k] = decay[k - 1] * y[k - 1] + (1.0 - decay[k - 1]) * x[k - 1]
    return y


def _lag_regressors(samples: FrictionSamples, sign: int, tau_s: float):
    """For a lag tau on the force path: measured friction = Tc L[s] + Td L[v] + (L[m a] - m a)."""
    v = sign * samples.v
    direction = (v > moving_threshold(samples)).astype(float)
    inertia = sign * (samples.inertia_n if samples.inertia_n is not None else np.zeros_like(v))
    lag = lambda x: _first_order_lag(x, samples.t, tau_s)  # noqa: E731
    return lag(direction), lag(np.maximum(v, 0.0) * direction), lag(inertia) - inertia


def analyse_dynamics(samples: FrictionSamples, sign: int, folds: int = CV_FOLDS,
                     block_s: float = CV_BLOCK_S) -> DynamicModels:
    """Score the published fit and fit two models that tell speeding up from slowing down.

    Parameters
    ----------
    samples : the friction samples (all of them: the lag runs over the whole time series).
    sign : the direction analysed (+1 or -1).
    folds, block_s : the cross-validation's folds of time blocks (as for the maps).

    Returns
    -------
    DynamicModels
    """
    sel = sign * samples.v > moving_threshold(samples)
    t, speed, f = samples.t[sel], np.abs(samples.v[sel]), sign * samples.f[sel]
    accel = np.gradient(speed, t)
    published = f - PUBLISHED_FIT.predict(speed)
    p = PUBLISHED_FIT
    published_gauss = f - (p.coulomb_n + p.viscous_n_s_per_m * speed +
                           p.stribeck_level_n * np.exp(-(speed / p.stribeck_velocity_m_s) ** 2))
    fold = _folds(t, folds, block_s)
    a_inertia = np.column_stack([np.ones_like(speed), speed, accel])
    res_inertia = np.empty_like(f)
    lag_table = {}
    for tau in LAG_GRID_S:
        d, vv, known = _lag_regressors(samples, sign, float(tau))
        lag_table[float(tau)] = (np.column_stack([d[sel], vv[sel]]), f - known[sel])
    res_lag = np.empty_like(f)
    for k in range(folds):
        train, test = fold != k, fold == k
        if not test.any():
            continue
        coef = np.linalg.lstsq(a_inertia[train], f[train], rcond=None)[0]
        res_inertia[test] = f[test] - a_inertia[test] @ coef
        best = min(lag_table, key=lambda tau: float(np.sum((lag_table[tau][1][train] - lag_table[tau][0][train] @
                                                            nnls(lag_table[tau][0][train],
                                                                 lag_table[tau][1][train])[0]) ** 2)))
        a, b = lag_table[best]
        res_lag[test] = b[test] - a[test] @ nnls(a[train], b[train])[0]
    dm = float(np.linalg.lstsq(a_inertia, f, rcond=None)[0][2])
    tau = min(lag_table, key=lambda tau: nnls(*lag_table[tau])[1])
    (tc, td), _ = nnls(*lag_table[tau])
    up = accel > 0
    return DynamicModels(published_rms_n=_rms(published), inertia_rms_n=_rms(res_inertia), inertia_dm_kg=dm,
                         lag_rms_n=_rms(res_lag), lag_s=tau, lag_fit=MapFit(float(tc), float(td)),
                         gap_cv_n=_phase_gap(speed, f - fit_coulomb_viscous(speed, f).predict(speed), up),
                         gap_lag_n=_phase_gap(speed, res_lag, up), gap_inertia_n=_phase_gap(speed, res_inertia, up),
                         published_gauss_rms_n=_rms(published_gauss))
