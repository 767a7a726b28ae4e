"""ROS 2 bags of the topics the policy reads and writes, with rosbags (no ROS install): the
real message types of ROS 2 Humble, written and read as CDR in rosbag2's sqlite3 storage.

    /scan       sensor_msgs/msg/LaserScan
    /odom       nav_msgs/msg/Odometry        the base's pose in the goal's frame
    /goal_pose  geometry_msgs/msg/PoseStamped
    /cmd_vel    geometry_msgs/msg/Twist

`read` checks that each topic asked for is there with its type (`BagError`, one line) and
returns every message in time order; the builders below make the messages a recording writes.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable, NamedTuple

import numpy as np
from rosbags.rosbag2 import Reader, ReaderError, Writer
from rosbags.typesys import Stores, get_typestore

TOPICS = {"/scan": "sensor_msgs/msg/LaserScan", "/odom": "nav_msgs/msg/Odometry", "/goal_pose": "geometry_msgs/msg/PoseStamped",
          "/cmd_vel": "geometry_msgs/msg/Twist"}
STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types


class BagError(ValueError):
    """A bag the replay cannot read (one line: what is missing or wrong)."""


class Message(NamedTuple):
    topic: str
    time_ns: int  # when it was recorded
    msg: object


def stamp(time_ns: int):
    return T["builtin_interfaces/msg/Time"](sec=int(time_ns // 1_000_000_000), nanosec=int(time_ns % 1_000_000_000))


def header(time_ns: int, frame: str):
    return T["std_msgs/msg/Header"](stamp=stamp(time_ns), frame_id=frame)


def quaternion(yaw: float):
    return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def pose(x: float, y: float, yaw: float):
    return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0), orientation=quaternion(yaw))


def vector(x: float = 0.0, y: float = 0.0, z: float = 0.0):
    return T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def twist_msg(v: float, w: float):
    return T["geometry_msgs/msg/Twist"](linear=vector(v), angular=vector(z=w))


def scan_msg(time_ns: int, angle_min: float, angle_increment: float, ranges: np.ndarray, range_min: float, range_max: float,
             scan_time: float = 0.1, frame: str = "laser"):
    ranges = np.asarray(ranges, np.float32)
    return T["sensor_msgs/msg/LaserScan"](
        header=header(time_ns, frame), angle_min=float(angle_min), angle_max=float(angle_min + (len(ranges) - 1) * angle_increment),
        angle_increment=float(angle_increment), time_increment=0.0, scan_time=float(scan_time), range_min=float(range_min),
        range_max=float(range_max), ranges=ranges, intensities=np.zeros(0, np.float32))


def odometry_msg(time_ns: int, x: float, y: float, yaw: float, v: float = 0.0, w: float = 0.0, frame: str = "odom", child: str = "base_link"):
    covariance = np.zeros(36, np.float64)
    return T["nav_msgs/msg/Odometry"](
        header=header(time_ns, frame), child_frame_id=child,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(x, y, yaw), covariance=covariance),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist_msg(v, w), covariance=covariance.copy()))


def goal_msg(time_ns: int, x: float, y: float, frame: str = "odom"):
    return T["geometry_msgs/msg/PoseStamped"](header=header(time_ns, frame), pose=pose(x, y, 0.0))


def write(path: str | Path, messages: Iterable[Message], types: dict[str, str] | None = None) -> Path:
    """A new bag at `path` holding `messages`, each topic's type from `types` (default TOPICS)."""
    types = {**TOPICS, **(types or {})}
    path = Path(path)
    with Writer(path, version=9) as writer:
        connections = {}
        for m in messages:
            if m.topic not in connections:
                connections[m.topic] = writer.add_connection(m.topic, types[m.topic], typestore=STORE)
            writer.write(connections[m.topic], int(m.time_ns), STORE.serialize_cdr(m.msg, types[m.topic]))
    return path


def read(path: str | Path, topics: dict[str, str] | None = None) -> list[Message]:
    """Every message of `topics` (name -> type, default TOPICS) in the bag, in time order."""
    path, topics = Path(path), TOPICS if topics is None else topics
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path} is not a ROS 2 bag folder (no metadata.yaml)")
    try:
        with Reader(path) as reader:
            found = {c.topic: c.msgtype for c in reader.connections}
            for topic, wanted in topics.items():
                if topic not in found:
                    raise BagError(f"{path} has no topic {topic} ({wanted}); it holds {', '.join(sorted(found)) or 'no topic'}")
                if found[topic] != wanted:
                    raise BagError(f"topic {topic} in {path} carries {found[topic]}; the policy needs {wanted} there")
            chosen = [c for c in reader.connections if c.topic in topics]
            out = [Message(c.topic, t, STORE.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages(connections=chosen)]
    except ReaderError as error:
        raise BagError(f"{path}: {str(error).splitlines()[0]}") from None
    return sorted(out, key=lambda m: m.time_ns)
