"""Writing a model check's outcome: report.json, report.md, the plots and the extended model."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ipcs_model.params import AXES, dump_rig_params, load_rig_params

from .analysis import CheckResult, own_rms, significant
from .causes import MAIN_PARAMETER, Candidate
from .evidence import evidence
from .friction_map import FrictionMapResult, result_to_json

EXTENDED_PARAMS = "extended_params.yaml"
UNITS = {"x": "N", "y": "N", "theta": "N m", "phi": "N m"}
PLOTS = {"residuals": "residuals_before_after.png", "friction": "friction_velocity_map.png",
         "evidence": "cause_evidence.png"}


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (np.floating, float)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


def metric_name(ee, channels) -> str:
    """The report's name of the gain metric on some channels.

    Parameters
    ----------
    ee : EquationError
        The analysis (unused but for symmetry with the other metrics).
    channels : Iterable of str
        Channel names.

    Returns
    -------
    str
        A sentence naming the channels and their units.
    """
    names = " and ".join(f"{c} ({UNITS[c]})" for c in channels)
    return (f"held-out RMS equation error on {names}, as equivalent force, samples weighted by their "
            "measurement uncertainty")


def gain_of(result: CheckResult, c: Candidate | None) -> dict:
    """Held-out RMS before and after a candidate, on its own channels.

    Parameters
    ----------
    result : CheckResult
        The check's outcome.
    c : Candidate or None
        The candidate; None for the nominal model (no gain).

    Returns
    -------
    dict
        metric, before and after (N or N m), reduction (fraction).
    """
    ee, split, w = result.ee, result.split, result.weights
    channels = c.channels if c is not None else ee.channels
    before = own_rms(ee, ee.baseline, w, split.held, channels)
    after = own_rms(ee, c.residual, w, split.held, channels) if c is not None else before
    return {"metric": metric_name(ee, channels), "before": before, "after": after,
            "reduction": 1.0 - after / before if before > 0 else 0.0}


def named_causes(result: CheckResult) -> list[dict]:
    """Every named cause, ranked by its held-out gain.

    Parameters
    ----------
    result : CheckResult
        The check; a further cause hangs on `result.further`.

    Returns
    -------
    list of dict
        Per cause: its parameters, intervals, main parameter and gain (the second one's gain
        measured against the model extended by the first).
    """
    out, step = [], result
    while step is not None and step.chosen is not None:
        c = step.chosen
        out.append({"cause": c.cause, "axis": c.axis, "parameters": dict(c.values),
                    "parameters_ci": c.intervals, "main_parameter": MAIN_PARAMETER.get(c.cause),
                    "gain": gain_of(step, c)})
        step = step.further
    return sorted(out, key=lambda d: -d["gain"]["before"] * d["gain"]["reduction"])


def report_dict(result: CheckResult, source: str) -> dict:
    """The report as plain JSON-ready data.

    Parameters
    ----------
    result : CheckResult
        The check's outcome.
    source : str
        The data's name.

    Returns
    -------
    dict
        Cause, axis, parameters, gain, candidates and data summary (the report.json schema).
    """
    chosen = result.chosen
    rec = result.ee.rec
    moving = {axis: bool(np.ptp(rec.position(axis)) > 0) for axis in AXES}
    return _plain({
        "cause": result.cause,
        "axis": chosen.axis if chosen else None,
        "parameters": dict(chosen.values) if chosen else {},
        "parameters_ci": chosen.intervals if chosen else {},
        "gain": gain_of(result, chosen),
        "causes": named_causes(result),
        "candidates": [{"cause": c.cause, "axis": c.axis, "score": c.score, "parameters": c.values,
                        "held_out_reduction": c.own_reduction, "blocks_improved": c.block_wins,
                        "n_parameters": c.n_params, "significant": significant(c),
                        "held_out_drop": c.own_drop_n, "resolution": c.resolution_n,
                        "parameters_ci": c.intervals or None, "moved": c.moved,
                        "near_equivalent_to_chosen": any(c is o for o in result.close)}
                       for c in result.candidates],
        "near_equivalent": [{"cause": c.cause, "axis": c.axis, "score": c.score} for c in result.close],
        "main_parameter": MAIN_PARAMETER.get(chosen.cause) if chosen else None,
        "extended_params": EXTENDED_PARAMS,
        "data": {"source": source, "samples": rec.n, "duration_s": rec.duration_s, "sample_rate_hz": 1.0 / rec.dt,
                 "cart_only": not rec.has_angles, "axes_moving": moving,
                 "held_out_fraction": float(np.mean(result.split.held)),
                 "rod_on_stop_fraction": float(np.mean(result.ee.on_stop))},
        "nominal_rms": {ch: {"value": v, "unit": UNITS[ch]} for ch, v in result.baseline_rms.items()},
        "evidence": evidence(result.ee),
    })


def evidence_markdown(ev: dict) -> list[str]:
    """The report.md lines of the near-zero-command and position-spectrum evidence.

    Parameters
    ----------
    ev : dict
        report.json's "evidence".

    Returns
    -------
    list of str
        Markdown lines.
    """
    lines = ["", "## Evidence on the carts (nominal residual, N)", "",
             "| axis | near 0 V: level | near 0 V: odd step | position spectrum: peak period | peak amplitude | "
             "peak / floor |", "|---|---|---|---|---|---|"]
    for axis, z in ev["near_zero_command"].items():
        sp = ev["position_spectrum"][axis]

        def pm(value, se):
            return "–" if value is None else f"{value:+.4g} ± {se:.2g}"
        period = "–" if sp["peak_period_m"] is None else f"{1000 * sp['peak_period_m']:.2f} mm"
        lines.append(f"| {axis} | {pm(z['level_n'], z['level_se_n'])} | {pm(z['step_n'], z['step_se_n'])} | "
                     f"{period} | {_fmt(sp['peak_amplitude_n'])} | {_fmt(sp['peak_over_floor'])} |")
    lines += ["", f"Near 0 V: the residual over commands within ±{ev['near_zero_command']['x']['window_v']} V fitted "
              "as level + step sign(u); a DAC offset shows as a level, a dead zone as a negative step (± one "
              "standard error). Position spectrum: the best sine in cart position; a cogging force is a peak far "
              "above the floor (clean recordings: 2-3 times)."]
    return lines


def _fmt(v: float) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def report_markdown(d: dict) -> str:
    """The report as Markdown.

    Parameters
    ----------
    d : dict
        From `report_dict`.

    Returns
    -------
    str
        The text of report.md.
    """
    lines = ["# Model check", "", f"Data: `{d['data']['source']}` — {d['data']['samples']} samples, "
             f"{d['data']['duration_s']:.1f} s, {'cart only' if d['data']['cart_only'] else 'carts and pendulum'}.", ""]
    still = [a for a, m in d["data"]["axes_moving"].items() if not m]
    if still:
        lines += [f"**Warning:** axis {', '.join(still)} never moved; causes on it cannot be seen in this data.", ""]
    if d["data"]["rod_on_stop_fraction"] > 0:
        lines += [f"**Note:** the rod touched its stop around {100 * d['data']['rod_on_stop_fraction']:.0f} % of "
                  "the samples; they are left out (the stop's contact torque is in no model here).", ""]
    g = d["gain"]
    if d["cause"] == "none":
        lines += ["## Result: no significant model error", "",
                  "No candidate extension improves the held-out prediction enough (see the criteria below); "
                  "the nominal model explains this recording.", ""]
    else:
        where = f" on axis {d['axis']}" if d["axis"] else ""
        lines += [f"## Result: {d['cause']}{where}", "", "| parameter | fitted value | 95 % interval | nominal |",
                  "|---|---|---|---|"]
        ci = d.get("parameters_ci") or {}
        lines += [f"| {k} | {_fmt(v)} | " + (f"{_fmt(ci[k]['low'])} – {_fmt(ci[k]['high'])} | {_fmt(ci[k]['nominal'])}"
                                              if k in ci else "– | –") + " |" for k, v in d["parameters"].items()]
        if len(d.get("causes", [])) > 1:
            lines += ["", "**Causes named** (ranked by held-out gain; each later one fitted on top of the ones "
                      "before, all in the extended model):", ""]
            lines += [f"{i + 1}. {c['cause']}{' on ' + c['axis'] if c['axis'] else ''}: "
                      + ", ".join(f"{k}={_fmt(v)}" for k, v in c["parameters"].items())
                      + f"; held-out {c['gain']['before']:.4g} → {c['gain']['after']:.4g}"
                      for i, c in enumerate(d["causes"])]
        lines += ["", f"Gain ({g['metric']}): {g['before']:.4g} → {g['after']:.4g}, "
                  f"a reduction of {100 * g['reduction']:.1f} %.", "",
                  f"The extended model is `{d['extended_params']}`: pass it to the simulator (or to this tool "
                  "with `--params`) to rerun with the fix.", ""]
        if d["near_equivalent"]:
            lines += ["**Near-equivalent explanations:** " + ", ".join(
                f"{c['cause']}{'/' + c['axis'] if c['axis'] not in (None, 'both') else ''} (score {c['score']:.3f})"
                for c in d["near_equivalent"]) + f" explain the data almost as well as {d['cause']} "
                "(score within 25 %); more varied excitation would separate them.", ""]
    lines += ["## Nominal model residual (held-out RMS)", "", "| channel | RMS |", "|---|---|"]
    lines += [f"| {ch} | {v['value']:.4g} {v['unit']} |" for ch, v in d["nominal_rms"].items()]
    lines += evidence_markdown(d["evidence"])
    lines += ["", "## Candidates (best first)", "",
              "| cause | axis | score | held-out reduction | blocks improved | parameters |",
              "|---|---|---|---|---|---|"]
    for c in d["candidates"]:
        params = ", ".join(f"{k}={_fmt(v)}" for k, v in c["parameters"].items())
        mark = " ✓" if c["significant"] else ""
        lines.append(f"| {c['cause']}{mark} | {c['axis'] or '-'} | {c['score']:.4f} | "
                     f"{100 * c['held_out_reduction']:.1f} % | {100 * c['blocks_improved']:.0f} % | {params} |")
    lines += ["", "Score: relative fall of the held-out cost minus 2 k / n_eff (k parameters). A cause is chosen only "
              "if its score is at least 0.02, the held-out RMS on its own channels falls by at least 10 % and it "
              "improves at least 75 % of the held-out blocks (✓ marks candidates passing all three).", "",
              "## Plots", ""]
    lines += [f"- `{name}`" for name in PLOTS.values()]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------- plots

def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _label(ax, xlabel: str, ylabel: str, title: str) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)


MAX_PLOT_POINTS = 6000


def _every(n: int) -> slice:
    return slice(None, None, max(1, n // MAX_PLOT_POINTS))


def _held_spans(result: CheckResult):
    t, block = result.ee.t, result.split.block
    for b in result.split.held_blocks:
        inside = t[block == b]
        yield float(inside[0]), float(inside[-1])


def plot_residuals(result: CheckResult, path: Path) -> None:
    """The PNG `path`: the check's held-out residuals before and after the chosen extension."""
    plt = _plt()
    ee, chosen = result.ee, result.chosen
    channels = chosen.channels if chosen else ee.channels
    fig, axes = plt.subplots(len(channels), 1, figsize=(10, 2.6 * len(channels)), sharex=True, squeeze=False)
    step = _every(len(ee.t))
    for ax, ch in zip(axes[:, 0], channels):
        i = ee.channels.index(ch)
        scale = ee.force_scale[i]
        for k, (a, b) in enumerate(_held_spans(result)):
            ax.axvspan(a, b, color="0.92", label="held out" if k == 0 else None)
        ax.plot(ee.t[step], ee.baseline[step, i] * scale, lw=0.6, color="tab:red", label="nominal model")
        if chosen:
            ax.plot(ee.t[step], chosen.residual[step, i] * scale, lw=0.6, color="tab:blue",
                    label=f"with {chosen.label}")
        ax.set_ylabel(f"{ch} residual ({UNITS[ch]})")
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle("Equation error (smoothed measured minus model acceleration, as force)")
    _save(fig, path)


