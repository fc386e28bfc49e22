"""`ros2 bag info BAG`: a rosbag2's metadata as ros2bag prints it (from metadata.yaml)."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import yaml


def _size(total_bytes: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if total_bytes < 1024 or unit == "GiB":
            return f"{total_bytes:.1f} {unit}" if unit != "B" else f"{total_bytes} B"
        total_bytes /= 1024
    return f"{total_bytes} B"


def _time(nanoseconds: int) -> str:
    when = datetime.fromtimestamp(nanoseconds / 1e9, tz=UTC)
    return f"{when:%b %d %Y %H:%M:%S}.{nanoseconds % 1_000_000_000:09d} ({nanoseconds / 1e9:.9f})"


def bag_info_text(bag: Path) -> str:
    """The info block of a bag directory.

    Parameters
    ----------
    bag : Path
        A rosbag2 directory (with metadata.yaml).

    Returns
    -------
    str

    Raises
    ------
    ValueError
        Not a bag directory, or metadata that cannot be read.
    """
    metadata_path = bag / "metadata.yaml"
    if not metadata_path.is_file():
        raise ValueError("no metadata.yaml: not a rosbag2 directory (or the recording was not closed)")
    try:
        info = yaml.safe_load(metadata_path.read_text())["rosbag2_bagfile_information"]
    except (yaml.YAMLError, KeyError, TypeError):
        raise ValueError("metadata.yaml: not rosbag2 bag file information") from None
    files = info.get("relative_file_paths", [])
    size = sum((bag / f).stat().st_size for f in files if (bag / f).is_file())
    start = int(info.get("starting_time", {}).get("nanoseconds_since_epoch", 0))
    duration = int(info.get("duration", {}).get("nanoseconds", 0))
    topics = info.get("topics_with_message_count", [])
    lines = [f"Files:             {(chr(10) + ' ' * 19).join(files)}",
             f"Bag size:          {_size(size)}",
             f"Storage id:        {info.get('storage_identifier', '')}",
             f"ROS Distro:        {info.get('ros_distro', 'unknown')}",
             f"Duration:          {duration / 1e9:.9f}s",
             f"Start:             {_time(start)}",
             f"End:               {_time(start + duration)}",
             f"Messages:          {info.get('message_count', 0)}"]
    rows = [f"Topic: {t['topic_metadata']['name']} | Type: {t['topic_metadata']['type']} | "
            f"Count: {t['message_count']} | Serialization Format: {t['topic_metadata']['serialization_format']}"
            for t in topics]
    lines.append("Topic information: " + ("\n" + " " * 19).join(rows))
    return "\n".join(lines)
