"""1. Swing-up from rest on the 18 deg stops, both axes, then balance (Figure 10)."""

from __future__ import annotations

import math
from pathlib import Path

from .. import definitions as sc
from .. import metrics as m
from ..backends import FULL_STACK, single_run
from ..results import ExperimentResult, Row, balance_detail, fmt, per_axis_s, quiet

DESCRIPTION = (f"1. swing-up from the {math.degrees(sc.STOP_RAD):g} deg stops, both axes, then balance "
               "(full stack, lockstep)")


def run(out_dir: Path, backend: str = FULL_STACK, say=quiet, duration_s: float = 8.0) -> ExperimentResult:
    """Swing up from the stops and balance; checks the balance over the last 3 s.

    Parameters
    ----------
    out_dir, backend, say
        As for every experiment (ipcs_experiments.paper).
    duration_s : float
        The run's length (s).

    Returns
    -------
    ExperimentResult
        data: swing_up (metrics.SwingUp), balance (metrics.Balance), excursion_mm ({"x", "y"}).
    """
    from ..plots import axis_figure

    experiment = sc.swing_up(duration_s)
    title = f"1. Swing-up from rest at the {math.degrees(sc.STOP_RAD):g} deg stops, both axes, then balance"
    one = single_run("swing_up", title, experiment, backend, out_dir, say)
    result, trace, enter = one.result, one.trace, one.hinf_enter_deg
    up = m.swing_up(trace, band_deg=enter)
    final = m.balance(trace, duration_s - 3.0, enter)
    excursion = {a: 1e3 * m.nanmax_abs(trace.measured_state[:, m.AXIS_INDEX[a]]) for a in ("x", "y")}
    result.data.update(swing_up=up, balance=final, excursion_mm=excursion)
    result.rows += [
        Row("H-inf law takes over for good (X / Y)", per_axis_s(up.hinf_time_s), "Figure 10 (time not printed)"),
        Row(f"angle within {enter:g} deg for good (X / Y)", per_axis_s(up.settle_time_s), "-"),
        Row("largest cart excursion (X / Y)", f"{fmt(excursion['x'], 1)} mm / {fmt(excursion['y'], 1)} mm",
            f"within the {1e3 * experiment.params.hardware.table_travel_m:g} mm travel"),
        Row("largest |angle| over the last 3 s", f"{fmt(final.max_angle_deg)} deg", "balanced (Figure 10)"),
    ]
    result.check(f"balanced after the swing-up: |theta|, |phi| < {enter:g} deg (the H-inf region) over the last 3 s, "
                 "no fault", final.balanced, balance_detail(final))
    result.check("both axes in the H-inf law over the last 3 s", final.hinf_share > 0.99,
                 f"{100 * final.hinf_share:.1f} % of the samples")
    result.figures.append(axis_figure(trace, out_dir / "fig10_swing_up.png", "Figure 10: swing-up and balance"))
    return one.finish()
