"""`cli`: the ros2cli verbs the suite's users need, where no real ros2cli is installed.

Same syntax and the same output as ros2cli (Jazzy) for:
  ros2 node list [-a]
  ros2 topic list [-t] [--include-hidden-topics]
  ros2 service list [-t] [--include-hidden-services]
  ros2 service call SERVICE TYPE [VALUES]
  ros2 param list [NODE]
  ros2 param get NODE NAME
  ros2 param set NODE NAME VALUE
  ros2 param describe NODE NAME [NAME...]
  ros2 lifecycle get NODE
  ros2 lifecycle set NODE TRANSITION
  ros2 bag info PATH
The graph listings wait for discovery: ros2cli asks its daemon, which has watched the graph for
long; here the graph is read until it is whole (see Graph.settled), at most `--spin-time` (ros2cli's
flag), longer while a discovered ROS reader or writer has no node name yet. The verbs that address
one node wait only until that node is in the graph.
Errors: one line on stderr and exit code 1 (a node or service not found) or 2 (bad input).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

import yaml

PROGRAM = "ros2"
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"
# DDS names of ROS topics, service requests and replies; rmw's own ros_discovery_info belongs to no node
ROS_TOPIC_PREFIXES = ("rt/", "rq/", "rr/")
SERVICE_TIMEOUT_S = 10.0
HIDDEN_PREFIX = "_"   # rclpy's: a node, or a topic or service name token, starting with it is hidden
# Fast DDS re-announces every participant (SPDP) every 3 s: after one period plus a margin every running
# participant has been heard, also one whose answer to our first announcements was late or lost.
ANNOUNCEMENT_PERIOD_S = 3.0
QUIET_S = 0.5      # the graph unchanged this long: the endpoints of the participants heard have arrived


def listing_done(since_start_s: float, since_change_s: float, named: bool, spin_time_s: float) -> bool:
    """Whether a graph listing may print (see Graph.settled).

    Parameters
    ----------
    since_start_s : float
        Time since this process's participant was created, in s.
    since_change_s : float
        Time since the listed graph last changed, in s.
    named : bool
        Whether every discovered ROS endpoint has its node name.
    spin_time_s : float
        `--spin-time`, the longest wait, in s (twice that while an endpoint has no node name).

    Returns
    -------
    bool
        True once one announcement period and QUIET_S of no change have passed with every endpoint named,
        or at the longest wait.
    """
    if since_start_s >= 2 * spin_time_s or (named and since_start_s >= spin_time_s):
        return True
    shortest_s = min(ANNOUNCEMENT_PERIOD_S + QUIET_S, spin_time_s)
    return named and since_start_s >= shortest_s and since_change_s >= QUIET_S


class CliError(Exception):
    """A failure to report as one line: (message, exit code)."""

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code


def interface_class(type_name: str, kind: str):
    """'pkg/srv/Name' (or 'pkg/Name') -> the generated Python class."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], kind, parts[1]]
    if len(parts) != 3 or parts[1] != kind:
        raise CliError(f"the passed {'service' if kind == 'srv' else 'message'} type is invalid: '{type_name}'", 2)
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError):
        raise CliError(f"the passed type '{type_name}' cannot be loaded (is its package sourced?)", 2) from None


def set_fields(message, values: dict, where: str = "") -> None:
    """Fill a message from a mapping, as ros2cli's set_message_fields does."""
    fields = message.get_fields_and_field_types()
    for key, value in values.items():
        if key not in fields:
            raise CliError(f"field '{where}{key}': not in {type(message).__name__} (fields: {', '.join(fields)})", 2)
        current = getattr(message, key)
        if hasattr(current, "get_fields_and_field_types"):
            if not isinstance(value, dict):
                raise CliError(f"field '{where}{key}': expected a mapping, got {value!r}", 2)
            set_fields(current, value, f"{where}{key}.")
            continue
        if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        try:
            setattr(message, key, value)
        except (TypeError, ValueError, AssertionError) as exc:
            raise CliError(f"field '{where}{key}': {exc}", 2) from None


