"""4. The 9 V battery on the head at 1 s and 9.9 s (Figure 13), and the largest impulse recovered from."""

from __future__ import annotations

from pathlib import Path

from .. import definitions as sc
from .. import metrics as m
from ..backends import FULL_STACK, single_run
from ..results import ExperimentResult, Row, check_balanced_at_end, fmt, quiet
from ..searches import bisect_largest, parallel_map, recovers

DESCRIPTION = (f"4. 9 V battery on the head at {sc.PAPER.battery_impact_times_s[0]:g} s and "
               f"{sc.PAPER.battery_impact_times_s[1]:g} s (full stack, lockstep) + impulse tolerance (in process)")


def _survives_impulse(axis: str, impulse_ns: float) -> bool:
    experiment = sc.Experiment(f"impulse_{axis}_{impulse_ns:g}", "impulse tolerance", 5.0,
                               events=(sc.battery(1.0, axis, impulse_ns=impulse_ns),))
    return recovers(experiment)


def _largest_impulse(axis: str, resolution_ns: float) -> tuple[float, list[tuple[float, bool]]]:
    return bisect_largest(lambda j: _survives_impulse(axis, j), resolution_ns, 0.2, resolution_ns)


def impulse_tolerance(resolution_ns: float = 0.005) -> dict[str, tuple[float, list[tuple[float, bool]]]]:
    """The largest head impulse the hybrid controller recovers from, upright at rest, in process.

    Parameters
    ----------
    resolution_ns : float
        The bisection's resolution (N s), on [resolution_ns, 0.2] N s.

    Returns
    -------
    dict
        axis -> (the impulse in N s, every (impulse, recovered) tried).
    """
    found = parallel_map(_largest_impulse, ("x", "y"), (resolution_ns, resolution_ns))
    return dict(zip(("x", "y"), found))


def _tolerance_rows(result: ExperimentResult, impulse_ns: float) -> None:
    limits = impulse_tolerance()
    result.data["tolerance_ns"] = {axis: value for axis, (value, _tried) in limits.items()}
    result.rows.append(Row("largest head impulse recovered from, upright at rest, X / Y (in process)",
                           f"{limits['x'][0]:.3f} / {limits['y'][0]:.3f} N s",
                           f"a 9 V battery (estimate: {impulse_ns:.3f} N s)"))
    result.notes.append("Impulse tolerance (in process, bisection to 0.005 N s on 0.005-0.2 N s, impact at 1 s "
                        "from upright at rest, recovered = no fault and within the H-inf region over the last "
                        "1.5 s of 5 s): " + "; ".join(
                            f"{a.upper()}: " + ", ".join(f"{v:.3f}{'+' if ok else '-'}" for v, ok in tried)
                            for a, (_v, tried) in limits.items()) + ".")


def _linear_bound_notes(result: ExperimentResult, impulse_ns: float) -> None:
    from ipcs_control.impulse_analysis import head_impulse_response
    from ipcs_model.params import load_rig_params

    params = load_rig_params()
    bounds = {axis: head_impulse_response(params, axis) for axis in ("x", "y")}
    half = 0.5 * params.hardware.table_travel_m
    result.rows.append(Row("largest head impulse the H-inf law absorbs within the half table, X / Y "
                           "(linear model)",
                           " / ".join(f"{bounds[a].admissible_impulse_ns(half):.3f}" for a in ("x", "y")) + " N s",
                           "Figure 13 recovers"))
    result.notes.append(
        f"Impulse: a 9 V battery (~{sc.BATTERY_MASS_KG * 1e3:.0f} g) meeting the head at ~{sc.BATTERY_SPEED_M_S:g} m/s "
        f"and stopping there hands over J = m v = {impulse_ns:.4f} N s, horizontal, at the head. The paper gives no "
        "speed; on the linear model the paper's H-inf law moves the cart "
        + " / ".join(f"{bounds[a].excursion_m_per_ns:.2f}" for a in ("x", "y"))
        + f" m per N s (X / Y), so a blow above {min(b.admissible_impulse_ns(half) for b in bounds.values()):.3f} N s "
        "would take the cart to the table's end, and Figure 13 shows recovery. The first blow pushes toward +x, the "
        "second toward +y.")


def run(out_dir: Path, backend: str = FULL_STACK, say=quiet, impulse_ns: float = sc.BATTERY_IMPULSE_NS,
        first_s: float = sc.PAPER.battery_impact_times_s[0], second_s: float = sc.PAPER.battery_impact_times_s[1],
        duration_s: float = 14.0, tolerance: bool = True) -> ExperimentResult:
    """The battery toward +x at `first_s` and toward +y at `second_s`; the recoveries.

    Parameters
    ----------
    out_dir, backend, say
        As for every experiment (ipcs_experiments.paper).
    impulse_ns : float
        The battery's impulse at the head (N s).
    first_s, second_s, duration_s : float
        The impact times and the run's length (s).
    tolerance : bool
        Also search (in process) for the largest impulse recovered from.

    Returns
    -------
    ExperimentResult
        data: recoveries (metrics.Recovery per impact), balance (the last 2 s), tolerance_ns (with `tolerance`).
    """
    from ..plots import axis_figure

    one = single_run("impacts", f"4. 9 V battery impact on the head at {first_s:g} s and {second_s:g} s",
                     sc.impacts(first_s, second_s, duration_s, impulse_ns), backend, out_dir, say)
    result, trace, enter = one.result, one.trace, one.hinf_enter_deg
    if tolerance:
        say("impacts: the largest impulse the controller recovers from, in process")
        _tolerance_rows(result, impulse_ns)
    recoveries = m.impact_recoveries(trace, duration_s, sc.ANGLE_COUNT_RAD)
    for r in recoveries:
        result.rows += [
            Row(f"impact at {r.time_s:.2f} s on {r.axis.upper()}: peak |{m.ANGLE_NAME[r.axis]}|",
                f"{fmt(r.peak_angle_deg)} deg, {fmt(r.peak_time_s, unit='s')} after", "Figure 13 (not printed)"),
            Row(f"impact at {r.time_s:.2f} s on {r.axis.upper()}: recovery time",
                f"{fmt(r.recovery_time_s, unit='s')} (band {fmt(r.band_deg)} deg)", "Figure 13 (not printed)"),
            Row(f"impact at {r.time_s:.2f} s on {r.axis.upper()}: peak cart excursion",
                f"{fmt(r.peak_position_mm, 1)} mm", "-"),
        ]
    for r in recoveries:
        result.check(f"recovers from the impact at {r.time_s:.2f} s (finite recovery time)",
                     r.recovery_time_s is not None, f"peak {fmt(r.peak_angle_deg)} deg")
    final = check_balanced_at_end(result, trace, duration_s, enter)
    result.data.update(recoveries=recoveries, balance=final)
    _linear_bound_notes(result, impulse_ns)
    result.notes.append("Recovery time: from the impact until the angle stays for 1 s within the band it kept "
                        "before the impact or in the 2 s before the next event (whichever is wider), plus one "
                        "encoder count.")
    result.figures.append(axis_figure(trace, out_dir / "fig13_impacts.png", "Figure 13: 9 V battery impacts"))
    return one.finish()
