"""SwarmPath's messages as ROS 2's standard ones, and the topic table of what the bridge offers. Pure: no rclpy,
no Zenoh. services/ros2_bridge/cdr.py writes these plain records as ``geometry_msgs``, ``nav_msgs``,
``visualization_msgs`` and ``diagnostic_msgs`` messages in CDR, which the DDS side (rclpy_adapter.py) and the bag
writer (swarmpath/analysis/rosbag_export.py) send as they are; a second transport (rmw_zenoh) would too.

Frames follow REP 103/105: ``world`` is the scenario's frame (x forward, y left, z up, metres); stamps are our
``stamp_ns`` (the sender's clock, ns since the Unix epoch) as ROS ``builtin_interfaces/Time``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, StrEnum

import numpy as np

NAMESPACE = "/swarmpath"
WORLD_FRAME = "world"
NS_PER_S = 1_000_000_000

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
"""A quaternion (x, y, z, w), as geometry_msgs/Quaternion orders it."""
PoseData = tuple[Vec3, Quat]
IDENTITY: Quat = (0.0, 0.0, 0.0, 1.0)


def ros_time(stamp_ns: int) -> tuple[int, int]:
    """``builtin_interfaces/Time`` (sec, nanosec) of ``stamp_ns`` [ns since the Unix epoch]."""
    return stamp_ns // NS_PER_S, stamp_ns % NS_PER_S


@dataclass(frozen=True)
class Header:
    """std_msgs/Header: when [ns since the Unix epoch] and in which frame."""

    stamp_ns: int
    frame_id: str = WORLD_FRAME


@dataclass(frozen=True)
class PoseStamped:
    header: Header
    pose: PoseData


@dataclass(frozen=True)
class PoseArray:
    """geometry_msgs/PoseArray: ``poses`` one row a pose, (x, y, z [m], qx, qy, qz, qw), float64 (N x 7): a mocap
    frame's arrays as they come, written to CDR in one piece (docs/speed.md, "The ROS 2 bridge")."""

    header: Header
    poses: np.ndarray


@dataclass(frozen=True)
class Path:
    """nav_msgs/Path: the header's, then each point's pose."""

    header: Header
    poses: tuple[PoseStamped, ...]


class MarkerType(IntEnum):
    """visualization_msgs/Marker's types used here (its constants)."""

    SPHERE = 2
    CYLINDER = 3
    LINE_STRIP = 4
    LINE_LIST = 5
    TEXT_VIEW_FACING = 9


MARKER_ADD = 0


@dataclass(frozen=True)
class Marker:
    """visualization_msgs/Marker: its namespace and id name it (RViz replaces one of the same pair)."""

    header: Header
    ns: str
    id: int
    type: MarkerType
    pose: PoseData
    scale: Vec3
    color: tuple[float, float, float, float]
    """RGBA [0..1]."""
    points: tuple[Vec3, ...] = ()
    text: str = ""


@dataclass(frozen=True)
class MarkerArray:
    markers: tuple[Marker, ...]


class DiagnosticLevel(IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class DiagnosticStatus:
    level: DiagnosticLevel
    name: str
    message: str
    hardware_id: str = ""
    values: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class DiagnosticArray:
    header: Header
    status: tuple[DiagnosticStatus, ...]


class Reliability(StrEnum):
    BEST_EFFORT = "best_effort"
    RELIABLE = "reliable"


class Durability(StrEnum):
    VOLATILE = "volatile"
    TRANSIENT_LOCAL = "transient_local"


@dataclass(frozen=True)
class Qos:
    """A topic's QoS: keep-last ``depth``."""

    reliability: Reliability
    durability: Durability
    depth: int


STREAM = Qos(Reliability.BEST_EFFORT, Durability.VOLATILE, 5)
"""Poses and setpoints: a late one is worth nothing, the newest replaces it."""
FRAMES = Qos(Reliability.BEST_EFFORT, Durability.VOLATILE, 50)
"""Every mocap frame, in order: after a stall the bridge sends what queued in one burst, and a reader on this host
takes each from the writer's history, so a depth of 5 let the burst's newest overwrite its unread oldest (docs/speed.md,
"The ROS 2 bridge"). 50 is half a second of frames at 100 Hz."""
LATCHED = Qos(Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, 1)
"""What a node joining late must still get: the last one, delivered."""
STATUS = Qos(Reliability.RELIABLE, Durability.VOLATILE, 5)


@dataclass(frozen=True)
class RosTopic:
    """One topic the bridge offers: its name under :data:`NAMESPACE` (``{id}``: a drone's), ROS type and QoS."""

    name: str
    type: str
    qos: Qos
    what: str


POSES = "poses"
"""The one stream that carries every mocap frame."""
TOPICS = (
    RosTopic(POSES, "geometry_msgs/msg/PoseArray", FRAMES,
             "every drone's measured pose, one message a mocap frame, in the scenario's drone order"),
    RosTopic("{id}/pose", "geometry_msgs/msg/PoseStamped", STREAM, "one drone's measured pose, at --pose-rate"),
    RosTopic("{id}/setpoint", "geometry_msgs/msg/PoseStamped", STREAM, "its follower's setpoint, at --pose-rate"),
    RosTopic("leader/pose", "geometry_msgs/msg/PoseStamped", STREAM, "the virtual leader, at --pose-rate"),
    RosTopic("leader/path", "nav_msgs/msg/Path", LATCHED, "the leader's guide path ahead"),
    RosTopic("markers", "visualization_msgs/msg/MarkerArray", LATCHED,
             "poles with their r_apf and r_imp rings, drones, leader, each drone's link, goal: on change and at 2 Hz"),
    RosTopic("status", "diagnostic_msgs/msg/DiagnosticArray", STATUS,
             "each service's presence and each drone's state, battery, link quality and safety reason, at 1 Hz"),
)
STREAMS = tuple(t.name for t in TOPICS if t.qos.durability == Durability.VOLATILE)
"""The topics sent only while something reads them (the latched ones always go out, for whoever joins later)."""
COMMAND_SERVICES = ("takeoff", "start", "land", "estop")
"""std_srvs/srv/Trigger services under :data:`NAMESPACE`, with ``--ros2-commands`` only."""


def topic_name(pattern: str, drone_id: str = "") -> str:
    """``/swarmpath/cf1/pose`` of ``{id}/pose``."""
    return f"{NAMESPACE}/{pattern.format(id=drone_id)}"


def qos_of(pattern: str) -> Qos:
    return next(t.qos for t in TOPICS if t.name == pattern)


def ring(center: tuple[float, float], radius: float, z: float, segments: int = 48) -> tuple[Vec3, ...]:
    """A closed circle of ``radius`` [m] about ``center`` (x, y) at height ``z`` [m, world], as a line strip."""
    return tuple((center[0] + radius * math.cos(a), center[1] + radius * math.sin(a), z)
                 for a in (2 * math.pi * k / segments for k in range(segments + 1)))
