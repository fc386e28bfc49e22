"""tools/run_tests.sh (what `make test` runs) stops every pass at Ctrl-C, as a terminal sends it.

One pass runs in the background beside the others (the unit pass). A plain `command &` of a non-interactive
bash starts with SIGINT ignored, and Python then installs no KeyboardInterrupt handler: Ctrl-C stopped the
foreground pass but left the background one, and whatever its tests had started, running. Here the script runs
on a small tree of its own (one test per pass) in a session of its own; SIGINT goes to that whole process group,
as a terminal sends it.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

WAITING_TEST = '''
import os, time
from pathlib import Path

import pytest


@pytest.fixture
def marks():
    Path(os.environ["RUN_TESTS_MARKS"], "{name}.pid").write_text(str(os.getpid()))
    yield
    Path(os.environ["RUN_TESTS_MARKS"], "{name}.torn-down").write_text("")


def test_waits(marks):
    time.sleep(120)
'''


# tools/run_tests.sh as a terminal starts it: SIGINT at its default. Where this test runs (an xdist worker) SIGINT
# is ignored, and a shell that starts with a signal ignored can never take it back.
FROM_A_TERMINAL = ("import os, signal; signal.signal(signal.SIGINT, signal.SIG_DFL); "
                   "os.execvp('bash', ['bash', 'tools/run_tests.sh'])")


def _tree(root: Path) -> None:
    (root / "tools").mkdir()
    shutil.copy2(ROOT / "tools" / "run_tests.sh", root / "tools" / "run_tests.sh")
    (root / "tests").mkdir()
    (root / "tests" / "test_realtime.py").write_text(
        "import pytest\n\n\n@pytest.mark.realtime\ndef test_quick():\n    pass\n")
    (root / "tests" / "test_lockstep.py").write_text(WAITING_TEST.format(name="lockstep"))
    (root / "ros2_ws" / "src").mkdir(parents=True)
    (root / "ros2_ws" / "src" / "test_unit.py").write_text(WAITING_TEST.format(name="unit"))
    (root / "pytest.ini").write_text("[pytest]\nmarkers =\n    realtime: in real time\n")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_ctrl_c_stops_the_unit_and_the_lockstep_pass_and_runs_their_teardowns(tmp_path):
    tree, marks = tmp_path / "tree", tmp_path / "marks"
    tree.mkdir()
    marks.mkdir()
    _tree(tree)
    env = dict(os.environ, RUN_TESTS_MARKS=str(marks), IPCS_TEST_WORKERS="0")
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    script = subprocess.Popen([sys.executable, "-c", FROM_A_TERMINAL], cwd=tree, env=env, start_new_session=True,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60.0
        pids = {}
        while time.monotonic() < deadline and len(pids) < 2:
            for name in ("unit", "lockstep"):
                path = marks / f"{name}.pid"
                if name not in pids and path.exists() and path.read_text():
                    pids[name] = int(path.read_text())
            time.sleep(0.1)
        assert len(pids) == 2, f"the two passes did not both start within 60 s (started: {sorted(pids)})"
        os.killpg(script.pid, signal.SIGINT)
        try:
            output, _ = script.communicate(timeout=30.0)
        except subprocess.TimeoutExpired:
            pytest.fail("tools/run_tests.sh was still running 30 s after SIGINT; still alive: "
                        f"{[name for name, pid in pids.items() if _alive(pid)]}")
        assert script.returncode != 0, f"an interrupted run exited 0:\n{output[-2000:]}"
        for name, pid in pids.items():
            assert not _alive(pid), f"the {name} pass's pytest (pid {pid}) outlived the script"
            assert (marks / f"{name}.torn-down").exists(), f"the {name} pass's fixture was not torn down"
    finally:
        if script.poll() is None:
            os.killpg(script.pid, signal.SIGKILL)
            script.wait()
