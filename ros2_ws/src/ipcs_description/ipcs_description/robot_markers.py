"""`robot_markers`: the rig as a visualization_msgs/MarkerArray, from the live joint states.

For installs without robot_state_publisher and RViz (the PyPI wheels): Foxglove shows the
markers from the live topic or from a bag. Decimated: one MarkerArray per `period_s` (wall time)
at most, from the newest joint state; header.frame_id "table" (names.FRAME_TABLE), the stamp of
that joint state. Topics (relative, in the node's namespace, /ipcs by default): in `joint_states`,
out `robot_markers`.
"""

from __future__ import annotations

import sys
import time

from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from ipcs_common import names, qos
from ipcs_common.parameters import ParameterError, ParamSpec, declare_parameters, in_range
from ipcs_common.runner import run_node
from ipcs_model.params import RigParamsError, load_rig_params

from .kinematics import rod_direction, rod_orientation

PROGRAM = "robot_markers"
NODE_NAME = "robot_markers"
SPECS = [
    ParamSpec("rig_params_file", "", "rig parameter YAML for the lengths ('' = the paper's values)"),
    ParamSpec("period_s", 0.04, "shortest time between two MarkerArrays (wall time; 0.04 s = 25 Hz)",
              in_range(0.005, 10.0, unit="s")),
]
_COLORS = {"table": (0.55, 0.55, 0.6), "carriage": (0.2, 0.4, 0.8), "rod": (0.9, 0.9, 0.9), "head": (0.85, 0.2, 0.2)}


def _marker(marker_id: int, kind: int, color: str, scale: tuple[float, float, float]) -> Marker:
    marker = Marker()
    marker.header.frame_id = names.FRAME_TABLE
    marker.ns = "ipcs"
    marker.id = marker_id
    marker.type = kind
    marker.action = Marker.ADD
    marker.pose.orientation.w = 1.0
    marker.scale.x, marker.scale.y, marker.scale.z = scale
    marker.color.r, marker.color.g, marker.color.b = _COLORS[color]
    marker.color.a = 1.0
    return marker


def build_markers(positions: dict[str, float], head_length_m: float, half_travel_m: float, stamp=None) -> MarkerArray:
    """The table, the carriage, the rod and the head for one joint state.

    Parameters
    ----------
    positions : dict
        Joint name (names.JOINT_NAMES) -> position (m or rad).
    head_length_m : float
        Pivot to head.
    half_travel_m : float
        Half the table travel (the table's drawn size).
    stamp : builtin_interfaces/Time, optional

    Returns
    -------
    visualization_msgs/MarkerArray
    """
    x, y = positions.get("cart_x", 0.0), positions.get("cart_y", 0.0)
    theta, phi = positions.get("pendulum_theta", 0.0), positions.get("pendulum_phi", 0.0)
    side = 2.0 * half_travel_m + 0.08
    table = _marker(0, Marker.CUBE, "table", (side, side, 0.02))
    table.pose.position.z = -0.03
    carriage = _marker(1, Marker.CUBE, "carriage", (0.06, 0.06, 0.01))
    carriage.pose.position.x, carriage.pose.position.y, carriage.pose.position.z = x, y, -0.005
    rod = _marker(2, Marker.CYLINDER, "rod", (0.008, 0.008, head_length_m))
    ux, uy, uz = rod_direction(theta, phi)
    half = 0.5 * head_length_m
    rod.pose.position.x, rod.pose.position.y, rod.pose.position.z = x + half * ux, y + half * uy, half * uz
    q = rod_orientation(theta, phi)
    rod.pose.orientation.x, rod.pose.orientation.y, rod.pose.orientation.z, rod.pose.orientation.w = q
    head = _marker(3, Marker.SPHERE, "head", (0.03, 0.03, 0.03))
    head.pose.position.x = x + head_length_m * ux
    head.pose.position.y = y + head_length_m * uy
    head.pose.position.z = head_length_m * uz
    array = MarkerArray()
    array.markers = [table, carriage, rod, head]
    if stamp is not None:
        for marker in array.markers:
            marker.header.stamp = stamp
    return array


class RobotMarkersNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME, namespace=names.NAMESPACE)
        values = declare_parameters(self, SPECS)
        try:
            rig = load_rig_params(values["rig_params_file"] or None)
        except RigParamsError as exc:
            raise ParameterError(f"parameter 'rig_params_file': {exc}") from None
        self.head_length_m = rig.pendulum.head_length_m
        self.half_travel_m = 0.5 * rig.hardware.table_travel_m
        self.period_s = values["period_s"]
        self._last_wall = -float("inf")
        self.published = 0
        self.pub = self.create_publisher(MarkerArray, names.relative(names.ROBOT_MARKERS), qos.RELIABLE)
        self.create_subscription(JointState, names.relative(names.JOINT_STATES), self._on_joints, qos.SENSOR_DATA)

    def _on_joints(self, msg: JointState) -> None:
        now = time.monotonic()
        if now - self._last_wall < self.period_s:
            return
        self._last_wall = now
        positions = dict(zip(msg.name, msg.position))
        self.pub.publish(build_markers(positions, self.head_length_m, self.half_travel_m, msg.header.stamp))
        self.published += 1


def main(argv=None) -> int:
    return run_node(PROGRAM, RobotMarkersNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    raise SystemExit(main())
