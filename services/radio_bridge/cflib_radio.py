"""What the cflib backend sends, off the bridge's loop: one writer thread per link, one broadcaster per
Crazyradio.

cflib's radio link takes one packet at a time (a queue of one) and its ``send_packet`` waits until the link's
thread has taken the last; with several links sharing a dongle that wait is several packets long. The bridge's
loop must never wait on a radio (it is the last line: it holds and lands drones), so each link gets a
:class:`LinkWriter`: commands go out in order and are never dropped, a setpoint waits in a slot of one (a newer
one replaces it). Each dongle's drones get their mocap poses packed into broadcasts by a :class:`Broadcaster`
(services/radio_bridge/packing.py) through cflib's own shared instance of that dongle, the one its links use.
"""

from __future__ import annotations

import array
import logging
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from services.radio_bridge.packing import Packed, emergency_stop_packet, pack_poses, pack_positions

log = logging.getLogger("swarmpath.radio.cflib")

BROADCAST_ADDRESS = (0xFF, 0xE7, 0xE7, 0xE7, 0xE7)
"""The Crazyflie's broadcast address: every drone on the channel hears it, none acks."""
CLOSE_TIMEOUT_S = 2.0
BROADCAST_REPEATS = 15
"""A broadcast command is never acked: sent this many times, back to back (Crazyswarm2's ``num_repeats``)."""
LINK_ARC = 3
"""The dongle's retries of an unacked packet for its links: cflib's (and the firmware's) default."""
FRAME_BURST = 2.0
"""Frames a broadcaster may send back to back after a late one: at most ``rate_hz`` on average, but mocap's
jitter is not cut (paced to exactly one frame a period, two frames in one period kept only the newer)."""

Send = Callable[[], None]


class _Captured:
    """Stands in for a ``Crazyflie`` to cflib's commanders: keeps each packet they make (header byte, data)."""

    def __init__(self) -> None:
        self.packets: list[bytes] = []

    def send_packet(self, packet: object) -> None:
        self.packets.append(bytes([packet.header]) + bytes(packet.data))  # type: ignore[attr-defined]


def takeoff_packets(height_m: float, duration_s: float) -> list[bytes]:
    """cflib's own high-level take-off to ``height_m`` [m, world] in ``duration_s`` [s], every group."""
    from cflib.crazyflie.high_level_commander import HighLevelCommander

    captured = _Captured()
    HighLevelCommander(captured).takeoff(height_m, duration_s)
    return captured.packets


def landing_packets(duration_s: float) -> list[bytes]:
    """cflib's notify-stop (streamed setpoints give way to the high-level commander: crazyflie-firmware
    #1297), then its high-level landing to the floor in ``duration_s`` [s]."""
    from cflib.crazyflie.commander import Commander
    from cflib.crazyflie.high_level_commander import HighLevelCommander

    captured = _Captured()
    Commander(captured).send_notify_setpoint_stop()
    HighLevelCommander(captured).land(0.0, duration_s)
    return captured.packets


def enqueue_together(radio: object, packets: list[bytes]) -> bool:
    """ARC 0, ``packets``, ARC ``LINK_ARC``: put into the dongle thread's queue of cflib's shared instance
    ``radio`` back to back, then each packet's answer awaited. Its own ``send_packet`` waits for the answer
    before the next can be queued, and while the broadcaster waited its turn every link's next packet would
    join the queue at ARC 0 (16% of the gate's link packets, 67% of eight drones'; cflib's link quality then
    counts a lost one as never retried). The instance's queues are cflib's (0.1.34), not its API: False, and
    nothing queued, where they are not there."""
    try:
        from cflib.crtp.radiodriver import _RadioCommands

        set_arc, send = _RadioCommands.SET_ARC, _RadioCommands.SEND_PACKET
        queue, answers, me = radio._cmd_queue, radio._rsp_queue, radio._instance_id  # type: ignore[attr-defined]
        where = (radio._channel, radio._address, radio._datarate)  # type: ignore[attr-defined]
    except (ImportError, AttributeError):
        return False
    queue.put((me, set_arc, 0))
    for packet in packets:
        queue.put((me, send, (*where, array.array("B", packet))))
    queue.put((me, set_arc, LINK_ARC))
    for _ in packets:
        answers.get()
    return True


class LinkWriter:
    """One link's sends on a thread of its own: commands first and in order, then the newest setpoint."""

    def __init__(self, name: str) -> None:
        self.name = name
        self._cond = threading.Condition()
        self._commands: deque[Send] = deque()
        self._setpoint: Send | None = None
        self._closing = False
        self.sent = self.replaced = self.failed = 0
        """Setpoints sent, setpoints replaced before they went (the link was slower than the bridge), sends
        that raised."""
        self._thread = threading.Thread(target=self._run, name=f"link-{name}", daemon=True)
        self._thread.start()

    def command(self, send: Send) -> None:
        """Queued behind earlier commands; a setpoint not yet sent is dropped (the command supersedes it)."""
        with self._cond:
            self._commands.append(send)
            self._setpoint = None
            self._cond.notify()

    def setpoint(self, send: Send) -> None:
        with self._cond:
            if self._setpoint is not None:
                self.replaced += 1
            self._setpoint = send
            self._cond.notify()

    def _next(self) -> tuple[Send | None, bool]:
        with self._cond:
            self._cond.wait_for(lambda: self._commands or self._setpoint is not None or self._closing)
            if self._commands:
                return self._commands.popleft(), False
            if self._setpoint is not None:
                send, self._setpoint = self._setpoint, None
                return send, True
            return None, False

    def _run(self) -> None:
        while True:
            send, is_setpoint = self._next()
            if send is None:
                return
            try:
                send()
                self.sent += is_setpoint
            except Exception as exc:  # a link gone: the backend notices its silence and says so
                self.failed += 1
                if self.failed == 1:
                    log.warning("%s: a send failed (%s)", self.name, str(exc).splitlines()[0][:200] if str(exc) else
                                type(exc).__name__)

    def close(self) -> None:
        """Send what commands are queued (a landing, an emergency stop), then stop."""
        with self._cond:
            self._setpoint = None
            self._closing = True
            self._cond.notify()
        self._thread.join(timeout=CLOSE_TIMEOUT_S)


