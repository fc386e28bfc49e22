"""The identified rig parameter file, and the report (tables, residuals, Figures 5 and 6)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from ipcs_model.params import (
    ANGLES,
    AXES,
    RigParams,
    RigParamsError,
    default_params_path,
    load_rig_params,
    rig_params_from_mapping,
)

from .fit import DIRECTION_NAMES, Identification

BRANCH_KEYS = ("coulomb_n", "stiction_n", "stribeck_velocity_m_s", "viscous_n_s_per_m")
DIRECTION_KEYS = {1: "positive", -1: "negative"}
PARAMS_FILE = "identified_params.yaml"


def _raw(path: str | Path) -> dict:
    load_rig_params(path)           # validates; raises RigParamsError with a one-line message
    return yaml.safe_load(Path(path).read_text())


def identified_mapping(result: Identification, base_path: str | Path) -> dict:
    """The base file's mapping with only the identified keys replaced.

    Parameters
    ----------
    result : Identification
    base_path : path of the base rig parameter file

    Returns
    -------
    dict
        Validated by `rig_params_from_mapping`.
    """
    raw = _raw(base_path)
    for (axis, sign), fit in result.branches.items():
        branch = raw["cart"][axis]["friction"][DIRECTION_KEYS[sign]]
        branch["coulomb_n"] = round(fit.coulomb_n.value, 6)
        branch["stiction_n"] = round(max(fit.stiction_n.value, fit.coulomb_n.value), 6)
        branch["stribeck_velocity_m_s"] = float(f"{fit.stribeck_velocity_m_s.value:.5g}")
        branch["viscous_n_s_per_m"] = round(fit.viscous_n_s_per_m.value, 5)
    for angle, fit in result.joints.items():
        raw["pendulum"]["joint_coulomb_n"][angle] = round(fit.coulomb_n.value, 6)
        raw["pendulum"]["joint_viscous_kg_per_s"][angle] = round(fit.viscous_kg_per_s.value, 4)
    rig_params_from_mapping(raw)
    return raw


def write_params(result: Identification, base_path: str | Path, path: str | Path) -> RigParams:
    """Write the identified parameter file and read it back through load_rig_params."""
    mapping = identified_mapping(result, base_path)
    header = (f"# Rig parameters identified by ipcs_identification.rig_friction (Section 3 of the paper)\n"
              f"# from: {', '.join(result.sources) or 'recordings'}; base file: {base_path}\n"
              "# Only cart.*.friction and pendulum.joint_* were identified; the rest is the base file's.\n")
    Path(path).write_text(header + yaml.safe_dump(mapping, sort_keys=False))
    try:
        return load_rig_params(path)
    except RigParamsError as exc:          # would be a bug here: the mapping was validated
        raise RuntimeError(f"identified file does not reload: {exc}") from None


def summary(result: Identification, paper: RigParams) -> dict:
    """Everything fitted, with intervals, residuals and the paper's eq. (7)/(8) values."""
    branches = {}
    for (axis, sign), fit in result.branches.items():
        paper_branch = getattr(paper.cart[axis].friction, DIRECTION_KEYS[sign])
        branches[fit.name] = {
            **{key: {"value": getattr(fit, key).value, "low": getattr(fit, key).low, "high": getattr(fit, key).high,
                     "paper": getattr(paper_branch, key)} for key in BRANCH_KEYS},
            "steady_points": len(fit.points_v), "line_above_m_s": fit.line_limit_m_s,
            "line_residual_rms_n": fit.line_residual_rms_n, "stribeck_log_residual_rms": fit.stribeck_residual_rms,
            "breakaways_n": [float(f) for f in fit.breakaways_n]}
    joints = {}
    for angle, fit in result.joints.items():
        joints[angle] = {
            "joint_coulomb_n": {"value": fit.coulomb_n.value, "low": fit.coulomb_n.low, "high": fit.coulomb_n.high,
                                "paper": paper.pendulum.joint_coulomb_n[angle]},
            "joint_viscous_kg_per_s": {"value": fit.viscous_kg_per_s.value, "low": fit.viscous_kg_per_s.low,
                                       "high": fit.viscous_kg_per_s.high,
                                       "paper": paper.pendulum.joint_viscous_kg_per_s[angle]},
            "half_cycles": fit.half_cycles, "energy_residual_rms_j": fit.residual_rms_j,
            "amplitude_first_last_deg": [float(fit.amplitudes_deg[0]), float(fit.amplitudes_deg[-1])],
            "stop_band_counts": fit.stop_band_counts}
    return {"sources": result.sources, "branches": branches, "joints": joints}


