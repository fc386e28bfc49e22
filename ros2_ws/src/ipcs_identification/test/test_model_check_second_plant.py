"""The model check on balancing recordings of a second, structurally different simulator of the rig.

`second_plant_recordings` shares no integrator, friction or measurement code with ipcs_sim.plant
(RK4 with located stick/slip events, tanh joint friction, its own Lagrangian, its own LQR and
excitation, or the suite's HybridController).  Here: its equations agree with the suite's model
(so the check is tested against the same physics written twice), a clean recording from each
balancer gives `none`, and every cause of the catalogue, planted at twice its detection limit
(docs/model_check.md, section 7), is named with its axis and its main parameter within 25 %.  One
recording per cause, the axis and sign alternating over the catalogue; the three-seed sweep over
both axes and signs is `bench/model_check_sweeps.py sweep`.
"""

from __future__ import annotations

import ast
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from ipcs_identification.model_check import simulated_recordings
from ipcs_identification.model_check.analysis import check
from ipcs_identification.model_check.causes import CAUSES, judged_parameters, nominal_values
from ipcs_model import dynamics
from ipcs_model.params import load_rig_params

sys.path.insert(0, str(Path(__file__).resolve().parent))
import second_plant_recordings as second  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[4] / "bench"))
from model_check_sweeps import LIMITS  # noqa: E402  (the measured limits)

pytestmark = pytest.mark.slow

NOMINAL = load_rig_params()
TOLERANCE = 0.25
SIGNED = simulated_recordings.SIGNED_CAUSES


def planted_case(cause: str) -> tuple[str, float]:
    """The axis and signed size of a cause's one recording here: axes and signs alternate."""
    i = CAUSES.index(cause)
    axis = "xy"[i % 2]
    sign = -1.0 if cause in SIGNED and (i // 2) % 2 else 1.0
    return axis, sign * 2.0 * LIMITS[cause]


def checked(make):
    """A recording and its check.  Every test makes its own (no two use the same one): a shared module
    fixture would put all fifteen in one pytest-xdist group, one worker's queue."""
    rec = make()
    return rec, check(rec, NOMINAL)


def frictionless(rig):
    """The same rig without cart or joint friction."""
    rig.branches = [{d: type(b)(0.0, 0.0, 1.0, 0.0) for d, b in axis.items()} for axis in rig.branches]
    rig.joint_viscous, rig.joint_coulomb = [0.0, 0.0], [0.0, 0.0]
    return rig


def test_the_second_plant_uses_none_of_the_suites_plant_friction_or_sensor_code():
    tree = ast.parse(Path(second.__file__).read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    forbidden = {m for m in imported if m and (m.startswith("ipcs_sim") or m in {
        "ipcs_model.dynamics", "ipcs_model.friction", "ipcs_model.actuator", "ipcs_model.sensors"})}
    assert forbidden == set()


def test_the_second_plants_equations_agree_with_the_suites_model():
    """Both write the same Lagrangian (derived apart): accelerations at random states match ipcs_model.dynamics."""
    rng = np.random.default_rng(3)
    rig = frictionless(second.SecondRig(NOMINAL))
    for _ in range(20):
        s = [*rng.uniform(-0.05, 0.05, 2), *rng.uniform(-0.3, 0.3, 2), *rng.uniform(-0.2, 0.2, 2),
             *rng.uniform(-1.0, 1.0, 2)]
        volts = rng.uniform(-3.0, 3.0, 2)
        rig.mode = [1 if s[4] > 0 else -1, 1 if s[5] > 0 else -1]
        rig.drive_n = [rig.drive_force(i, volts[i]) for i in range(2)]
        ours = rig._derivative(s)[4:]
        suite = dynamics.accelerations(NOMINAL, s, rig.drive_n)
        assert np.allclose(ours, suite, rtol=1e-9, atol=1e-9), (s, ours, suite)


def test_a_frictionless_released_rod_keeps_its_energy():
    """RK4 on the Lagrangian: with friction, drive and joint losses off the energy stays put over 1 s."""
    rig = frictionless(second.SecondRig(NOMINAL))
    rig.s = [0.0, 0.0, 0.05, -0.03, 0.01, 0.0, 0.0, 0.2]
    rig.mode = [1, 1]

    def energy(s):
        m, _ = rig._terms(s)
        qd = s[4:]
        kinetic = 0.5 * sum(qd[i] * m[i][j] * qd[j] for i in range(4) for j in range(4))
        return kinetic + NOMINAL.k1 * NOMINAL.gravity_m_s2 * math.cos(s[2]) * math.cos(s[3])

    before = energy(rig.s)
    for _ in range(500):
        rig._run(NOMINAL.sample_time_s)
    assert abs(energy(rig.s) - before) <= 1e-9 * abs(before)
    assert abs(rig.s[2]) > 0.1       # the inverted rod has fallen away from upright: it really moved


@pytest.mark.parametrize("kind", ["lqr", "hybrid"])
def test_a_clean_second_plant_recording_gives_none(kind):
    rec, result = checked(lambda: second.record(NOMINAL, NOMINAL, 11 if kind == "lqr" else 12, kind))
    assert [c.label for c in result.named] == [], [(c.label, c.values, round(c.score, 3)) for c in result.named]


@pytest.mark.parametrize("cause", CAUSES)
def test_each_cause_at_twice_its_limit_is_named_on_the_second_plant(cause):
    axis, size = planted_case(cause)
    truth, where, true = simulated_recordings.planted(NOMINAL, cause, axis, size)
    kind = "cart_only" if cause == "stribeck" else "lqr"
    _, result = checked(lambda: second.record(truth, NOMINAL, 100 + CAUSES.index(cause), kind))
    first = result.chosen
    note = f"planted {cause}/{where} {true}; named {[(c.label, c.values) for c in result.named]}"
    assert first is not None and (first.cause, first.axis) == (cause, where), note
    base = nominal_values(cause, where if where != "both" else None, NOMINAL)
    keys = [k for k in judged_parameters(cause, where) if k in true]
    moves = {k: (true[k] - base.get(k, 0.0), first.values[k] - base.get(k, 0.0)) for k in keys}
    scale = max(abs(planted) for planted, _ in moves.values())
    assert all(abs(fitted - planted) <= TOLERANCE * scale for planted, fitted in moves.values()), note
    assert any(ci["excludes_nominal"] for ci in first.intervals.values()), f"{first.intervals}; {note}"
