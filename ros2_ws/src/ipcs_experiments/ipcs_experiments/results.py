"""What an experiment hands back (ROS-free): rows beside the paper's, checks, notes, figures, the measured
values; and the formatting the rows share.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from . import metrics as m


class Stopwatch:
    """Progress lines on stderr: `[  12.3 s] message`."""

    def __init__(self, stream=None) -> None:
        self.start = time.monotonic()
        self.stream = stream or sys.stderr

    def __call__(self, message: str) -> None:
        print(f"[{time.monotonic() - self.start:7.1f} s] {message}", file=self.stream, flush=True)


def quiet(_message: str) -> None:
    """A progress callback that says nothing."""


@dataclass
class Check:
    description: str
    passed: bool
    detail: str = ""
    required: bool = True        # False: reported beside the others, not part of the verdict


@dataclass
class Row:
    quantity: str
    measured: str
    paper: str


@dataclass
class ExperimentResult:
    name: str
    title: str
    backend: str
    rows: list[Row] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    bag: Path | None = None
    wall_time_s: float = 0.0
    data: dict = field(default_factory=dict)          # the measured values, for tests and tables
    traces: dict[str, m.Trace] = field(default_factory=dict)
    tables: list[tuple[list[str], list[list[str]]]] = field(default_factory=list)   # extra (header, rows)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks if c.required)

    def check(self, description: str, passed: bool, detail: str = "", required: bool = True) -> bool:
        """Record a check and return its outcome."""
        self.checks.append(Check(description, bool(passed), detail, required))
        return bool(passed)


def fmt(value, digits: int = 2, unit: str = "") -> str:
    """A measured number for a row: "never" for None, "n/a" when not finite (the run did not get there)."""
    if value is None:
        return "never"
    if isinstance(value, float) and not math.isfinite(value):
        return "n/a"
    return f"{value:.{digits}f}{(' ' + unit) if unit else ''}"


def per_axis_s(values: dict) -> str:
    """`{"x": s, "y": s}` as "X s / Y s"."""
    return f"{fmt(values['x'], unit='s')} / {fmt(values['y'], unit='s')}"


def balance_detail(b: m.Balance) -> str:
    """A balance check's detail: the largest angle, how much of the window was recorded, a fault."""
    if b.coverage == 0.0:
        text = f"the run ended before {b.start_s:g} s"
    else:
        text = f"max {fmt(b.max_angle_deg)} deg"
        if b.coverage < 1.0:
            text += f", {100 * b.coverage:.1f} % of the window recorded"
    if b.fault_time_s is not None:
        text += f", fault (controller or driver) at {b.fault_time_s:.2f} s"
    return text


def check_balanced_at_end(result: ExperimentResult, trace: m.Trace, duration_s: float, enter_deg: float,
                          last_s: float = 2.0) -> m.Balance:
    """Measure the balance over the run's last `last_s` and record it as a check.

    Parameters
    ----------
    result : ExperimentResult
        Gets the check.
    trace : Trace
        The run.
    duration_s : float
        The run's length (s).
    enter_deg : float
        The H-inf region (deg): balanced means both angles below it.
    last_s : float
        The window at the end (s).

    Returns
    -------
    Balance
        The measured balance.
    """
    final = m.balance(trace, duration_s - last_s, enter_deg)
    result.check(f"balanced at the end (|angle| < {enter_deg:g} deg over the last {last_s:g} s, no fault)",
                 final.balanced, balance_detail(final))
    return final
