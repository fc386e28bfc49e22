"""Force <-> volts (servo gain Ka Kt Kn) and volts <-> DAC codes (signed, saturating).

Codes: code = round(v / range * (2^(bits-1) - 1)) clipped to [-2^(bits-1), 2^(bits-1) - 1];
for the rig's 16-bit +-10 V DAC that is round(v / 10 * 32767) in [-32768, 32767], one code
= 0.305 mV, and code -32768 reads back as -10.0003 V.  Rounding is half away from zero.

`params` is always the rig's `RigParams` and `axis` "x" or "y"; an unknown axis or a non-finite number
is a ValueError.
"""

from __future__ import annotations

import math

import numpy as np

from .params import AXES, AxisImperfections, RigParams


def _check_axis(axis: str) -> None:
    if axis not in AXES:
        raise ValueError(f"actuator: axis must be one of {AXES}, got {axis!r}")


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"actuator: {name} must be finite, got {value}")
    return value


def dac_code_limits(params: RigParams) -> tuple[int, int]:
    """(lowest, highest) code of the signed DAC: (-2^(bits-1), 2^(bits-1) - 1)."""
    half = 1 << (params.hardware.dac_bits - 1)
    return -half, half - 1


def volts_per_code(params: RigParams) -> float:
    """One DAC code's voltage, in V per code."""
    return params.hardware.dac_range_v / dac_code_limits(params)[1]


def volts_to_code(params: RigParams, volts: float) -> int:
    """The DAC code nearest to `volts` (V), saturated at the DAC's ends."""
    lo, hi = dac_code_limits(params)
    return nearest_code(_finite("volts", volts), params.hardware.dac_range_v, lo, hi)


def nearest_code(volts: float, dac_range_v: float, lo: int, hi: int) -> int:
    """`volts_to_code` for finite `volts` with the DAC's range and code limits given (no checks: hot loops)."""
    scaled = volts / dac_range_v * hi
    code = int(math.floor(abs(scaled) + 0.5)) * (1 if scaled >= 0 else -1)
    return max(lo, min(hi, code))


def code_to_volts(params: RigParams, code: int) -> float:
    """The voltage of a DAC `code` within `dac_code_limits` (else ValueError), in V."""
    lo, hi = dac_code_limits(params)
    if isinstance(code, bool) or not isinstance(code, int) or not lo <= code <= hi:
        raise ValueError(f"actuator: DAC code must be an integer in [{lo}, {hi}], got {code!r}")
    return code * params.hardware.dac_range_v / hi


def force_to_volts(params: RigParams, axis: str, force_n: float) -> float:
    """The voltage (V) the controller commands for a force `force_n` (N), with the nominal servo gain."""
    _check_axis(axis)
    return _finite("force", force_n) / params.cart[axis].servo_gain_n_per_v


def volts_to_force(params: RigParams, axis: str, volts: float) -> float:
    """The force (N) the nominal servo gain makes of `volts` (V)."""
    _check_axis(axis)
    return _finite("volts", volts) * params.cart[axis].servo_gain_n_per_v


def force_to_code(params: RigParams, axis: str, force_n: float) -> int:
    """The saturated DAC code the controller sends for `force_n` (`force_to_volts`, then `volts_to_code`)."""
    return volts_to_code(params, force_to_volts(params, axis, force_n))


def driver_input_volts(imperfections: AxisImperfections, dac_volts: float) -> float:
    """What the driver acts on: the DAC output plus its offset, through the driver's dead zone.

    Parameters
    ----------
    imperfections : AxisImperfections
        The axis's offset and dead zone.
    dac_volts : float
        DAC output, in V.

    Returns
    -------
    float
        In V.
    """
    v = dac_volts + imperfections.dac_offset_v
    dz = imperfections.dac_deadzone_v
    if v > dz:
        return v - dz
    if v < -dz:
        return v + dz
    return 0.0


def driver_input_volts_array(imperfections: AxisImperfections, dac_volts: np.ndarray) -> np.ndarray:
    """`driver_input_volts` over an array, the same operations per element.

    Parameters
    ----------
    imperfections : AxisImperfections
        The axis's offset and dead zone.
    dac_volts : numpy.ndarray
        DAC outputs, in V.

    Returns
    -------
    numpy.ndarray
        In V, shaped like `dac_volts`.
    """
    v = np.asarray(dac_volts, dtype=float) + imperfections.dac_offset_v
    dz = imperfections.dac_deadzone_v
    return np.where(v > dz, v - dz, np.where(v < -dz, v + dz, 0.0))


def plant_drive_force(params: RigParams, axis: str, dac_volts: float) -> float:
    """The force (N) the real (imperfect) drive puts on the cart for a DAC output of `dac_volts` (V)."""
    _check_axis(axis)
    imp = getattr(params.imperfections, axis)
    gain = params.cart[axis].servo_gain_n_per_v * imp.servo_gain_ratio
    return gain * driver_input_volts(imp, _finite("volts", dac_volts))
