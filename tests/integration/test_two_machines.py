"""DDS between two "machines": two network namespaces joined by a veth pair (issue #14, item 8).

The rig PC (namespace A, 10.231.14.1) runs a state publisher with the driver's topic and QoS; the laptop
(namespace B, 10.231.14.2) runs `ros2 topic echo /ipcs/state --once`. Discovery as docs/multi_machine.md
sets it up: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (multicast on the link), or LOCALHOST plus
ROS_STATIC_PEERS naming the other machine (OFF would disable the peers too). The private addresses exist
only inside the two namespaces, which the test makes and removes. Skipped where namespaces cannot be
made (not root, no `ip`).

Why the fixture waits for both veth ends to be RUNNING (issue 14): a Fast DDS participant takes the
interfaces it finds at its creation and keeps them. Created while its link had no carrier yet (operstate
not UP), the rig PC's participant announced only loopback and never reached the laptop, even after the link
came up: `ros2 topic echo` then waited out its whole timeout and the publisher was stopped by the test
("publisher's context is invalid" is rclpy's answer to the SIGTERM, in passing runs too).
"""

import json
import os
import select
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
SHIM = ROOT / "ros2_ws" / "src" / "ipcs_tools" / "scripts" / "ros2"
RIG_ADDRESS, LAPTOP_ADDRESS = "10.231.14.1", "10.231.14.2"
STARTUP_TIMEOUT_S = 60.0
LINK_UP_TIMEOUT_S = 10.0
# Discovery plus the first sample took 2.0 s (median) and 9.5 s at most in 75 passing runs at load 10-15
# (tcpdump in the laptop namespace: its first SPDP announcement to the first /ipcs/state sample).
DISCOVERY_TIMEOUT_S = 20.0

PUBLISHER = """
import faulthandler
import signal
import sys
import time
faulthandler.register(signal.SIGUSR1)   # the test asks for the stack when the laptop saw nothing
import rclpy
from ipcs_common import names, qos
from ipcs_msgs.msg import PendulumState
rclpy.init()
node = rclpy.create_node(names.DRIVER_NODE, namespace=names.NAMESPACE)
publisher = node.create_publisher(PendulumState, names.relative(names.STATE), qos.SENSOR_DATA)
print("publishing", file=sys.stderr, flush=True)
k = 0
end = time.monotonic() + 90
while time.monotonic() < end:
    publisher.publish(PendulumState(sample_counter=k, theta=0.001 * k))
    k += 1
    time.sleep(0.002)
"""


def run(*command, check=True):
    return subprocess.run(list(command), capture_output=True, text=True, check=check, timeout=30)


def link_state(namespace, device):
    """(operstate, flags, rx packets, tx packets) of `device` in `namespace`."""
    link = json.loads(run("ip", "-n", namespace, "-j", "-s", "link", "show", "dev", device).stdout)[0]
    return link["operstate"], link["flags"], link["stats64"]["rx"]["packets"], link["stats64"]["tx"]["packets"]


def wait_until_running(links, timeout_s):
    """Wait until every (namespace, device) has carrier and operstate UP; the states seen at the end."""
    deadline = time.monotonic() + timeout_s
    while True:
        states = {device: link_state(namespace, device) for namespace, device in links}
        if all(state[0] == "UP" and "LOWER_UP" in state[1] for state in states.values()):
            return states
        if time.monotonic() > deadline:
            pytest.fail(f"the veth pair is not up after {timeout_s:g} s: {states}")
        time.sleep(0.02)


