"""The suite on the simulated rig, for a full ROS 2 install: `ros2 launch ipcs_bringup ipcs_sim.launch.py`.

A thin mapping of ipcs_bringup.suite's description (the same one `ros2 run ipcs_bringup launch` runs):
the CAN hub first, then the nodes once the hub reports it is listening; any of them exiting shuts the
launch down. Arguments: `ros2 launch ipcs_bringup ipcs_sim.launch.py --show-args`, plus NODE.PARAM:=VALUE.
`viewer:=auto|rviz|markers` also starts the robot model's viewer (ipcs_description: robot_state_publisher
and RViz where installed, else the MarkerArray publisher); `viewer:=none` (the default) starts none.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessIO
from launch_ros.actions import Node

from ipcs_bringup.suite import LAUNCH_ARGUMENTS, NODES, build_suite, options_from_arguments


def generate_launch_description():
    arguments = [DeclareLaunchArgument(name, default_value=default, description=description)
                 for name, default, description in LAUNCH_ARGUMENTS]
    arguments.append(DeclareLaunchArgument("viewer", default_value="none",
                                           description="none, auto, rviz (robot_state_publisher + RViz) or markers"))
    return LaunchDescription([*arguments, OpaqueFunction(function=launch_setup)])


def launch_setup(context, *_args, **_kwargs):
    configurations = dict(context.launch_configurations)
    options = options_from_arguments(configurations, strict=False)
    if options.composed:       # one process: ipcs_bringup composed with the same arguments
        known = {name for name, _, _ in LAUNCH_ARGUMENTS} - {"composed"}
        arguments = [f"{key}:={value}" for key, value in configurations.items()
                     if key in known or key.split(".", 1)[0] in NODES and "." in key]
        return [Node(package="ipcs_bringup", executable="composed", output="screen", arguments=arguments,
                     on_exit=Shutdown(reason="composed exited"))]
    suite = build_suite(options)
    hub = ExecuteProcess(cmd=suite.hub.command(), name=suite.hub.name, output="screen",
                         on_exit=Shutdown(reason=f"{suite.hub.name} exited"))
    nodes = [Node(package=node.package, executable=node.executable, namespace=node.namespace, output="screen",
                  remappings=list(node.remaps),
                  parameters=[*node.params_files, dict(node.parameters)],
                  on_exit=Shutdown(reason=f"{node.name} exited") if node.required else None)
             for node in suite.nodes]
    viewer = context.launch_configurations.get("viewer", "none")
    if viewer != "none":
        from ipcs_description.view import view_actions
        nodes += view_actions(viewer, suite.nodes[0].namespace)
    started = []

    def start_nodes_when_ready(event):
        if not started and suite.hub.ready_text in event.text.decode(errors="replace"):
            started.append(True)
            return nodes
        return None

    ready = OnProcessIO(target_action=hub, on_stdout=start_nodes_when_ready, on_stderr=start_nodes_when_ready)
    return [RegisterEventHandler(ready), hub]
