"""Eq. (13): the per-axis linearisation about upright, state [pos, vel, angle, rate].

`params` is always the rig's `RigParams` and `axis` "x" or "y".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import RigParams


@dataclass(frozen=True)
class LinearAxisModel:
    """x' = A x + B (F - f) + E tau, y = C x with outputs [position m, angle rad].

    Attributes
    ----------
    A : numpy.ndarray
        4x4, state [pos m, vel m/s, angle rad, rate rad/s].
    B, E : numpy.ndarray
        4x1: force input (N) and joint torque input (N m).
    C : numpy.ndarray
        2x4: outputs position and angle.
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    C: np.ndarray


def linear_axis_model(params: RigParams, axis: str) -> LinearAxisModel:
    """Eq. (13) for one axis, linearised about upright.

    Returns
    -------
    LinearAxisModel
        The model.
    """
    k0, k1, k2, g = params.k0(axis), params.k1, params.k2, params.gravity_m_s2
    det = k0 * k2 - k1 ** 2
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [0.0, 0.0, -k1 ** 2 * g / det, 0.0],
                  [0.0, 0.0, 0.0, 1.0],
                  [0.0, 0.0, k0 * k1 * g / det, 0.0]])
    B = np.array([[0.0], [k2 / det], [0.0], [-k1 / det]])
    E = np.array([[0.0], [k1 / det], [0.0], [-k0 / det]])
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return LinearAxisModel(A, B, E, C)


def open_loop_poles(params: RigParams, axis: str) -> np.ndarray:
    """Poles of eq. (13)'s A.

    Returns
    -------
    numpy.ndarray
        Four poles, sorted, in rad/s.
    """
    return np.sort_complex(np.linalg.eigvals(linear_axis_model(params, axis).A))


def position_zeros(params: RigParams) -> np.ndarray:
    """Zeros of force -> cart position: s^2 = g k1 / k2 (Table V's +-4.9).

    Returns
    -------
    numpy.ndarray
        [-w, w], in rad/s.
    """
    w = np.sqrt(params.gravity_m_s2 * params.k1 / params.k2)
    return np.array([-w, w])
