"""In every lockstep run of the suite the rig waits for the driver longer than the driver waits for its controller."""

import yaml

from ipcs_bringup.suite import LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S, LOCKSTEP_RIG_ANSWER_TIMEOUT_S, node_spec
from ipcs_experiments import definitions, fullstack, identification


def test_the_rig_outlasts_the_drivers_wait_in_the_experiments_and_the_identification(tmp_path):
    experiments_driver = yaml.safe_load(fullstack.overlay_files(definitions.shift(), tmp_path)["driver"][0].read_text())
    driver_wait = experiments_driver["/**"]["ros__parameters"]["lockstep_controller_timeout_s"]
    assert driver_wait == LOCKSTEP_DRIVER_ANSWER_TIMEOUT_S
    rig = dict(node_spec("rig", "lockstep", None, params_files=()).parameters)
    assert rig["lockstep_timeout_s"] == LOCKSTEP_RIG_ANSWER_TIMEOUT_S
    # with a margin for the driver's own work after its wait ran out
    assert rig["lockstep_timeout_s"] >= 2 * max(driver_wait, identification.ANSWER_TIMEOUT_S)


def test_an_override_still_wins():
    rig = dict(node_spec("rig", "lockstep", None, params_files=(), overrides={"lockstep_timeout_s": 5.0}).parameters)
    assert rig["lockstep_timeout_s"] == 5.0
