"""Controller configuration (a plain mapping, defaults = the paper) and the per-axis H-infinity design.

`controller_config(mapping)` merges a partial mapping (for example parsed from YAML) over
DEFAULT_CONFIG and validates it: an unknown key, a wrong type or a non-physical value raises
ControllerConfigError (a ValueError) naming the key. `design_hinf(params, axis, config)` runs
the loop-shaping design of Section 4.2 for one axis from the rig parameters.

As elsewhere in the library, `params` is the rig's `RigParams` and `axis` is "x" or "y".
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ipcs_model.linear import linear_axis_model
from ipcs_model.params import AXES, RigParams

from . import lsdp

DEFAULT_CONFIG: dict[str, Any] = {
    "friction_compensation": {"zero_band_counts_per_sample": 1.0},
    # velocity: "position_difference" (backward difference of the position estimate) or
    # "rate_estimate" (the state's rate); see docs/control.md for why the default is the first.
    # The samples between a command's sample and the tick the card applies it (ipcs_card/docs/card_protocol.md:
    # 1). The DOB compares each velocity with the command that caused it; the H-inf handover models it.
    "timing": {"command_delay_samples": 1},
    "dob": {"cutoff_hz": 100.0, "velocity": "position_difference"},
    # The one nominal cart that the DOB's Pn and the plant of the H-inf design share (docs/control.md):
    # "none": Pn = Ka / (k0 s) and eq. (13) as printed; the Tustin term takes all of eq. (2), viscous included.
    # "table_iv": Pn = Ka / (k0 s + Td), Table IV's coefficients, and eq. (13) with the same Td v on the cart.
    # "table_iv_dob_only": the paper as printed, Table IV's DOB with the H-inf law of eq. (13) without Td (the
    # two disagree about the cart; kept to reproduce the paper's design and for comparison).
    "nominal_cart": {"damping": "none"},
    "feedback_linearization": {"k_angle": {"x": 254.5, "y": 145.6},
                               "k_rate": {"x": 32.02, "y": 24.3}},
    "hinf": {"w1_gain": 2.4, "w1_zero_rad_s": 5.0, "w1_pole_rad_s": 12.0,
             "w2_position": 400.0, "w2_angle": 360.0,
             # "servo_gain": W1 on each axis is w1_gain * Ka_axis / Ka_x, the paper's one controller
             # in volts for both axes; "none": the same W1 (in N) on both axes.
             "w1_scaling": "servo_gain",
             "gamma_factor": 1.0, "reduced_order": 4,
             # "observer": the H-inf state follows the force the law actually got when the DAC clips
             # (observer-form anti-windup, state-estimator gain from the dual Riccati equation);
             # "none": the state integrates the unclipped error.
             "anti_windup": "observer",
             # The position reference moves to a new setpoint (or back from where the cart entered
             # the H-inf region) at most this fast.
             "setpoint_rate_m_s": 0.1,
             # Upright trim: the angle the H-inf law holds the rod at moves, with this time constant, so
             # that the cart returns to its setpoint. Without it an angle offset (the encoder's zero, a
             # tilted table) leaves the cart off its setpoint by about 66 mm per degree (W1 has no
             # integrator). 0 s: off. The trim stays within angle_trim_limit_deg.
             "angle_trim_s": 5.0, "angle_trim_limit_deg": 0.5},
    # hinf_start: the H-inf state when it takes over from FL, its force continuing the FL force
    # (ipcs_control.handover): "cost_to_go" (the state that minimises the closed loop's cost to come,
    # weighted by start_cost: per m^2, rad^2, N^2; 1 mm of cart costs as 1 N, 1 deg as 1.6 N) or
    # "least_norm" (the smallest change of the state).
    "switching": {"hinf_enter_deg": 3.0, "hinf_exit_deg": 3.5, "fl_max_deg": 12.0, "fault_deg": 12.5,
                  "hinf_start": "cost_to_go",
                  "start_cost": {"position": 1.0e6, "angle": 8100.0, "force": 1.0}},
    # A small sinusoidal force added to the H-inf command (not to FL or the swing-up), per axis in N, that
    # keeps the joint from sticking in its Coulomb friction (docs/control.md); 0 N turns it off. Only while
    # that axis's |angle| < max_angle_deg: balancing, not catching.
    "dither": {"frequency_hz": 50.0, "amplitude_n": {"x": 0.0, "y": 0.0}, "max_angle_deg": 1.5},
    "swing_up": {"voltage_v": 6.0, "reference_angle_deg": 18.0, "push_duration_s": 0.5, "timeout_s": 3.0,
                 "first_push": "away_from_head", "travel_margin_m": 0.01},
    # The catch between the H-inf region and fl_max_deg when it starts from a release or an H-inf exit (after
    # the swing-up it is always FL): "feedback_linearization" (eq. (11)) or "mpc" (ipcs_control.catch_mpc: a
    # shrinking-horizon LP on eq. (13) that keeps |F| within force_fraction of the DAC and |x| within
    # travel_limit_m; re-planned every block_samples; the H-inf law takes over inside its region once the rod
    # is slower than handover_rate_deg_s and the cart than handover_speed_m_s).
    "catch": {"law": "feedback_linearization", "horizon_s": 1.5, "block_samples": 5, "travel_limit_m": 0.15,
              "force_fraction": 0.95, "handover_rate_deg_s": 5.0, "handover_speed_m_s": 0.05},
}


NOMINAL_CART_DAMPING = ("none", "table_iv", "table_iv_dob_only")
CATCH_LAWS = ("feedback_linearization", "mpc")

# The paper's design as printed (Table IV's DOB, eq. (13)'s H-inf plant, W2 = diag(30, 90), no anti-windup,
# no dither): the defaults depart from it in these keys only (docs/control.md, "Design choices").
PAPER_DESIGN: dict[str, Any] = {"nominal_cart": {"damping": "table_iv_dob_only"},
                                "hinf": {"w2_position": 30.0, "w2_angle": 90.0, "anti_windup": "none",
                                         "angle_trim_s": 0.0},
                                "dither": {"amplitude_n": {"x": 0.0, "y": 0.0}}}


class ControllerConfigError(ValueError):
    """A controller configuration that cannot be used."""


def _number(key: str, value: Any, low: float = -math.inf, high: float = math.inf,
            low_open: bool = True, integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)):
        kind = "an integer" if integer else "a number"
        raise ControllerConfigError(f"controller config key '{key}': expected {kind}, got "
                                    f"{type(value).__name__} {value!r}")
    if not math.isfinite(value):
        raise ControllerConfigError(f"controller config key '{key}': must be finite, got {value}")
    if (value <= low if low_open else value < low) or value > high:
        bound = f"> {low}" if low_open else f">= {low}"
        limit = f" and <= {high}" if high < math.inf else ""
        raise ControllerConfigError(f"controller config key '{key}': must be {bound}{limit}, got {value}")
    return int(value) if integer else float(value)


def _choice(key: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ControllerConfigError(f"controller config key '{key}': must be one of "
                                    f"{', '.join(repr(a) for a in allowed)}, got {value!r}")
    return value


def _merge(key: str, defaults: Mapping[str, Any], given: Any) -> dict:
    if not isinstance(given, Mapping):
        raise ControllerConfigError(f"controller config key '{key or '<top level>'}': expected a mapping, "
                                    f"got {type(given).__name__} {given!r}")
    out = copy.deepcopy(dict(defaults))
    for name, value in given.items():
        child = f"{key}.{name}" if key else str(name)
        if name not in defaults:
            raise ControllerConfigError(f"controller config key '{child}': unknown key "
                                        f"(expected one of {', '.join(defaults)})")
        out[name] = _merge(child, defaults[name], value) if isinstance(defaults[name], Mapping) else value
    return out


def controller_config(mapping: Mapping[str, Any] | None = None) -> dict:
    """The validated configuration: `mapping` (partial, may be None) over the defaults.

    Parameters
    ----------
    mapping : Mapping or None
        A partial configuration in the shape of `DEFAULT_CONFIG`.

    Returns
    -------
    dict
        The full configuration (a new copy).

    Raises
    ------
    ControllerConfigError
        On an unknown key, a wrong type or a non-physical value; the message names the key.
    """
    c = _merge("", DEFAULT_CONFIG, {} if mapping is None else mapping)
    _number("friction_compensation.zero_band_counts_per_sample",
            c["friction_compensation"]["zero_band_counts_per_sample"], 0.0, low_open=False)
    _number("dob.cutoff_hz", c["dob"]["cutoff_hz"], 0.0)
    _number("timing.command_delay_samples", c["timing"]["command_delay_samples"], 0, high=10, low_open=False,
            integer=True)
    _choice("dob.velocity", c["dob"]["velocity"], ("position_difference", "rate_estimate"))
    _choice("nominal_cart.damping", c["nominal_cart"]["damping"], NOMINAL_CART_DAMPING)
    _number("dither.frequency_hz", c["dither"]["frequency_hz"], 0.0)
    _number("dither.max_angle_deg", c["dither"]["max_angle_deg"], 0.0, high=90.0)
    for axis in AXES:
        _number(f"dither.amplitude_n.{axis}", c["dither"]["amplitude_n"][axis], 0.0, low_open=False)
    for gains in ("k_angle", "k_rate"):
        for axis in AXES:
            _number(f"feedback_linearization.{gains}.{axis}", c["feedback_linearization"][gains][axis], 0.0)
    h = c["hinf"]
    for name in ("w1_gain", "w1_zero_rad_s", "w1_pole_rad_s", "w2_position", "w2_angle"):
        _number(f"hinf.{name}", h[name], 0.0)
    _choice("hinf.w1_scaling", h["w1_scaling"], ("servo_gain", "none"))
    _choice("hinf.anti_windup", h["anti_windup"], ("observer", "none"))
    _number("hinf.gamma_factor", h["gamma_factor"], 1.0, high=10.0, low_open=False)
    _number("hinf.setpoint_rate_m_s", h["setpoint_rate_m_s"], 0.0)
    _number("hinf.angle_trim_s", h["angle_trim_s"], 0.0, low_open=False)
    _number("hinf.angle_trim_limit_deg", h["angle_trim_limit_deg"], 0.0, high=3.0)
    _number("hinf.reduced_order", h["reduced_order"], 1, high=6, low_open=False, integer=True)
    s = c["switching"]
    _choice("switching.hinf_start", s["hinf_start"], ("cost_to_go", "least_norm"))
    for name in ("position", "angle", "force"):
        _number(f"switching.start_cost.{name}", s["start_cost"][name], 0.0, low_open=name == "force")
    for name in ("hinf_enter_deg", "hinf_exit_deg", "fl_max_deg", "fault_deg"):
        _number(f"switching.{name}", s[name], 0.0, high=90.0)
    if not s["hinf_enter_deg"] <= s["hinf_exit_deg"] < s["fl_max_deg"] <= s["fault_deg"]:
        raise ControllerConfigError(
            "controller config key 'switching': need hinf_enter_deg <= hinf_exit_deg < fl_max_deg <= fault_deg, "
            f"got {s['hinf_enter_deg']}, {s['hinf_exit_deg']}, {s['fl_max_deg']}, {s['fault_deg']}")
    w = c["swing_up"]
    _number("swing_up.voltage_v", w["voltage_v"], 0.0)
    _number("swing_up.reference_angle_deg", w["reference_angle_deg"], 0.0, high=89.0)
    _number("swing_up.push_duration_s", w["push_duration_s"], 0.0)
    _number("swing_up.timeout_s", w["timeout_s"], 0.0)
    _number("swing_up.travel_margin_m", w["travel_margin_m"], 0.0, high=0.5, low_open=False)
    _choice("swing_up.first_push", w["first_push"], ("away_from_head", "toward_head"))
    k = c["catch"]
    _choice("catch.law", k["law"], CATCH_LAWS)
    _number("catch.horizon_s", k["horizon_s"], 0.0, high=10.0)
    _number("catch.block_samples", k["block_samples"], 1, high=100, low_open=False, integer=True)
    _number("catch.travel_limit_m", k["travel_limit_m"], 0.0, high=0.5)
    _number("catch.force_fraction", k["force_fraction"], 0.0, high=1.0)
    _number("catch.handover_rate_deg_s", k["handover_rate_deg_s"], 0.0)
    _number("catch.handover_speed_m_s", k["handover_speed_m_s"], 0.0)
    return c


def validate_against_rig(config: Mapping[str, Any], params: RigParams) -> None:
    """Checks that need the rig: the DOB filter and the dither below Nyquist.

    Parameters
    ----------
    config : Mapping
        A configuration from `controller_config`.
    params : RigParams
        The rig.

    Raises
    ------
    ControllerConfigError
        If the dither frequency or the DOB cutoff is at or above the Nyquist frequency.
    """
    nyquist = 0.5 * params.hardware.sample_rate_hz
    if config["dither"]["frequency_hz"] >= nyquist:
        raise ControllerConfigError(f"controller config key 'dither.frequency_hz': must be below the Nyquist "
                                    f"frequency {nyquist} Hz, got {config['dither']['frequency_hz']}")
    if config["dob"]["cutoff_hz"] >= nyquist:
        raise ControllerConfigError(f"controller config key 'dob.cutoff_hz': must be below the Nyquist "
                                    f"frequency {nyquist} Hz, got {config['dob']['cutoff_hz']}")


# ----------------------------------------------------------------------------
# H-infinity design for one axis

@dataclass(frozen=True)
class HinfAxisDesign:
    """K in ERROR form: F = K(s) [x_e, Theta_e], x_e = x_d - x, Theta_e = Theta_d - Theta, as eq. (19).

    Attributes
    ----------
    axis : str
        "x" or "y".
    loop : LoopShapingDesign
        The positive-feedback design on the outputs, u = K_pos y.
    full : StateSpace
        -K_pos, continuous, error form.
    reduced : StateSpace
        Balanced truncation of `full`.
    discrete : StateSpace
        `reduced` by Tustin at the sample time.
    hankel_singular_values : numpy.ndarray
        Of the stable part of `full`.
    design_time_s : float
        Wall time of the design, in s.
    """

    axis: str
    loop: lsdp.LoopShapingDesign     # positive-feedback controller on the outputs, u = K_pos y
    full: lsdp.StateSpace            # -K_pos, continuous, error form
    reduced: lsdp.StateSpace         # balanced truncation of `full`
    discrete: lsdp.StateSpace        # `reduced` by Tustin at the sample time
    hankel_singular_values: np.ndarray
    design_time_s: float

    @property
    def gamma_min(self) -> float:
        """The smallest achievable gamma of eq. (15)."""
        return self.loop.gamma_min

    @property
    def gamma(self) -> float:
        """The gamma the controller was designed for."""
        return self.loop.gamma


def nominal_damping(params: RigParams, axis: str, config: Mapping[str, Any] | None = None) -> tuple[float, float]:
    """The nominal cart's viscous coefficient (N s/m) as (DOB's Pn, H-inf design plant).

    Parameters
    ----------
    config : mapping, optional
        A validated controller configuration (default: the defaults).

    Returns
    -------
    tuple of float
        Td in the DOB's Pn = Ka / (k0 s + Td), and Td on the cart of the plant the H-inf law is designed on.
    """
    damping = (config or controller_config())["nominal_cart"]["damping"]
    td = params.nominal_viscous(axis)
    return {"none": (0.0, 0.0), "table_iv": (td, td), "table_iv_dob_only": (td, 0.0)}[damping]


def axis_plant(params: RigParams, axis: str, viscous_n_s_per_m: float = 0.0) -> lsdp.StateSpace:
    """Eq. (13): force -> [position m, angle rad], with an optional viscous force -Td v on the cart.

    Parameters
    ----------
    viscous_n_s_per_m : float
        Td of the nominal cart (0: eq. (13) as printed).

    Returns
    -------
    StateSpace
        The continuous plant, 4 states [position, velocity, angle, rate], 1 input (N), 2 outputs.
    """
    m = linear_axis_model(params, axis)
    a = m.A - viscous_n_s_per_m * m.B @ np.array([[0.0, 1.0, 0.0, 0.0]])
    return lsdp.StateSpace(a, m.B, m.C, np.zeros((2, 1)))


def weights(params: RigParams, axis: str, hinf: Mapping[str, Any]) -> tuple[lsdp.StateSpace, lsdp.StateSpace]:
    """The loop-shaping weights W1 (dynamic, on the force) and W2 (static, on the outputs).

    Parameters
    ----------
    hinf : Mapping
        The configuration's "hinf" section.

    Returns
    -------
    tuple of StateSpace
        (W1, W2).
    """
    gain = hinf["w1_gain"]
    if hinf["w1_scaling"] == "servo_gain":
        gain *= params.cart[axis].servo_gain_n_per_v / params.cart["x"].servo_gain_n_per_v
    w1 = lsdp.from_transfer_function([gain, gain * hinf["w1_zero_rad_s"]], [1.0, hinf["w1_pole_rad_s"]])
    w2 = lsdp.static_gain(np.diag([hinf["w2_position"], hinf["w2_angle"]]))
    return w1, w2


def design_hinf(params: RigParams, axis: str, config: Mapping[str, Any] | None = None) -> HinfAxisDesign:
    """Run the loop-shaping design of Section 4.2 for one axis.

    Parameters
    ----------
    config : Mapping or None
        A configuration from `controller_config`; None for the defaults.

    Returns
    -------
    HinfAxisDesign
        The controllers, full, reduced and sampled.

    Raises
    ------
    ControllerConfigError
        If hinf.reduced_order exceeds the controller's order.
    """
    started = time.perf_counter()
    config = config or controller_config()
    hinf = config["hinf"]
    w1, w2 = weights(params, axis, hinf)
    plant = axis_plant(params, axis, nominal_damping(params, axis, config)[1])
    loop = lsdp.loop_shaping_design(plant, w1, w2, hinf["gamma_factor"])
    full = lsdp.negate(loop.controller)
    order = hinf["reduced_order"]
    if order > full.order:
        raise ControllerConfigError(f"controller config key 'hinf.reduced_order': the controller has only "
                                    f"{full.order} states, got {order}")
    reduced, hsv = lsdp.reduce_order(full, order)
    discrete = lsdp.discretize(reduced, params.sample_time_s, "bilinear")
    return HinfAxisDesign(axis, loop, full, reduced, discrete, hsv, time.perf_counter() - started)
