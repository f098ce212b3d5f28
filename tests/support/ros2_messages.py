"""The bridge's records as rclpy's own message objects, field by field: the oracle services/ros2_bridge/cdr.py is
held to (the bridge sent these objects until it wrote CDR itself). Needs rclpy (swarmpath[ros2])."""

from __future__ import annotations

from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray as RosDiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from geometry_msgs.msg import PoseArray as RosPoseArray
from geometry_msgs.msg import PoseStamped as RosPoseStamped
from nav_msgs.msg import Path as RosPath
from std_msgs.msg import ColorRGBA
from std_msgs.msg import Header as RosHeader
from visualization_msgs.msg import Marker
from visualization_msgs.msg import MarkerArray as RosMarkerArray

from services.ros2_bridge.mapping import (
    DiagnosticArray,
    Header,
    MarkerArray,
    Path,
    PoseArray,
    PoseData,
    PoseStamped,
    ros_time,
)


def message_types() -> dict[type, type]:
    """Each of the core's records as rclpy's message class."""
    return {PoseStamped: RosPoseStamped, PoseArray: RosPoseArray, Path: RosPath, MarkerArray: RosMarkerArray,
            DiagnosticArray: RosDiagnosticArray}


def _header(header: Header) -> object:
    sec, nanosec = ros_time(header.stamp_ns)
    msg = RosHeader(frame_id=header.frame_id)
    msg.stamp.sec, msg.stamp.nanosec = sec, nanosec
    return msg


def _pose(pose: PoseData) -> object:
    (x, y, z), (qx, qy, qz, qw) = pose
    return Pose(position=Point(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))


def _pose_stamped(types: dict, record: PoseStamped) -> object:
    return types[PoseStamped](header=_header(record.header), pose=_pose(record.pose))


def _pose_array(types: dict, record: PoseArray) -> object:
    return types[PoseArray](header=_header(record.header),
                            poses=[_pose((tuple(r[:3]), tuple(r[3:]))) for r in record.poses.tolist()])


def _path(types: dict, record: Path) -> object:
    return types[Path](header=_header(record.header), poses=[_pose_stamped(types, p) for p in record.poses])


def _marker_array(types: dict, record: MarkerArray) -> object:
    markers = []
    for mk in record.markers:
        r, g, b, a = mk.color
        markers.append(Marker(header=_header(mk.header), ns=mk.ns, id=mk.id, type=int(mk.type), action=Marker.ADD,
                              pose=_pose(mk.pose), scale=Vector3(x=mk.scale[0], y=mk.scale[1], z=mk.scale[2]),
                              color=ColorRGBA(r=r, g=g, b=b, a=a), text=mk.text,
                              points=[Point(x=p[0], y=p[1], z=p[2]) for p in mk.points]))
    return types[MarkerArray](markers=markers)


def _diagnostic_array(types: dict, record: DiagnosticArray) -> object:
    status = [DiagnosticStatus(level=bytes([int(s.level)]), name=s.name, message=s.message,
                               hardware_id=s.hardware_id, values=[KeyValue(key=k, value=v) for k, v in s.values])
              for s in record.status]
    return types[DiagnosticArray](header=_header(record.header), status=status)


_CONVERT: dict[type, Callable[[dict, object], object]] = {
    PoseStamped: _pose_stamped, PoseArray: _pose_array, Path: _path, MarkerArray: _marker_array,
    DiagnosticArray: _diagnostic_array}


def to_ros_message(types: dict[type, type], record: object) -> object:
    """The ROS 2 message of one of the core's records (``types``: :func:`message_types`)."""
    return _CONVERT[type(record)](types, record)
