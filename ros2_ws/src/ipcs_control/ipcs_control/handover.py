"""The H-inf controller's state when it takes over from feedback linearization (bumpless transfer).

The controller has more states than outputs, so "its force continues the FL force" leaves most of
its state free. "least_norm" moves the state by the smallest step that makes the force match.
"cost_to_go" picks, among the states that make the force match, the one that minimises the
closed-loop cost still to come

    J = sum_k  w_x x_k^2 + w_a Theta_k^2 + w_u u_k^2,

from the current plant state, on the sampled linear model with the card's command delay: the
plant state [x - r, v, Theta, Theta_dot], the commands sent but not yet applied and the controller
state form the closed loop z_k+1 = Acl z_k, J = z^T P z with Acl^T P Acl - P + Q = 0; minimising
over the controller's part of z under the one linear force constraint is a small least-squares
problem, solved once at design time.

As elsewhere in the library, `params` is the rig's `RigParams` and `axis` is "x" or "y".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import linalg, signal

from ipcs_model.linear import linear_axis_model
from ipcs_model.params import RigParams

from .lsdp import StateSpace


@dataclass(frozen=True)
class CostToGoStart:
    """The cost-to-go start for one axis: controller state from plant state, commands and errors.

    x_k = gain @ [x - r, v, Theta, Theta_dot, pending forces (oldest first)], corrected so that the
    controller's output is the force it takes over.

    Attributes
    ----------
    gain : numpy.ndarray
        (n_k, 4 + delay).
    weighting : numpy.ndarray
        P_kk^-1, (n_k, n_k).
    c : numpy.ndarray
        The controller's output row.
    d : numpy.ndarray
        Its direct feed-through from [x_e, Theta_e].
    """

    gain: np.ndarray          # (n_k, 4 + delay)
    weighting: np.ndarray     # P_kk^-1, (n_k, n_k)
    c: np.ndarray             # the controller's output row
    d: np.ndarray             # its direct feed-through from [x_e, Theta_e]

    def state(self, plant: Sequence[float], pending_forces: Sequence[float], errors: Sequence[float],
              force: float) -> list[float]:
        """The controller state for this plant state whose output for `errors` is `force`.

        Parameters
        ----------
        plant : Sequence[float]
            [x - r (m), v (m/s), Theta (rad), Theta_dot (rad/s)].
        pending_forces : Sequence[float]
            Commands sent but not yet applied, oldest first, in N.
        errors : Sequence[float]
            The controller's inputs [x_e (m), Theta_e (rad)].
        force : float
            The force the controller must output, in N.

        Returns
        -------
        list of float
            The controller state.
        """
        x = self.gain @ np.array([*plant, *pending_forces], dtype=float)
        target = force - float(self.d @ np.asarray(errors, dtype=float))
        mc = self.weighting @ self.c
        x = x + mc * (target - float(self.c @ x)) / float(self.c @ mc)
        return [float(v) for v in x]


def cost_to_go_start(params: RigParams, axis: str, controller: StateSpace, delay_samples: int,
                     weights: Mapping[str, float], viscous_n_s_per_m: float = 0.0) -> CostToGoStart:
    """Design the cost-to-go start for one axis, once, at design time.

    Parameters
    ----------
    controller : StateSpace
        The sampled error-form H-inf law (u = K [x_e, Theta_e]).
    delay_samples : int
        The card's command delay, in samples.
    weights : Mapping[str, float]
        "position" (per m^2), "angle" (per rad^2), "force" (per N^2).
    viscous_n_s_per_m : float, optional
        The nominal cart's damping Td in N s/m, as in the plant the law was designed on (default 0).

    Returns
    -------
    CostToGoStart
        The start.
    """
    m = linear_axis_model(params, axis)
    a = m.A - viscous_n_s_per_m * m.B @ np.array([[0.0, 1.0, 0.0, 0.0]])
    ad, bd, _, _, _ = signal.cont2discrete((a, m.B, m.C, np.zeros((2, 1))), params.sample_time_s, method="zoh")
    ak, bk, ck, dk = controller.A, controller.B, controller.C, controller.D
    n, nd, nk = 4, delay_samples, controller.order
    size = n + nd + nk                                  # [plant, pending forces, controller]
    force_row = np.zeros((1, size))
    force_row[0, :n], force_row[0, n + nd:] = -(dk @ m.C)[0], ck[0]
    acl = np.zeros((size, size))
    acl[:n, :n] = ad
    if nd:
        acl[:n, n:n + 1] = bd                           # the oldest pending force acts over this sample
        for j in range(nd - 1):
            acl[n + j, n + j + 1] = 1.0                 # the others move up
        acl[n + nd - 1] = force_row[0]                  # and this sample's force joins the queue
    else:
        acl[:n] += bd @ force_row
    acl[n + nd:, :n], acl[n + nd:, n + nd:] = -bk @ m.C, ak
    radius = max(abs(np.linalg.eigvals(acl)))
    if radius >= 1.0:
        raise ValueError(f"handover: the sampled closed loop on {axis} with {nd} samples of command delay is not "
                         f"stable (spectral radius {radius:.4f}); use switching.hinf_start: least_norm")
    q = np.zeros((size, size))
    q[:n, :n] = m.C.T @ np.diag([weights["position"], weights["angle"]]) @ m.C
    q += weights["force"] * force_row.T @ force_row
    p = _discrete_lyapunov(acl.T, q)
    weighting = np.linalg.inv(p[n + nd:, n + nd:])
    return CostToGoStart(-weighting @ p[n + nd:, :n + nd], weighting, np.array(ck[0], dtype=float),
                         np.array(dk[0], dtype=float))


def _discrete_lyapunov(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """X with a X a^T - X + q = 0, solved on a balanced a (a = T b T^-1, X = T Y T^T).

    The loop's states are scaled far apart (X up to 1e9): on a as it is, scipy's direct solve warned of an
    ill-conditioned matrix (rcond 1e-18) at every controller start, although its X was accurate to 1e-12.
    """
    b, t = linalg.matrix_balance(a, permute=False)
    t_inv = np.linalg.inv(t)
    y = linalg.solve_discrete_lyapunov(b, t_inv @ q @ t_inv.T)
    return t @ y @ t.T
