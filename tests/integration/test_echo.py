"""`ros2 topic echo|hz` (the suite's echo tool) against a publisher in another process."""

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.integration

MSG_FILE = Path(__file__).resolve().parents[2] / "ros2_ws" / "src" / "ipcs_msgs" / "msg" / "PendulumState.msg"

# Publishes one fixed PendulumState at RATE Hz on /ipcs/state with the driver's QoS, until stopped.
PUBLISHER = """
import sys, time
import rclpy
from rclpy.qos import qos_profile_sensor_data
from ipcs_msgs.msg import PendulumState
rate, seconds = float(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("state_publisher")
publisher = node.create_publisher(PendulumState, "/ipcs/state", qos_profile_sensor_data)
msg = PendulumState(sample_counter=4242, x=0.0125, y=-0.02, theta=0.0523, phi=-0.0175, x_dot=0.1, y_dot=-0.2,
                    theta_dot=0.3, phi_dot=-0.4, x_counts=10000, y_counts=-16000, theta_counts=60, phi_counts=-20,
                    driver_state=PendulumState.DRIVER_ARMED)
msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = 12, 345000000, "rig"
start = time.monotonic()
i = 0
try:
    while time.monotonic() - start < seconds:
        publisher.publish(msg)
        i += 1
        delay = start + i / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
except KeyboardInterrupt:
    pass
"""

EXPECTED = {"header": {"stamp": {"sec": 12, "nanosec": 345000000}, "frame_id": "rig"}, "sample_counter": 4242,
            "x": 0.0125, "y": -0.02, "theta": 0.0523, "phi": -0.0175, "x_dot": 0.1, "y_dot": -0.2,
            "theta_dot": 0.3, "phi_dot": -0.4, "x_counts": 10000, "y_counts": -16000, "theta_counts": 60,
            "phi_counts": -20, "driver_state": 2}


def msg_field_names(path: Path) -> list[str]:
    """Field names in the .msg file, in order (constants and comments skipped)."""
    names = []
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line and "=" not in line:
            names.append(line.split()[1])
    return names


def start_publisher(processes, rate, seconds):
    return processes.start("publisher", [sys.executable, "-c", PUBLISHER, str(rate), str(seconds)])


def test_once_prints_the_message_as_yaml(processes, ros_env):
    start_publisher(processes, 50, 30)
    result = subprocess.run(["ros2", "topic", "echo", "/ipcs/state", "--once"], env=ros_env, capture_output=True,
                            text=True, timeout=20)
    assert result.returncode == 0, result.stderr
    document = result.stdout.split("\n---", 1)[0]
    printed = yaml.safe_load(document)
    assert list(printed) == msg_field_names(MSG_FILE)
    assert printed == EXPECTED
    assert result.stdout.rstrip().endswith("---") and result.stdout.count("---") == 1


def test_hz_reports_the_publishing_rate(processes, ros_env):
    start_publisher(processes, 500, 30)
    result = subprocess.run(["ros2", "topic", "hz", "/ipcs/state", "--duration", "1.5"], env=ros_env,
                            capture_output=True, text=True, timeout=20)
    assert result.returncode == 0, result.stderr
    rates = [float(r) for r in re.findall(r"average rate: ([0-9.]+)", result.stdout)]
    assert rates, result.stdout
    print(f"echo --hz of a 500 Hz publisher: {rates}")
    assert 300 < rates[-1] < 700


def test_missing_topic_is_one_line_and_exit_1(ros_env):
    result = subprocess.run(["ros2", "topic", "echo", "ipcs/nothing_here", "--timeout", "1"], env=ros_env,
                            capture_output=True, text=True, timeout=20)
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == ["echo: error: topic '/ipcs/nothing_here' not found within 1 s"]
    assert result.stdout == ""
