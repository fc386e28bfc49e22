"""builtin_interfaces/Time from seconds, without going through rclpy's Time object (hot path)."""


def set_stamp(msg_stamp, seconds: float) -> None:
    ns = int(round(seconds * 1e9))
    msg_stamp.sec, msg_stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
