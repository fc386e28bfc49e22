"""The model_check command: outputs on good data, one clear line and exit code 2 on bad data."""

import contextlib
import io
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ipcs_identification.model_check import data, simulated_recordings
from ipcs_identification.model_check.cli import main
from ipcs_model.params import load_rig_params
from ipcs_sim.simulate import simulate

P = load_rig_params()
FULL = ["t", "x", "y", "theta", "phi", "u_x", "u_y"]
# The rack-and-pinion data set travels with the package (data/rack_pinion_friction).
REAL = Path(__file__).resolve().parents[1] / "data" / "rack_pinion_friction"


@pytest.fixture(scope="module")
def offset_csv(tmp_path_factory):
    """A 20 s balancing recording of a rig whose X DAC reads 60 mV high."""
    truth = P.with_changes(imperfections=replace(P.imperfections, x=replace(P.imperfections.x, dac_offset_v=0.06)))
    scenario = simulated_recordings.balancing_scenario(truth, 20.0, 5)
    result = simulate(simulated_recordings.LqrBalancer(P), scenario, 20.0, 5)
    path = tmp_path_factory.mktemp("rec") / "offset.csv"
    data.write_csv(simulated_recordings.recording_from_sim(result, P), path)
    return path


@pytest.fixture(scope="module")
def offset_report(offset_csv, tmp_path_factory):
    """One run of the command on the offset recording: (exit code, output directory, its stderr).
    Both tests below read it (the second checks again against the extended model it wrote)."""
    out = tmp_path_factory.mktemp("report") / "out"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main([str(offset_csv), "--out", str(out)])
    return rc, out, err.getvalue()


def test_report_names_the_cause_and_writes_everything(offset_report):
    rc, out, err = offset_report
    assert rc == 0
    d = json.loads((out / "report.json").read_text())
    assert set(d) >= {"cause", "axis", "parameters", "gain", "candidates"}
    assert set(d["gain"]) >= {"metric", "before", "after", "reduction"}
    assert all({"cause", "score"} <= set(c) for c in d["candidates"])
    assert (d["cause"], d["axis"]) == ("dac_offset", "x")
    # the near-equivalent explanations are flagged among the candidates and named in the report
    flagged = {(c["cause"], c["axis"]) for c in d["candidates"] if c["near_equivalent_to_chosen"]}
    assert flagged == {(c["cause"], c["axis"]) for c in d["near_equivalent"]}
    assert d["parameters"]["offset_v"] == pytest.approx(0.06, rel=0.1)
    assert d["gain"]["after"] < d["gain"]["before"]
    for name in ("report.md", "residuals_before_after.png", "friction_velocity_map.png", "cause_evidence.png"):
        assert (out / name).stat().st_size > 0, name
    extended = load_rig_params(out / d["extended_params"])
    assert extended.imperfections.x.dac_offset_v == pytest.approx(d["parameters"]["offset_v"])
    assert "dac_offset" in (out / "report.md").read_text()
    assert "verdict: dac_offset" in err          # progress goes to stderr


def test_checking_against_the_extended_model_finds_nothing_left(offset_csv, offset_report, tmp_path):
    rc, first, _ = offset_report
    assert rc == 0
    second = tmp_path / "b"
    assert main([str(offset_csv), "--params", str(first / "extended_params.yaml"), "--out",
                 str(second), "--quiet"]) == 0
    assert json.loads((second / "report.json").read_text())["cause"] == "none"


def _one_error_line(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("model_check: error:") and match in err[0], err
    assert "Traceback" not in err[0]


def made(seconds):
    t = np.arange(int(seconds * 500)) / 500.0
    waves = [0.01 * np.sin(2 * np.pi * f * t) for f in (0.3, 0.5, 0.7, 1.1, 1.3, 1.7)]
    return data.Recording(t, *waves[:4], *waves[4:], source="made")


def _csv(tmp_path, mutate=None, names=FULL, seconds=6.0):
    rec = made(seconds)
    rows = np.column_stack([getattr(rec, n) for n in names])
    if mutate:
        mutate(rows)
    path = tmp_path / "bad.csv"
    np.savetxt(path, rows, delimiter=",", header=",".join(names), comments="")
    return str(path)


def test_bad_input_missing_columns(tmp_path, capsys):
    _one_error_line(capsys, [_csv(tmp_path, names=["t", "x", "y", "u_x"]), "--out", str(tmp_path)], "u_y")


def test_bad_input_non_uniform_time(tmp_path, capsys):
    def gap(rows):
        rows[700:, 0] += 0.01
    _one_error_line(capsys, [_csv(tmp_path, gap), "--out", str(tmp_path)], "not uniformly sampled")


def test_bad_input_non_monotonic_time(tmp_path, capsys):
    def back(rows):
        rows[900, 0] = rows[800, 0]
    _one_error_line(capsys, [_csv(tmp_path, back), "--out", str(tmp_path)], "not increasing")


def test_bad_input_nan(tmp_path, capsys):
    def hole(rows):
        rows[1234, 6] = np.nan
    _one_error_line(capsys, [_csv(tmp_path, hole), "--out", str(tmp_path)], "NaN")


def test_bad_input_too_short(tmp_path, capsys):
    _one_error_line(capsys, [_csv(tmp_path, seconds=3.0), "--out", str(tmp_path)], "too short")


def test_bad_input_rod_lying_on_its_stop(tmp_path, capsys):
    def fallen(rows):
        rows[:, 3] = np.radians(P.pendulum.stop_angle_deg)
    _one_error_line(capsys, [_csv(tmp_path, fallen, seconds=8.0), "--out", str(tmp_path)], "mechanical stop")


def test_bad_input_bag_without_the_topics(tmp_path, capsys):
    bag = data.write_bag(made(5.0), tmp_path / "bag", topics=("/ipcs/state",))
    _one_error_line(capsys, [str(bag), "--out", str(tmp_path / "o")], "/ipcs/command")


def test_bad_input_missing_file_and_bad_params(tmp_path, capsys):
    _one_error_line(capsys, [str(tmp_path / "none.csv")], "no such file")
    bad = tmp_path / "p.yaml"
    bad.write_text("gravity_m_s2: -1\n")
    _one_error_line(capsys, [_csv(tmp_path), "--params", str(bad)], "gravity_m_s2")


def test_python_dash_m_runs_the_same_command(tmp_path):
    run = subprocess.run([sys.executable, "-m", "ipcs_identification.model_check", str(tmp_path / "x.csv")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and run.stderr.strip().startswith("model_check: error:")
    assert "Traceback" not in run.stderr


@pytest.mark.skipif(not REAL.is_dir(), reason="the rack-and-pinion data set is not on this machine")
def test_friction_map_mode_on_real_data(tmp_path):
    out = tmp_path / "fm"
    assert main([str(REAL), "--out", str(out), "--quiet"]) == 0      # detected without --friction-map
    d = json.loads((out / "report.json").read_text())
    assert d["mode"] == "friction_map"
    g = d["gain"]
    assert g["reduction"] == pytest.approx(1 - g["after"] / g["before"])
    assert (out / "friction_velocity_map.png").stat().st_size > 0
    assert "Coulomb + viscous" in (out / "report.md").read_text()