def estimated_friction(result: CheckResult, axis: str, candidate: Candidate | None = None):
    """Smoothed velocity and friction per output sample: the model's friction minus the residual.

    Parameters
    ----------
    result : CheckResult
        The check's outcome.
    axis : str
        "x" or "y".
    candidate : Candidate or None
        Not used yet (the nominal model's residual is taken).

    Returns
    -------
    v : numpy.ndarray
        Smoothed velocity, in m/s.
    friction : numpy.ndarray
        Estimated friction, in N.
    """
    ee = result.ee
    i = AXES.index(axis)
    v = ee.smooth(ee.velocity(axis))
    f_model = ee.smooth(ee.friction_samples(ee.params, axis))
    residual = ee.baseline[:, i] * ee.force_scale[i]
    return v, f_model - residual


def _tustin_curve(params, axis, v):
    from ipcs_model.friction import cart_friction

    return cart_friction(params, axis, v)


def plot_friction_map(result: CheckResult, path: Path) -> None:
    """The PNG `path`: the friction the check's data imply against velocity, with the nominal and chosen maps."""
    plt = _plt()
    ee, chosen = result.ee, result.chosen
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, axis in zip(axes, AXES):
        v, f = estimated_friction(result, axis)
        v, f = v[_every(len(v))], f[_every(len(f))]
        moving = np.abs(v) > 1e-4
        ax.plot(v[moving] * 1000, f[moving], ".", ms=1.5, alpha=0.3, color="0.4", label="from data")
        vmax = float(np.percentile(np.abs(v), 99.5)) if v.size else 0.05
        grid = np.linspace(-vmax, vmax, 801)
        grid = grid[grid != 0]
        ax.plot(grid * 1000, _tustin_curve(ee.params, axis, grid), color="tab:red", label="nominal eq. (7)")
        if chosen and chosen.axis == axis and chosen.cause in ("stribeck", "coulomb_asymmetry", "viscous"):
            ax.plot(grid * 1000, _tustin_curve(chosen.params, axis, grid), color="tab:blue", label="fitted")
        _label(ax, f"{axis} velocity (mm/s)", "friction (N)", f"{axis} axis friction-velocity map")
    _save(fig, path)


