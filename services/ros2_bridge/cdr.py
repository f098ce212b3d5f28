"""The two messages the bridge sends most, ``geometry_msgs/PoseStamped`` and ``geometry_msgs/PoseArray``, in ROS
2's CDR (little-endian XCDR1, as rmw_fastrtps serialises them), written directly from the core's records. Pure:
``struct`` only. A recording's export builds its bag from these: through rclpy's own message objects, a
50-drone minute took 15 s, most of it making Python objects (tests/test_ros2_core.py holds the bytes equal to
rclpy's ``serialize_message``)."""

from __future__ import annotations

import struct

from services.ros2_bridge.mapping import Header, PoseArray, PoseStamped, ros_time

ENCAPSULATION = b"\x00\x01\x00\x00"
"""CDR, little-endian, no options."""
_POSE = struct.Struct("<7d")


def _header(header: Header) -> bytes:
    """std_msgs/Header: stamp (int32 sec, uint32 nanosec), then frame_id (uint32 length with its NUL, bytes)."""
    sec, nanosec = ros_time(header.stamp_ns)
    frame = header.frame_id.encode()
    return struct.pack("<iII", sec, nanosec, len(frame) + 1) + frame + b"\x00"


def _pad(data: bytes, alignment: int) -> bytes:
    """``data`` padded so the next field starts on ``alignment`` (counted after the encapsulation header)."""
    return data + b"\x00" * (-len(data) % alignment)


def pose_stamped(record: PoseStamped) -> bytes:
    (x, y, z), (qx, qy, qz, qw) = record.pose
    return ENCAPSULATION + _pad(_header(record.header), 8) + _POSE.pack(x, y, z, qx, qy, qz, qw)


def pose_array(record: PoseArray) -> bytes:
    head = _pad(_header(record.header), 4) + struct.pack("<I", len(record.poses))
    if record.poses:  # the first pose's doubles start on 8
        head = _pad(head, 8)
    return ENCAPSULATION + head + b"".join(_POSE.pack(*p, *q) for p, q in record.poses)


SERIALISERS = {PoseStamped: pose_stamped, PoseArray: pose_array}
"""The records with a direct CDR form (the rest go through rclpy)."""
