"""The identification sequence and fits on perturbed simulated rigs (lockstep, no ROS).

Three seeds of rigs whose friction (Tc, Ts, v_s, Td per axis and direction, jc, jd) is changed by
20-50 %; the sequence knows only the paper's file. One simulation per seed, shared by the tests.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from ipcs_identification.model_check.data import Recording, write_csv
from ipcs_identification.rig_friction import cli
from ipcs_identification.rig_friction.fit import identify
from ipcs_identification.rig_friction.output import write_report
from ipcs_identification.rig_friction.simulated import perturbed_friction, relative_errors, simulate_identification
from ipcs_model.params import AXES, default_params_path, load_rig_params

SEEDS = (1, 2, 3)
TOLERANCE = 0.10
VS_TOLERANCE = 0.25


def misses(errors: dict[str, float]) -> dict[str, float]:
    return {k: e for k, e in errors.items()
            if abs(e) > (VS_TOLERANCE if "stribeck_velocity" in k else TOLERANCE)}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    paper = load_rig_params()
    out = {}
    for seed in SEEDS:
        true = perturbed_friction(paper, seed)
        cart, joint = simulate_identification(true, paper, seed=seed)
        result = identify([cart, joint], paper)
        directory = tmp_path_factory.mktemp(f"seed{seed}")
        write_report(result, default_params_path(), directory, figures=seed == SEEDS[0])
        out[seed] = {"true": true, "cart": cart, "joint": joint, "result": result, "dir": directory,
                     "identified": load_rig_params(directory / "identified_params.yaml")}
    return out


def test_the_perturbation_moves_every_parameter_by_20_to_50_percent(runs):
    paper = load_rig_params()
    for run in runs.values():
        changes = [abs(e) for e in relative_errors(run["true"], paper).values()]
        assert min(changes) >= 0.2 - 1e-9 and max(changes) <= 0.5 + 1e-9


@pytest.mark.parametrize("seed", SEEDS)
def test_every_parameter_is_recovered_within_10_percent_and_v_s_within_25(runs, seed):
    run = runs[seed]
    assert misses(relative_errors(run["identified"], run["true"])) == {}


def test_the_papers_values_in_place_of_the_fit_fail_the_same_check(runs):
    paper = load_rig_params()
    for run in runs.values():
        assert len(misses(relative_errors(paper, run["true"]))) >= 10


def test_the_identified_file_changes_only_the_friction_keys_of_the_base_file(runs):
    base = yaml.safe_load(default_params_path().read_text())
    written = yaml.safe_load((runs[SEEDS[0]]["dir"] / "identified_params.yaml").read_text())
    assert written["hardware"] == base["hardware"] and written["gravity_m_s2"] == base["gravity_m_s2"]
    for axis in AXES:
        assert written["cart"][axis]["mass_kg"] == base["cart"][axis]["mass_kg"]
        assert written["cart"][axis]["servo_gain_n_per_v"] == base["cart"][axis]["servo_gain_n_per_v"]
        assert written["cart"][axis]["friction"] != base["cart"][axis]["friction"]
    pendulum = {k: v for k, v in written["pendulum"].items() if not k.startswith("joint_") or k == "joint_radius_m"}
    assert pendulum == {k: v for k, v in base["pendulum"].items() if not k.startswith("joint_") or
                        k == "joint_radius_m"}


def test_the_report_lists_the_fit_beside_the_papers_eq_7_and_8(runs):
    directory = runs[SEEDS[0]]["dir"]
    text = (directory / "report.md").read_text()
    assert "(paper 0.4151)" in text and "(paper 0.168)" in text
    assert (directory / "friction_velocity_map.png").stat().st_size > 10_000
    assert (directory / "joint_decay.png").stat().st_size > 10_000


def test_the_cli_refits_csv_recordings_to_the_same_file(runs, tmp_path):
    run = runs[SEEDS[0]]
    paths = []
    for name in ("cart", "joint"):
        path = tmp_path / f"{name}.csv"
        write_csv(run[name], path)
        paths.append(str(path))
    assert cli.main([*paths, "--out", str(tmp_path / "out"), "--no-figures"]) == 0
    refit = load_rig_params(tmp_path / "out" / "identified_params.yaml")
    errors = relative_errors(refit, run["identified"])
    # The CSV's 9 significant digits move the data by 1e-9; the points that sit on the Stribeck
    # region's limit (3 v_s) may then fall on the other side (measured: 0.56 % on one parameter).
    assert {k: e for k, e in errors.items() if abs(e) > 0.01} == {}


def _error_line(capsys) -> str:
    lines = [line for line in capsys.readouterr().err.splitlines() if line]
    assert len(lines) == 1, lines
    return lines[0]


def _cart_only(t, x, u_x) -> Recording:
    zeros = np.zeros_like(t)
    return Recording(t=t, x=x, y=zeros, theta=None, phi=None, u_x=u_x, u_y=zeros, source="synthetic")


def test_a_recording_without_steady_motion_is_refused_with_one_line_and_exit_2(tmp_path, capsys):
    t = np.arange(0, 10.0, 0.002)
    path = tmp_path / "still.csv"
    write_csv(_cart_only(t, np.zeros_like(t), np.zeros_like(t)), path)
    assert cli.main([str(path), "--out", str(tmp_path / "o")]) == 2
    line = _error_line(capsys)
    assert line.startswith("identify_fit: error: x+: only 0 steady-state point(s)") and "no steady state" in line


def test_a_ramp_that_never_breaks_away_is_refused_with_one_line_and_exit_2(tmp_path, capsys):
    t = np.arange(0, 10.0, 0.002)
    u = np.where((t > 1.0) & (t < 6.0), (t - 1.0) * 0.0305, 0.0)
    u = np.round(u / (10 / 32767)) * (10 / 32767)
    path = tmp_path / "stuck.csv"
    write_csv(_cart_only(t, np.zeros_like(t), u), path)
    assert cli.main([str(path), "--out", str(tmp_path / "o")]) == 2
    line = _error_line(capsys)
    assert line.startswith("identify_fit: error: x+: the ramp reached 0.152 V") and "never broke away" in line


def test_a_rod_that_never_settles_is_refused_with_one_line_and_exit_2(runs, tmp_path, capsys):
    run = runs[SEEDS[0]]
    cart = tmp_path / "cart.csv"
    write_csv(run["cart"], cart)
    t = np.arange(0, 20.0, 0.002)
    count = np.radians(0.05)
    swing = np.round(np.radians(16.0) * np.sin(4.9 * t) / count) * count
    zeros = np.zeros_like(t)
    joint = tmp_path / "joint.csv"
    write_csv(Recording(t=t, x=zeros, y=zeros, theta=swing, phi=swing, u_x=zeros, u_y=zeros, source="undamped"),
              joint)
    assert cli.main([str(cart), str(joint), "--out", str(tmp_path / "o")]) == 2
    line = _error_line(capsys)
    assert line.startswith("identify_fit: error: theta: the rod never settles")


@pytest.fixture(scope="module")
def balancing(runs):
    """The true rig balanced with the identified file: by the default (hybrid) controller at a fixed
    setpoint, and by the model check's excitation (an LQR with a 3 cm multisine setpoint,
    docs/model_check.md section 3)."""
    from ipcs_control.hybrid_controller import HybridController
    from ipcs_identification.model_check import simulated_recordings
    from ipcs_sim.scenario import Scenario
    from ipcs_sim.simulate import simulate

    run = runs[SEEDS[0]]
    scenario = simulated_recordings.balancing_scenario(run["true"], BALANCING_S, SEEDS[0])
    at_rest = Scenario(params=run["true"], initial_state=scenario.initial_state, name="balancing-at-rest")
    hybrid = simulate(HybridController(run["identified"]), at_rest, BALANCING_S, SEEDS[0])
    multisine = simulate(simulated_recordings.LqrBalancer(run["identified"]), scenario, BALANCING_S, SEEDS[0])
    rec = simulated_recordings.recording_from_sim(multisine, run["identified"], source="balancing")
    return run, hybrid, rec


BALANCING_S = 20.0


def test_the_default_controller_balances_the_rig_with_the_identified_file(balancing):
    """Designed from the identified file, on the true (perturbed) rig, from the recording's start within
    0.6 deg: it never leaves the H-inf region and holds the carts at the setpoint."""
    from ipcs_control.design import controller_config

    _, hybrid, _ = balancing
    angles = np.degrees(np.abs(hybrid.true_state[:, 2:4]))
    assert angles.max() < controller_config()["switching"]["hinf_enter_deg"]
    # the last 10 s within the paper's Table VI row of full compensation (ipcs_experiments'
    # data/paper_results.yaml): |x| < 1.4 mm, |y| < 1.2 mm, |theta|, |phi| < 0.1 deg
    last_10_s = hybrid.true_state[hybrid.t >= hybrid.t[-1] - 10.0]
    assert np.abs(last_10_s[:, 0]).max() < 1.4e-3 and np.abs(last_10_s[:, 1]).max() < 1.2e-3
    assert np.degrees(np.abs(last_10_s[:, 2:4])).max() < 0.1


def test_the_model_check_finds_nothing_left_with_the_identified_file(balancing):
    from ipcs_identification.model_check.analysis import check

    run, _, rec = balancing
    assert check(rec, run["identified"]).chosen is None


def test_the_model_check_names_a_cause_with_the_papers_file_on_the_same_recording(balancing):
    from ipcs_identification.model_check.analysis import check

    _, _, rec = balancing
    assert check(rec, load_rig_params()).chosen is not None
