"""The rig's parameters: one YAML schema, one validated loading path.

Every consumer (controller design, simulator, model tools, nodes) gets a
`RigParams` from `load_rig_params()`; nothing else parses these files.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

AXES = ("x", "y")
ANGLES = ("theta", "phi")
# The pendulum angle that an axis's force mainly drives.
ANGLE_OF_AXIS = {"x": "theta", "y": "phi"}


class RigParamsError(ValueError):
    """A parameter file or mapping that does not describe a physical rig."""


@dataclass(frozen=True)
class TustinBranch:
    """Eq. (2) for one direction of motion; all magnitudes, in N and m/s."""

    coulomb_n: float
    stiction_n: float
    stribeck_velocity_m_s: float
    viscous_n_s_per_m: float


@dataclass(frozen=True)
class TustinFrictionParams:
    """Eq. (2) friction of one cart axis: branch `positive` for motion toward +axis, `negative` toward -axis.

    Both hold magnitudes, not signed values.
    """

    positive: TustinBranch
    negative: TustinBranch

    def toward(self, direction: int) -> TustinBranch:
        """The branch for motion toward +axis (`direction` > 0) or -axis (otherwise)."""
        return self.positive if direction > 0 else self.negative


@dataclass(frozen=True)
class CartAxisParams:
    """One cart axis of the X-Y table.

    Attributes
    ----------
    mass_kg : float
        Cart mass m0 of this axis, in kg.
    servo_gain_n_per_v : float
        Servo amplifier gain from DAC command to force, in N/V.
    friction : TustinFrictionParams
        The axis's eq. (2) friction.
    """

    mass_kg: float
    servo_gain_n_per_v: float
    friction: TustinFrictionParams


@dataclass(frozen=True)
class PendulumParams:
    """The bi-axial pendulum: head and rod, joint friction and mechanical stop.

    Attributes
    ----------
    head_mass_kg, rod_mass_kg : float
        Masses m2 (head) and m1 (rod), in kg.
    head_length_m, rod_half_length_m : float
        Joint to head centre, and joint to rod centre, in m.
    head_inertia_kg_m2, rod_inertia_kg_m2 : float
        Moments of inertia about each body's own centre, in kg m^2.
    joint_radius_m : float
        Radius at which the joint's Coulomb friction acts, in m.
    joint_coulomb_n : Mapping[str, float]
        Coulomb friction force of each joint ("theta", "phi"), in N.
    joint_viscous_kg_per_s : Mapping[str, float]
        Viscous coefficient of each joint ("theta", "phi"), in kg/s.
    stop_angle_deg : float
        Angle of the mechanical stop from upright, in degrees.
    """

    head_mass_kg: float
    rod_mass_kg: float
    head_length_m: float
    rod_half_length_m: float
    head_inertia_kg_m2: float
    rod_inertia_kg_m2: float
    joint_radius_m: float
    joint_coulomb_n: Mapping[str, float]
    joint_viscous_kg_per_s: Mapping[str, float]
    stop_angle_deg: float


@dataclass(frozen=True)
class HardwareParams:
    """The I/O card, encoders and table.

    Attributes
    ----------
    sample_rate_hz : float
        Control sample rate, in Hz.
    dac_bits : int
        DAC resolution, in bits.
    dac_range_v : float
        DAC full scale (symmetric, +/-), in V.
    cart_counts_per_rev : int
        Cart motor encoder counts per ball-screw revolution.
    ball_screw_pitch_m : float
        Cart travel per ball-screw revolution, in m.
    angle_counts_per_rev : int
        Pendulum encoder counts per revolution.
    table_travel_m : float
        Usable travel of each cart, in m.
    """

    sample_rate_hz: float
    dac_bits: int
    dac_range_v: float
    cart_counts_per_rev: int
    ball_screw_pitch_m: float
    angle_counts_per_rev: int
    table_travel_m: float


@dataclass(frozen=True)
class AxisImperfections:
    """Effects outside the paper's model on one cart axis, neutral by default (see docs/model.md).

    The defaults are the paper's ideal drive and table: a file sets only the effects measured on its rig.

    Attributes
    ----------
    dac_offset_v : float
        Constant offset added to the DAC output, in V.
    dac_deadzone_v : float
        Half-width of the servo amplifier's dead zone, in V.
    servo_gain_ratio : float
        True servo gain over the nominal one (1 = nominal).
    cable_spring_n_per_m : float
        Stiffness of the cable chain pulling the cart to centre, in N/m.
    cogging_amplitude_n : float
        Amplitude of the position-periodic cogging force, in N.
    cogging_period_m : float
        Period of the cogging force along the axis, in m.
    backlash_m : float
        Total backlash between motor and cart, in m.
    """

    dac_offset_v: float = 0.0
    dac_deadzone_v: float = 0.0
    servo_gain_ratio: float = 1.0
    cable_spring_n_per_m: float = 0.0
    cogging_amplitude_n: float = 0.0
    cogging_period_m: float = 0.005
    backlash_m: float = 0.0


@dataclass(frozen=True)
class Imperfections:
    """Rig-wide effects outside the paper's model, neutral by default.

    Attributes
    ----------
    input_delay_s : float
        Delay between a command and its force, in s.
    encoder_offset_rad : Mapping[str, float]
        Zero offset of each angle encoder ("theta", "phi"), in rad.
    x, y : AxisImperfections
        Per-axis effects.
    """

    input_delay_s: float = 0.0
    encoder_offset_rad: Mapping[str, float] = field(
        default_factory=lambda: {"theta": 0.0, "phi": 0.0})
    x: AxisImperfections = field(default_factory=AxisImperfections)
    y: AxisImperfections = field(default_factory=AxisImperfections)


@dataclass(frozen=True)
class RigParams:
    """Everything that describes one rig: the model of eqs. (1)-(7) and its hardware.

    Get one from `load_rig_params` or `rig_params_from_mapping`; both validate.

    Attributes
    ----------
    gravity_m_s2 : float
        Gravitational acceleration, in m/s^2.
    cart : Mapping[str, CartAxisParams]
        The cart axes, keyed "x" and "y".
    pendulum : PendulumParams
        The pendulum.
    hardware : HardwareParams
        Card, encoders and table.
    imperfections : Imperfections
        Effects outside the paper's model (neutral by default).
    """

    gravity_m_s2: float
    cart: Mapping[str, CartAxisParams]
    pendulum: PendulumParams
    hardware: HardwareParams
    imperfections: Imperfections = field(default_factory=Imperfections)

    # Lumped constants of eq. (1); derived, never stored in files.
    @property
    def pendulum_mass_kg(self) -> float:
        """Head plus rod mass m1 + m2, in kg."""
        return self.pendulum.head_mass_kg + self.pendulum.rod_mass_kg

    def k0(self, axis: str) -> float:
        """Total mass moved by `axis`'s motor, m0 + m1 + m2 (eq. (1)), in kg."""
        return self.cart[axis].mass_kg + self.pendulum_mass_kg

    @property
    def k1(self) -> float:
        """First moment of the pendulum about its joint, m2 l2 + m1 l1 (eq. (1)), in kg m."""
        p = self.pendulum
        return p.head_mass_kg * p.head_length_m + p.rod_mass_kg * p.rod_half_length_m

    @property
    def k2(self) -> float:
        """Moment of inertia of the pendulum about its joint (eq. (1)), in kg m^2."""
        p = self.pendulum
        return (p.head_inertia_kg_m2 + p.rod_inertia_kg_m2
                + p.head_mass_kg * p.head_length_m ** 2
                + p.rod_mass_kg * p.rod_half_length_m ** 2)

    @property
    def sample_time_s(self) -> float:
        """The control sample time, in s."""
        return 1.0 / self.hardware.sample_rate_hz

    def nominal_viscous(self, axis: str) -> float:
        """The DOB's nominal damping on `axis`: mean of the two directions' viscous terms, in N s/m."""
        f = self.cart[axis].friction
        return 0.5 * (f.positive.viscous_n_s_per_m + f.negative.viscous_n_s_per_m)

    def with_changes(self, **changes: Any) -> RigParams:
        """A copy with some top-level fields replaced (`dataclasses.replace`; not validated again).

        Parameters
        ----------
        **changes
            Field name -> new value, e.g. ``cart={...}``.

        Returns
        -------
        RigParams
            The changed copy.
        """
        return replace(self, **changes)


