"""H-infinity loop shaping (McFarlane-Glover, eqs. (14)-(18)) with scipy only.

python-control has no ncfsyn and balred needs slycot, so the pieces are here:
a small state-space record, series connection, the two Riccati equations,
the central controller (with the descriptor reduction at gamma = gamma_min),
square-root balanced truncation, and an H-infinity norm by Hamiltonian
bisection. Conventions: the controller Ks of eq. (18) is in POSITIVE feedback,
u = Ks y, as in eq. (14)'s (I - Gs Ks)^-1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import mul

import numpy as np
from scipy import linalg, signal


@dataclass(frozen=True)
class StateSpace:
    """x' = A x + B u, y = C x + D u (continuous), or x[k+1] = ... if dt is set.

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        The matrices (converted to 2-D float arrays).
    dt : float or None
        Sample time, in s; None for continuous time.

    Raises
    ------
    ValueError
        If the shapes do not fit.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None = None

    def __post_init__(self):
        """Convert the matrices to 2-D float arrays and check that their shapes fit."""
        for name in ("A", "B", "C", "D"):
            object.__setattr__(self, name, np.atleast_2d(np.asarray(getattr(self, name), dtype=float)))
        n = self.A.shape[0]
        if self.A.shape != (n, n) or self.B.shape[0] != n or self.C.shape[1] != n \
                or self.D.shape != (self.C.shape[0], self.B.shape[1]):
            raise ValueError(f"state-space shapes do not fit: A{self.A.shape} B{self.B.shape} "
                             f"C{self.C.shape} D{self.D.shape}")

    @property
    def order(self) -> int:
        """The number of states."""
        return self.A.shape[0]

    def poles(self) -> np.ndarray:
        """Eigenvalues of A.

        Returns
        -------
        numpy.ndarray
            The poles (empty for a static gain).
        """
        return np.linalg.eigvals(self.A) if self.order else np.zeros(0)

    def freqresp(self, w: np.ndarray) -> np.ndarray:
        """Complex frequency response at the frequencies `w` (rad/s), shape (len(w), outputs, inputs)."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        z = np.exp(1j * w * self.dt) if self.dt else 1j * w
        n = self.order
        out = np.empty((len(w),) + self.D.shape, dtype=complex)
        for i, zi in enumerate(z):
            out[i] = self.D + (self.C @ np.linalg.solve(zi * np.eye(n) - self.A, self.B) if n else 0.0)
        return out


def static_gain(matrix) -> StateSpace:
    """A system with no states: y = matrix u.

    Parameters
    ----------
    matrix : array_like
        The gain.

    Returns
    -------
    StateSpace
        The static system.
    """
    m = np.atleast_2d(np.asarray(matrix, dtype=float))
    return StateSpace(np.zeros((0, 0)), np.zeros((0, m.shape[1])), np.zeros((m.shape[0], 0)), m)


def from_transfer_function(num, den) -> StateSpace:
    """A SISO rational function of s, coefficients highest power first.

    Parameters
    ----------
    num, den : array_like
        Polynomial coefficients.

    Returns
    -------
    StateSpace
        A realisation.
    """
    A, B, C, D = signal.tf2ss(num, den)
    return StateSpace(A, B, C, D)


def series(first: StateSpace, second: StateSpace) -> StateSpace:
    """The system u -> second(first(u)).

    Parameters
    ----------
    first, second : StateSpace
        The two systems.

    Returns
    -------
    StateSpace
        The cascade.

    Raises
    ------
    ValueError
        If both are sampled with different sample times.
    """
    n1, n2 = first.order, second.order
    A = np.block([[first.A, np.zeros((n1, n2))], [second.B @ first.C, second.A]])
    B = np.vstack([first.B, second.B @ first.D])
    C = np.hstack([second.D @ first.C, second.C])
    if first.dt and second.dt and first.dt != second.dt:
        raise ValueError(f"series: sample times differ ({first.dt} and {second.dt})")
    return StateSpace(A, B, C, second.D @ first.D, first.dt or second.dt)


def negate(sys: StateSpace) -> StateSpace:
    """The system -`sys`: the same A and B, C and D negated."""
    return StateSpace(sys.A, sys.B, -sys.C, -sys.D, sys.dt)


def inverse(sys: StateSpace) -> StateSpace:
    """The inverse system of a square `sys` with invertible D (a biproper weight)."""
    Dinv = np.linalg.inv(sys.D)
    return StateSpace(sys.A - sys.B @ Dinv @ sys.C, sys.B @ Dinv, -Dinv @ sys.C, Dinv, sys.dt)


# ----------------------------------------------------------------------------
# McFarlane-Glover

@dataclass(frozen=True)
class RiccatiSolutions:
    """The two Riccati solutions of the normalised coprime-factor problem.

    Attributes
    ----------
    X : numpy.ndarray
        Control ARE (17).
    Z : numpy.ndarray
        Filter ARE (16).
    """

    X: np.ndarray  # control ARE (17)
    Z: np.ndarray  # filter ARE (16)

    @property
    def gamma_min(self) -> float:
        """Eq. (15): (1 + lambda_max(XZ))^(1/2)."""
        return float(np.sqrt(1.0 + np.max(np.linalg.eigvals(self.X @ self.Z).real)))


def riccati_solutions(gs: StateSpace) -> RiccatiSolutions:
    """Solve eqs. (16) and (17) for a shaped plant.

    Parameters
    ----------
    gs : StateSpace
        The shaped plant.

    Returns
    -------
    RiccatiSolutions
        X and Z.
    """
    A, B, C, D = gs.A, gs.B, gs.C, gs.D
    R = np.eye(D.shape[0]) + D @ D.T
    S = np.eye(D.shape[1]) + D.T @ D
    A_bar = A - B @ np.linalg.solve(S, D.T @ C)
    Z = linalg.solve_continuous_are(A_bar.T, C.T, B @ np.linalg.solve(S, B.T), R)
    X = linalg.solve_continuous_are(A_bar, B, C.T @ np.linalg.solve(R, C), S)
    return RiccatiSolutions(X, Z)


def central_controller(gs: StateSpace, gamma: float, ric: RiccatiSolutions | None = None,
                       singular_tol: float = 1e-8) -> StateSpace:
    """Eq. (18), positive feedback u = Ks y.

    At gamma = gamma_min, L = (1 - gamma^2) I + XZ is singular and (18) cannot
    be formed. Multiplying the state equation by L^T gives the descriptor form
    L^T xi' = (L^T (A + BF) + gamma^2 Z C^T (C + DF)) xi + gamma^2 Z C^T y,
    u = B^T X xi - D^T y, which stays valid. Its singular directions are
    algebraic constraints; eliminating them (SVD of L^T) leaves a proper
    controller of order n - rank deficiency, with a direct feed-through.

    Parameters
    ----------
    gs : StateSpace
        The shaped plant.
    gamma : float
        Robustness level, >= gamma_min.
    ric : RiccatiSolutions or None
        Precomputed solutions for `gs`.
    singular_tol : float
        Relative singular-value threshold of the descriptor elimination.

    Returns
    -------
    StateSpace
        The controller Ks.

    Raises
    ------
    ValueError
        If gamma is below gamma_min.
    """
    ric = ric or riccati_solutions(gs)
    if gamma < ric.gamma_min * (1.0 - 1e-9):
        raise ValueError(f"gamma {gamma} is below gamma_min {ric.gamma_min}: no stabilising controller")
    A, B, C, D = gs.A, gs.B, gs.C, gs.D
    X, Z = ric.X, ric.Z
    n = A.shape[0]
    S = np.eye(D.shape[1]) + D.T @ D
    F = -np.linalg.solve(S, D.T @ C + B.T @ X)
    Lt = ((1.0 - gamma ** 2) * np.eye(n) + X @ Z).T
    Ad = Lt @ (A + B @ F) + gamma ** 2 * Z @ C.T @ (C + D @ F)
    Bd = gamma ** 2 * Z @ C.T
    Cd = B.T @ X
    Dd = -D.T
    U, sv, Vt = np.linalg.svd(Lt)
    r = int(np.sum(sv > singular_tol * sv[0]))
    if r == n:
        return StateSpace(np.linalg.solve(Lt, Ad), np.linalg.solve(Lt, Bd), Cd, Dd)
    # Coordinates xi = V eta; rows premultiplied by U^T: diag(sv) eta' = ...
    At = U.T @ Ad @ Vt.T
    Bt = U.T @ Bd
    Ct = Cd @ Vt.T
    A11, A12, A21, A22 = At[:r, :r], At[:r, r:], At[r:, :r], At[r:, r:]
    B1, B2 = Bt[:r], Bt[r:]
    C1, C2 = Ct[:, :r], Ct[:, r:]
    # 0 = A21 eta1 + A22 eta2 + B2 y  ->  eta2 = -A22^-1 (A21 eta1 + B2 y)
    A22_A21 = np.linalg.solve(A22, A21)
    A22_B2 = np.linalg.solve(A22, B2)
    s_inv = 1.0 / sv[:r]
    return StateSpace(s_inv[:, None] * (A11 - A12 @ A22_A21), s_inv[:, None] * (B1 - A12 @ A22_B2),
                      C1 - C2 @ A22_A21, Dd - C2 @ A22_B2)


@dataclass(frozen=True)
class LoopShapingDesign:
    """A loop-shaping design: the plant, its weights and the controllers.

    Attributes
    ----------
    plant : StateSpace
        G.
    shaped_plant : StateSpace
        Gs = W2 G W1.
    w1, w2 : StateSpace
        The weights.
    shaped_controller : StateSpace
        Ks, positive feedback.
    controller : StateSpace
        K = W1 Ks W2, positive feedback u = K y.
    gamma_min, gamma : float
        The optimal and the achieved robustness level.
    """

    plant: StateSpace          # G
    shaped_plant: StateSpace   # Gs = W2 G W1
    w1: StateSpace
    w2: StateSpace
    shaped_controller: StateSpace  # Ks, positive feedback
    controller: StateSpace         # K = W1 Ks W2, positive feedback u = K y
    gamma_min: float
    gamma: float


def loop_shaping_design(plant: StateSpace, w1: StateSpace, w2: StateSpace,
                        gamma_factor: float = 1.0) -> LoopShapingDesign:
    """LSDP: shape, robustly stabilise the shaped plant at gamma_factor * gamma_min, unshape.

    Parameters
    ----------
    plant : StateSpace
        G.
    w1, w2 : StateSpace
        Input and output weights.
    gamma_factor : float
        gamma / gamma_min, >= 1.

    Returns
    -------
    LoopShapingDesign
        The design.

    Raises
    ------
    ValueError
        If gamma_factor < 1.
    """
    if gamma_factor < 1.0:
        raise ValueError(f"gamma_factor must be >= 1, got {gamma_factor}")
    gs = series(series(w1, plant), w2)
    ric = riccati_solutions(gs)
    gamma = gamma_factor * ric.gamma_min
    ks = central_controller(gs, gamma, ric)
    k = series(series(w2, ks), w1)
    return LoopShapingDesign(plant, gs, w1, w2, ks, k, ric.gamma_min, gamma)


# ----------------------------------------------------------------------------
# Analysis and reduction

def four_block(plant: StateSpace, controller: StateSpace) -> StateSpace:
    """(v1, v2) -> (u, e) of [K; I](I - G K)^-1 [I, G], the left side of eq. (14).

    Positive feedback: e = G (u + v2) + v1, u = K e. Both systems share dt.

    Parameters
    ----------
    plant : StateSpace
        G.
    controller : StateSpace
        K.

    Returns
    -------
    StateSpace
        The closed loop.
    """
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    Ak, Bk, Ck, Dk = controller.A, controller.B, controller.C, controller.D
    ny, nu = D.shape
    n, nk = plant.order, controller.order
    # e = E (C x + D Ck xk + v1 + D v2), E = (I - D Dk)^-1
    E = np.linalg.inv(np.eye(ny) - D @ Dk)
    e_x = np.hstack([E @ C, E @ D @ Ck])
    e_v = np.hstack([E, E @ D])
    u_x = np.hstack([np.zeros((nu, n)), Ck]) + Dk @ e_x
    u_v = Dk @ e_v
    Acl = np.block([[A, np.zeros((n, nk))], [np.zeros((nk, n)), Ak]]) \
        + np.vstack([B @ u_x, Bk @ e_x])
    Bcl = np.vstack([B @ u_v + np.hstack([np.zeros((n, ny)), B]), Bk @ e_v])
    return StateSpace(Acl, Bcl, np.vstack([u_x, e_x]), np.vstack([u_v, e_v]), plant.dt or controller.dt)


def is_stable(sys: StateSpace) -> bool:
    """Whether `sys` is stable: all poles inside the unit circle (sampled) or in the open left half-plane."""
    p = sys.poles()
    return bool(np.all(np.abs(p) < 1.0)) if sys.dt else bool(np.all(p.real < 0.0))


def hinf_norm(sys: StateSpace, rel_tol: float = 1e-7) -> float:
    """H-infinity norm of a stable continuous system (Hamiltonian bisection).

    gamma is above the norm iff the Hamiltonian has no imaginary-axis
    eigenvalue; a frequency sweep supplies the starting lower bound.

    Parameters
    ----------
    sys : StateSpace
        The system.
    rel_tol : float
        Relative tolerance of the bisection.

    Returns
    -------
    float
        The norm; inf for an unstable system.

    Raises
    ------
    ValueError
        For a sampled system (use `peak_gain`).
    """
    if sys.dt:
        raise ValueError("hinf_norm is for continuous systems; use peak_gain for sampled ones")
    if not is_stable(sys):
        return float("inf")
    A, B, C, D = sys.A, sys.B, sys.C, sys.D
    if sys.order == 0:          # a static gain: its Hamiltonian is empty, the norm is sigma_max(D)
        return float(np.linalg.norm(D, 2))
    wmax = 10.0 * max(1.0, float(np.max(np.abs(sys.poles()))))
    w = np.concatenate([[0.0], np.logspace(-4, np.log10(wmax), 400)])
    low = max(float(np.max(np.linalg.svd(sys.freqresp(w), compute_uv=False))), float(np.linalg.norm(D, 2)))
    high = 2.0 * low + 1e-12

    def crosses(g: float) -> bool:
        R = g * g * np.eye(D.shape[1]) - D.T @ D
        Ri = np.linalg.inv(R)
        Ah = A + B @ Ri @ D.T @ C
        H = np.block([[Ah, B @ Ri @ B.T],
                      [-C.T @ (np.eye(D.shape[0]) + D @ Ri @ D.T) @ C, -Ah.T]])
        ev = np.linalg.eigvals(H)
        return bool(np.any(np.abs(ev.real) < 1e-8 * max(1.0, float(np.max(np.abs(ev))))))

    while crosses(high):
        low, high = high, 2.0 * high
    while (high - low) > rel_tol * high:
        mid = 0.5 * (low + high)
        if crosses(mid):
            low = mid
        else:
            high = mid
    return high


def peak_gain(sys: StateSpace, points: int = 3000) -> float:
    """Largest singular value over a log frequency grid up to Nyquist (sampled) or 1e4 rad/s.

    Parameters
    ----------
    sys : StateSpace
        The system.
    points : int
        Grid size.

    Returns
    -------
    float
        The peak gain.
    """
    top = np.pi / sys.dt if sys.dt else 1e4
    w = np.concatenate([[0.0], np.logspace(-4, np.log10(top), points)])
    sv = np.linalg.svd(sys.freqresp(w), compute_uv=False)[:, 0]
    i = int(np.argmax(sv))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, len(w) - 1)]
    fine = np.linspace(lo, hi, 200)
    return float(max(sv[i], np.max(np.linalg.svd(sys.freqresp(fine), compute_uv=False)[:, 0])))


def balanced_truncation(sys: StateSpace, order: int) -> tuple[StateSpace, np.ndarray]:
    """Square-root balanced truncation of a stable continuous system.

    Parameters
    ----------
    sys : StateSpace
        The system.
    order : int
        Order to keep.

    Returns
    -------
    reduced : StateSpace
        The reduced system.
    hsv : numpy.ndarray
        All Hankel singular values.
    """
    if not is_stable(sys):
        raise ValueError("balanced truncation needs a stable system (the controller has unstable poles)")
    if not 0 < order <= sys.order:
        raise ValueError(f"order must be in 1..{sys.order}, got {order}")
    A, B, C = sys.A, sys.B, sys.C
    P = linalg.solve_continuous_lyapunov(A, -B @ B.T)
    Q = linalg.solve_continuous_lyapunov(A.T, -C.T @ C)
    Lp = _psd_factor(P)
    Lq = _psd_factor(Q)
    U, hsv, Vt = np.linalg.svd(Lq.T @ Lp)
    s = hsv[:order] ** -0.5
    T = Lp @ Vt[:order].T * s          # right projection
    Ti = (s[:, None] * U[:, :order].T) @ Lq.T  # left projection, Ti T = I
    return StateSpace(Ti @ A @ T, Ti @ B, C @ T, sys.D), hsv


def reduce_order(sys: StateSpace, order: int) -> tuple[StateSpace, np.ndarray]:
    """Balanced truncation that keeps unstable modes (the optimal K can have one).

    The stable and unstable parts are separated (ordered real Schur form, then
    a Sylvester equation decouples them); only the stable part is truncated.

    Parameters
    ----------
    sys : StateSpace
        The system.
    order : int
        Order to keep, at least the number of unstable poles.

    Returns
    -------
    reduced : StateSpace
        The reduced system.
    hsv : numpy.ndarray
        The stable part's Hankel singular values.

    Raises
    ------
    ValueError
        If `order` is below the number of unstable poles.
    """
    n = sys.order
    T_schur, U, n_stable = linalg.schur(sys.A, output="real", sort="lhp")
    n_unstable = n - n_stable
    if order < n_unstable:
        raise ValueError(f"cannot reduce to order {order}: the system has {n_unstable} unstable poles")
    if n_unstable == 0:
        return balanced_truncation(sys, order)
    B, C = U.T @ sys.B, sys.C @ U
    A11, A12, A22 = T_schur[:n_stable, :n_stable], T_schur[:n_stable, n_stable:], T_schur[n_stable:, n_stable:]
    # [I W; 0 I] decouples the blocks when A11 W - W A22 = -A12.
    W = linalg.solve_sylvester(A11, -A22, -A12)
    B1 = B[:n_stable] - W @ B[n_stable:]
    C2 = C[:, n_stable:] + C[:, :n_stable] @ W
    stable = StateSpace(A11, B1, C[:, :n_stable], sys.D)
    unstable = StateSpace(A22, B[n_stable:], C2, np.zeros_like(sys.D))
    reduced, hsv = balanced_truncation(stable, order - n_unstable) if order > n_unstable else (None, None)
    if reduced is None:
        return StateSpace(unstable.A, unstable.B, unstable.C, sys.D), np.zeros(0)
    assert hsv is not None  # returned with `reduced`
    A = linalg.block_diag(reduced.A, unstable.A)
    return StateSpace(A, np.vstack([reduced.B, unstable.B]), np.hstack([reduced.C, unstable.C]), sys.D), hsv


def _psd_factor(M: np.ndarray) -> np.ndarray:
    """L with L L^T = M for a symmetric positive semi-definite M."""
    M = 0.5 * (M + M.T)
    try:
        return np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(M)
        return V * np.sqrt(np.clip(w, 0.0, None))


def discretize(sys: StateSpace, dt: float, method: str = "bilinear") -> StateSpace:
    """Sample a continuous system (scipy's cont2discrete).

    Parameters
    ----------
    sys : StateSpace
        The system.
    dt : float
        Sample time, in s.
    method : str
        Discretisation method, e.g. "bilinear" (Tustin) or "zoh".

    Returns
    -------
    StateSpace
        The sampled system.
    """
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((sys.A, sys.B, sys.C, sys.D), dt, method=method)
    return StateSpace(Ad, Bd, Cd, Dd, dt)


def siso_transfer_function(sys: StateSpace, input_index: int = 0, output_index: int = 0):
    """Numerator and monic denominator (highest power first) of one channel.

    Parameters
    ----------
    sys : StateSpace
        The system.
    input_index, output_index : int
        The channel.

    Returns
    -------
    tuple of numpy.ndarray
        (num, den).
    """
    num, den = signal.ss2tf(sys.A, sys.B, sys.C, sys.D, input=input_index)
    num = np.atleast_2d(num)[output_index]
    return num / den[0], den / den[0]


class DiscreteController:
    """A sampled single-output controller run in plain float arithmetic (no numpy per step).

    `output(e)` is y = C x + D e for this sample's input; `advance(e)` then moves the state
    with the same input. `match_output(e, y)` moves the state by the least-norm step that makes
    output(e) equal y (bumpless transfer).

    Anti-windup in observer form: given `anti_windup_gain` L, `advance(e, applied)` moves the state
    as x+ = A x + B e + L (applied - y), an observer of the controller's own state driven by the force
    the plant actually got. Unclipped (applied = y) it is the controller itself; clipped, the state
    follows A - L C (stable) instead of integrating the error the clipped force cannot remove.

    Parameters
    ----------
    sys : StateSpace
        A sampled system with one output.
    anti_windup_gain : numpy.ndarray, optional
        The observer gain L, one value per state (see `observer_anti_windup_gain`); None (default)
        for no anti-windup.

    Raises
    ------
    ValueError
        If `sys` is continuous or has more than one output, or L has the wrong length.
    """

    def __init__(self, sys: StateSpace, anti_windup_gain: np.ndarray | None = None) -> None:
        if not sys.dt or sys.D.shape[0] != 1:
            raise ValueError("DiscreteController needs a sampled single-output system")
        self.L = None if anti_windup_gain is None else tuple(float(v) for v in np.ravel(anti_windup_gain))
        if self.L is not None and len(self.L) != sys.A.shape[0]:
            raise ValueError(f"DiscreteController: anti-windup gain needs {sys.A.shape[0]} values, got {len(self.L)}")
        self.A = tuple(tuple(float(v) for v in row) for row in sys.A)
        self.B = tuple(tuple(float(v) for v in row) for row in sys.B)
        self.C = tuple(float(v) for v in sys.C[0])
        self.D = tuple(float(v) for v in sys.D[0])
        self._c_norm2 = sum(c * c for c in self.C)
        self.x = [0.0] * len(self.A)
        # Per step, the state and the input as one list [x..., e...] against these rows: sum(map(mul, ...))
        # adds the same products in the same order as a loop over A then B, at a third of the time.
        self._ab = tuple(a + b for a, b in zip(self.A, self.B))
        self._cd = self.C + self.D
        self._rows_and_gains = None if self.L is None else tuple(zip(self._ab, self.L))

    def output(self, e) -> float:
        """The output y = C x + D e for this sample's input.

        Parameters
        ----------
        e : Sequence[float]
            The controller's inputs.

        Returns
        -------
        float
            The output.
        """
        return sum(map(mul, self._cd, [*self.x, *e]))

    def advance(self, e, applied: float | None = None, output: float | None = None) -> None:
        """Move the state one sample with input `e`.

        Parameters
        ----------
        e : Sequence[float]
            The same inputs as this sample's `output`.
        applied : float, optional
            The force the plant got this sample (after clipping), for the anti-windup; None
            (default) or no anti-windup gain: the plain controller update.
        output : float, optional
            This sample's `output(e)` when the caller has it (the state unchanged since), to save
            computing it again for the anti-windup.
        """
        xe = [*self.x, *e]
        if applied is not None and self._rows_and_gains is not None:
            shortfall = applied - (sum(map(mul, self._cd, xe)) if output is None else output)
            if shortfall != 0.0:
                self.x = [sum(map(mul, row, xe)) + gain * shortfall for row, gain in self._rows_and_gains]
                return
        self.x = [sum(map(mul, row, xe)) for row in self._ab]

    def match_output(self, e, y: float) -> None:
        """Move the state by the least-norm step that makes output(e) = y.

        Parameters
        ----------
        e : Sequence[float]
            The controller's inputs.
        y : float
            The output to match.
        """
        if self._c_norm2 == 0.0:
            return
        step = (y - self.output(e)) / self._c_norm2
        self.x = [xi + step * c for xi, c in zip(self.x, self.C)]

    def reset(self) -> None:
        """Set the state to zero."""
        self.x = [0.0] * len(self.A)


def position_per_angle_at_dc(sys: StateSpace) -> float:
    """The cart offset per unit of angle offset that an error-form controller settles at.

    At rest the force is zero: K_position(1) x_e + K_angle(1) Theta_e = 0, so an angle offset d leaves
    the cart K_angle(1) / K_position(1) x d from its reference (m per rad).

    Parameters
    ----------
    sys : StateSpace
        The sampled controller with inputs [x_e, Theta_e] and one output.

    Returns
    -------
    float
        K_angle(1) / K_position(1), in m/rad.

    Raises
    ------
    ValueError
        If the controller has no finite, non-zero DC gain from the position error.
    """
    a = np.asarray(sys.A, dtype=float)
    gain = np.asarray(sys.C) @ np.linalg.solve(np.eye(a.shape[0]) - a, np.asarray(sys.B)) + np.asarray(sys.D)
    position, angle = float(gain[0, 0]), float(gain[0, 1])
    if not (math.isfinite(position) and math.isfinite(angle)) or position == 0.0:
        raise ValueError(f"controller has no usable DC gain from the position error (got {position})")
    return angle / position


def observer_anti_windup_gain(sys: StateSpace) -> np.ndarray:
    """Design the anti-windup gain L of a sampled single-output controller.

    L is the steady-state predictor gain of the controller's state from its own output (dual discrete
    Riccati equation, identity state weight, output weight C C^T). A gentle gain on purpose: a faster
    A - L C lost the balance from small starts (docs/control.md).

    Parameters
    ----------
    sys : StateSpace
        The sampled controller, x+ = A x + B e, y = C x + D e.

    Returns
    -------
    numpy.ndarray
        L, shape (n,), with A - L C Schur stable.

    Raises
    ------
    ValueError
        If A - L C is not Schur stable.
    """
    a, c = sys.A, sys.C
    r = np.atleast_2d(float((c @ c.T)[0, 0]))
    p = linalg.solve_discrete_are(a.T, c.T, np.eye(a.shape[0]), r)
    gain = a @ p @ c.T @ np.linalg.inv(c @ p @ c.T + r)
    radius = max(abs(np.linalg.eigvals(a - gain @ c)))
    if radius >= 1.0:
        raise ValueError(f"anti-windup: A - L C is not stable (spectral radius {radius:.4f})")
    return np.ravel(gain)
