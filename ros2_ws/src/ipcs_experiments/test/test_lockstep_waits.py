"""In every lockstep run of the suite the rig waits for the driver longer than the driver waits for its controller."""

from ipcs_bringup.suite import LOCKSTEP_RIG_ANSWER_TIMEOUT_S, node_spec
from ipcs_experiments import fullstack, identification


def test_the_rig_outlasts_the_drivers_wait_in_the_experiments_and_the_identification():
    rig = dict(node_spec("rig", "lockstep", None, params_files=()).parameters)
    assert rig["lockstep_timeout_s"] == LOCKSTEP_RIG_ANSWER_TIMEOUT_S
    # with a margin for the driver's own work after its wait ran out
    assert rig["lockstep_timeout_s"] >= 2 * max(fullstack.LOCKSTEP_ANSWER_TIMEOUT_S, identification.ANSWER_TIMEOUT_S)


def test_an_override_still_wins():
    rig = dict(node_spec("rig", "lockstep", None, params_files=(), overrides={"lockstep_timeout_s": 5.0}).parameters)
    assert rig["lockstep_timeout_s"] == 5.0
