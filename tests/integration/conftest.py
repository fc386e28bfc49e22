"""Integration tests: real processes from the installed workspace, real DDS, real CAN.

Each test gets its own ROS domain (an exclusive lease) and its own CAN hub port,
so no test can talk to another test's nodes. DDS stays on loopback.
"""

import os
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
INSTALL = ROOT / "ros2_ws" / "install"

if not (INSTALL / "setup.bash").exists() or "ipcs_msgs" not in os.environ.get("AMENT_PREFIX_PATH", ""):
    pytest.exit("integration tests need the built workspace in the environment: run them through `make test`",
                returncode=3)

from ipcs_bringup.processes import DomainLease, ProcessGroup, ros_environment  # noqa: E402

# Helpers shared by test modules (harness.py) import as plain modules: --import-mode=importlib does not put
# this directory on sys.path.
HERE = str(Path(__file__).resolve().parent)
if HERE not in sys.path:
    sys.path.insert(0, HERE)


@pytest.fixture
def domain():
    lease = DomainLease()
    yield lease.domain_id
    lease.release()


@pytest.fixture
def ros_env(domain, monkeypatch):
    env = ros_environment(domain)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION"):
        monkeypatch.setenv(key, env[key])
    return env


@pytest.fixture
def processes(ros_env, tmp_path):
    group = ProcessGroup(env=ros_env, log_dir=tmp_path / "logs")
    yield group
    group.stop_all()


@pytest.fixture
def python():
    return sys.executable


def require_tool(name):
    if shutil.which(name) is None:
        pytest.fail(f"{name} is required on PATH")


@pytest.fixture
def probe(ros_env):
    """probe(**kwargs) -> a harness.Probe in this test's domain; all are closed at the end of the test."""
    from harness import Probe

    probes = []

    def make(**kwargs):
        probes.append(Probe(**kwargs))
        return probes[-1]

    yield make
    for p in probes:
        p.close()
