"""The model check on the 8 development recordings of an independent simulator of the rig.

The recordings (`../shared/data/independent-recordings/` next to the repository, their planted
effects in its README) come from a simulator that shares no code with this project: its own
Lagrangian, event-located stick-slip, RK4, a 16-bit DAC, balanced by its own LQR or by the suite's
HybridController.  Every one must be named right (both effects of P06), every named cause's
parameter interval must exclude its nominal value, and the report of the two-effect recording must
list both causes and write both into extended_params.yaml.  Skipped, with the reason, where the
shared folder is absent.
"""

import json
from pathlib import Path

import pytest

from ipcs_identification.model_check.analysis import check
from ipcs_identification.model_check.check_report import report_dict, write_report
from ipcs_identification.model_check.data import read_csv
from ipcs_model.params import load_rig_params

REPO = Path(__file__).resolve().parents[4]
RELATIVE = Path("shared") / "data" / "independent-recordings"


def _main_checkout(repo: Path) -> Path:
    """The repository's main checkout (a git worktree's `.git` file names it)."""
    git = repo / ".git"
    if git.is_file():
        gitdir = Path(git.read_text().split("gitdir:", 1)[1].strip())
        return gitdir.parents[2]
    return repo


FOLDER = next((base.parent / RELATIVE for base in (REPO, _main_checkout(REPO))
               if (base.parent / RELATIVE).is_dir()), REPO.parent / RELATIVE)
NOMINAL = load_rig_params()
TOLERANCE = 0.25
# file -> [(cause, axis, main parameter, planted value)], from the folder's README.
PLANTED = {
    "P01": [],
    "P02": [],
    "P03": [("cogging", "y", "amplitude_n", 0.8), ("cogging", "y", "period_m", 0.005)],
    "P04": [("dac_deadzone", "y", "width_v", 0.1)],
    "P05": [("servo_gain", "x", "gain_ratio", 1.1)],
    "P06": [("input_delay", "both", "delay_s", 0.002), ("cable_spring", "y", "k_n_per_m", 40.0)],
    "P07": [("viscous", "x", "td_n_s_per_m", 0.5 * (16.78 + 19.46))],
    "P08": [("encoder_offset", "phi", "phi_offset_rad", 0.003)],
}
# Judged as the change from nominal (a ratio of 1.1 is within 25 % of 1.0: the value alone proves little).
DEVIATION = {"gain_ratio": 1.0, "td_n_s_per_m": None}

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not FOLDER.is_dir(), reason=f"the development recordings are not here: {FOLDER}")]


# The recordings checked together in one module fixture: those one test looks at side by side (the
# evidence test compares P03 and P04 with the clean P01) share one.  The others get one each, so that
# pytest-xdist (the root conftest groups the tests of a shared fixture) spreads the recordings over its
# workers instead of checking all 8 in one.  Every test uses exactly one of these fixtures.
CHECKED_TOGETHER = (("P01", "P03", "P04"), ("P02",), ("P05",), ("P06",), ("P07",), ("P08",))


def _checked_fixture(names: tuple[str, ...]):
    @pytest.fixture(scope="module", name="checked_" + "_".join(names))
    def checked():
        """These recordings checked once for the module, by name."""
        return {name: check(read_csv(FOLDER / f"{name}.csv.gz"), NOMINAL) for name in names}
    return checked


for _names in CHECKED_TOGETHER:
    globals()["checked_" + "_".join(_names)] = _checked_fixture(_names)


def _nominal(name: str, axis: str) -> float | None:
    if name == "td_n_s_per_m":
        return NOMINAL.nominal_viscous(axis)
    return DEVIATION.get(name)


def assert_named_right(name: str, result) -> None:
    """The planted causes, and only they, are named, each main parameter within TOLERANCE of the planted value."""
    named = {(c.cause, c.axis): c for c in result.named}
    expected = {(cause, axis) for cause, axis, _, _ in PLANTED[name]}
    note = f"{name}: named {[c.label for c in result.named]}, planted {sorted(expected)}"
    assert set(named) == expected, note
    for cause, axis, key, planted in PLANTED[name]:
        found = named[(cause, axis)].values[key]
        base = _nominal(key, axis if axis != "both" else "x")
        if base is not None:
            found, planted = found - base, planted - base
        assert found == pytest.approx(planted, rel=TOLERANCE), f"{note}: {key} {found:.4g}, planted {planted:.4g}"


def assert_intervals_exclude_nominal(name: str, result) -> None:
    """A named cause whose interval contains its nominal value would be a bug."""
    assert result.named or not PLANTED[name], f"{name}: no cause named"
    for c in result.named:
        assert c.intervals, f"{name}: {c.label} named without an interval"
        assert any(not (ci["low"] <= ci["nominal"] <= ci["high"]) for ci in c.intervals.values()), \
            f"{name}: {c.label} named although its intervals {c.intervals} contain the nominal value"


