"""Mocap poses packed for a radio broadcast, in the Crazyflie firmware's own layouts (crazyflie-firmware
``src/modules/src/crtp_localization_service.c``, CRTP port 6). Pure: bytes in, bytes out.

* ``EXT_POSITION_PACKED`` (channel 2): items ``{uint8 id; int16 x, y, z [mm]}``, 7 bytes, 4 a packet;
* ``EXT_POSE_PACKED`` (channel 1, type byte 9): items ``{uint8 id; int16 x, y, z [mm]; uint32 quat}``,
  11 bytes, 2 a packet, the quaternion in the firmware's "smallest three" compression (``quatcompress.h``).

``id`` is the last byte of the drone's radio address; a drone takes the item with its id as its own external
pose and the others' for peer localization. Positions are in the world frame; values beyond int16 mm
(32.767 m) cannot be sent: such an item is left out and counted.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

LOCALIZATION_PORT = 6
GENERIC_CHANNEL, POSITION_PACKED_CHANNEL = 1, 2
EXT_POSE_PACKED = 9
"""The generic channel's type byte for packed poses."""
EMERGENCY_STOP = 3
"""The generic channel's type byte for an emergency stop (what Crazyswarm broadcasts: every drone that hears
it stops its motors)."""
POSITION_ITEM = struct.Struct("<Bhhh")
POSE_ITEM = struct.Struct("<BhhhI")
POSITIONS_PER_PACKET, POSES_PER_PACKET = 4, 2
MM_PER_M = 1000.0
INT16_MM = 32767
QUAT_BITS = 9
QUAT_MASK = (1 << QUAT_BITS) - 1
SMALLEST_THREE_MAX = 1.0 / math.sqrt(2.0)
"""The largest the second-largest element of a unit quaternion can be: the compressed range."""


def crtp_header(port: int, channel: int) -> int:
    """A CRTP header byte (the two link bits set, as cflib sets them)."""
    return (port & 0x0F) << 4 | 0x0C | (channel & 0x03)


def emergency_stop_packet() -> bytes:
    """The localization service's emergency stop, for a broadcast."""
    return bytes([crtp_header(LOCALIZATION_PORT, GENERIC_CHANNEL), EMERGENCY_STOP])


def quat_compress(q: Sequence[float]) -> int:
    """A unit quaternion (x, y, z, w) in 32 bits, as the firmware's ``quatcompress``: the index of the largest
    element (2 bits), then the other three, each a sign bit and 9 bits of magnitude over 1/sqrt(2)."""
    largest = max(range(4), key=lambda i: abs(q[i]))
    negate = q[largest] < 0
    packed = largest
    for i in range(4):
        if i != largest:
            negative = (q[i] < 0) ^ negate
            magnitude = int(QUAT_MASK * (abs(q[i]) / SMALLEST_THREE_MAX) + 0.5)
            packed = (packed << 10) | (int(negative) << QUAT_BITS) | magnitude
    return packed


@dataclass(frozen=True)
class Packed:
    """One frame's packets (CRTP header first, each at most 31 bytes) and the items left out of range."""

    packets: list[bytes]
    left_out: int


def _millimetres(position: Sequence[float]) -> tuple[int, int, int] | None:
    mm = [round(v * MM_PER_M) for v in position]
    return (mm[0], mm[1], mm[2]) if all(-INT16_MM <= v <= INT16_MM for v in mm) else None


def pack_positions(ids: Sequence[int], positions: np.ndarray) -> Packed:
    """``EXT_POSITION_PACKED`` packets for drones ``ids`` (address bytes) at ``positions`` (N, 3) [m, world]."""
    items, left_out = [], 0
    for ident, position in zip(ids, positions.tolist(), strict=True):
        mm = _millimetres(position) if all(map(math.isfinite, position)) else None
        if mm is None:
            left_out += 1
            continue
        items.append(POSITION_ITEM.pack(ident, *mm))
    header = bytes([crtp_header(LOCALIZATION_PORT, POSITION_PACKED_CHANNEL)])
    packets = [header + b"".join(items[k:k + POSITIONS_PER_PACKET])
               for k in range(0, len(items), POSITIONS_PER_PACKET)]
    return Packed(packets, left_out)


def pack_poses(ids: Sequence[int], positions: np.ndarray, orientations: np.ndarray) -> Packed:
    """``EXT_POSE_PACKED`` packets: ``positions`` (N, 3) [m, world], ``orientations`` (N, 4) unit quaternions
    (x, y, z, w) [world]."""
    items, left_out = [], 0
    for ident, position, q in zip(ids, positions.tolist(), orientations.tolist(), strict=True):
        finite = all(map(math.isfinite, [*position, *q]))
        mm = _millimetres(position) if finite else None
        norm = math.sqrt(sum(v * v for v in q)) if finite else 0.0
        if mm is None or norm < 1e-6:
            left_out += 1
            continue
        items.append(POSE_ITEM.pack(ident, *mm, quat_compress([v / norm for v in q])))
    header = bytes([crtp_header(LOCALIZATION_PORT, GENERIC_CHANNEL), EXT_POSE_PACKED])
    packets = [header + b"".join(items[k:k + POSES_PER_PACKET]) for k in range(0, len(items), POSES_PER_PACKET)]
    return Packed(packets, left_out)
