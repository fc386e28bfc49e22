"""Two simulated rigs side by side in one ROS domain, under the namespaces /rig1 and /rig2 (issue #14, item 3).

Each is a whole lockstep suite started by the launcher (`namespace:=/rigN`): its own hub, rig, driver and
controller. Every topic and service lives under its namespace; each stream has exactly its own
publishers and subscribers (no cross talk), and both advance.
"""

import time

import pytest
from harness import TestNode
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from ipcs_common import names
from ipcs_msgs.msg import ActuatorCommand, PendulumState

pytestmark = pytest.mark.integration

NAMESPACES = ("/rig1", "/rig2")
DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=500, reliability=ReliabilityPolicy.BEST_EFFORT)


def test_two_namespaced_rigs_share_a_domain_without_cross_talk(processes, domain):
    for namespace in NAMESPACES:
        processes.start(f"suite{namespace.replace('/', '_')}",
                        ["ros2", "run", "ipcs_bringup", "launch", "mode:=lockstep", f"namespace:={namespace}",
                         "hub_priority:=0"])
    client = TestNode("namespaces_probe", domain)
    from rclpy.executors import SingleThreadedExecutor
    received = {ns: {"state": [], "command": []} for ns in NAMESPACES}
    for ns in NAMESPACES:
        client.node.create_subscription(PendulumState, names.in_namespace(names.RELATIVE["STATE"], ns),
                                        lambda m, ns=ns: received[ns]["state"].append(m.sample_counter), DEEP)
        client.node.create_subscription(ActuatorCommand, names.in_namespace(names.RELATIVE["COMMAND"], ns),
                                        lambda m, ns=ns: received[ns]["command"].append(m.state_sample_counter),
                                        DEEP)
    client.start_spinning(SingleThreadedExecutor(context=client.context))
    try:
        deadline = time.monotonic() + 150
        while time.monotonic() < deadline and not all(len(r["command"]) > 200 for r in received.values()):
            assert not processes.exited(), [processes.log_tail(c, 20) for c in processes.exited()]
            time.sleep(0.2)
        assert all(len(r["command"]) > 200 for r in received.values()), \
            {ns: {k: len(v) for k, v in r.items()} for ns, r in received.items()}
        node = client.node
        nodes = {f"{ns.rstrip('/')}/{name}" for name, ns in node.get_node_names_and_namespaces()}
        for ns in NAMESPACES:
            assert {f"{ns}/driver", f"{ns}/controller", f"{ns}/rig"} <= nodes, nodes
            state = names.in_namespace(names.RELATIVE["STATE"], ns)
            command = names.in_namespace(names.RELATIVE["COMMAND"], ns)
            publishers = {(i.node_namespace, i.node_name) for i in node.get_publishers_info_by_topic(state)}
            assert publishers == {(ns, "driver")}, publishers
            listeners = {(i.node_namespace, i.node_name) for i in node.get_subscriptions_info_by_topic(command)
                         if i.node_name != node.get_name()}
            assert listeners == {(ns, "driver")}, listeners
            commanders = {(i.node_namespace, i.node_name) for i in node.get_publishers_info_by_topic(command)}
            assert commanders == {(ns, "controller")}, commanders
            clock = names.in_namespace("clock", ns)
            assert {(i.node_namespace, i.node_name) for i in node.get_publishers_info_by_topic(clock)} == \
                {(ns, "rig")}, "each lockstep rig keeps its clock in its namespace"
        topics = {name for name, _ in node.get_topic_names_and_types()}
        assert not any(t.startswith(names.NAMESPACE + "/") for t in topics), "nothing left in the default namespace"
        assert not node.get_publishers_info_by_topic(names.CLOCK), "no rig on the global /clock"
    finally:
        client.close()
