"""Section 3's identification through the driver (ipcs_experiments.identification), full stack.

The simulated rig (with a perturbed friction file the sequence does not know), the driver with
its safety on and the sequencer that answers the driver's samples, composed in one process in
lockstep (ipcs_experiments.sequencer_node), and the recorder in another. Both sessions are recorded
to rosbag2, read back and fitted.
One seed here, on a shorter plan than the CLI's (SHORT_CARTS, SHORT_JOINTS: 86 s simulated instead of
109 s); three seeds of the same sequence code run in process on the default plan in
ros2_ws/src/ipcs_identification/test/test_rig_friction_recovery.py. On the short plan, in process,
seeds 1, 2, 3 recover every parameter with the largest error 3.6 %, 7.2 %, 3.3 % (v_s aside;
measured 2026-12-17, docs/experiments.md).
"""

from __future__ import annotations

import json
import re

import pytest

from ipcs_experiments.identification import run_identification
from ipcs_identification.rig_friction.sequence import CartPlan, JointPlan
from ipcs_identification.rig_friction.simulated import perturbed_friction, relative_errors
from ipcs_model.params import dump_rig_params, load_rig_params

pytestmark = [pytest.mark.integration, pytest.mark.slow]

SEED = 1
# Shorter speed steps and 6 s free oscillations (defaults 0.3 / 1.0 / 1.5 s and 10 s).
SHORT_CARTS = CartPlan(step_s=0.2, max_step_s=0.6, first_step_extra_s=1.0)
SHORT_JOINTS = JointPlan(decay_s=6.0)


def _misses(errors):
    return {k: round(e, 4) for k, e in errors.items() if abs(e) > (0.25 if "stribeck" in k else 0.10)}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("identify")
    true = perturbed_friction(load_rig_params(), SEED)
    rig_file = out / "true_rig.yaml"
    dump_rig_params(true, rig_file)
    summary = run_identification(out / "run", rig_params_file=str(rig_file), seed=SEED, cart_plan=SHORT_CARTS,
                                 joint_plan=SHORT_JOINTS, say=lambda _m: None)
    return true, out / "run", summary


def test_the_ros_experiment_recovers_every_perturbed_parameter(run):
    true, directory, _ = run
    identified = load_rig_params(directory / "identified_params.yaml")
    assert _misses(relative_errors(identified, true)) == {}


def test_the_papers_values_in_place_of_the_fit_fail_the_same_check(run):
    true, _, _ = run
    assert len(_misses(relative_errors(load_rig_params(), true))) >= 10


def test_both_sessions_were_recorded_through_the_driver_without_a_gap(run):
    _, directory, summary = run
    for session in ("carts", "joints"):
        assert (directory / session / "rosbag2" / "metadata.yaml").is_file()
        log = (directory / session / "logs" / "recorder.log").read_text()
        for topic in ("/ipcs/state", "/ipcs/command", "/ipcs/dac"):
            assert re.search(rf"{topic}: 0 samples dropped \(\w+ gaps\), 0 out of order", log), (session, log)
        # lockstep: the driver waited for every answer; the sequencer answers all but the state after its end
        counts = {t: int(n) for t, n in re.findall(r"(/ipcs/\w+) (\d+)", log.split("rosbag2: ", 1)[1].splitlines()[0])}
        assert counts["/ipcs/command"] == counts["/ipcs/state"] - 1, (session, counts)
    report = json.loads((directory / "report.json").read_text())
    assert report == json.loads(json.dumps(summary))
    assert all(b["breakaways_n"] for b in report["branches"].values())
    assert all(j["half_cycles"] >= 6 for j in report["joints"].values())