def message_repr(message) -> str:
    """ros2cli prints the response as the message's repr."""
    return repr(message)


class Graph:
    """One rclpy node that reads the ROS graph and calls services."""

    def __init__(self, spin_time_s: float) -> None:
        import rclpy
        self.rclpy = rclpy
        rclpy.init(args=["ros2"])
        self.node = rclpy.create_node(f"_ros2cli_{int(time.time() * 1000) % 100000}", start_parameter_services=False,
                                      enable_rosout=False)
        self.spin_time_s = spin_time_s
        self.created_s = time.monotonic()     # discovery starts with the node's participant

    def close(self) -> None:
        self.node.destroy_node()
        if self.rclpy.ok():
            self.rclpy.shutdown()

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.rclpy.spin_once(self.node, timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def endpoints_named(self) -> bool:
        """Whether every discovered ROS endpoint belongs to a node whose name has arrived."""
        for topic, _types in self.node.get_topic_names_and_types(no_demangle=True):
            if not topic.startswith(ROS_TOPIC_PREFIXES):
                continue
            for info in (*self.node.get_publishers_info_by_topic(topic, no_mangle=True),
                         *self.node.get_subscriptions_info_by_topic(topic, no_mangle=True)):
                if info.node_name == UNKNOWN_NODE:
                    return False
        return True

    def signature(self):
        """Everything a listing shows (hidden names aside: other ros2 calls come and go): nodes, topics and
        services with their types."""
        return self._read_node_names(False), self._read_topics(False), self._read_services(False)

    def settled(self, read):
        """read() once the graph is whole, at the latest after spin_time_s (2 * spin_time_s while an
        endpoint's node is still unknown).

        Whole: one SPDP announcement period has passed (every running participant has announced
        itself to us), the graph has not changed for QUIET_S, and every ROS endpoint has its node.
        A quiet graph alone is no proof: on a loaded machine (load 15, two cores) a participant's
        answer came 1.7 s after the first part of the graph, with nothing changing in between.
        """
        start, changed = self.created_s, time.monotonic()
        last = self.signature()
        while True:
            now = time.monotonic()
            if listing_done(now - start, now - changed, self.endpoints_named(), self.spin_time_s):
                break
            self.spin(0.05)
            current = self.signature()
            if current != last:
                last, changed = current, time.monotonic()
        return read()

    def own(self, name: str) -> bool:
        return name.endswith(self.node.get_name()) or f"/{self.node.get_name()}/" in name

    def _read_node_names(self, include_hidden: bool = True) -> list[str]:
        return sorted(f"{ns.rstrip('/')}/{name}" for name, ns in self.node.get_node_names_and_namespaces()
                      if name != self.node.get_name() and (include_hidden or not name.startswith(HIDDEN_PREFIX)))

    def _read_topics(self, include_hidden: bool) -> list[tuple[str, list[str]]]:
        return sorted((n, sorted(t)) for n, t in self.node.get_topic_names_and_types()
                      if include_hidden or not hidden(n))

    def _read_services(self, include_hidden: bool) -> list[tuple[str, list[str]]]:
        return sorted((n, sorted(t)) for n, t in self.node.get_service_names_and_types()
                      if not self.own(n) and (include_hidden or not hidden(n)))

    def node_names(self, include_hidden: bool = False) -> list[str]:
        return self.settled(lambda: self._read_node_names(include_hidden))

    def has_node(self, name: str) -> bool:
        """Whether node `name` (absolute) is in the graph: True as soon as it is seen, False after spin_time_s."""
        start = time.monotonic()
        while name not in self._read_node_names():
            if time.monotonic() - start >= self.spin_time_s:
                return False
            self.spin(0.05)
        return True

    def topics(self, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
        return self.settled(lambda: self._read_topics(include_hidden))

    def services(self, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
        return self.settled(lambda: self._read_services(include_hidden))

    def call(self, service_type, name: str, request, timeout_s: float = SERVICE_TIMEOUT_S,
             wait_for_service: bool = False):
        """The response; with wait_for_service, wait for the server as long as it takes (ros2cli's
        `service call`), else at most timeout_s."""
        client = self.node.create_client(service_type, name)
        try:
            if wait_for_service:
                if not client.wait_for_service(timeout_sec=1.0):
                    print("waiting for service to become available...", flush=True)
                    while not client.wait_for_service(timeout_sec=1.0):
                        pass
            elif not client.wait_for_service(timeout_sec=timeout_s):
                raise CliError(f"service '{name}' not available (waited {timeout_s:g} s)", 1)
            future = client.call_async(request)
            self.rclpy.spin_until_future_complete(self.node, future, timeout_sec=timeout_s)
            if not future.done():
                raise CliError(f"service '{name}' did not answer within {timeout_s:g} s", 1)
            return future.result()
        finally:
            self.node.destroy_client(client)


def hidden(name: str) -> bool:
    """Whether a topic or service name is hidden (ros2cli lists it only when asked to)."""
    return any(token.startswith(HIDDEN_PREFIX) for token in name.split("/"))


def absolute_node(name: str) -> str:
    return name if name.startswith("/") else "/" + name


# ---------------------------------------------------------------------- verbs

def cmd_node_list(graph: Graph, args) -> None:
    for name in graph.node_names(args.all):
        print(name)


def cmd_topic_list(graph: Graph, args) -> None:
    for name, types in graph.topics(args.include_hidden_topics):
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)


def cmd_service_list(graph: Graph, args) -> None:
    for name, types in graph.services(args.include_hidden_services):
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)


def cmd_service_call(graph: Graph, args) -> None:
    service_type = interface_class(args.service_type, "srv")
    request = service_type.Request()
    try:
        values = yaml.safe_load(args.values) if args.values else {}
    except yaml.YAMLError:
        raise CliError(f"the passed value '{args.values}' is not valid YAML", 2) from None
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise CliError(f"the passed value '{args.values}' must be a mapping, e.g. \"{{strategy: hinf}}\"", 2)
    set_fields(request, values)
    name = args.service_name if args.service_name.startswith("/") else "/" + args.service_name
    print("requester: making request: " + message_repr(request) + "\n")
    response = graph.call(service_type, name, request, wait_for_service=True)
    print("response:\n" + message_repr(response) + "\n")


def _parameter_value(value):
    from rcl_interfaces.msg import ParameterType
    kind = value.type
    return {ParameterType.PARAMETER_BOOL: ("Boolean", value.bool_value),
            ParameterType.PARAMETER_INTEGER: ("Integer", value.integer_value),
            ParameterType.PARAMETER_DOUBLE: ("Double", value.double_value),
            ParameterType.PARAMETER_STRING: ("String", value.string_value),
            ParameterType.PARAMETER_BYTE_ARRAY: ("Byte values", list(value.byte_array_value)),
            ParameterType.PARAMETER_BOOL_ARRAY: ("Boolean values", list(value.bool_array_value)),
            ParameterType.PARAMETER_INTEGER_ARRAY: ("Integer values", list(value.integer_array_value)),
            ParameterType.PARAMETER_DOUBLE_ARRAY: ("Double values", list(value.double_array_value)),
            ParameterType.PARAMETER_STRING_ARRAY: ("String values", list(value.string_array_value)),
            }.get(kind, (None, None))


TYPE_NAMES = {1: "boolean", 2: "integer", 3: "double", 4: "string", 5: "byte array", 6: "boolean array",
              7: "integer array", 8: "double array", 9: "string array"}


def _parameter_services(graph: Graph, node: str, verb: str):
    node = absolute_node(node)
    if not graph.has_node(node):
        raise CliError(f"Node not found: {node}", 1)
    return node, f"{node}/{verb}"


def cmd_param_list(graph: Graph, args) -> None:
    from rcl_interfaces.srv import ListParameters
    nodes = [absolute_node(args.node_name)] if args.node_name else graph.node_names()
    for node in nodes:
        if args.node_name:
            _parameter_services(graph, node, "list_parameters")
        else:
            print(f"{node}:")
        try:
            result = graph.call(ListParameters, f"{node}/list_parameters", ListParameters.Request(), 5.0)
        except CliError:
            if args.node_name:
                raise
            continue
        for name in sorted(result.result.names):
            print(f"  {name}")


def cmd_param_get(graph: Graph, args) -> None:
    from rcl_interfaces.srv import GetParameters
    node, service = _parameter_services(graph, args.node_name, "get_parameters")
    result = graph.call(GetParameters, service, GetParameters.Request(names=[args.parameter_name]))
    if not result.values or result.values[0].type == 0:
        raise CliError(f"Parameter not set: {args.parameter_name}", 1)
    label, value = _parameter_value(result.values[0])
    if label is None:
        raise CliError(f"Unknown parameter type '{result.values[0].type}'", 1)
    if isinstance(value, bool):
        value = str(value)
    print(f"{label} value is: {value}")


def parameter_value_from_text(text: str):
    """ros2cli's get_parameter_value: the YAML value of `text`, typed as rcl does."""
    from rcl_interfaces.msg import ParameterType, ParameterValue
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    result = ParameterValue()
    if isinstance(value, bool):
        result.type, result.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int):
        result.type, result.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        result.type, result.double_value = ParameterType.PARAMETER_DOUBLE, value
    elif isinstance(value, list) and value and all(isinstance(v, bool) for v in value):
        result.type, result.bool_array_value = ParameterType.PARAMETER_BOOL_ARRAY, value
    elif isinstance(value, list) and value and all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        result.type, result.integer_array_value = ParameterType.PARAMETER_INTEGER_ARRAY, value
    elif isinstance(value, list) and value and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                   for v in value):
        result.type, result.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, [float(v) for v in value]
    elif isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        result.type, result.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, value
    else:
        result.type, result.string_value = ParameterType.PARAMETER_STRING, text if value is None else str(value)
    return result


