"""`echo`: print a topic as YAML, its rate, or the topic list (like `ros2 topic`).

ros2cli is not on PyPI; on a full ROS 2 install, plain `ros2 topic echo` works
just as well. Usage:
  echo TOPIC [--once] [--count N] [--timeout S]
  echo --hz TOPIC [--window N] [--duration S]
  echo --list
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
import time

import rclpy
from rclpy.qos import qos_profile_sensor_data

from ipcs_common.runner import fail


def message_class(type_name: str):
    """'pkg/msg/Name' -> the generated Python class."""
    try:
        package, kind, name = type_name.split("/")
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ValueError, ImportError, AttributeError):
        raise LookupError(f"cannot load message type '{type_name}'") from None


def to_plain(value):
    if hasattr(value, "get_fields_and_field_types"):
        return {field: to_plain(getattr(value, field)) for field in value.get_fields_and_field_types()}
    if isinstance(value, (list, tuple)) or type(value).__name__ == "ndarray" or type(value).__name__ == "array":
        return [to_plain(v) for v in value]
    if isinstance(value, bytes):
        return list(value)
    return value


def to_yaml(value, indent: int = 0) -> str:
    pad = "  " * indent
    lines = []
    for key, item in value.items():
        if isinstance(item, dict):
            lines.append(f"{pad}{key}:")
            lines.append(to_yaml(item, indent + 1))
        elif isinstance(item, list):
            if not item:
                lines.append(f"{pad}{key}: []")
            elif all(not isinstance(v, (dict, list)) for v in item):
                lines.append(f"{pad}{key}:")
                lines.extend(f"{pad}- {scalar(v)}" for v in item)
            else:
                lines.append(f"{pad}{key}:")
                for v in item:
                    block = to_yaml(v, indent + 1).lstrip()
                    lines.append(f"{pad}- {block}")
        else:
            lines.append(f"{pad}{key}: {scalar(item)}")
    return "\n".join(lines)


def scalar(value) -> str:
    if isinstance(value, str):
        if value == "" or any(c in value for c in ":#{}[],&*?|-<>=!%@`\"'"):
            return "'" + value.replace("'", "''") + "'"
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        return repr(value) if math.isfinite(value) else (".inf" if value > 0 else "-.inf")
    return str(value)


def wait_for_type(node, topic: str, timeout: float) -> str:
    """The topic's type once it is in the graph; timeout 0 waits as long as it takes (as ros2cli does)."""
    start = time.monotonic()
    noted = False
    while not timeout or time.monotonic() - start < timeout:
        for name, types in node.get_topic_names_and_types():
            if name == topic and types:
                return types[0]
        if not noted and time.monotonic() - start > 2.0:
            noted = True
            print(f"waiting for topic '{topic}' to be published...", file=sys.stderr, flush=True)
        rclpy.spin_once(node, timeout_sec=0.1)
    raise TimeoutError(f"topic '{topic}' not found within {timeout:g} s")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="echo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("topic", nargs="?")
    parser.add_argument("--once", action="store_true", help="print one message and exit")
    parser.add_argument("--count", type=int, default=0, help="exit after N messages")
    parser.add_argument("--hz", action="store_true", help="print the receive rate instead of messages")
    parser.add_argument("--window", type=int, default=500, help="messages per rate window (--hz)")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after S seconds (0: run until Ctrl-C)")
    parser.add_argument("--timeout", type=float, default=0.0,
                        help="seconds to wait for the topic to appear (0: until it does, as ros2cli)")
    parser.add_argument("--list", action="store_true", help="list topics and types")
    args, ros_args = parser.parse_known_args(sys.argv[1:] if argv is None else argv)
    if not args.list and not args.topic:
        return fail("echo", "a topic is required (or --list)")
    if args.topic and not args.topic.startswith("/"):
        args.topic = "/" + args.topic   # as ros2 topic resolves it for a node in the root namespace
    rclpy.init(args=["echo", *ros_args])
    node = rclpy.create_node("ipcs_echo", start_parameter_services=False)
    try:
        if args.list:
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.1)
            for name, types in sorted(node.get_topic_names_and_types()):
                print(f"{name} [{', '.join(types)}]")
            return 0
        try:
            cls = message_class(wait_for_type(node, args.topic, args.timeout))
        except (TimeoutError, LookupError) as exc:
            return fail("echo", str(exc), 1)
        limit = 1 if args.once else args.count
        received = []
        stamps = []

        def on_message(msg):
            if args.hz:
                stamps.append(time.monotonic())
                if len(stamps) > args.window:
                    del stamps[0]
            else:
                print(to_yaml(to_plain(msg)) + "\n---", flush=True)
            received.append(1)

        node.create_subscription(cls, args.topic, on_message, qos_profile_sensor_data)
        start = last_report = time.monotonic()
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.05)
            now = time.monotonic()
            if limit and len(received) >= limit:
                break
            if args.duration and now - start >= args.duration:
                break
            if args.hz and now - last_report >= 1.0:
                last_report = now
                report_rate(stamps)
        if args.hz:
            report_rate(stamps)
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def report_rate(stamps: list[float]) -> None:
    if len(stamps) < 2:
        print("no new messages", flush=True)
        return
    periods = [b - a for a, b in zip(stamps, stamps[1:])]
    mean = sum(periods) / len(periods)
    std = math.sqrt(sum((p - mean) ** 2 for p in periods) / len(periods))
    print(f"average rate: {1.0 / mean:.3f}\n\tmin: {min(periods):.6f}s max: {max(periods):.6f}s "
          f"std dev: {std:.6f}s window: {len(stamps)}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
