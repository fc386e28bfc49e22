"""Declare a node's parameters from a spec, validate them in one place, and apply live changes.

A parameter file with an unknown key, a wrong type or a non-physical value is
reported as one `ParameterError` naming the key; `run_node` turns it into a
one-line message and exit code 2.

Every parameter is declared with a `ParameterDescriptor`: its description, its
integer or floating-point range where the check is a range (`in_range`), the
check as `additional_constraints`, and `read_only=True` unless the spec is
`live`. A live parameter changes at run time through `watch_live_parameters`:
the value is checked against the spec and then handed to the node, which applies
it or refuses it with a reason (e.g. safety limits while armed).

The spec is the one place of the defaults: config/*.yaml and the docs' tables
repeat them, and a test checks that they agree.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node

STANDARD_PARAMETERS = ("use_sim_time", "start_type_description_service")
STANDARD_PREFIXES = ("qos_overrides.",)


class ParameterError(ValueError):
    """A node parameter that cannot be used."""


@dataclass(frozen=True)
class Range:
    """A numeric interval check that also becomes the descriptor's range.

    `integer` ranges accept only ints (not bools). An open end (`low_open`,
    `high_open`) is checked here; the descriptor's range is the closed interval.
    """

    low: float
    high: float
    low_open: bool = False
    high_open: bool = False
    integer: bool = False
    unit: str = ""

    def __call__(self, value) -> bool:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if self.integer and not isinstance(value, int):
            return False
        if not math.isfinite(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    @property
    def requirement(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if math.isinf(self.high):
            return f"must be {'an integer ' if self.integer else ''}{'>' if self.low_open else '>='} {self.low:g}{unit}"
        if self.integer and not self.low_open and not self.high_open:
            return f"must be an integer in [{self.low:g}, {self.high:g}]"
        left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
        return f"must be {'an integer ' if self.integer else ''}in {left}{self.low:g}, {self.high:g}{right}{unit}"


def in_range(low: float, high: float, *, low_open: bool = False, high_open: bool = False, unit: str = "") -> Range:
    """A floating-point range check.

    Parameters
    ----------
    low, high : float
        The interval's ends.
    low_open, high_open : bool
        Exclude that end.
    unit : str
        Unit named in the error text, e.g. "s".

    Returns
    -------
    Range
    """
    return Range(float(low), float(high), low_open, high_open, False, unit)


def integer_in(low: int, high: int) -> Range:
    """An integer range check, both ends included.

    Parameters
    ----------
    low, high : int
        The smallest and largest accepted integer.

    Returns
    -------
    Range
    """
    return Range(low, high, integer=True)


def at_least(low: float, *, strictly: bool = False, unit: str = "") -> Range:
    """A floating-point lower bound (the descriptor's range goes up to infinity).

    Parameters
    ----------
    low : float
    strictly : bool
        Exclude `low` itself.
    unit : str

    Returns
    -------
    Range
    """
    return Range(float(low), math.inf, strictly, False, False, unit)


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str = ""
    check: Callable[[Any], bool] | None = None
    requirement: str = ""   # human text of `check`, e.g. "must be > 0"; a Range brings its own
    live: bool = False      # may change at run time (watch_live_parameters); else read once, read-only

    @property
    def requirement_text(self) -> str:
        if self.requirement:
            return self.requirement
        return getattr(self.check, "requirement", "")


def positive(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


def non_negative(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value >= 0


def one_of(*choices):
    return lambda value: value in choices


def descriptor_of(spec: ParamSpec) -> ParameterDescriptor:
    """The rcl_interfaces ParameterDescriptor of `spec`: description, range, constraints, read-only flag."""
    when = "live: may be set at run time" if spec.live else "read once at start (read-only)"
    descriptor = ParameterDescriptor(name=spec.name, description=f"{spec.description} [{when}]",
                                     additional_constraints=spec.requirement_text, read_only=not spec.live)
    check = spec.check
    if isinstance(check, Range):
        if isinstance(spec.default, int) and not isinstance(spec.default, bool):
            descriptor.integer_range = [IntegerRange(from_value=int(check.low), to_value=int(check.high), step=1)]
        elif isinstance(spec.default, float):
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(check.low),
                                                                  to_value=float(check.high), step=0.0)]
    return descriptor


def is_standard_parameter(name: str) -> bool:
    """True for the parameters every ROS 2 node accepts (use_sim_time, qos_overrides.*, ...)."""
    return name in STANDARD_PARAMETERS or name.startswith(STANDARD_PREFIXES)


def check_value(spec: ParamSpec, value: Any) -> tuple[Any, str | None]:
    """Validate one value against its spec.

    Parameters
    ----------
    spec : ParamSpec
    value : Any
        The value given (an int for a float spec is accepted and converted).

    Returns
    -------
    (value, problem) : tuple
        The value as the node uses it, and None or the reason it is refused.
    """
    if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(value, float) and not math.isfinite(value):
        return value, f"must be finite, got {value}"
    if spec.check is not None and not spec.check(value):
        return value, f"{spec.requirement_text or 'invalid value'}, got {value!r}"
    return value, None


def declare_parameters(node: Node, specs: list[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on the node (with its descriptor) and return the checked values.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : list of ParamSpec

    Returns
    -------
    dict
        Parameter name -> value.

    Raises
    ------
    ParameterError
        For an unknown key, a wrong type or a value the spec refuses.
    """
    known = {spec.name for spec in specs}
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    unknown = sorted(name for name in set(overrides) - known if not is_standard_parameter(name))
    if unknown:
        listed = ", ".join(sorted(known | set(STANDARD_PARAMETERS)))
        raise ParameterError(f"parameter '{unknown[0]}': unknown (known: {listed}, qos_overrides.*)")
    values = {}
    for spec in specs:
        given = overrides.get(spec.name)
        if given is not None and given.value is not None:   # our message before rclpy's range check
            _, problem = check_value(spec, given.value)
            if problem is not None and type(given.value) is type(spec.default):
                raise ParameterError(f"parameter '{spec.name}': {problem}")
        try:
            value = node.declare_parameter(spec.name, spec.default, descriptor_of(spec)).value
        except InvalidParameterTypeException as exc:
            got = exc.args[1] if len(exc.args) > 1 else "another type"
            expected = type(spec.default).__name__
            raise ParameterError(f"parameter '{spec.name}': expected {expected}, got {got}") from None
        except ParameterException as exc:
            raise ParameterError(f"parameter '{spec.name}': {exc}") from None
        value, problem = check_value(spec, value)
        if problem is not None:
            raise ParameterError(f"parameter '{spec.name}': {problem}")
        values[spec.name] = value
    return values


def watch_live_parameters(node: Node, specs: list[ParamSpec],
                          apply: Callable[[Mapping[str, Any]], str | None]) -> Callable:
    """Let the live specs change at run time: check each value, then let the node apply them.

    Parameters that are not live are declared read-only, so rclpy refuses them before
    this callback runs. `use_sim_time` is refused: the nodes choose their clock at start.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : list of ParamSpec
    apply : callable
        Called with {name: checked value} for one set_parameters request; returns None
        when applied or the reason it cannot be (nothing is applied then).

    Returns
    -------
    callable
        The registered on-set callback (for remove_on_set_parameters_callback).
    """
    by_name = {spec.name: spec for spec in specs}

    def on_set(parameters) -> SetParametersResult:
        changes = {}
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is None:
                if parameter.name == "use_sim_time":
                    return SetParametersResult(successful=False, reason="use_sim_time is read once at start: "
                                               "restart the node with -p use_sim_time:=true")
                continue
            if not spec.live:
                return SetParametersResult(successful=False, reason=f"{spec.name} is read once at start: "
                                           f"restart the node with -p {spec.name}:=VALUE")
            value, problem = check_value(spec, parameter.value)
            if problem is not None:
                return SetParametersResult(successful=False, reason=f"{spec.name}: {problem}")
            changes[spec.name] = value
        if changes:
            reason = apply(changes)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return on_set


def render_default(value: Any) -> str:
    """A default `value` as the docs' tables and the YAML files write it (`""`, `true`, `0.05`, `[0.15, 0.15]`)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '""' if value == "" else value
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(render_default(v) for v in value) + "]"
    return repr(value)


def spec_table(specs: list[ParamSpec]) -> str:
    """The Markdown table of a node's parameters (docs/driver.md, docs/controller_node.md).

    Parameters
    ----------
    specs : list of ParamSpec

    Returns
    -------
    str
        One row per parameter: key, default, check, live, meaning.
    """
    rows = ["| key | default | check | live | meaning |", "|---|---|---|---|---|"]
    for spec in specs:
        meaning = spec.description.replace("|", "\\|")
        check = spec.requirement_text.replace("|", "\\|")
        rows.append(f"| `{spec.name}` | `{render_default(spec.default)}` | {check} | "
                    f"{'yes' if spec.live else ''} | {meaning} |")
    return "\n".join(rows)
