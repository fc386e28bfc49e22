"""The markdown report: every measured number beside the paper's, which backend measured it, the checks.

Everything in it comes from the ExperimentResults of the run that writes it.
"""

from __future__ import annotations

import os
import platform
import subprocess
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

from .paper_results import DEFAULT_PATH

PAPER_RESULTS_FILE = f"ipcs_experiments/{DEFAULT_PATH.parent.name}/{DEFAULT_PATH.name}"

# Where the simulated rig is not the paper's rig, whatever the controller does.
SIMULATION_LIMITS = (
    "The plant is the model of docs/model.md with the paper's Table III and eq. (7)/(8) values: rigid bodies, "
    "Tustin friction on the carts, Coulomb and viscous friction in the joint, a 16-bit DAC, ideal drivers (no "
    "current loop, no backlash, no cable forces, no input delay) and noiseless encoders. The real rig has all of "
    "these; their absence changes every friction-dominated number (Table VI, the tracking of 0.1 mm steps).",
    "The paper's numbers are read off its experiments on the real rig; no parameter here was tuned to reproduce "
    "them. The controller is ipcs_control's implementation of Sections 3-4, designed from the same parameters.",
    "In lockstep the rig advances one sample per answered command, so the timing of the PC does not show; the "
    "real-time run shows it on this machine, which other jobs share.",
    "Setpoints and disturbances on the full stack are sent ahead, each for its sample (the Setpoint message and "
    "the rig's ApplyDisturbance service carry the sample counter); the controller and the rig hold them until "
    "then, so they land on their planned sample. A lockstep run in which one came late fails; in real time the "
    "applied sample is measured and used.",
)


def _git_revision() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(_cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return lines


def _relative(path: Path, base: Path) -> str:
    try:
        return os.path.relpath(path, base)
    except ValueError:
        return str(path)


def render(results, title: str, base: Path, wall_time_s: float | None = None, preamble: Sequence[str] = ()) -> str:
    lines = [f"# {title}", ""]
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines.append(f"Written {stamp} on {platform.node() or 'this machine'} ({os.cpu_count()} CPUs, "
                 f"Python {platform.python_version()}), revision {_git_revision()}"
                 + (f"; wall time {wall_time_s:.1f} s." if wall_time_s is not None else "."))
    lines.append(f"The paper's numbers beside the measured ones are read from `{PAPER_RESULTS_FILE}`.")
    lines.append("")
    lines += list(preamble)
    if preamble:
        lines.append("")
    lines += ["## Summary", ""]
    summary = [[r.title, r.backend, "pass" if r.passed else "FAIL", f"{r.wall_time_s:.1f} s"] for r in results]
    lines += markdown_table(["experiment", "backend", "checks", "wall time"], summary)
    lines.append("")
    for r in results:
        lines += [f"## {r.title}", "", f"Backend: **{r.backend}**.", ""]
        if r.rows:
            lines += markdown_table(["quantity", "measured", "paper"], [[x.quantity, x.measured, x.paper]
                                                                       for x in r.rows])
            lines.append("")
        for header, rows in r.tables:
            lines += markdown_table(header, rows)
            lines.append("")
        if r.checks:
            lines.append("Checks:")
            lines.append("")
            for c in r.checks:
                mark = "pass" if c.passed else ("FAIL" if c.required else "no")
                kind = "" if c.required else " (reported, not part of the verdict)"
                lines.append(f"- **{mark}**{kind}: {c.description}" + (f" — {c.detail}" if c.detail else ""))
            lines.append("")
        for note in r.notes:
            lines += [note, ""]
        for figure in r.figures:
            lines += [f"![{Path(figure).stem}]({_relative(Path(figure), base)})", ""]
    lines += ["## Where the simulation differs from the paper's rig", ""]
    lines += [f"- {text}" for text in SIMULATION_LIMITS]
    lines.append("")
    return "\n".join(lines)


def write_report(results, path: Path, title: str, wall_time_s: float | None = None,
                 preamble: Sequence[str] = ()) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render(results, title, path.parent, wall_time_s, preamble))
    return path
