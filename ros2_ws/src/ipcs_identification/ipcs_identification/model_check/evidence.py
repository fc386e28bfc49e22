"""Evidence beside the fits: the cart residual against the command near 0 V and against position.

Near 0 V shows a dead zone or a DAC offset; position shows cogging as a spectral peak in the
position domain.

Both look at the nominal model's residual on each cart channel, in N, at the output samples:

* near zero command: least squares of the residual on [1, sign(u)] over the samples whose held
  command is within NEAR_ZERO_WINDOW_V of 0 V.  A DAC offset shows as a level (Ka x offset), a dead
  zone of half-width w as an odd step of -Ka w (the drive makes less force than commanded on both
  sides).  Standard errors count one independent sample per kernel width.
* position spectrum: the amplitude of the best sine in position, residual ~ a sin(2 pi x / P) +
  b cos(2 pi x / P), over the sliding samples, for periods P on a geometric grid; the peak, its period
  and its height over the median amplitude (the floor).  The smoothing kernel attenuates a fast
  ripple, so the amplitude is a lower bound of the force's; the cause's fit (causes.fit_cogging)
  models that, this is the picture.
"""

from __future__ import annotations

import numpy as np

from ipcs_model.params import AXES

from .residuals import EquationError

NEAR_ZERO_WINDOW_V = 0.3
SPECTRUM_PERIODS_M = np.geomspace(1e-3, 2.5e-2, 160)


def _independent_fraction(ee: EquationError) -> float:
    """Independent samples per output sample: one per cart kernel width."""
    return min(1.0, ee.rec.dt / (2.0 * ee.cart_half_width_s))


def _near_zero(u: np.ndarray, r: np.ndarray, window_v: float, independent: float) -> dict:
    """Residual r (N) ~ level + step sign(u) over |u| <= window_v, with standard errors."""
    near = (np.abs(u) <= window_v) & (u != 0.0)
    n = int(np.sum(near))
    out = {"window_v": window_v, "samples": n}
    if n < 20:
        return out | {"level_n": None, "level_se_n": None, "step_n": None, "step_se_n": None}
    a = np.column_stack([np.ones(n), np.sign(u[near])])
    coef, *_ = np.linalg.lstsq(a, r[near], rcond=None)
    resid = r[near] - a @ coef
    n_eff = max(n * independent, 3.0)
    cov = np.linalg.inv(a.T @ a) * float(np.sum(resid ** 2)) / (n - 2) * n / n_eff
    se = np.sqrt(np.diag(cov))
    return out | {"level_n": float(coef[0]), "level_se_n": float(se[0]), "step_n": float(coef[1]),
                  "step_se_n": float(se[1])}


def _spectrum(x: np.ndarray, r: np.ndarray, periods_m: np.ndarray) -> dict:
    """The best sine in position per period: peak period and amplitude, the median amplitude, their ratio."""
    if len(x) < 100:
        return {"peak_period_m": None, "peak_amplitude_n": None, "floor_amplitude_n": None, "peak_over_floor": None}
    r = r - r.mean()
    arg = 2.0 * np.pi * x[None, :] / np.asarray(periods_m)[:, None]
    s, c = np.sin(arg), np.cos(arg)
    # the 2x2 normal equations of [sin, cos] for every period at once
    ss, cc, sc = np.sum(s * s, axis=1), np.sum(c * c, axis=1), np.sum(s * c, axis=1)
    sr, cr = s @ r, c @ r
    det = ss * cc - sc * sc
    amplitudes = np.hypot((cc * sr - sc * cr) / det, (ss * cr - sc * sr) / det)
    k = int(np.argmax(amplitudes))
    floor = float(np.median(amplitudes))
    return {"peak_period_m": float(periods_m[k]), "peak_amplitude_n": float(amplitudes[k]),
            "floor_amplitude_n": floor, "peak_over_floor": float(amplitudes[k] / floor) if floor > 0 else None}


def evidence(ee: EquationError, window_v: float = NEAR_ZERO_WINDOW_V,
             periods_m: np.ndarray = SPECTRUM_PERIODS_M) -> dict:
    """The nominal cart residual against the command near 0 V and against position, for both carts.

    Parameters
    ----------
    ee : EquationError
        The analysis of the recording.
    window_v : float
        Commands within +-window_v are the near-zero samples, in V.
    periods_m : numpy.ndarray
        Trial periods of the position spectrum, in m.

    Returns
    -------
    dict
        {"near_zero_command": {axis: {window_v, samples, level_n, level_se_n, step_n, step_se_n}},
         "position_spectrum": {axis: {peak_period_m, peak_amplitude_n, floor_amplitude_n, peak_over_floor}}},
        forces in N (residual = level + step sign(u) near 0 V); None values where too few samples.
    """
    near, spectrum = {}, {}
    for i, axis in enumerate(AXES):
        r = ee.baseline[:, i] * ee.force_scale[i]
        near[axis] = _near_zero(ee.rec.volts(axis)[ee.out], r, window_v, _independent_fraction(ee))
        sliding = ee.moving(axis)[ee.out]
        spectrum[axis] = _spectrum(ee.q[ee.out, i][sliding], r[sliding], periods_m)
    return {"near_zero_command": near, "position_spectrum": spectrum}
