#!/usr/bin/env python3
"""Apply each mutation listed in issue #17 by hand, run the unit test named to kill it, and restore the source.

Every entry is one textual change in one source file (the original text must occur exactly once) and the
pytest node that must fail with it. The unmutated tests run first and must pass. The source is put back
byte for byte after each run, also on an interrupt. Each run puts the package's source directory first on
PYTHONPATH, so the mutated file is the one imported (the colcon build holds copies).

Usage: ``python tools/mutation_checklist.py`` (from a shell with ``source tools/env.sh``); prints one line per
mutation, exit 0 when every mutation is killed, 1 when one survives, 2 on a bad entry.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "ros2_ws" / "src"

# (what the issue calls it, package, file under the package, original text, mutated text, killing test)
CHECKLIST = [
    ("safety: back-stop watchdog `>` -> `>=`", "ipcs_driver", "ipcs_driver/safety.py",
     "if t - self._last_command_t > c.watchdog_s:", "if t - self._last_command_t >= c.watchdog_s:",
     "test/test_safety_boundaries.py::test_back_stop_watchdog_holds_at_exactly_the_watchdog_and_trips_just_after"),
    ("safety: sample timeout one sample late", "ipcs_driver", "ipcs_driver/safety.py",
     "elif t - self._last_sample_t > c.sample_timeout_s:",
     "elif t - self._last_sample_t > c.sample_timeout_s + c.params.sample_time_s:",
     "test/test_safety_boundaries.py::test_sample_timeout_holds_at_exactly_the_timeout_and_trips_just_after"),
    ("safety: `position_limit_m[0]` for both axes", "ipcs_driver", "ipcs_driver/safety.py",
     "if abs(s[i]) > c.position_limit_m[i]:", "if abs(s[i]) > c.position_limit_m[0]:",
     "test/test_safety_boundaries.py::test_each_axis_trips_at_its_own_soft_limit"),
    ("protocol: sign extension `w >= half` -> `w > half`", "ipcs_card", "ipcs_card/protocol.py",
     "w - mod if w >= half else w", "w - mod if w > half else w",
     "test/test_golden_frames.py::test_first_sample_reads_the_extreme_24_bit_counts_as_signed"),
    ("protocol: sample-gap limit one smaller", "ipcs_card", "ipcs_card/protocol.py",
     "if delta > max_gap + 1:", "if delta > max_gap:",
     "test/test_golden_frames.py::test_sample_gap_is_accepted_up_to_max_sample_gap_lost_and_refused_one_beyond"),
    ("protocol: DAC range check dropped for Y", "ipcs_card", "ipcs_card/protocol.py",
     "max(abs(dac_x), abs(dac_y)) > c.dac_code_limit", "abs(dac_x) > c.dac_code_limit",
     "test/test_golden_frames.py::test_card_refuses_dac_code_minus_32768_on_either_axis"),
    ("controller: lower force clamp removed", "ipcs_control", "ipcs_control/hybrid_controller.py",
     "total = min(limit, max(-limit, law_force[i] + tustin[i] + dob_applied[i] + dither[i]))",
     "total = min(limit, law_force[i] + tustin[i] + dob_applied[i] + dither[i])",
     "test/test_hybrid_law_boundaries.py::test_fl_forces_clamp_at_each_axis_own_limit_on_both_signs"),
    ("LSDP: feed-through sign flipped", "ipcs_control", "ipcs_control/lsdp.py",
     "Dd = -D.T", "Dd = D.T",
     "test/test_lsdp_feedthrough.py::test_central_controller_with_feedthrough_stabilises_and_achieves_gamma"),
    ("DOB: delay comparison `>` -> `>=`", "ipcs_control", "ipcs_control/dob.py",
     "if len(pending) > self.command_delay_samples else 0.0",
     "if len(pending) >= self.command_delay_samples else 0.0",
     "test/test_dob_delay.py::test_compensation_matches_an_independent_zoh_filter_with_the_delayed_force"),
    ("estimator: correction after lost samples changed (steps ignored)", "ipcs_model", "ipcs_model/estimation.py",
     "predicted = self.position + steps * self.dt * self.rate", "predicted = self.position + self.dt * self.rate",
     "test/test_estimation_independent.py::test_lost_samples_with_a_residual_follow_the_predict_correct_arithmetic"),
    ("params: stiction >= Coulomb on one axis only", "ipcs_model", "ipcs_model/params.py",
     "    for axis in AXES:\n        for direction in (\"positive\", \"negative\"):\n            b = raw",
     "    for axis in AXES[:1]:\n        for direction in (\"positive\", \"negative\"):\n            b = raw",
     "test/test_params_boundaries.py::test_stiction_below_coulomb_is_refused_on_every_axis_and_direction"),
    ("params: stiction >= Coulomb in one direction only", "ipcs_model", "ipcs_model/params.py",
     "for direction in (\"positive\", \"negative\"):\n            b = raw",
     "for direction in (\"positive\",):\n            b = raw",
     "test/test_params_boundaries.py::test_stiction_below_coulomb_is_refused_on_every_axis_and_direction"),
    ("params: input-delay limit raised tenfold", "ipcs_model", "ipcs_model/params.py",
     "if delay > 0.1:", "if delay > 1.0:",
     "test/test_params_boundaries.py::test_input_delay_is_allowed_up_to_a_tenth_of_a_second"),
    ("model check: significance test removed", "ipcs_identification",
     "ipcs_identification/model_check/analysis.py", "if not significant(c):", "if False:",
     "test/test_model_check_decision_rule.py::test_nothing_significant_means_none_and_no_close_list"),
    ("model check: minimum score removed", "ipcs_identification", "ipcs_identification/model_check/analysis.py",
     "return (c.score >= MIN_SCORE and c.own_reduction", "return (c.own_reduction",
     "test/test_model_check_decision_rule.py::test_each_threshold_is_inclusive_and_the_next_value_below_fails"),
    ("model check: parameter penalty removed", "ipcs_identification", "ipcs_identification/model_check/analysis.py",
     "c.score = 1.0 - c.held_cost / base_cost - 2.0 * c.n_params / n_eff",
     "c.score = 1.0 - c.held_cost / base_cost",
     "test/test_model_check_decision_rule.py::test_the_penalty_is_two_per_parameter_per_independent_sample"),
]


def run_tests(package: str, nodes: list[str]) -> int:
    """pytest's exit code for some nodes of one package, with its source directory first on PYTHONPATH.

    Parameters
    ----------
    package : str
        The package under ros2_ws/src.
    nodes : list[str]
        Test node ids relative to the package directory.

    Returns
    -------
    int
        pytest's exit code (0 passed, 1 a test failed).
    """
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1", PYTEST_DISABLE_PLUGIN_AUTOLOAD="1",
               PYTHONPATH=f"{SRC / package}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return subprocess.call([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *nodes],
                           cwd=SRC / package, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def main() -> int:
    for name, package, path, old, _new, _ in CHECKLIST:
        count = (SRC / package / path).read_text().count(old)
        if count != 1:
            print(f"mutation_checklist: '{name}': the original text occurs {count} times in {package}/{path}",
                  file=sys.stderr)
            return 2
    by_package: dict[str, list[str]] = {}
    for _, package, _, _, _, test in CHECKLIST:
        by_package.setdefault(package, []).append(test)
    for package, tests in by_package.items():
        if run_tests(package, sorted(set(tests))) != 0:
            print(f"mutation_checklist: the unmutated tests of {package} fail", file=sys.stderr)
            return 2
    survived = 0
    for name, package, path, old, new, test in CHECKLIST:
        source = SRC / package / path
        pristine = source.read_bytes()
        try:
            source.write_text(pristine.decode().replace(old, new))
            code = run_tests(package, [test])
        finally:
            source.write_bytes(pristine)
        verdict = "killed" if code == 1 else f"SURVIVED (pytest exit {code})"
        survived += code != 1
        print(f"{name}: {verdict} by {test.rpartition('::')[2] or test}", flush=True)
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