def assert_checked_right(name: str, checked: dict) -> None:
    """The check of recording `name` (from its fixture's `checked`) names it right, every interval off nominal."""
    assert_named_right(name, checked[name])
    assert_intervals_exclude_nominal(name, checked[name])


# One test per recording (each with its own fixture: see above): named right, and every named cause's
# interval excludes its nominal value.
def test_p01_clean_is_named_right(checked_P01_P03_P04):
    assert_checked_right("P01", checked_P01_P03_P04)


def test_p02_clean_under_the_hybrid_controller_is_named_right(checked_P02):
    assert_checked_right("P02", checked_P02)


def test_p03_cogging_on_y_is_named_right_with_its_interval_off_nominal(checked_P01_P03_P04):
    assert_checked_right("P03", checked_P01_P03_P04)


def test_p04_dac_dead_zone_on_y_is_named_right_with_its_interval_off_nominal(checked_P01_P03_P04):
    assert_checked_right("P04", checked_P01_P03_P04)


def test_p05_servo_gain_on_x_is_named_right_with_its_interval_off_nominal(checked_P05):
    assert_checked_right("P05", checked_P05)


def test_p06_input_delay_and_cable_spring_are_both_named_right_with_intervals_off_nominal(checked_P06):
    assert_checked_right("P06", checked_P06)


def test_p07_viscous_on_x_is_named_right_with_its_interval_off_nominal(checked_P07):
    assert_checked_right("P07", checked_P07)


def test_p08_phi_encoder_offset_is_named_right_with_its_interval_off_nominal(checked_P08):
    assert_checked_right("P08", checked_P08)


def test_every_development_recording_has_its_test_and_its_check():
    assert set(PLANTED) == {name.split("_")[1].upper() for name in globals() if name.startswith("test_p0")}
    assert sorted(PLANTED) == sorted(name for names in CHECKED_TOGETHER for name in names)


def test_two_effects_are_both_reported_ranked_and_both_in_the_extended_model(checked_P06, tmp_path):
    result = checked_P06["P06"]
    d = write_report(result, tmp_path, "P06.csv.gz")
    on_disk = json.loads((tmp_path / "report.json").read_text())
    assert on_disk["causes"] == json.loads(json.dumps(d["causes"]))
    causes = [(c["cause"], c["axis"]) for c in d["causes"]]
    assert sorted(causes) == [("cable_spring", "y"), ("input_delay", "both")], causes
    gains = [c["gain"]["before"] - c["gain"]["after"] for c in d["causes"]]
    assert gains == sorted(gains, reverse=True)
    for c in d["causes"]:
        key = c["main_parameter"]
        assert c["parameters_ci"][key]["excludes_nominal"], c
    extended = load_rig_params(tmp_path / "extended_params.yaml")
    assert extended.imperfections.input_delay_s == pytest.approx(0.002, rel=TOLERANCE)
    assert extended.imperfections.y.cable_spring_n_per_m == pytest.approx(40.0, rel=TOLERANCE)


def test_report_json_carries_the_interval_of_the_named_parameter(checked_P05):
    d = report_dict(checked_P05["P05"], "P05.csv.gz")
    ci = d["parameters_ci"]["gain_ratio"]
    assert ci["low"] < d["parameters"]["gain_ratio"] < ci["high"]
    assert ci["nominal"] == 1.0 and ci["excludes_nominal"]
    # The interval is a real uncertainty: the block estimates spread, and the planted value is inside.
    assert ci["block_spread"] > 0 and ci["low"] <= 1.1 <= ci["high"]


def test_the_evidence_shows_the_dead_zone_near_0_v_and_the_cogging_in_position(checked_P01_P03_P04):
    """report.json's evidence: P04's Y dead zone is a negative odd step of the residual near 0 V (the drive
    makes less force than commanded on both sides), P03's Y cogging a position-domain peak at its 5 mm;
    the clean P01 shows neither."""
    ev = {name: report_dict(result, name)["evidence"] for name, result in checked_P01_P03_P04.items()}
    dead = ev["P04"]["near_zero_command"]["y"]
    assert dead["step_n"] < -5.0 * dead["step_se_n"], dead
    clean = ev["P01"]["near_zero_command"]["y"]
    assert abs(clean["step_n"]) < 3.0 * clean["step_se_n"], clean
    cogging = ev["P03"]["position_spectrum"]["y"]
    assert cogging["peak_period_m"] == pytest.approx(0.005, rel=0.05) and cogging["peak_over_floor"] > 5.0, cogging
    assert ev["P01"]["position_spectrum"]["y"]["peak_over_floor"] < 5.0, ev["P01"]["position_spectrum"]["y"]