def cmd_param_set(graph: Graph, args) -> None:
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters
    node, service = _parameter_services(graph, args.node_name, "set_parameters")
    request = SetParameters.Request(parameters=[Parameter(name=args.parameter_name,
                                                          value=parameter_value_from_text(args.value))])
    result = graph.call(SetParameters, service, request).results[0]
    if result.successful:
        print("Set parameter successful" + (f": {result.reason}" if result.reason else ""))
    else:
        raise CliError("Setting parameter failed" + (f": {result.reason}" if result.reason else ""), 1)


def cmd_param_describe(graph: Graph, args) -> None:
    from rcl_interfaces.srv import DescribeParameters
    node, service = _parameter_services(graph, args.node_name, "describe_parameters")
    result = graph.call(DescribeParameters, service, DescribeParameters.Request(names=args.parameter_names))
    for descriptor in result.descriptors:
        print(f"Parameter name: {descriptor.name}")
        print(f"  Type: {TYPE_NAMES.get(descriptor.type, 'not set')}")
        if descriptor.description:
            print(f"  Description: {descriptor.description}")
        if (descriptor.read_only or descriptor.floating_point_range or descriptor.integer_range
                or descriptor.additional_constraints):
            print("  Constraints:")
            if descriptor.read_only:
                print("    Read only: true")
            for bounds in (*descriptor.floating_point_range, *descriptor.integer_range):
                print(f"    Min value: {bounds.from_value}")
                print(f"    Max value: {bounds.to_value}")
                if bounds.step:
                    print(f"    Step: {bounds.step}")
            if descriptor.additional_constraints:
                print(f"    Additional constraints: {descriptor.additional_constraints}")


