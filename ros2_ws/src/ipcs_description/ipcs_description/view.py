"""Which viewer to start, shared by the launch files (ROS-free apart from launch_ros at call time)."""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = "ipcs_description"
VIEWERS = ("auto", "rviz", "markers")


def share_file(*parts: str) -> Path | None:
    """A file of this package's share directory on AMENT_PREFIX_PATH, if installed."""
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        path = Path(prefix, "share", PACKAGE, *parts)
        if prefix and path.is_file():
            return path
    return None


def installed(package: str) -> bool:
    """Whether a ROS package (e.g. rviz2) is on AMENT_PREFIX_PATH."""
    return any(prefix and Path(prefix, "share", "ament_index", "resource_index", "packages", package).is_file()
               for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep))


def choose_viewer(viewer: str) -> str:
    """'rviz' or 'markers' for an argument of VIEWERS.

    Parameters
    ----------
    viewer : str
        "auto" picks rviz where robot_state_publisher and rviz2 are installed.

    Returns
    -------
    str
    """
    if viewer not in VIEWERS:
        raise ValueError(f"viewer '{viewer}': must be one of {', '.join(VIEWERS)}")
    has_rviz = installed("robot_state_publisher") and installed("rviz2")
    if viewer == "rviz" and not has_rviz:
        raise ValueError("viewer 'rviz': robot_state_publisher and rviz2 are not installed "
                         "(apt: ros-jazzy-robot-state-publisher ros-jazzy-rviz2); use viewer:=markers")
    if viewer == "auto":
        return "rviz" if has_rviz else "markers"
    return viewer


def view_actions(viewer: str, namespace: str = "/ipcs") -> list:
    """launch_ros Node actions of the chosen viewer."""
    from launch_ros.actions import Node
    chosen = choose_viewer(viewer)
    if chosen == "markers":
        return [Node(package=PACKAGE, executable="robot_markers", namespace=namespace, output="screen")]
    urdf = share_file("urdf", "ipcs.urdf")
    rviz = share_file("rviz", "ipcs.rviz")
    return [Node(package="robot_state_publisher", executable="robot_state_publisher", namespace=namespace,
                 output="screen", parameters=[{"robot_description": urdf.read_text()}]),
            Node(package="rviz2", executable="rviz2", namespace=namespace, arguments=["-d", str(rviz)],
                 output="screen")]
