"""Section 3's identification through the driver (ipcs_experiments.identification), full stack.

The hub, the simulated rig (with a perturbed friction file the sequence does not know), the
driver with its safety on and the recorder run as processes in lockstep; the sequencer in this
process answers the driver's samples. Both sessions are recorded to rosbag2, read back and fitted.
One seed here; three seeds of the same sequence code run in process in
ros2_ws/src/ipcs_identification/test/test_rig_friction_recovery.py.
"""

from __future__ import annotations

import json

import pytest

from ipcs_experiments.identification import run_identification
from ipcs_identification.rig_friction.simulated import perturbed_friction, relative_errors
from ipcs_model.params import dump_rig_params, load_rig_params

# The recorder must keep up with the lockstep run: once, with other jobs on the machine, the joint session's
# bag had a 0.748 s gap and the fit refused it (make test runs the integration tests one at a time).
pytestmark = [pytest.mark.integration, pytest.mark.slow]

SEED = 1


def _misses(errors):
    return {k: round(e, 4) for k, e in errors.items() if abs(e) > (0.25 if "stribeck" in k else 0.10)}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("identify")
    true = perturbed_friction(load_rig_params(), SEED)
    rig_file = out / "true_rig.yaml"
    dump_rig_params(true, rig_file)
    summary = run_identification(out / "run", rig_params_file=str(rig_file), seed=SEED, say=lambda _m: None)
    return true, out / "run", summary


def test_the_ros_experiment_recovers_every_perturbed_parameter(run):
    true, directory, _ = run
    identified = load_rig_params(directory / "identified_params.yaml")
    assert _misses(relative_errors(identified, true)) == {}


def test_the_papers_values_in_place_of_the_fit_fail_the_same_check(run):
    true, _, _ = run
    assert len(_misses(relative_errors(load_rig_params(), true))) >= 10


def test_both_sessions_were_recorded_through_the_driver(run):
    _, directory, summary = run
    for session in ("carts", "joints"):
        assert (directory / session / "rosbag2" / "metadata.yaml").is_file()
    report = json.loads((directory / "report.json").read_text())
    assert report == json.loads(json.dumps(summary))
    assert all(b["breakaways_n"] for b in report["branches"].values())
    assert all(j["half_cycles"] >= 6 for j in report["joints"].values())