LIFECYCLE_LABELS = {"configure", "cleanup", "activate", "deactivate", "shutdown"}


def cmd_lifecycle_get(graph: Graph, args) -> None:
    from lifecycle_msgs.srv import GetState
    node, service = _parameter_services(graph, args.node_name, "get_state")
    state = graph.call(GetState, service, GetState.Request()).current_state
    print(f"{state.label} [{state.id}]")


def cmd_lifecycle_set(graph: Graph, args) -> None:
    from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions
    node, service = _parameter_services(graph, args.node_name, "change_state")
    available = graph.call(GetAvailableTransitions, f"{node}/get_available_transitions",
                           GetAvailableTransitions.Request()).available_transitions
    by_label = {t.transition.label: t.transition for t in available}
    if args.transition not in by_label:
        raise CliError(f"Unknown transition requested, available ones are: "
                       f"{', '.join(sorted(by_label)) or '(none)'}", 1)
    request = ChangeState.Request()
    request.transition = by_label[args.transition]
    if graph.call(ChangeState, service, request).success:
        print("Transitioning successful")
    else:
        raise CliError("Transitioning failed", 1)


def cmd_bag_info(_graph, args) -> None:
    from .bag_info import bag_info_text
    try:
        print(bag_info_text(Path(args.bag_path)))
    except (OSError, ValueError) as exc:
        raise CliError(f"bag '{args.bag_path}': {exc}", 2) from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROGRAM, description="ipcs minimal ros2 (node, topic, service, param, "
                                     "lifecycle, bag)")
    verbs = parser.add_subparsers(dest="verb", required=True)

    def add(group, name, handler, needs_graph=True):
        sub = group.add_parser(name)
        sub.set_defaults(handler=handler, needs_graph=needs_graph)
        sub.add_argument("--spin-time", type=float, default=10.0,
                         help="longest wait for the graph to be discovered (s)")
        return sub

    node = verbs.add_parser("node").add_subparsers(dest="sub", required=True)
    add(node, "list", cmd_node_list).add_argument("-a", "--all", action="store_true",
                                                  help="also hidden nodes (names starting with _)")
    topic = verbs.add_parser("topic").add_subparsers(dest="sub", required=True)
    topic_list = add(topic, "list", cmd_topic_list)
    topic_list.add_argument("-t", "--show-types", action="store_true")
    topic_list.add_argument("--include-hidden-topics", action="store_true")
    service = verbs.add_parser("service").add_subparsers(dest="sub", required=True)
    service_list = add(service, "list", cmd_service_list)
    service_list.add_argument("-t", "--show-types", action="store_true")
    service_list.add_argument("--include-hidden-services", action="store_true")
    call = add(service, "call", cmd_service_call)
    call.add_argument("service_name")
    call.add_argument("service_type")
    call.add_argument("values", nargs="?", default="")
    param = verbs.add_parser("param").add_subparsers(dest="sub", required=True)
    add(param, "list", cmd_param_list).add_argument("node_name", nargs="?")
    get = add(param, "get", cmd_param_get)
    get.add_argument("node_name")
    get.add_argument("parameter_name")
    put = add(param, "set", cmd_param_set)
    put.add_argument("node_name")
    put.add_argument("parameter_name")
    put.add_argument("value")
    describe = add(param, "describe", cmd_param_describe)
    describe.add_argument("node_name")
    describe.add_argument("parameter_names", nargs="+")
    lifecycle = verbs.add_parser("lifecycle").add_subparsers(dest="sub", required=True)
    lget = add(lifecycle, "get", cmd_lifecycle_get)
    lget.add_argument("node_name")
    lset = add(lifecycle, "set", cmd_lifecycle_set)
    lset.add_argument("node_name")
    lset.add_argument("transition")
    bag = verbs.add_parser("bag").add_subparsers(dest="sub", required=True)
    add(bag, "info", cmd_bag_info, needs_graph=False).add_argument("bag_path")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    except SystemExit as exc:         # argparse printed the usage line
        return 2 if exc.code else 0
    graph = None
    try:
        if args.needs_graph:
            graph = Graph(args.spin_time)
        args.handler(graph, args)
        return 0
    except CliError as exc:
        print(f"{PROGRAM} {args.verb} {args.sub}: {exc}", file=sys.stderr)
        return exc.code
    except KeyboardInterrupt:
        return 130
    finally:
        if graph is not None:
            graph.close()


if __name__ == "__main__":
    sys.exit(main())