def _markdown(data: dict, params_file: str) -> str:
    lines = ["# Friction identification (Section 3)", "",
             f"Recordings: {', '.join(data['sources'])}. Parameter file: `{params_file}`.", "",
             "## Carts: Tustin's model, eq. (2); the paper's values are eq. (7)", "",
             "| branch | Tc (N) | Ts (N) | v_s (mm/s) | Td (N s/m) | points | line above (mm/s) | line rms (N) |",
             "|---|---|---|---|---|---|---|---|"]

    def cell(entry, scale=1.0, digits=4):
        return (f"{entry['value'] * scale:.{digits}g} [{entry['low'] * scale:.{digits}g}, "
                f"{entry['high'] * scale:.{digits}g}] (paper {entry['paper'] * scale:.{digits}g})")

    for name, b in data["branches"].items():
        lines.append(f"| {name} | {cell(b['coulomb_n'])} | {cell(b['stiction_n'])} | "
                     f"{cell(b['stribeck_velocity_m_s'], 1e3, 3)} | {cell(b['viscous_n_s_per_m'])} | "
                     f"{b['steady_points']} | {b['line_above_m_s'] * 1e3:.3g} | {b['line_residual_rms_n']:.2g} |")
    lines += ["", "Intervals are 95 % (least squares; Ts: the breakaway's resolution or the spread of repeats).", "",
              "## Joints: eq. (8); the paper's values: jc = 0.168 N, jd = 45 / 30 kg/s", "",
              "| angle | jc (N) | jd (kg/s) | half cycles | amplitude (deg) | energy rms (J) | stop band (counts) |",
              "|---|---|---|---|---|---|---|"]
    for angle, j in data["joints"].items():
        first, last = j["amplitude_first_last_deg"]
        lines.append(f"| {angle} | {cell(j['joint_coulomb_n'])} | {cell(j['joint_viscous_kg_per_s'])} | "
                     f"{j['half_cycles']} | {first:.2f} -> {last:.2f} | {j['energy_residual_rms_j']:.2g} | "
                     f"{j['stop_band_counts']:.2f} |")
    lines += ["", "Figures: `friction_velocity_map.png` (Figure 5), `joint_decay.png` (Figure 6).", ""]
    return "\n".join(lines)


def _figures(result: Identification, out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ipcs_model.friction import tustin_friction
    from ipcs_model.params import TustinBranch

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, axis in zip(axes, AXES):
        for sign in (1, -1):
            fit = result.branches.get((axis, sign))
            if fit is None:
                continue
            ax.plot(sign * fit.points_v * 1e3, sign * fit.points_f, "o", ms=4,
                    label=f"{fit.name} steady states")
            branch = TustinBranch(fit.coulomb_n.value, fit.stiction_n.value, fit.stribeck_velocity_m_s.value,
                                  fit.viscous_n_s_per_m.value)
            v = np.linspace(0.0, float(fit.points_v.max()), 300)
            ax.plot(sign * v * 1e3, sign * np.asarray(tustin_friction(branch, v)), "-", label=f"{fit.name} fit")
        ax.set_xlabel("steady velocity (mm/s)")
        ax.set_ylabel("friction (N)")
        ax.set_title(f"{axis.upper()} axis (Figure 5)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "friction_velocity_map.png", dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, angle in zip(axes, ANGLES):
        fit = result.joints.get(angle)
        if fit is not None:
            ax.plot(fit.amplitudes_deg, "o-", ms=3)
        ax.set_xlabel("half cycle")
        ax.set_ylabel("amplitude (deg)")
        ax.set_title(f"{angle}: free oscillation, carts still (Figure 6)")
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "joint_decay.png", dpi=110)
    plt.close(fig)


def write_report(result: Identification, base_path: str | Path | None, out_dir: str | Path,
                 figures: bool = True) -> dict:
    """identified_params.yaml, report.json, report.md and the figures in `out_dir`; returns the summary."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = Path(base_path) if base_path is not None else default_params_path()
    write_params(result, base, out / PARAMS_FILE)
    data = summary(result, load_rig_params(default_params_path()))
    data["params_file"] = PARAMS_FILE
    data["base_file"] = str(base)
    (out / "report.json").write_text(json.dumps(data, indent=2))
    (out / "report.md").write_text(_markdown(data, PARAMS_FILE))
    if figures:
        _figures(result, out)
    return data


__all__ = ["DIRECTION_NAMES", "identified_mapping", "write_params", "write_report", "summary"]
