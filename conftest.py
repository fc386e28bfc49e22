"""How `make test` spreads the suite over pytest-xdist workers (tools/run_tests.sh runs `-n 2 --dist loadgroup`).

Tests that share a module- or class-scoped fixture (one simulation or one running stack checked by several
tests) must run in the same worker, or the fixture is built once per worker. Each such set becomes one
`xdist_group`; every other test is scheduled on its own, so the long files spread over both workers instead of
one file holding a worker for minutes.

The integration tests (tests/) that run real processes in real time (a recorder that must keep up, a
watchdog, a graph that must settle) are marked `realtime`: tools/run_tests.sh runs them one at a time with no
stack of ours beside them (the unit tests, ROS-free, run beside them at nice 19). The others, in LOCKSTEP_SAFE,
run in lockstep or in process, where a slower machine changes how long a run takes, not what it gives (the
answer timeouts they depend on are hang guards of 2-30 s, or their assertions are physical properties; the
killed-controller test keeps 0.2 s, below); they
run afterwards on two workers (IPCS_LOCKSTEP_WORKERS=0: one at a time). On 2026-12-17, before the experiments'
conductor ran at SCHED_FIFO with an events executor, two lockstep workers with one core busy once made the rapid
shift's conductor send a setpoint after its sample. Tried and dropped on 2026-12-17: the real-time tests in one
xdist group beside a worker of lockstep runs. With one core busy each fresh-clone run then failed another
real-time test (the driver not armed within 20 s, a parameter service not answering within 10 s), and at nice
+10 the lockstep runs starved beside the busy core (19 min 23 s).
"""

from __future__ import annotations

import pytest

SHARED_SCOPES = ("module", "class")
INTEGRATION = "tests/integration/"
# Node-id prefixes of the integration tests that may run beside another test (see the module docstring).
LOCKSTEP_SAFE = (
    "tests/integration/test_experiments.py::",        # composed lockstep (timeouts 2 s) or in process
    "tests/integration/test_identification.py::",     # lockstep; the sequencer's answer is waited for
    "tests/integration/test_composed.py::",           # two lockstep runs compared sample by sample, timeouts 2 s
    "tests/integration/test_catch_on_stack.py::",     # composed lockstep, as the experiments
    "tests/integration/test_rig_driver.py::test_lockstep_runs_are_reproducible_for_a_seed",
    "tests/integration/test_rig_driver.py::test_driver_reports_the_rig_state_exactly",
    "tests/integration/test_rig_driver.py::test_stiction_holds_the_cart_still_on_the_stop",
    "tests/integration/test_rig_driver.py::test_constant_force_moves_the_cart_as_the_plant_model_predicts",
    "tests/integration/test_rig_driver.py::test_malformed_frames_are_rejected_counted_and_survived",
    "tests/integration/test_faults.py::test_five_percent_of_commands_dropped",
    # keeps the driver's 0.2 s answer timeout (it paces the samples after the kill); the test reads the zero's
    # tick from the commands the controller did send, and holds no other sample to a tick
    "tests/integration/test_faults.py::test_a_killed_controller_leaves_0_v",
    "tests/integration/test_faults.py::test_a_thousand_fuzzed_frames",
    "tests/integration/test_faults.py::test_nan_inf_and_huge_commands",
    "tests/integration/test_faults.py::test_one_stray_sample_frame",
    "tests/integration/test_run_tests_script.py::",   # tools/run_tests.sh on a tree of its own; no stack
)


def runs_in_real_time(nodeid: str) -> bool:
    """An integration test that must not share the machine with another real-time test."""
    return nodeid.startswith(INTEGRATION) and not nodeid.startswith(LOCKSTEP_SAFE)


def _shared_fixtures(item) -> set[str]:
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return set()
    return {name for name, defs in info.name2fixturedefs.items() if defs and defs[-1].scope in SHARED_SCOPES}


def _groups(items) -> dict[int, str]:
    """Item index -> group name, for the items linked to another item by a shared fixture of their module."""
    parent = list(range(len(items)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    first_user: dict[tuple[str, str], int] = {}
    for index, item in enumerate(items):
        for name in sorted(_shared_fixtures(item)):
            key = (str(item.path), name)
            if key in first_user:
                # The smaller index becomes the root: every worker, whatever its set order, names a group
                # after the same (first) item, or xdist sees different collections in its workers.
                a, b = root(index), root(first_user[key])
                parent[max(a, b)] = min(a, b)
            else:
                first_user[key] = index
    sizes: dict[int, int] = {}
    for index in range(len(items)):
        sizes[root(index)] = sizes.get(root(index), 0) + 1
    # No brackets in a group name: xdist splits the `@group` suffix off after the last "]".
    return {index: items[root(index)].nodeid.translate(str.maketrans("[]@", "()_"))
            for index in range(len(items)) if sizes[root(index)] > 1}


@pytest.hookimpl(wrapper=True)
def pytest_collection_modifyitems(config, items):
    # Marked before every other implementation runs: xdist's own turns the marks into the node ids'
    # `@group` suffix. In an xdist worker, `--dist loadgroup` shows as option.loadgroup.
    for item in items:
        if runs_in_real_time(item.nodeid):
            item.add_marker(pytest.mark.realtime)
    if getattr(config.option, "loadgroup", False):
        for index, group in _groups(items).items():
            items[index].add_marker(pytest.mark.xdist_group(name=group))
    return (yield)
