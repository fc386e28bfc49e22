"""Test-wide set-up: the ROS-free core libraries import from the source tree.

Integration tests (tests/integration) run the installed workspace instead; see
tests/integration/conftest.py.
"""

import sys
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "ros2_ws" / "src"
for package in ("ipcs_model", "ipcs_control", "ipcs_driver", "ipcs_sim"):
    path = str(SRC / package)
    if path not in sys.path:
        sys.path.insert(0, path)