def plot_evidence(result: CheckResult, path: Path) -> None:
    """The PNG `path`: the check's candidate scores and the chosen cause's evidence."""
    plt = _plt()
    ee, chosen = result.ee, result.chosen
    fig, (bars, scatter) = plt.subplots(1, 2, figsize=(12, 4.5))
    top = result.candidates[:10]
    labels = [c.label for c in top][::-1]
    scores = [c.score for c in top][::-1]
    colors = ["tab:blue" if chosen is not None and c is chosen else "0.6" for c in top][::-1]
    bars.barh(labels, scores, color=colors)
    bars.axvline(0.02, color="k", lw=0.8, ls="--")
    bars.set_xlabel("held-out score")
    bars.set_title("Candidate causes")
    shown = chosen or (result.candidates[0] if result.candidates else None)
    if shown is not None:
        i = ee.channels.index(shown.channels[0])
        held = np.flatnonzero(result.split.held)
        held = held[_every(len(held))]
        scale = ee.force_scale[i]
        before = ee.baseline[held, i] * scale
        explained = (ee.baseline[held, i] - shown.residual[held, i]) * scale
        scatter.plot(explained, before, ".", ms=1.5, alpha=0.4)
        lim = float(np.max(np.abs(np.concatenate([before, explained])))) if before.size else 1.0
        scatter.plot([-lim, lim], [-lim, lim], "k--", lw=0.8)
        scatter.set_xlabel(f"{shown.label}: predicted correction ({UNITS[shown.channels[0]]})")
        scatter.set_ylabel(f"nominal residual on {shown.channels[0]} ({UNITS[shown.channels[0]]})")
        verdict = "chosen" if chosen else "best, not significant"
        scatter.set_title(f"Held-out samples: residual vs {shown.label} ({verdict})")
    _save(fig, path)