@pytest.fixture
def two_namespaces():
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2's `ip`")
    tag = f"{os.getpid() % 100000}"
    rig, laptop = f"ipcs_rig_{tag}", f"ipcs_laptop_{tag}"
    try:
        run("ip", "netns", "add", rig)
        run("ip", "netns", "add", laptop)
    except subprocess.CalledProcessError as exc:
        for name in (rig, laptop):
            run("ip", "netns", "del", name, check=False)
        pytest.skip(f"cannot create network namespaces here: {exc.stderr.strip()}")
    try:
        run("ip", "link", "add", f"veth_r{tag}", "netns", rig, "type", "veth", "peer", "name", f"veth_l{tag}",
            "netns", laptop)
        links = ((rig, f"veth_r{tag}"), (laptop, f"veth_l{tag}"))
        for (name, device), address in zip(links, (RIG_ADDRESS, LAPTOP_ADDRESS)):
            run("ip", "-n", name, "addr", "add", f"{address}/24", "dev", device)
            run("ip", "-n", name, "link", "set", device, "up")
            run("ip", "-n", name, "link", "set", "lo", "up")
        # As on real machines, DDS starts once the network is up (see the module docstring).
        wait_until_running(links, LINK_UP_TIMEOUT_S)
        yield links
    finally:
        for name in (rig, laptop):
            run("ip", "netns", "del", name, check=False)


# Variables that steer DDS: a "machine" gets exactly the ones docs/multi_machine.md sets, nothing that the
# test process (after a thousand other tests) happens to carry.
DDS_PREFIXES = ("ROS_", "RMW_", "FASTRTPS_", "FASTDDS_", "CYCLONEDDS_")


def environment(domain, **dds):
    env = {k: v for k, v in os.environ.items() if not k.startswith(DDS_PREFIXES)}
    env.update(ROS_DOMAIN_ID=str(domain), RMW_IMPLEMENTATION="rmw_fastrtps_cpp", **dds)
    return env


def read_until(process, line, timeout_s):
    """What `process` wrote to stderr up to and including `line`, or up to the timeout or its exit."""
    text, deadline = "", time.monotonic() + timeout_s
    while time.monotonic() < deadline and not text.endswith(line + "\n"):
        if not select.select([process.stderr], [], [], 0.2)[0]:
            continue
        chunk = process.stderr.readline()
        if not chunk:
            break
        text += chunk
    return text


def on_machine(namespace, *command):
    """`command` in network namespace `namespace`, with a /dev/shm of its own: two machines share no memory,
    and Fast DDS's shared-memory segments of the processes outside (same port numbers, some left behind by
    killed processes) cannot reach into the "machine"."""
    mount_private_shm = 'mount -t tmpfs -o size=64m,mode=1777 ipcs_machine_shm /dev/shm && exec "$@"'
    return ["ip", "netns", "exec", namespace, "sh", "-c", mount_private_shm, "machine", *command]


@pytest.mark.parametrize("discovery", ["subnet", "static_peers"])
def test_state_published_on_the_rig_pc_reaches_the_laptop(two_namespaces, ros_env, discovery):
    (rig, _), (laptop, _) = two_namespaces
    domain = int(ros_env["ROS_DOMAIN_ID"])
    if discovery == "subnet":
        rig_env = laptop_env = environment(domain, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
    else:
        rig_env = environment(domain, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS=LAPTOP_ADDRESS)
        laptop_env = environment(domain, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS=RIG_ADDRESS)
    publisher = subprocess.Popen(on_machine(rig, sys.executable, "-c", PUBLISHER), env=rig_env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        # The rig PC runs before the laptop starts watching (the user's order).
        started = read_until(publisher, "publishing", STARTUP_TIMEOUT_S)
        assert started.endswith("publishing\n"), (started, publisher.poll())
        echo = subprocess.run(on_machine(laptop, str(SHIM), "topic", "echo", "/ipcs/state", "--once",
                                         "--timeout", f"{DISCOVERY_TIMEOUT_S:g}"), env=laptop_env,
                              capture_output=True, text=True, timeout=DISCOVERY_TIMEOUT_S + STARTUP_TIMEOUT_S)
        links = {}
        if echo.returncode != 0:
            # What the next failure needs to name its cause: did packets cross the link, is it up?
            links = {device: link_state(namespace, device) for namespace, device in two_namespaces}
            if publisher.poll() is None:
                publisher.send_signal(signal.SIGUSR1)
                time.sleep(1.0)
        publisher.terminate()
        publisher_log = publisher.communicate(timeout=20)[1]
        assert echo.returncode == 0, (echo.stdout, echo.stderr, links, publisher.returncode,
                                      started + publisher_log)
        assert "sample_counter:" in echo.stdout and "theta:" in echo.stdout
    finally:
        if publisher.poll() is None:
            publisher.kill()
            publisher.wait(20)
