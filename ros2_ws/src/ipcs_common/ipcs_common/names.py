"""Node, topic and service names of the suite, in one place.

The nodes create their topics and services under relative names (`RELATIVE`), in their
namespace: `NAMESPACE` by default, another one with `--ros-args -r __ns:=/rig2` (or the
launcher's `--namespace`). Two rigs therefore share a domain under two namespaces.
`/diagnostics` and `/clock` stay absolute, as ROS 2 tools expect them.

The module's attributes named after the keys of `RELATIVE` (STATE, ARM, ...) are the absolute
names under the default namespace, derived from the table when read: what a client outside the
nodes (a test, a tool) uses; `in_namespace` gives them for another namespace.
"""

NAMESPACE = "/ipcs"

DRIVER_NODE = "driver"
CONTROLLER_NODE = "controller"
RIG_NODE = "rig"

RELATIVE = {
    "STATE": "state",                        # ipcs_msgs/PendulumState, 500 Hz, sensor-data QoS
    "JOINT_STATES": "joint_states",          # sensor_msgs/JointState, same samples
    "COMMAND": "command",                    # ipcs_msgs/ActuatorCommand, controller -> driver
    "DAC": "dac",                            # ipcs_msgs/ActuatorCommand, what the driver wrote to the card
    "CONTROLLER_STATUS": "controller/status",  # ipcs_msgs/ControllerStatus
    "SETPOINT": "setpoint",                  # ipcs_msgs/Setpoint
    "ROBOT_MARKERS": "robot_markers",        # visualization_msgs/MarkerArray, decimated (ipcs_description)
    "DIAGNOSTICS": "/diagnostics",           # diagnostic_msgs/DiagnosticArray
    "CLOCK": "/clock",                       # rosgraph_msgs/Clock, lockstep simulation only
    "RIG_TRUTH": "rig/true_state",           # ipcs_msgs/PendulumState, simulated rig only
    "RIG_DAC": "rig/dac",                    # ipcs_msgs/ActuatorCommand: the card's DAC output at every change
    "ARM": "driver/arm",                     # std_srvs/Trigger
    "DISARM": "driver/disarm",               # std_srvs/Trigger
    "ESTOP": "driver/estop",                 # std_srvs/Trigger
    "SET_STRATEGY": "controller/set_strategy",  # ipcs_msgs/SetStrategy
    "CONTROLLER_ARM": "controller/arm",      # std_srvs/Trigger: (re)start swing-up / balance
    "APPLY_DISTURBANCE": "rig/apply_disturbance",  # ipcs_msgs/ApplyDisturbance
}


def in_namespace(relative_name: str, namespace: str = NAMESPACE) -> str:
    """The absolute name of a relative topic or service name in a namespace.

    Parameters
    ----------
    relative_name : str
        A name of `RELATIVE` (absolute names are returned unchanged).
    namespace : str
        The nodes' namespace, e.g. "/ipcs" or "/rig2".

    Returns
    -------
    str
    """
    if relative_name.startswith("/"):
        return relative_name
    return f"{namespace.rstrip('/')}/{relative_name}"


def relative(absolute_name: str) -> str:
    """The relative name a node creates for an absolute default name (STATE -> "state").

    Parameters
    ----------
    absolute_name : str
        One of this module's absolute constants.

    Returns
    -------
    str
    """
    prefix = NAMESPACE + "/"
    return absolute_name[len(prefix):] if absolute_name.startswith(prefix) else absolute_name


def suite_node_options(node_options: dict) -> dict:
    """rclpy Node keywords (e.g. a composed process's cli_args for one node) with the suite's default namespace."""
    return {"namespace": NAMESPACE, **node_options}


def __getattr__(key: str) -> str:
    """names.STATE, names.ARM, ...: the absolute name of each entry of `RELATIVE` under the default namespace."""
    if key in RELATIVE:
        return in_namespace(RELATIVE[key])
    raise AttributeError(f"module 'ipcs_common.names' has no attribute '{key}'")


def node_name(node: str, namespace: str = NAMESPACE) -> str:
    """The fully qualified name of one of the suite's nodes, e.g. "/ipcs/driver"."""
    return in_namespace(node, namespace)


DRIVER_CHANGE_STATE = in_namespace(f"{DRIVER_NODE}/change_state")       # lifecycle_msgs/ChangeState
CONTROLLER_CHANGE_STATE = in_namespace(f"{CONTROLLER_NODE}/change_state")

JOINT_NAMES = ("cart_x", "cart_y", "pendulum_theta", "pendulum_phi")
FRAME_TABLE = "table"          # header.frame_id of states and joint states: the fixed X-Y table frame