def write_report(result: CheckResult, out_dir: Path, source: str) -> dict:
    """Write report.json, report.md, the plots and the extended parameter file.

    Parameters
    ----------
    result : CheckResult
        The check's outcome.
    out_dir : Path
        Output directory (created).
    source : str
        The data's name.

    Returns
    -------
    dict
        The report (as in report.json).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    d = report_dict(result, source)
    dump_rig_params(result.final_params, out_dir / EXTENDED_PARAMS)
    load_rig_params(out_dir / EXTENDED_PARAMS)         # the simulator must accept what we wrote
    (out_dir / "report.json").write_text(json.dumps(d, indent=2) + "\n")
    (out_dir / "report.md").write_text(report_markdown(d))
    plot_residuals(result, out_dir / PLOTS["residuals"])
    plot_friction_map(result, out_dir / PLOTS["friction"])
    plot_evidence(result, out_dir / PLOTS["evidence"])
    return d


# ---------------------------------------------------------------------------- friction-map mode

def _gap(v) -> str:
    return "–" if v is None else f"{v:+.2f}"


def friction_markdown(d: dict) -> str:
    """The friction-map report as Markdown.

    Parameters
    ----------
    d : dict
        From `friction_map.result_to_json`.

    Returns
    -------
    str
        The text of report.md.
    """
    lines = ["# Friction-velocity map", "", f"Data: `{d['source']}`.", ""]
    for dr in d["directions"]:
        cv, st = dr["coulomb_viscous"], dr["stribeck"]
        lines += [f"## {dr['direction'].capitalize()} motion ({dr['samples']} moving samples, "
                  f"{dr['speed_range_m_s'][0]:.3g}–{dr['speed_range_m_s'][1]:.3g} m/s)", "",
                  "| model | Tc (N) | Td (N s/m) | Ts - Tc (N) | vs (m/s) | CV RMS (N) | CV RMS, low speed (N) |",
                  "|---|---|---|---|---|---|---|",
                  f"| Coulomb + viscous | {cv['tc_n']:.3g} | {cv['td_n_s_per_m']:.3g} | – | – | "
                  f"{dr['cv_rms_n']['coulomb_viscous']:.3g} | {dr['low_speed_cv_rms_n']['coulomb_viscous']:.3g} |",
                  f"| + Stribeck (eq. 2) | {st['tc_n']:.3g} | {st['td_n_s_per_m']:.3g} | "
                  f"{st['stribeck_level_n']:.3g} | "
                  f"{st['stribeck_velocity_m_s']:.3g} | {dr['cv_rms_n']['stribeck']:.3g} | "
                  f"{dr['low_speed_cv_rms_n']['stribeck']:.3g} |", "",
                  f"Low-speed band: below {dr['low_speed_band_m_s'][1]:.3g} m/s; there the Coulomb + viscous map's "
                  f"mean cross-validated residual is {dr['low_speed_mean_residual_coulomb_viscous_n']:+.3g} N."]
        up = dr.get("speeding_up_only_cv_rms_n")
        if up:
            lines.append(f"Speeding-up samples alone (fitted and cross-validated on them): Coulomb + viscous "
                         f"{up['coulomb_viscous']:.3g} N, with Stribeck {up['stribeck']:.3g} N "
                         f"({100 * (1 - up['stribeck'] / up['coulomb_viscous']):+.1f} %).")
        if dr["accelerating_minus_decelerating_n"] is not None:
            lines.append(f"Friction while speeding up minus while slowing down at the same speed: "
                         f"{dr['accelerating_minus_decelerating_n']:+.3g} N (a static map has none).")
        lines.append("")
    g = d["gain"]
    lines += [f"**Stribeck term gain** ({g['metric']}): {g['before']:.4g} → {g['after']:.4g} N, "
              f"reduction {100 * g['reduction']:.1f} %.", ""]
    if d["clock_offset_scan"]:
        lines += ["## Sensitivity to the clock offset between the two recorders", "",
                  "| offset (ms) | CV RMS C+V (N) | CV RMS Stribeck (N) |", "|---|---|---|"]
        lines += [f"| {1000 * r['offset_s']:.0f} | {r['cv_rms_coulomb_viscous_n']:.3g} | {r['cv_rms_stribeck_n']:.3g} |"
                  for r in d["clock_offset_scan"]]
        lines += ["", f"Calibration offset used: {1000 * d['clock_offset_used_s']:.0f} ms; best fitting: "
                  f"{1000 * d['best_clock_offset_s']:.0f} ms.", ""]
    dm = d.get("dynamic_models")
    if dm:
        pub, inert, lag = dm["published_fit"], dm["inertia_error"], dm["load_cell_lag"]
        gap = dm["accelerating_minus_decelerating_residual_n"]
        lines += ["## Against the original authors' fit, and the speeding-up / slowing-down difference", "",
                  "| model | parameters | RMS (N) | speeding up minus slowing down, residual (N) |",
                  "|---|---|---|---|",
                  f"| published fit (not refitted) | Tc {pub['tc_n']:.3g} N, Td {pub['td_n_s_per_m']:.3g} N s/m, "
                  f"F_max {pub['f_max_n']:.3g} N, vs {1000 * pub['stribeck_velocity_m_s']:.3g} mm/s | "
                  f"{pub['rms_n']:.3g} (in-sample) | – |",
                  f"| Coulomb + viscous | above | {d['gain']['before']:.3g} (CV) | {_gap(gap['coulomb_viscous'])} |",
                  f"| + moving-mass error dm a | dm {inert['dm_kg']:+.3g} kg | {inert['cv_rms_n']:.3g} (CV) | "
                  f"{_gap(gap['inertia_error'])} |",
                  f"| seen through a load-cell lag | lag {1000 * lag['lag_s']:.3g} ms | {lag['cv_rms_n']:.3g} (CV) | "
                  f"{_gap(gap['load_cell_lag'])} |", ""]
    lines += ["Plot: `friction_velocity_map.png`."]
    return "\n".join(lines) + "\n"


def plot_friction_data(result: FrictionMapResult, path: Path) -> None:
    """Plot friction against speed with both fitted maps, per direction.

    Parameters
    ----------
    result : FrictionMapResult
        The friction map's outcome.
    path : Path
        The PNG file to write.
    """
    plt = _plt()
    fig, axes = plt.subplots(1, len(result.directions), figsize=(6.5 * len(result.directions), 4.5), squeeze=False)
    for ax, d in zip(axes[0], result.directions):
        acc = d.accelerating
        ax.plot(d.speed[acc], d.friction[acc], ".", ms=2, color="tab:orange", label="speeding up")
        ax.plot(d.speed[~acc], d.friction[~acc], ".", ms=2, color="tab:green", label="slowing down")
        grid = np.linspace(d.speed_range[0], d.speed_range[1], 400)
        ax.plot(grid, d.coulomb_viscous.predict(grid), "k--", label="Coulomb + viscous")
        ax.plot(grid, d.stribeck.predict(grid), "tab:blue", label="+ Stribeck")
        _label(ax, "speed (m/s)", "friction (N)", f"{d.direction} motion")
    _save(fig, path)


def write_friction_report(result: FrictionMapResult, out_dir: Path) -> dict:
    """Write the friction-map report.json, report.md and the plot of `plot_friction_data` (same `result`).

    Parameters
    ----------
    out_dir : Path
        Output directory (created).

    Returns
    -------
    dict
        The report (as in report.json).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    d = _plain(result_to_json(result))
    (out_dir / "report.json").write_text(json.dumps(d, indent=2) + "\n")
    (out_dir / "report.md").write_text(friction_markdown(d))
    plot_friction_data(result, out_dir / PLOTS["friction"])
    return d
