"""The paper's published numbers (data/paper_results.yaml), loaded and checked once (ROS-free).

The experiments print them beside the measured values, the experiment definitions take the paper's
settings (the impact times, the 75 mm shift, the 10 deg incline, ...) from them, and the tests compare
with them. A missing, unknown or non-numeric key is a one-line `PaperResultsError` naming the key.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import yaml

DEFAULT_PATH = Path(__file__).resolve().parent / "data" / "paper_results.yaml"


class PaperResultsError(ValueError):
    """The paper's data file is unreadable or a key in it is missing or malformed."""


@dataclass(frozen=True)
class TableViRow:
    """One row of Table VI: the largest steady-state errors of one compensation strategy."""

    label: str
    theta_deg: float
    phi_deg: float
    x_mm: float
    y_mm: float

    @property
    def errors(self) -> tuple[float, float, float, float]:
        """(|theta_e|max deg, |phi_e|max deg, |x_e|max mm, |y_e|max mm)."""
        return (self.theta_deg, self.phi_deg, self.x_mm, self.y_mm)


@dataclass(frozen=True)
class PaperResults:
    """What the paper reports, in the units it uses (deg, mm, s, g, cm)."""

    table_vi: Mapping[str, TableViRow]
    compensation_improvement_min: float
    moa_deg: Mapping[str, tuple[float, float]]        # strategy -> (X, Y)
    battery_impact_times_s: tuple[float, float]
    shift_mm: float
    shift_undershoot_times_s: tuple[float, float]
    inclination_deg: float
    tracking_step_mm: float
    slot_width_mm: float
    light_head: tuple[float, float]                   # (mass g, height cm)
    typical_head: tuple[float, float]


def _mapping(value, key: str) -> Mapping:
    if not isinstance(value, Mapping):
        raise PaperResultsError(f"key '{key}': expected a mapping, got {type(value).__name__} {value!r}")
    return value


def _take(parent: Mapping, name: str, prefix: str = ""):
    if name not in parent:
        raise PaperResultsError(f"key '{prefix}{name}': missing")
    return parent[name]


def _number(parent: Mapping, name: str, prefix: str = "") -> float:
    value = _take(parent, name, prefix)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise PaperResultsError(f"key '{prefix}{name}': expected a finite number, got {value!r}")
    if value < 0:
        raise PaperResultsError(f"key '{prefix}{name}': must be >= 0, got {value}")
    return float(value)


def _pair(parent: Mapping, name: str, prefix: str = "") -> tuple[float, float]:
    value = _take(parent, name, prefix)
    if not isinstance(value, list) or len(value) != 2:
        raise PaperResultsError(f"key '{prefix}{name}': expected a list of two numbers, got {value!r}")
    items = dict(enumerate(value))
    return (_number(items, 0, f"{prefix}{name}."), _number(items, 1, f"{prefix}{name}."))


def _only(parent: Mapping, names: tuple[str, ...], prefix: str) -> None:
    unknown = [k for k in parent if k not in names]
    if unknown:
        raise PaperResultsError(f"key '{prefix}{unknown[0]}': unknown key (expected one of {', '.join(names)})")


def _parse(data: Mapping) -> PaperResults:
    top = ("table_vi", "compensation_improvement_min", "moa_deg", "battery_impact_times_s", "shift", "inclined",
           "head")
    _only(data, top, "")
    table = {}
    for strategy, row in _mapping(_take(data, "table_vi"), "table_vi").items():
        prefix = f"table_vi.{strategy}."
        row = _mapping(row, prefix[:-1])
        _only(row, ("label", "theta_deg", "phi_deg", "x_mm", "y_mm"), prefix)
        label = _take(row, "label", prefix)
        if not isinstance(label, str) or not label:
            raise PaperResultsError(f"key '{prefix}label': expected a text, got {label!r}")
        table[strategy] = TableViRow(label, *(_number(row, k, prefix) for k in ("theta_deg", "phi_deg", "x_mm",
                                                                                 "y_mm")))
    moa = {}
    for strategy, axes in _mapping(_take(data, "moa_deg"), "moa_deg").items():
        prefix = f"moa_deg.{strategy}."
        axes = _mapping(axes, prefix[:-1])
        _only(axes, ("x", "y"), prefix)
        moa[strategy] = (_number(axes, "x", prefix), _number(axes, "y", prefix))
    shift = _mapping(_take(data, "shift"), "shift")
    _only(shift, ("distance_mm", "undershoot_times_s"), "shift.")
    inclined = _mapping(_take(data, "inclined"), "inclined")
    _only(inclined, ("inclination_deg", "step_mm", "slot_width_mm"), "inclined.")
    head = _mapping(_take(data, "head"), "head")
    _only(head, ("light", "typical"), "head.")
    heads = {}
    for name in ("light", "typical"):
        prefix = f"head.{name}."
        values = _mapping(_take(head, name, "head."), prefix[:-1])
        _only(values, ("mass_g", "height_cm"), prefix)
        heads[name] = (_number(values, "mass_g", prefix), _number(values, "height_cm", prefix))
    return PaperResults(
        table_vi=MappingProxyType(table),
        compensation_improvement_min=_number(data, "compensation_improvement_min"),
        moa_deg=MappingProxyType(moa),
        battery_impact_times_s=_pair(data, "battery_impact_times_s"),
        shift_mm=_number(shift, "distance_mm", "shift."),
        shift_undershoot_times_s=_pair(shift, "undershoot_times_s", "shift."),
        inclination_deg=_number(inclined, "inclination_deg", "inclined."),
        tracking_step_mm=_number(inclined, "step_mm", "inclined."),
        slot_width_mm=_number(inclined, "slot_width_mm", "inclined."),
        light_head=heads["light"],
        typical_head=heads["typical"],
    )


def read_paper_results(path: str | Path) -> PaperResults:
    """Read and check a paper-results file.

    Parameters
    ----------
    path : str or Path
        A YAML file laid out as data/paper_results.yaml.

    Returns
    -------
    PaperResults
        The paper's numbers.

    Raises
    ------
    PaperResultsError
        One line naming the file and the key that is missing, unknown or malformed.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise PaperResultsError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except yaml.YAMLError:
        raise PaperResultsError(f"{path}: not valid YAML") from None
    try:
        return _parse(_mapping(data, "(top level)"))
    except PaperResultsError as exc:
        raise PaperResultsError(f"{path}: {exc}") from None


@functools.cache
def load_paper_results() -> PaperResults:
    """The paper's numbers from the installed data/paper_results.yaml (read once).

    Returns
    -------
    PaperResults
        The paper's numbers.
    """
    return read_paper_results(DEFAULT_PATH)
