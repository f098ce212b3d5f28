"""Packed broadcast poses (services/radio_bridge/packing.py) read back through the firmware's own layouts
(tests/support/firmware_layouts.py): byte for byte, positions in mm, quaternions within their resolution; and
how a frame of them goes into cflib's queue to its dongle (services/radio_bridge/cflib_radio.py)."""

from __future__ import annotations

import math
import queue

import numpy as np
import pytest

from services.radio_bridge.cflib_radio import BROADCAST_ADDRESS, LINK_ARC, enqueue_together
from services.radio_bridge.packing import pack_poses, pack_positions, quat_compress
from tests.support.firmware_layouts import (
    CRTP_MAX_DATA,
    EXT_POSE_PACKED_TYPE,
    pose_items,
    position_items,
    quat_decompress,
)

RESOLUTION = (1.0 / math.sqrt(2.0)) / 511
"""One step of a compressed quaternion element."""


def test_six_positions_go_in_two_packets_of_the_firmware_s_layout() -> None:
    ids = [1, 2, 3, 4, 5, 0xAB]
    positions = np.array([[0.0, 0.0, 0.0], [1.2346, -2.0, 0.5], [-3.6, 1.5, 1.0], [10.0, -10.0, 2.5],
                          [0.0004, -0.0006, 0.001], [-32.767, 32.767, 0.0]])
    packed = pack_positions(ids, positions)
    assert [len(p) for p in packed.packets] == [1 + 4 * 7, 1 + 2 * 7] and packed.left_out == 0
    assert all(p[0] == 0x6E for p in packed.packets)  # port 6, channel 2, the link bits set
    assert all(len(p) - 1 <= CRTP_MAX_DATA for p in packed.packets)
    items = [item for p in packed.packets for item in position_items(p[1:])]
    assert [ident for ident, _ in items] == ids
    for (_, got), want in zip(items, positions.tolist(), strict=True):
        assert got == pytest.approx(want, abs=0.0005)  # millimetres, rounded
    assert packed.packets[0][1:8] == bytes([1, 0, 0, 0, 0, 0, 0])
    assert packed.packets[0][8:15] == bytes([2]) + (1235).to_bytes(2, "little", signed=True) + \
        (-2000).to_bytes(2, "little", signed=True) + (500).to_bytes(2, "little", signed=True)


def test_a_position_beyond_int16_millimetres_or_not_finite_is_left_out_and_counted() -> None:
    packed = pack_positions([1, 2, 3], np.array([[33.0, 0, 0], [np.nan, 0, 0], [1.0, 1.0, 1.0]]))
    assert packed.left_out == 2 and [ident for ident, _ in position_items(packed.packets[0][1:])] == [3]


def test_poses_go_two_a_packet_with_their_type_byte_and_the_quaternion_round_trips() -> None:
    rng = np.random.default_rng(7)
    quats = rng.normal(size=(5, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    positions = rng.uniform(-5, 5, (5, 3))
    packed = pack_poses([10, 11, 12, 13, 14], positions, quats)
    assert [len(p) for p in packed.packets] == [2 + 2 * 11, 2 + 2 * 11, 2 + 11]
    assert all(p[0] == 0x6D and p[1] == EXT_POSE_PACKED_TYPE for p in packed.packets)
    items = [item for p in packed.packets for item in pose_items(p[1:])]
    for (ident, position, q), want_id, want_p, want_q in zip(items, range(10, 15), positions, quats, strict=True):
        assert ident == want_id and position == pytest.approx(want_p.tolist(), abs=0.0005)
        sign = 1.0 if np.dot(q, want_q) >= 0 else -1.0  # q and -q are one rotation
        assert np.abs(sign * np.array(q) - want_q).max() < 2 * RESOLUTION


def test_the_compression_is_the_firmware_s_on_known_quaternions() -> None:
    assert quat_compress((0.0, 0.0, 0.0, 1.0)) == 3 << 30  # identity: w largest, the rest zero
    flipped = quat_compress((0.0, 0.0, 0.0, -1.0))  # -q is q: the largest goes positive, the zeros as -0
    assert flipped == 3 << 30 | 1 << 29 | 1 << 19 | 1 << 9 and quat_decompress(flipped) == pytest.approx((0, 0, 0, 1))
    half = math.sqrt(0.5)  # 90 degrees about z: (0, 0, 0.707, 0.707); the first largest is z (index 2)
    packed = quat_compress((0.0, 0.0, half, half))
    assert packed >> 30 == 2 and packed & 0x3FF == 511  # w: full magnitude, positive
    assert quat_decompress(packed) == pytest.approx((0.0, 0.0, half, half), abs=RESOLUTION)


class _SharedInstance:
    """What ``enqueue_together`` reads of cflib's shared instance of a dongle: its queue to the dongle's
    thread, its queue of answers, its id and where it sends."""

    def __init__(self, answers: int) -> None:
        self._cmd_queue: queue.Queue = queue.Queue()
        self._rsp_queue: queue.Queue = queue.Queue()
        for _ in range(answers):
            self._rsp_queue.put("ack")
        self._instance_id, self._channel, self._address, self._datarate = 7, 80, BROADCAST_ADDRESS, 2


def test_a_frame_goes_into_cflib_s_queue_with_the_retries_off_around_it_and_nothing_between() -> None:
    from cflib.crtp.radiodriver import _RadioCommands

    radio = _SharedInstance(answers=2)
    assert enqueue_together(radio, [b"\x6e\x01", b"\x6e\x02"])
    queued = list(radio._cmd_queue.queue)
    assert [(who, what) for who, what, _ in queued] == [
        (7, _RadioCommands.SET_ARC), (7, _RadioCommands.SEND_PACKET), (7, _RadioCommands.SEND_PACKET),
        (7, _RadioCommands.SET_ARC)]
    assert (queued[0][2], queued[-1][2]) == (0, LINK_ARC)
    assert [(ch, addr, rate, bytes(data)) for ch, addr, rate, data in (q[2] for q in queued[1:3])] == [
        (80, BROADCAST_ADDRESS, 2, b"\x6e\x01"), (80, BROADCAST_ADDRESS, 2, b"\x6e\x02")]
    assert radio._rsp_queue.empty(), "each packet's answer awaited"


def test_without_cflib_s_queues_a_frame_is_not_queued_that_way() -> None:
    assert not enqueue_together(object(), [b"\x6e\x01"])