class Broadcaster:
    """One Crazyradio's drones' poses, packed and broadcast at most ``rate_hz``, the newest of each drone's
    (with its orientation where mocap gives it, else its position alone)."""

    def __init__(self, devid: int, channel: int, datarate: int, ids: dict[int, int], rate_hz: float,
                 posed: set[int]) -> None:
        """``ids``: the backend's drone index -> its packed id (its address's last byte); ``posed``: the
        indices whose poses go with their orientation (mocap gives it), the others' positions alone."""
        from cflib.crtp.radiodriver import RadioManager

        self.devid, self.period_s, self.posed = devid, 1.0 / rate_hz, posed
        self._radio = RadioManager.open(devid)
        self._radio.set_channel(channel)
        self._radio.set_data_rate(datarate)
        self._radio.set_address(BROADCAST_ADDRESS)
        self._ids = ids
        self._cond = threading.Condition()
        self._fresh: dict[int, tuple[list[float], list[float]]] = {}
        self._urgent: deque[bytes] = deque()
        self._closing = False
        self.frames = self.packets = self.left_out = self.urgent_sent = 0
        self._thread = threading.Thread(target=self._run, name=f"broadcast-{devid}", daemon=True)
        self._thread.start()

    def offer(self, idx: np.ndarray, positions: np.ndarray, orientations: np.ndarray) -> None:
        """Fresh poses [m, world; x, y, z, w] of some of this dongle's drones (others are ignored)."""
        with self._cond:
            for i, p, q in zip(idx.tolist(), positions.tolist(), orientations.tolist(), strict=True):
                if i in self._ids:
                    self._fresh[i] = (p, q)
            self._cond.notify()

    def command(self, packets: list[bytes]) -> None:
        """Every drone on the channel hears ``packets``: each broadcast ``BROADCAST_REPEATS`` times, in order,
        before any pose waiting."""
        with self._cond:
            for packet in packets:
                self._urgent.extend([packet] * BROADCAST_REPEATS)
            self._cond.notify()

    def emergency_stop(self) -> None:
        """Every drone on the channel stops its motors (the localization service's stop); a take-off or
        landing not yet broadcast is dropped."""
        with self._cond:
            self._urgent.clear()
        self.command([emergency_stop_packet()])

    def _send_unacked(self, packets: list[bytes]) -> None:
        """``packets`` to the broadcast address with the dongle's retries off for them: no drone acks a
        broadcast, so a Crazyradio PA would send each ``LINK_ARC`` more times, waiting for an ack each time
        (about 2 ms a packet); two ARC requests cost 1 ms a frame. cflib's dongle thread serves one queue in
        order, so the requests and the packets go into it together (:func:`enqueue_together`): a link's
        packet queued meanwhile would go without the dongle's retries."""
        if not enqueue_together(self._radio, packets):
            self._radio.set_arc(0)  # not that cflib: one at a time, as its instance allows
            try:
                for packet in packets:
                    self._radio.send_packet(array.array("B", packet))
            finally:
                self._radio.set_arc(LINK_ARC)

    def _send_urgent(self) -> None:
        with self._cond:
            packets, self._urgent = list(self._urgent), deque()
        if packets:
            self._send_unacked(packets)
            self.urgent_sent += len(packets)

    def _packed(self, fresh: dict[int, tuple[list[float], list[float]]]) -> Packed:
        """Poses for the drones ``posed``, then positions for the others."""
        with_q = [i for i in fresh if i in self.posed]
        alone = [i for i in fresh if i not in self.posed]
        poses = pack_poses([self._ids[i] for i in with_q],
                           np.array([fresh[i][0] for i in with_q], dtype=float).reshape(-1, 3),
                           np.array([fresh[i][1] for i in with_q], dtype=float).reshape(-1, 4))
        positions = pack_positions([self._ids[i] for i in alone],
                                   np.array([fresh[i][0] for i in alone], dtype=float).reshape(-1, 3))
        return Packed(poses.packets + positions.packets, poses.left_out + positions.left_out)

    def _run(self) -> None:
        allowance, last = FRAME_BURST, time.monotonic()
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._fresh or self._urgent or self._closing)
                urgent = bool(self._urgent)
            if urgent:
                self._send_urgent()
            with self._cond:
                if self._closing:
                    return
                if not self._fresh:
                    continue
                fresh, self._fresh = self._fresh, {}
            packed = self._packed(fresh)
            self.left_out += packed.left_out
            self._send_unacked(packed.packets)
            self.frames += 1
            self.packets += len(packed.packets)
            now = time.monotonic()
            allowance = min(FRAME_BURST, allowance + (now - last) / self.period_s) - 1.0
            last = now
            if allowance < 0.0:  # ahead of the plan's rate: the next frame waits its turn
                time.sleep(-allowance * self.period_s)

    def close(self) -> None:
        """An emergency stop still queued goes out first."""
        with self._cond:
            self._closing = True
            self._cond.notify()
        self._thread.join(timeout=CLOSE_TIMEOUT_S)
        if not self._thread.is_alive():  # never two senders on the dongle's instance
            self._send_urgent()
        self._radio.close()
