"""Declare a node's parameters from a spec and validate them in one place.

A parameter file with an unknown key, a wrong type or a non-physical value is
reported as one `ParameterError` naming the key; `run_node` turns it into a
one-line message and exit code 2.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node


class ParameterError(ValueError):
    """A node parameter that cannot be used."""


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str = ""
    check: Callable[[Any], bool] | None = None
    requirement: str = ""   # human text of `check`, e.g. "must be > 0"


def positive(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


def non_negative(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value >= 0


def one_of(*choices):
    return lambda value: value in choices


def declare_parameters(node: Node, specs: list[ParamSpec]) -> dict[str, Any]:
    known = {spec.name for spec in specs} | {"use_sim_time"}
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ParameterError(f"parameter '{unknown[0]}': unknown (known: {', '.join(sorted(known))})")
    values = {}
    for spec in specs:
        try:
            value = node.declare_parameter(spec.name, spec.default).value
        except InvalidParameterTypeException as exc:
            got = exc.args[1] if len(exc.args) > 1 else "another type"
            expected = type(spec.default).__name__
            raise ParameterError(f"parameter '{spec.name}': expected {expected}, got {got}") from None
        except ParameterException as exc:
            raise ParameterError(f"parameter '{spec.name}': {exc}") from None
        if isinstance(spec.default, float) and isinstance(value, int):
            value = float(value)
        if isinstance(value, float) and not math.isfinite(value):
            raise ParameterError(f"parameter '{spec.name}': must be finite, got {value}")
        if spec.check is not None and not spec.check(value):
            raise ParameterError(f"parameter '{spec.name}': {spec.requirement or 'invalid value'}, got {value!r}")
        values[spec.name] = value
    return values
