"""The core's records in ROS 2's CDR (little-endian XCDR1, as rmw_fastrtps serialises them), written directly:
``geometry_msgs`` PoseStamped and PoseArray, ``nav_msgs/Path``, ``visualization_msgs/MarkerArray`` and
``diagnostic_msgs/DiagnosticArray``. Pure: ``struct`` and NumPy only. Through rclpy's message objects the
markers, path and diagnostics were a third of the bridge's loop at 50 drones (docs/speed.md, "The ROS 2
bridge"). tests/test_ros2_core.py holds every form to what rclpy's ``deserialize_message`` reads back.

XCDR1's rule: each primitive starts on a multiple of its size (8 at most), counted from the end of the 4-byte
encapsulation header; a sequence is its uint32 length, then its elements; a string its uint32 length with the
terminating NUL, then its bytes and the NUL.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

import numpy as np

from services.ros2_bridge.mapping import (
    MARKER_ADD,
    DiagnosticArray,
    Header,
    Marker,
    MarkerArray,
    Path,
    PoseArray,
    PoseData,
    PoseStamped,
    ros_time,
)

ENCAPSULATION = b"\x00\x01\x00\x00"
"""CDR, little-endian, no options."""
_POSE = struct.Struct("<7d")
_VEC3 = struct.Struct("<3d")
_RGBA = struct.Struct("<4f")
_U32 = struct.Struct("<I")
_I32X3 = struct.Struct("<iii")
_TIME = struct.Struct("<iI")


class _Writer:
    """A CDR body being written (alignment counted from its start, i.e. after the encapsulation header)."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def align(self, alignment: int) -> None:
        self.buf += b"\x00" * (-len(self.buf) % alignment)

    def put(self, packer: struct.Struct, alignment: int, *values: object) -> None:
        self.align(alignment)
        self.buf += packer.pack(*values)

    def u32(self, value: int) -> None:
        self.put(_U32, 4, value)

    def u8(self, value: int) -> None:
        self.buf.append(value)

    def string(self, text: str) -> None:
        data = text.encode()
        self.u32(len(data) + 1)
        self.buf += data
        self.buf.append(0)

    def header(self, header: Header) -> None:
        """std_msgs/Header: stamp (int32 sec, uint32 nanosec), then frame_id."""
        self.put(_TIME, 4, *ros_time(header.stamp_ns))
        self.string(header.frame_id)

    def pose(self, pose: PoseData) -> None:
        (x, y, z), (qx, qy, qz, qw) = pose
        self.put(_POSE, 8, x, y, z, qx, qy, qz, qw)

    def bytes(self) -> bytes:
        return ENCAPSULATION + bytes(self.buf)


def pose_stamped(record: PoseStamped) -> bytes:
    w = _Writer()
    w.header(record.header)
    w.pose(record.pose)
    return w.bytes()


def pose_array(record: PoseArray) -> bytes:
    w = _Writer()
    w.header(record.header)
    w.u32(len(record.poses))
    if len(record.poses):  # one alignment for all: each pose is 56 bytes, so every next one stays on 8
        w.align(8)
        w.buf += np.ascontiguousarray(record.poses, dtype="<f8").tobytes()
    return w.bytes()


def path(record: Path) -> bytes:
    """nav_msgs/Path: a header, then each PoseStamped."""
    w = _Writer()
    w.header(record.header)
    w.u32(len(record.poses))
    for stamped in record.poses:
        w.header(stamped.header)
        w.pose(stamped.pose)
    return w.bytes()


def _marker(w: _Writer, mk: Marker) -> None:
    """visualization_msgs/Marker (Jazzy's): the fields the core sets, then the empty rest (no lifetime: it stays
    until replaced; no per-point colours, texture, UV coordinates or mesh)."""
    w.header(mk.header)
    w.string(mk.ns)
    w.put(_I32X3, 4, mk.id, int(mk.type), MARKER_ADD)
    w.pose(mk.pose)
    w.put(_VEC3, 8, *mk.scale)
    w.put(_RGBA, 4, *mk.color)
    w.put(_TIME, 4, 0, 0)  # lifetime: builtin_interfaces/Duration, 0 = forever
    w.u8(0)  # frame_locked
    w.u32(len(mk.points))
    if mk.points:
        w.align(8)
        w.buf += b"".join(_VEC3.pack(*p) for p in mk.points)
    w.u32(0)  # colors
    w.string("")  # texture_resource
    w.header(Header(0, ""))  # texture: sensor_msgs/CompressedImage, empty
    w.string("")  # its format
    w.u32(0)  # its data
    w.u32(0)  # uv_coordinates
    w.string(mk.text)
    w.string("")  # mesh_resource
    w.string("")  # mesh_file.filename
    w.u32(0)  # mesh_file.data
    w.u8(0)  # mesh_use_embedded_materials


def marker_array(record: MarkerArray) -> bytes:
    w = _Writer()
    w.u32(len(record.markers))
    for mk in record.markers:
        _marker(w, mk)
    return w.bytes()


def diagnostic_array(record: DiagnosticArray) -> bytes:
    """diagnostic_msgs/DiagnosticArray: a header, then each status (level as one byte, three strings, its
    key-value pairs)."""
    w = _Writer()
    w.header(record.header)
    w.u32(len(record.status))
    for status in record.status:
        w.u8(int(status.level))
        w.string(status.name)
        w.string(status.message)
        w.string(status.hardware_id)
        w.u32(len(status.values))
        for key, value in status.values:
            w.string(key)
            w.string(value)
    return w.bytes()


SERIALISERS: dict[type, Callable] = {PoseStamped: pose_stamped, PoseArray: pose_array, Path: path,
                                     MarkerArray: marker_array, DiagnosticArray: diagnostic_array}
"""Every record of the core, as CDR bytes."""
