"""The Crazyflie firmware's packed localization layouts, written from its C structs (crtp_localization_service.c)
and its quaternion decompression (quatcompress.h), apart from the product's encoder so the two check each
other: what a real drone would read from the bytes the radio bridge broadcasts."""

from __future__ import annotations

import math
import struct

POSITION_PACKED_ITEM = struct.Struct("<Bhhh")  # uint8 id; int16 x, y, z [mm]
POSE_PACKED_ITEM = struct.Struct("<BhhhI")  # uint8 id; int16 x, y, z [mm]; uint32 quat
EXT_POSE_PACKED_TYPE = 9
EMERGENCY_STOP_TYPE = 3
"""The localization service's generic channel: type 3 stops the motors."""
CRTP_MAX_DATA = 30
"""Bytes after the CRTP header a packet may carry."""


def quat_decompress(comp: int) -> tuple[float, float, float, float]:
    """``quatdecompress``: (x, y, z, w) from the 32-bit "smallest three" form."""
    mask = (1 << 9) - 1
    largest = comp >> 30
    q = [0.0] * 4
    squares = 0.0
    for i in (3, 2, 1, 0):
        if i != largest:
            magnitude, negative = comp & mask, (comp >> 9) & 1
            comp >>= 10
            q[i] = (1.0 / math.sqrt(2.0)) * magnitude / mask * (-1.0 if negative else 1.0)
            squares += q[i] * q[i]
    q[largest] = math.sqrt(max(0.0, 1.0 - squares))
    return q[0], q[1], q[2], q[3]


def position_items(data: bytes) -> list[tuple[int, tuple[float, float, float]]]:
    """``extPositionPackedHandler``: the items of a channel-2 packet's data, positions [m]."""
    count = len(data) // POSITION_PACKED_ITEM.size
    items = [POSITION_PACKED_ITEM.unpack_from(data, k * POSITION_PACKED_ITEM.size) for k in range(count)]
    return [(ident, (x / 1000.0, y / 1000.0, z / 1000.0)) for ident, x, y, z in items]


def pose_items(data: bytes) -> list[tuple[int, tuple[float, float, float], tuple[float, float, float, float]]]:
    """The generic channel's ``EXT_POSE_PACKED``: the items after the type byte, positions [m], (x, y, z, w)."""
    body = data[1:]
    count = len(body) // POSE_PACKED_ITEM.size
    items = [POSE_PACKED_ITEM.unpack_from(body, k * POSE_PACKED_ITEM.size) for k in range(count)]
    return [(ident, (x / 1000.0, y / 1000.0, z / 1000.0), quat_decompress(q)) for ident, x, y, z, q in items]
