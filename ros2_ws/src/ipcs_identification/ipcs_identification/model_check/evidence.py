"""Evidence beside the fits: the cart residual against the command near 0 V and against position.

Near 0 V shows a dead zone or a DAC offset; position shows cogging as a spectral peak in the
position domain.

Both look at the nominal model's residual on each cart channel, in N, at the output samples:

* `near_zero_command`: least squares of the residual on [1, sign(u)] over the samples whose held
  command is within NEAR_ZERO_WINDOW_V of 0 V.  A DAC offset shows as a level (Ka x offset), a dead
  zone of half-width w as an odd step of -Ka w (the drive makes less force than commanded on both
  sides).  Standard errors count one independent sample per kernel width.
* `position_spectrum`: the amplitude of the best sine in position, residual ~ a sin(2 pi x / P) +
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


def _cart_residual_n(ee: EquationError, axis: str) -> np.ndarray:
    i = AXES.index(axis)
    return ee.baseline[:, i] * ee.force_scale[i]


def _independent_fraction(ee: EquationError) -> float:
    """Independent samples per output sample: one per cart kernel width."""
    return min(1.0, ee.rec.dt / (2.0 * ee.cart_half_width_s))


def near_zero_command(ee: EquationError, axis: str, window_v: float = NEAR_ZERO_WINDOW_V) -> dict:
    """The nominal cart residual against the command near 0 V: its level and its odd step at 0.

    Parameters
    ----------
    ee : EquationError
        The analysis of the recording.
    axis : str
        "x" or "y".
    window_v : float
        Commands within +-window_v are used, in V.

    Returns
    -------
    dict
        window_v, samples, level_n and step_n (residual = level + step sign(u)) with their standard
        errors level_se_n and step_se_n, all in N.
    """
    u = ee.rec.volts(axis)[ee.out]
    r = _cart_residual_n(ee, axis)
    near = (np.abs(u) <= window_v) & (u != 0.0)
    n = int(np.sum(near))
    out = {"window_v": window_v, "samples": n}
    if n < 20:
        return out | {"level_n": None, "level_se_n": None, "step_n": None, "step_se_n": None}
    a = np.column_stack([np.ones(n), np.sign(u[near])])
    coef, *_ = np.linalg.lstsq(a, r[near], rcond=None)
    resid = r[near] - a @ coef
    n_eff = max(n * _independent_fraction(ee), 3.0)
    cov = np.linalg.inv(a.T @ a) * float(np.sum(resid ** 2)) / (n - 2) * n / n_eff
    se = np.sqrt(np.diag(cov))
    return out | {"level_n": float(coef[0]), "level_se_n": float(se[0]), "step_n": float(coef[1]),
                  "step_se_n": float(se[1])}


def position_spectrum(ee: EquationError, axis: str, periods_m: np.ndarray = SPECTRUM_PERIODS_M) -> dict:
    """The nominal cart residual's amplitude against the period of a sine in position.

    Parameters
    ----------
    ee : EquationError
        The analysis of the recording.
    axis : str
        "x" or "y".
    periods_m : numpy.ndarray
        Trial periods, in m.

    Returns
    -------
    dict
        peak_period_m, peak_amplitude_n, floor_amplitude_n (the median over the periods) and
        peak_over_floor; None values when the cart hardly slides.
    """
    i = AXES.index(axis)
    sliding = ee.moving(axis)[ee.out]
    x = ee.q[ee.out, i][sliding]
    r = _cart_residual_n(ee, axis)[sliding]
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


def evidence(ee: EquationError) -> dict:
    """Both pieces of evidence for both carts.

    Parameters
    ----------
    ee : EquationError
        The analysis of the recording.

    Returns
    -------
    dict
        {"near_zero_command": {axis: ...}, "position_spectrum": {axis: ...}}.
    """
    return {"near_zero_command": {a: near_zero_command(ee, a) for a in AXES},
            "position_spectrum": {a: position_spectrum(ee, a) for a in AXES}}
