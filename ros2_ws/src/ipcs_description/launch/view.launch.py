"""The rig's model next to a running suite: `ros2 launch ipcs_description view.launch.py`.

With robot_state_publisher and rviz2 installed (apt: ros-jazzy-robot-state-publisher,
ros-jazzy-rviz2): robot_state_publisher on /ipcs/joint_states and RViz with rviz/ipcs.rviz.
Without them (the PyPI wheels): the MarkerArray publisher (`robot_markers`), for Foxglove.
Argument `viewer:=auto|rviz|markers` (auto: rviz where installed, else markers); `namespace:=/ipcs`.
"""

from ipcs_description.view import view_actions
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("viewer", default_value="auto", description="auto, rviz or markers"),
        DeclareLaunchArgument("namespace", default_value="/ipcs", description="namespace of the suite"),
        OpaqueFunction(function=lambda context: view_actions(context.launch_configurations["viewer"],
                                                             context.launch_configurations["namespace"])),
    ])
