"""The identification sequence on the lockstep simulator (ipcs_sim.plant), without ROS.

The session sees the measured counts in SI and its volts go through the DAC, exactly as behind
the driver; the recording is the model check's `Recording` (what a CSV or a bag carries).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ipcs_model import actuator, sensors
from ipcs_model.params import ANGLES, AXES, RigParams
from ipcs_sim.plant import RigPlant

from ..model_check.data import Recording
from .sequence import CartPlan, CartSession, JointPlan, JointSession

MAX_SESSION_S = 600.0


def cart_start_state(params: RigParams) -> tuple[float, ...]:
    """Carts at the centre, the rod resting on both stops."""
    stop = math.radians(params.pendulum.stop_angle_deg)
    return (0.0, 0.0, stop, stop, 0.0, 0.0, 0.0, 0.0)


def run_session(plant_params: RigParams, session, hanging: bool, start_state, seed: int = 0,
                encoder_noise_counts: float = 0.0) -> Recording:
    """Run `session` (CartSession or JointSession) on the simulated plant until it is done.

    Parameters
    ----------
    plant_params : RigParams
        The simulated rig's true parameters (the session knows only its own).
    session : CartSession or JointSession
    hanging : bool
        Table turned over (gravity reversed in table axes): the pendulum hangs.
    start_state : sequence of 8 floats
        True initial state.

    Returns
    -------
    Recording
        Measured positions and angles (SI, quantised) and the held DAC volts.
    """
    plant = RigPlant(plant_params, seed=seed, encoder_noise_counts=encoder_noise_counts)
    if hanging:
        plant.set_inclination(math.pi, 0.0)
    counts = plant.reset(start_state)
    dt = plant_params.sample_time_s
    rows, volts = [], []
    for _ in range(int(MAX_SESSION_S / dt)):
        q = sensors.counts_to_si(plant_params, counts)
        u = session.step(q)
        codes = [actuator.volts_to_code(plant_params, v) for v in u]
        rows.append(q)
        volts.append([actuator.code_to_volts(plant_params, c) for c in codes])
        if session.done:
            break
        counts = plant.step(codes)
    q = np.array(rows)
    v = np.array(volts)
    t = np.arange(len(q)) * dt
    return Recording(t=t, x=q[:, 0], y=q[:, 1], theta=q[:, 2], phi=q[:, 3], u_x=v[:, 0], u_y=v[:, 1],
                     source="simulation")


def simulate_identification(plant_params: RigParams, known_params: RigParams, seed: int = 0,
                            cart_plan: CartPlan | None = None, joint_plan: JointPlan | None = None):
    """Both sessions on the simulated rig: (cart recording, joint recording)."""
    cart = run_session(plant_params, CartSession(known_params, cart_plan), False, cart_start_state(plant_params),
                       seed)
    joint = run_session(plant_params, JointSession(known_params, joint_plan), True, (0.0,) * 8, seed)
    return cart, joint





def perturbed_friction(params: RigParams, seed: int, low: float = 0.2, high: float = 0.5) -> RigParams:
    """The rig with every friction parameter changed by a random 20-50 % (either way).

    Tc, Ts, v_s and Td of each axis and direction and jc, jd of each angle get independent factors
    1 +- U(low, high). A draw that leaves Ts below 1.1 Tc is drawn again (a Stribeck level of
    zero has no v_s to identify).

    Parameters
    ----------
    params : RigParams
    seed : int

    Returns
    -------
    RigParams
    """
    rng = np.random.default_rng(seed)

    def factor() -> float:
        return 1.0 + (1.0 if rng.random() < 0.5 else -1.0) * float(rng.uniform(low, high))

    cart = {}
    for axis in AXES:
        branches = {}
        for direction in ("positive", "negative"):
            b = getattr(params.cart[axis].friction, direction)
            while True:
                tc, ts = b.coulomb_n * factor(), b.stiction_n * factor()
                if ts >= 1.1 * tc:
                    break
            branches[direction] = replace(b, coulomb_n=tc, stiction_n=ts,
                                          stribeck_velocity_m_s=b.stribeck_velocity_m_s * factor(),
                                          viscous_n_s_per_m=b.viscous_n_s_per_m * factor())
        cart[axis] = replace(params.cart[axis], friction=replace(params.cart[axis].friction, **branches))
    pend = params.pendulum
    pend = replace(pend, joint_coulomb_n={a: pend.joint_coulomb_n[a] * factor() for a in ("theta", "phi")},
                   joint_viscous_kg_per_s={a: pend.joint_viscous_kg_per_s[a] * factor() for a in ("theta", "phi")})
    return params.with_changes(cart=cart, pendulum=pend)


FRICTION_KEYS = ("coulomb_n", "stiction_n", "stribeck_velocity_m_s", "viscous_n_s_per_m")
JOINT_KEYS = ("joint_coulomb_n", "joint_viscous_kg_per_s")


def relative_errors(identified: RigParams, true: RigParams) -> dict[str, float]:
    """Relative error identified / true - 1 of every parameter the identification fits.

    Parameters
    ----------
    identified, true : RigParams
        The fitted rig and the one the recordings came from.

    Returns
    -------
    dict of str to float
        Keyed "x.positive.coulomb_n" (each axis, direction and `FRICTION_KEYS`) and "theta.joint_coulomb_n"
        (each angle and `JOINT_KEYS`).
    """
    errors = {}
    for axis in AXES:
        for direction in ("positive", "negative"):
            a, b = (getattr(p.cart[axis].friction, direction) for p in (identified, true))
            for key in FRICTION_KEYS:
                errors[f"{axis}.{direction}.{key}"] = getattr(a, key) / getattr(b, key) - 1.0
    for angle in ANGLES:
        for key in JOINT_KEYS:
            errors[f"{angle}.{key}"] = getattr(identified.pendulum, key)[angle] / getattr(true.pendulum, key)[angle] - 1
    return errors
