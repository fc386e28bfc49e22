"""The URDF's joints move the head as the model does (eq. (13)'s signs; phi left-handed about +x)."""

import math
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest
from ipcs_description.kinematics import rod_direction, rod_orientation, rotate
from ipcs_description.robot_markers import build_markers

from ipcs_common import names
from ipcs_model.dynamics import head_jacobian
from ipcs_model.params import load_rig_params

URDF = Path(__file__).resolve().parents[1] / "urdf" / "ipcs.urdf"
RIG = load_rig_params(None)
POSES = [(0.0, 0.0, 0.0, 0.0), (0.05, -0.02, 0.2, 0.0), (0.0, 0.0, 0.0, 0.25), (-0.1, 0.08, -0.25, 0.3),
         (0.03, 0.01, 0.3, -0.2)]


def axis_rotation(axis, angle):
    x, y, z = np.asarray(axis, float) / np.linalg.norm(axis)
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
                     [y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s],
                     [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)]])


def urdf_head(q, head_length_m):
    """Forward kinematics of the URDF chain table -> rod for q = (x, y, theta, phi): the head in the table."""
    joints = {j.get("name"): j for j in ElementTree.parse(URDF).getroot().iter("joint")}
    rotation, position = np.eye(3), np.zeros(3)
    for name, value in zip(names.JOINT_NAMES, q):
        joint = joints[name]
        origin = joint.find("origin")
        offset = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()]) if origin is not None else 0
        position = position + rotation @ offset
        axis = np.array([float(v) for v in joint.find("axis").get("xyz").split()])
        if joint.get("type") == "prismatic":
            position = position + rotation @ (axis * value)
        else:
            rotation = rotation @ axis_rotation(axis, value)
    return position + rotation @ np.array([0.0, 0.0, head_length_m])


def test_the_urdf_has_the_four_joints_of_joint_states():
    joints = {j.get("name"): j.get("type") for j in ElementTree.parse(URDF).getroot().iter("joint")}
    assert joints == {"cart_x": "prismatic", "cart_y": "prismatic", "pendulum_theta": "revolute",
                      "pendulum_phi": "revolute"}


@pytest.mark.parametrize("q", POSES)
def test_urdf_head_motion_matches_the_model_jacobian(q):
    length = RIG.pendulum.head_length_m
    step = 1e-6
    numeric = np.column_stack([(urdf_head(np.add(q, step * e), length) - urdf_head(np.subtract(q, step * e), length))
                               / (2 * step) for e in np.eye(4)])
    assert np.allclose(numeric, head_jacobian(RIG, q), atol=1e-6)


@pytest.mark.parametrize("q", POSES)
def test_urdf_head_is_where_the_rod_direction_points(q):
    length = RIG.pendulum.head_length_m
    expected = np.array([q[0], q[1], 0.0]) + length * np.array(rod_direction(q[2], q[3]))
    assert np.allclose(urdf_head(q, length), expected, atol=1e-12)


def test_positive_phi_leans_the_rod_toward_plus_y_left_handed_about_x():
    head = urdf_head((0.0, 0.0, 0.0, 0.2), 1.0)
    assert head[1] > 0.19                        # a right-handed turn about +x would give y < 0


@pytest.mark.parametrize("q", POSES)
def test_markers_put_the_rod_and_head_where_the_urdf_does(q):
    markers = build_markers(dict(zip(names.JOINT_NAMES, q)), RIG.pendulum.head_length_m,
                            0.5 * RIG.hardware.table_travel_m)
    head = markers.markers[3].pose.position
    assert np.allclose([head.x, head.y, head.z], urdf_head(q, RIG.pendulum.head_length_m), atol=1e-12)
    o = markers.markers[2].pose.orientation
    assert np.allclose(rotate((o.x, o.y, o.z, o.w), (0.0, 0.0, 1.0)), rod_direction(q[2], q[3]), atol=1e-12)
    assert np.isclose(o.x ** 2 + o.y ** 2 + o.z ** 2 + o.w ** 2, 1.0)
    assert all(m.header.frame_id == names.FRAME_TABLE for m in markers.markers)
    assert rod_orientation(q[2], q[3]) == (o.x, o.y, o.z, o.w)