# ----------------------------------------------------------------------------
# Validation. Each leaf rule returns the converted value or raises with a reason.

def _positive(v: float) -> bool:
    return v > 0.0


def _non_negative(v: float) -> bool:
    return v >= 0.0


def _number(check, reason):
    def convert(key: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise RigParamsError(f"key '{key}': expected a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise RigParamsError(f"key '{key}': must be finite, got {value}")
        if not check(value):
            raise RigParamsError(f"key '{key}': {reason}, got {value}")
        return value
    return convert


def _integer(check, reason):
    def convert(key: str, value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise RigParamsError(f"key '{key}': expected an integer, got {type(value).__name__} {value!r}")
        if not check(value):
            raise RigParamsError(f"key '{key}': {reason}, got {value}")
        return value
    return convert


POSITIVE = _number(_positive, "must be > 0")
NON_NEGATIVE = _number(_non_negative, "must be >= 0")
ANY_REAL = _number(lambda v: True, "")
STOP_ANGLE = _number(lambda v: 0.0 < v < 90.0, "must be in (0, 90) deg")
DAC_BITS = _integer(lambda v: 2 <= v <= 32, "must be in [2, 32]")
COUNTS = _integer(lambda v: v > 0, "must be > 0")
GAIN_RATIO = _number(lambda v: 0.1 <= v <= 10.0, "must be in [0.1, 10]")


def _mapping(key: str, value: Any) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise RigParamsError(f"key '{key}': expected a mapping, got {type(value).__name__} {value!r}")
    return value


def _record(key: str, value: Any, schema: Mapping[str, Any], optional: bool = False) -> dict:
    """Apply `schema` to a mapping: name -> converter, or (nested schema, section optional).

    Keys of an optional section are optional too and take neutral defaults.
    """
    value = _mapping(key or "<top level>", value)
    prefix = f"{key}." if key else ""
    unknown = sorted(set(value) - set(schema))
    if unknown:
        raise RigParamsError(f"key '{prefix}{unknown[0]}': unknown key (expected one of {', '.join(schema)})")
    out = {}
    for name, rule in schema.items():
        child = prefix + name
        if name not in value:
            if optional or (isinstance(rule, tuple) and rule[1]):
                continue
            raise RigParamsError(f"key '{child}': missing")
        if isinstance(rule, tuple):  # (nested schema, optional?)
            out[name] = _record(child, value[name], rule[0], optional=rule[1])
        else:
            out[name] = rule(child, value[name])
    return out


_BRANCH = {"coulomb_n": NON_NEGATIVE, "stiction_n": NON_NEGATIVE,
           "stribeck_velocity_m_s": POSITIVE, "viscous_n_s_per_m": NON_NEGATIVE}
_AXIS = {"mass_kg": POSITIVE, "servo_gain_n_per_v": POSITIVE,
         "friction": ({"positive": (_BRANCH, False), "negative": (_BRANCH, False)}, False)}
_PER_ANGLE_NN = ({"theta": NON_NEGATIVE, "phi": NON_NEGATIVE}, False)
_PENDULUM = {"head_mass_kg": POSITIVE, "rod_mass_kg": NON_NEGATIVE, "head_length_m": POSITIVE,
             "rod_half_length_m": NON_NEGATIVE, "head_inertia_kg_m2": NON_NEGATIVE,
             "rod_inertia_kg_m2": NON_NEGATIVE, "joint_radius_m": NON_NEGATIVE,
             "joint_coulomb_n": _PER_ANGLE_NN, "joint_viscous_kg_per_s": _PER_ANGLE_NN,
             "stop_angle_deg": STOP_ANGLE}
_HARDWARE = {"sample_rate_hz": POSITIVE, "dac_bits": DAC_BITS, "dac_range_v": POSITIVE,
             "cart_counts_per_rev": COUNTS, "ball_screw_pitch_m": POSITIVE,
             "angle_counts_per_rev": COUNTS, "table_travel_m": POSITIVE}
_AXIS_IMPERFECTIONS = {"dac_offset_v": ANY_REAL, "dac_deadzone_v": NON_NEGATIVE,
                       "servo_gain_ratio": GAIN_RATIO, "cable_spring_n_per_m": NON_NEGATIVE,
                       "cogging_amplitude_n": NON_NEGATIVE, "cogging_period_m": POSITIVE,
                       "backlash_m": NON_NEGATIVE}
_IMPERFECTIONS = {"input_delay_s": NON_NEGATIVE,
                  "encoder_offset_rad": ({"theta": ANY_REAL, "phi": ANY_REAL}, True),
                  "x": (_AXIS_IMPERFECTIONS, True), "y": (_AXIS_IMPERFECTIONS, True)}
_SCHEMA = {"gravity_m_s2": POSITIVE,
           "cart": ({"x": (_AXIS, False), "y": (_AXIS, False)}, False),
           "pendulum": (_PENDULUM, False), "hardware": (_HARDWARE, False),
           "imperfections": (_IMPERFECTIONS, True)}


def _check_relations(raw: dict) -> None:
    for axis in AXES:
        for direction in ("positive", "negative"):
            b = raw["cart"][axis]["friction"][direction]
            if b["stiction_n"] < b["coulomb_n"]:
                raise RigParamsError(
                    f"key 'cart.{axis}.friction.{direction}.stiction_n': must be >= coulomb_n "
                    f"({b['coulomb_n']}), got {b['stiction_n']}")
    delay = raw.get("imperfections", {}).get("input_delay_s", 0.0)
    if delay > 0.1:
        raise RigParamsError(f"key 'imperfections.input_delay_s': must be <= 0.1 s, got {delay}")


def rig_params_from_mapping(data: Any) -> RigParams:
    """Validate a parsed mapping (for example from YAML) into RigParams.

    Parameters
    ----------
    data : Any
        The mapping, in the schema of ``config/paper.yaml``.

    Returns
    -------
    RigParams
        The validated parameters.

    Raises
    ------
    RigParamsError
        On a missing, unknown or out-of-range key; the message names the key.
    """
    if "imperfections" in (data or {}) and data["imperfections"] is None:
        data = {k: v for k, v in data.items() if k != "imperfections"}
    raw = _record("", data, _SCHEMA)
    _check_relations(raw)

    def branch(d):
        return TustinBranch(**d)

    cart = {a: CartAxisParams(mass_kg=raw["cart"][a]["mass_kg"],
                              servo_gain_n_per_v=raw["cart"][a]["servo_gain_n_per_v"],
                              friction=TustinFrictionParams(branch(raw["cart"][a]["friction"]["positive"]),
                                                            branch(raw["cart"][a]["friction"]["negative"])))
            for a in AXES}
    imp = raw.get("imperfections", {})
    offsets = {"theta": 0.0, "phi": 0.0, **imp.get("encoder_offset_rad", {})}
    imperfections = Imperfections(input_delay_s=imp.get("input_delay_s", 0.0), encoder_offset_rad=offsets,
                                  x=AxisImperfections(**imp.get("x", {})), y=AxisImperfections(**imp.get("y", {})))
    return RigParams(gravity_m_s2=raw["gravity_m_s2"], cart=cart, pendulum=PendulumParams(**raw["pendulum"]),
                     hardware=HardwareParams(**raw["hardware"]), imperfections=imperfections)


def default_params_path() -> Path:
    """The paper's parameter file shipped with the package.

    Returns
    -------
    Path
        Path of ``ipcs_model/config/paper.yaml``.
    """
    return Path(str(resources.files("ipcs_model") / "config" / "paper.yaml"))


def load_rig_params(path: str | Path | None = None) -> RigParams:
    """Load and validate a rig parameter file; None gives the paper's values.

    Parameters
    ----------
    path : str or Path or None
        The YAML file; None loads `default_params_path()`.

    Returns
    -------
    RigParams
        What `rig_params_from_mapping` makes of the file's mapping.

    Raises
    ------
    RigParamsError
        One line naming the file and the problem (unreadable, not YAML, or the offending key).
    """
    path = Path(path) if path is not None else default_params_path()
    try:
        text = path.read_text()
    except OSError as exc:
        raise RigParamsError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise RigParamsError(f"{path}: not valid YAML{where}") from None
    try:
        return rig_params_from_mapping(data)
    except RigParamsError as exc:
        raise RigParamsError(f"{path}: {exc}") from None


def rig_params_to_mapping(params: RigParams) -> dict:
    """`params` as plain nested dicts and numbers in the file schema: rig_params_from_mapping's inverse."""
    def plain(obj):
        if hasattr(obj, "__dataclass_fields__"):
            return {f.name: plain(getattr(obj, f.name)) for f in fields(obj)}
        if isinstance(obj, Mapping):
            return {k: plain(v) for k, v in obj.items()}
        return obj
    return plain(params)


def dump_rig_params(params: RigParams, path: str | Path) -> None:
    """Write parameters as YAML that `load_rig_params` reads back.

    Parameters
    ----------
    params : RigParams
        The parameters.
    path : str or Path
        The file to (over)write.
    """
    Path(path).write_text(yaml.safe_dump(rig_params_to_mapping(params), sort_keys=False))
