"""PNG figures in the style of the paper's Figures 10-14: per axis, position, control and angle against time.

matplotlib with the Agg backend (no display needed). Each figure has two columns, (a) X axis and
(b) Y axis, and three rows: cart position (mm, with the setpoint dashed), control (V, the
controller's command) and pendulum angle (deg). Disturbances are marked with vertical lines.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .metrics import AXIS_INDEX, Trace  # noqa: E402

ANGLE_LABEL = {"x": "theta", "y": "phi"}


def axis_figure(trace: Trace, path: Path, title: str, start: float | None = None, end: float | None = None,
                marks: Sequence[tuple[float, str]] = ()) -> Path:
    """The Figures 10-14 layout for `trace` between start and end (s); returns the PNG's path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lo = trace.t[0] if start is None else start
    hi = trace.t[-1] if end is None else end
    mask = (trace.t >= lo) & (trace.t <= hi)
    t = trace.t[mask]
    figure, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True, constrained_layout=True)
    event_marks = [(e.time_s, f"{e.kind.replace('_', ' ')} {e.axis}") for e in trace.events] + list(marks)
    for column, axis in enumerate(("x", "y")):
        i = AXIS_INDEX[axis]
        position, control, angle = axes[0][column], axes[1][column], axes[2][column]
        position.plot(t, 1e3 * trace.measured_state[mask, i], lw=0.9, label=f"{axis} (encoder)")
        position.plot(t, 1e3 * trace.setpoint[mask, i], "--", lw=0.8, color="0.4", label=f"{axis}_d")
        position.set_ylabel(f"Position of {axis.upper()}-axis (mm)")
        position.legend(loc="upper right", fontsize=7)
        control.plot(t, trace.volts[mask, i], lw=0.7, color="tab:green")
        control.set_ylabel(f"Control {axis.upper()} (V)")
        angle.plot(t, np.degrees(trace.measured_state[mask, 2 + i]), lw=0.9, color="tab:red")
        angle.set_ylabel(f"Angle {ANGLE_LABEL[axis]} (deg)")
        angle.set_xlabel("Time (s)")
        position.set_title(f"({'ab'[column]}) {axis.upper()}-axis")
        for row in (position, control, angle):
            row.grid(True, lw=0.3, alpha=0.6)
            for when, _text in event_marks:
                if lo <= when <= hi:
                    row.axvline(when, color="0.5", lw=0.6, ls=":")
    figure.suptitle(f"{title}  [{trace.backend}]", fontsize=10)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def table_vi_figure(rows: Sequence[tuple[str, Sequence[float], Sequence[float]]], path: Path) -> Path:
    """Bars of |theta_e|max, |phi_e|max (deg) and |x_e|max, |y_e|max (mm), measured next to the paper's.

    rows: (label, measured 4-tuple, paper 4-tuple) in (theta, phi, x, y) order."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure, axes = plt.subplots(1, 4, figsize=(14, 4.5), constrained_layout=True)
    labels = [r[0] for r in rows]
    y = np.arange(len(rows))
    for k, (ax, name) in enumerate(zip(axes, ("|theta_e|max (deg)", "|phi_e|max (deg)", "|x_e|max (mm)",
                                              "|y_e|max (mm)"))):
        measured = [r[1][k] if math.isfinite(r[1][k]) else 0.0 for r in rows]
        paper = [r[2][k] for r in rows]
        ax.barh(y - 0.2, measured, 0.4, label="simulated rig")
        ax.barh(y + 0.2, paper, 0.4, label="paper (Table VI)")
        ax.set_yticks(y)
        ax.set_yticklabels(labels if k == 0 else [""] * len(labels), fontsize=7)
        ax.invert_yaxis()
        ax.set_title(name, fontsize=9)
        ax.grid(True, axis="x", lw=0.3)
    axes[-1].legend(fontsize=7)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
