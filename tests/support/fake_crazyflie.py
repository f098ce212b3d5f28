"""Fake Crazyflies behind cflib's own seam, its UDP link: each drone answers CRTP on a loopback UDP port, so
**unmodified cflib** connects, fetches the log and parameter tables, writes parameters, streams log blocks
and sends commander, high-level, external-pose and supervisor packets. The drones are our simulator
(``SimDrones``, point model); their ground truth goes out on ``{ns}/sim/truth`` for the sim mocap source.

    python -m tests.support.fake_crazyflie --scenario S.yaml --ports 19850,19851,... --connect ROUTER --report OUT.json
    python -m tests.support.fake_crazyflie --scenario S.yaml --air PORT --uris radio://0/80/2M/E7E7E7E701,... ...

With ``--air`` the drones are on the radio instead: one UDP port where fake Crazyradio dongles
(tests/support/fake_crazyradio.py) send each packet they transmit; it reaches the drone tuned to its channel,
data rate and address (a broadcast, address FF:E7:E7:E7:E7, every drone on the channel), which answers in
the ack with its next downlink packet, as the Crazyflie's radio does (with cflib's safelink: a packet sent
again is not acted on twice, a downlink packet is resent until the ack says it arrived; with nothing to
send, a null packet).

On SIGTERM it writes ``--report``: per drone what it received (take-offs, landings, full-state setpoints,
external poses, parameters, notify-stops before high-level commands, emergency stops, arming). SIGUSR1
crashes the drone named by ``--crash`` (its radio goes silent, it falls): a drone lost mid-flight.
``--brushless``: every drone must be armed before its motors spin (a Brushless Crazyflie); ``--refuse-arming
ID`` never arms that one. Link-control echo packets (cflib's latency pings) are answered.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import select
import signal
import socket
import struct
import sys
import threading
import time
import zlib
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import zenoh

from services.radio_bridge.sim_backend import EMERGENCY, FLYING, LANDED, SimDrones
from shared import messages as m
from shared.keys import Keys
from shared.realtime import MAX_PRIORITY
from shared.scenario import load_scenario
from shared.zenoh_config import zenoh_config
from tests.support import firmware_layouts
from tests.support.fake_crazyradio import DATAGRAM as AIR_HEAD  # what each packet from a fake dongle starts with

PROTOCOL_VERSION = 12
TICK_S = 0.01
# CRTP ports and channels (cflib.crtp.crtpstack.CRTPPort and the services' modules)
PARAM, MEM, LOG, LOCALIZATION, GENERIC, HIGH_LEVEL, SUPERVISOR, PLATFORM, LINKCTRL = 2, 4, 5, 6, 7, 8, 9, 13, 15
TOC_CHANNEL = 0
LOG_TOC = [(0x07, "pm", "vbat"), (0x01, "pm", "state"), (0x02, "supervisor", "info"),
           (0x07, "stateEstimate", "x"), (0x07, "stateEstimate", "y"), (0x07, "stateEstimate", "z")]
READ_ONLY = 0x40
"""A parameter table entry's access bit: read-only."""
PARAM_TOC = [(0x08, "stabilizer", "estimator"), (0x08, "commander", "enHighLevel"),
             (0x06, "locSrv", "extPosStdDev"), (0x06, "locSrv", "extQuatStdDev"),
             (0x08, "kalman", "resetEstimation"), (0x08, "supervisor", "infdmp"),
             (0x08, "stabilizer", "controller"), (0x06, "kalman", "pNAcc_xy"), (0x08, "ring", "effect"),
             *((0x06, "pid_attitude", f"{axis}_{gain}") for axis in ("roll", "pitch", "yaw")
               for gain in ("kp", "ki", "kd")),
             (0x06, "posCtlPid", "xKp"), (0x06, "posCtlPid", "yKp"), (0x06, "posCtlPid", "zKp"),
             (0x09, "ring", "fadeTime"), (READ_ONLY | 0x0A, "firmware", "revision0")]
"""The parameters of a recent Crazyflie firmware that the tests use, with their real types (float, uint8,
uint16, a read-only uint32): the firmware's names, not ours."""
PARAM_FORMATS = {0x08: "<B", 0x09: "<H", 0x0A: "<L", 0x06: "<f"}
LOG_FORMATS = {0x01: "<B", 0x02: "<H", 0x07: "<f"}


def param_format(kind: int) -> str:
    return PARAM_FORMATS[kind & 0x0F]


def _header(port: int, channel: int) -> int:
    return (port & 0x0F) << 4 | 0x0C | (channel & 0x03)


NULL_PACKET = 0xF3
"""Port 15, channel 3: the null packet (a radio poll up, nothing to say down)."""
SAFELINK_ENABLE = b"\xff\x05\x01"
SAFELINK_BITS = 0x0C
DOWNLINK_QUEUE = 100
"""Packets a drone holds for the radio before it drops the oldest (its CRTP queue)."""
BROADCAST_ADDRESS = bytes([0xFF, 0xE7, 0xE7, 0xE7, 0xE7])
ACKED = bytes([0x01])
AIR_SWITCH_INTERVAL_S = 0.0002
AIR_PRIORITY = MAX_PRIORITY + 10
"""SCHED_FIFO priority of the drones on the air, above every service's: they stand for hardware (a Crazyflie's
radio acks in microseconds whatever the host is doing). Below the services, the air answered a dongle in
0.36 ms at the median but 5.4 ms at p90 while the stack was busy, and the drones got 90% of their poses."""


@dataclass
class RadioSide:
    """A drone on the radio: where it listens, what waits to go down in acks, cflib's safelink state."""

    channel: int
    datarate: int
    address: bytes
    downlink: collections.deque[bytes] = field(default_factory=lambda: collections.deque(maxlen=DOWNLINK_QUEUE))
    safelink: bool = False
    up_expected: int = 0
    pending: bytes | None = None
    pending_bit: int = 0


@dataclass
class FakeDrone:
    """One fake's radio side: its socket, the client's address, its parameters, log blocks, what it received."""

    drone_id: str
    sock: socket.socket | None
    battery_v: float
    radio: RadioSide | None = None
    client: tuple[str, int] | None = None
    params: dict[int, float] = field(default_factory=dict)
    """Its parameters' values by table index (all 0 at power-on)."""
    first_reading_delay_s: float = 0.0
    """Beyond a period, how late its log blocks' first packets come (inf: never: a log block that never
    delivers)."""
    keeps_params: bool = False
    """Echoes each parameter write but keeps its old value (a firmware that clamps or ignores it): a read-back
    shows it."""
    blocks: dict[int, tuple[list[int], float, float]] = field(default_factory=dict)  # id: vars, period, next
    received: Counter[str] = field(default_factory=Counter)
    last_setpoint_s: float | None = None
    streaming: bool = False
    crashed: bool = False
    armed: bool = True
    arms_on_request: bool = True
    arrivals: dict[str, list[float]] = field(default_factory=lambda: {"extpose": [], "full_state": []})
    """When each external pose and each full-state setpoint arrived [s, monotonic]: their rates."""
    last_packed: tuple | None = None
    """The last packed position (and quaternion) this drone took as its own [m, (x, y, z, w)]."""


def radio_side(uri: str) -> RadioSide:
    """Where a drone with this ``radio://`` URI listens (parsed as cflib parses it)."""
    from cflib.crtp.radiodriver import RadioDriver

    _, channel, datarate, address, _ = RadioDriver.parse_uri(uri)
    return RadioSide(channel, datarate, bytes(address))


@dataclass(frozen=True)
class Firmware:
    """What the fake drones' firmware is like: its CRTP protocol version, the parameters, log variables or log
    groups it lacks (an older or a custom build), each drone's first log packet later than a period, and drones
    that keep their parameters whatever is written."""

    protocol: int = PROTOCOL_VERSION
    lacks: frozenset[str] = frozenset()
    first_reading_delay_s: dict[str, float] = field(default_factory=dict)
    keeps_params: frozenset[str] = frozenset()

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Firmware:
        delays = {}
        for item in filter(None, args.first_reading_delay.split(",")):
            drone_id, _, seconds = item.partition("=")
            delays[drone_id] = float(seconds)
        delays.update({d: math.inf for d in filter(None, args.silent_log.split(","))})
        return cls(args.protocol, frozenset(filter(None, args.lacks.split(","))), delays,
                   frozenset(filter(None, args.keeps_params.split(","))))


class FakeFleet:
    def __init__(self, scenario_path: str, ports: list[int], ns: str, battery_v: list[float],
                 brushless: bool = False, refuse_arming: str | None = None, uris: list[str] | None = None,
                 firmware: Firmware | None = None) -> None:
        firmware = firmware or Firmware()
        self.param_toc = [e for e in PARAM_TOC if f"{e[1]}.{e[2]}" not in firmware.lacks]
        self.log_toc = [e for e in LOG_TOC if f"{e[1]}.{e[2]}" not in firmware.lacks
                        and e[1] not in firmware.lacks]
        self.protocol = firmware.protocol
        self.scenario = load_scenario(scenario_path)
        count = len(uris) if uris else len(ports)
        ids = list(self.scenario.drone_ids)[:count]
        self.sim = SimDrones(ids, self.scenario.start_slots()[:count], self.scenario.altitude)
        self.drones = []
        for i, drone_id in enumerate(ids):
            sock = None
            if not uris:
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                sock.bind(("127.0.0.1", ports[i]))
                sock.setblocking(False)
            self.drones.append(FakeDrone(drone_id, sock, battery_v[i] if i < len(battery_v) else 4.1,
                                         radio_side(uris[i]) if uris else None,
                                         armed=not brushless, arms_on_request=drone_id != refuse_arming,
                                         first_reading_delay_s=firmware.first_reading_delay_s.get(drone_id, 0.0),
                                         keeps_params=drone_id in firmware.keeps_params,
                                         params={k: 0 for k in range(len(self.param_toc))}))
        self.keys = Keys(ns)
        self.started = time.monotonic()
        self.lock = threading.Lock()
        """Held by the air's thread and the main loop alike: the drones are one state."""
        self.dongles: dict[int, dict[str, int]] = {}
        """Per fake dongle: what it said it did (transfers, vendor requests), what the air saw (packets,
        broadcasts, packets no drone heard)."""

    # ---- the radio ----

    def send(self, drone: FakeDrone, port: int, channel: int, data: bytes) -> None:
        if drone.crashed:
            return
        packet = bytes([_header(port, channel)]) + data
        if drone.radio is not None:
            if len(drone.radio.downlink) == DOWNLINK_QUEUE:
                drone.received["downlink_dropped"] += 1
            drone.radio.downlink.append(packet)
        elif drone.client is not None and drone.sock is not None:
            drone.sock.sendto(packet, drone.client)

    # ---- the radio (``--air``) ----

    def air(self, packet: bytes, now_s: float) -> bytes:
        """One packet a dongle sent, with its head: the ack the drone it reached answers (or no ack)."""
        if len(packet) < AIR_HEAD.size + 1:
            return bytes([0])
        dongle, channel, datarate, acks, arc, address, transfers, vendor, busy_us = AIR_HEAD.unpack_from(packet)
        payload = packet[AIR_HEAD.size:]
        seen = self.dongles.setdefault(dongle, collections.Counter())
        seen["transfers"], seen["vendor_requests"], seen["busy_ms"] = transfers, vendor, busy_us // 1000
        seen.setdefault("first_ms", int(now_s * 1000))
        seen["last_ms"] = int(now_s * 1000)
        seen["packets"] += 1
        tuned = [d for d in self.drones if d.radio is not None and not d.crashed
                 and d.radio.channel == channel and d.radio.datarate == datarate]
        if address == BROADCAST_ADDRESS:
            seen["broadcasts"] += 1
            seen["broadcasts_retried"] += bool(acks and arc)  # the dongle would send it ARC more times
            for drone in tuned:
                drone.received["broadcast_packets"] += 1
                self.handle(drone, payload[0] & ~SAFELINK_BITS, payload[1:], now_s, broadcast=True)
            return bytes([0])  # nobody acks a broadcast
        seen["unicast_without_retries"] += not (acks and arc)
        drone = next((d for d in tuned if d.radio is not None and d.radio.address == address), None)
        if drone is None:
            seen["unheard"] += 1
            return bytes([0])
        return ACKED + self._unicast(drone, payload, now_s)

    def _unicast(self, drone: FakeDrone, payload: bytes, now_s: float) -> bytes:
        radio = drone.radio
        assert radio is not None
        drone.received["radio_packets"] += 1
        if payload == SAFELINK_ENABLE:
            radio.safelink, radio.up_expected, radio.pending = True, 0, None
            return payload
        header = payload[0]
        fresh = True
        if radio.safelink:
            fresh = (header >> 3) & 1 == radio.up_expected
            if fresh:
                radio.up_expected ^= 1
            else:
                drone.received["radio_repeats"] += 1
        if (header & ~SAFELINK_BITS) & 0xFF == NULL_PACKET:
            drone.received["radio_polls"] += 1
        elif fresh:
            self.handle(drone, header & ~SAFELINK_BITS, payload[1:], now_s)
        if not radio.safelink:
            return radio.downlink.popleft() if radio.downlink else bytes([NULL_PACKET])
        down = (header >> 2) & 1
        if radio.pending is not None and radio.pending_bit != down:
            radio.pending = None  # the last ack arrived: cflib asks for the next one
        if radio.pending is None:
            radio.pending = radio.downlink.popleft() if radio.downlink else bytes([NULL_PACKET])
            radio.pending_bit = down
        return bytes([(radio.pending[0] & ~SAFELINK_BITS & 0xFF) | radio.pending_bit << 2]) + radio.pending[1:]

    def serve_air(self, sock: socket.socket, stop: threading.Event) -> None:
        """The air's thread: each packet answered at once (a dongle waits for its ack)."""
        sock.settimeout(0.2)
        while not stop.is_set():
            try:
                packet, sender = sock.recvfrom(128)
            except TimeoutError:
                continue
            with self.lock:
                ack = self.air(packet, time.monotonic())
            sock.sendto(ack, sender)

    def receive(self, now_s: float) -> None:
        sockets = [d.sock for d in self.drones if d.sock is not None]
        if not sockets:
            return
        ready, _, _ = select.select(sockets, [], [], 0)
        for drone in self.drones:
            if drone.sock not in ready:
                continue
            while drone.sock is not None:
                try:
                    datagram, addr = drone.sock.recvfrom(64)
                except BlockingIOError:
                    break
                if drone.crashed or not datagram:
                    continue
                drone.client = addr
                self.handle(drone, datagram[0], datagram[1:], now_s)

    def handle(self, drone: FakeDrone, header: int, data: bytes, now_s: float, broadcast: bool = False) -> None:
        """One CRTP packet for ``drone``; what came in a broadcast is counted apart (``..._broadcast``)."""
        port, channel = (header & 0xF0) >> 4, header & 0x03
        if header == 0xFF and drone.sock is not None:  # a scan's null probe
            drone.sock.sendto(b"\xff", drone.client)
        elif port == LINKCTRL and channel == 0:  # echo: cflib's latency ping
            self.send(drone, LINKCTRL, 0, data)
        elif port == LINKCTRL and channel == 1:
            self.send(drone, LINKCTRL, 1, b"Bitcraze Crazyflie" + bytes(12))
        elif port == PLATFORM and channel == 1 and data[:1] == b"\x00":
            self.send(drone, PLATFORM, 1, bytes([0, self.protocol]))
        elif port == PLATFORM and channel == 0 and data[:1] == b"\x01":  # arming request
            drone.received["arm"] += 1
        elif port == MEM and channel == 0 and data[:1] == b"\x01":
            self.send(drone, MEM, 0, bytes([1, 0]))  # no memories
        elif port in (LOG, PARAM) and channel == TOC_CHANNEL:
            self._toc(drone, port, data)
        elif port == LOG and channel == 1:
            self._log_control(drone, data, now_s)
        elif port == PARAM and channel == 1:  # read: id, status, value
            ident = struct.unpack("<H", data[:2])[0]
            fmt = param_format(self.param_toc[ident][0])
            drone.received["param_reads"] += 1
            self.send(drone, PARAM, 1, data[:2] + b"\x00" + struct.pack(fmt, drone.params[ident]))
        elif port == PARAM and channel == 2:  # write: id, value (echoed)
            ident = struct.unpack("<H", data[:2])[0]
            kind, group, name = self.param_toc[ident]
            if not drone.keeps_params and not kind & READ_ONLY:
                drone.params[ident] = struct.unpack(param_format(kind), data[2:])[0]
            drone.received[f"param {group}.{name}"] += 1
            self.send(drone, PARAM, 2, data)
        elif port == GENERIC and channel == 0 and data[:1] == bytes([6]):
            self._full_state(drone, data, now_s)
        elif port == GENERIC and channel == 1 and data[:1] == b"\x00":
            drone.received["notify_setpoint_stop" + ("_broadcast" if broadcast else "")] += 1
            drone.streaming = False
        elif port == HIGH_LEVEL:
            self._high_level(drone, data, "_broadcast" if broadcast else "")
        elif port == LOCALIZATION and channel == 2:
            self._packed(drone, [(i, p, None) for i, p in firmware_layouts.position_items(data)], data, data, 7,
                         now_s)
        elif port == LOCALIZATION and channel == 1 and data[:1] == bytes([firmware_layouts.EXT_POSE_PACKED_TYPE]):
            self._packed(drone, firmware_layouts.pose_items(data), data, data[1:], 11, now_s)
        elif port == LOCALIZATION and channel == 1 and data[:1] == bytes([firmware_layouts.EMERGENCY_STOP_TYPE]):
            drone.received["estop_localization"] += 1  # what a broadcast emergency stop is
            self.sim.command("estop", [drone.drone_id], "emergency stop")
        elif port == LOCALIZATION and channel == 1 and data[:1] == bytes([8]):
            drone.received["extpose"] += 1
            drone.arrivals["extpose"].append(now_s)
        elif port == SUPERVISOR and channel == 1 and data[:1] == bytes([3]):
            drone.received["estop"] += 1
            self.sim.command("estop", [drone.drone_id], "emergency stop")
        elif port == SUPERVISOR and channel == 1 and data[:1] == bytes([1]):
            drone.received["arm"] += 1
            drone.armed = drone.armed or (drone.arms_on_request and data[1:2] == b"\x01")

    def _packed(self, drone: FakeDrone, items: list, data: bytes, body: bytes, item_bytes: int, now_s: float) -> None:
        """A packed broadcast: the item with this drone's id (its address's last byte) is its external pose; the
        packet must hold whole items, its data at most 30 bytes."""
        if not items or len(body) % item_bytes or len(data) > firmware_layouts.CRTP_MAX_DATA:
            drone.received["packed_malformed"] += 1
            return
        if drone.radio is None:
            return
        mine = [item for item in items if item[0] == drone.radio.address[-1]]
        drone.received["packed_items_for_others"] += len(items) - len(mine)
        for _, position, quaternion in mine:
            drone.received["packed_pose" if quaternion is not None else "packed_position"] += 1
            drone.arrivals["extpose"].append(now_s)
            drone.last_packed = (position, quaternion)

    def _toc(self, drone: FakeDrone, port: int, data: bytes) -> None:
        toc = self.log_toc if port == LOG else self.param_toc
        if data[:1] == b"\x03":  # info v2: count, crc (of the table's content, as the firmware's: a cache key)
            crc = zlib.crc32(repr(toc).encode())
            self.send(drone, port, 0, struct.pack("<BHI", 3, len(toc), crc) + bytes([8, 8]))
        elif data[:1] == b"\x02":  # item v2
            ident = struct.unpack("<H", data[1:3])[0]
            kind, group, name = toc[ident]
            self.send(drone, port, 0, bytes([2]) + struct.pack("<H", ident) + bytes([kind])
                      + group.encode() + b"\0" + name.encode() + b"\0")

    def _log_control(self, drone: FakeDrone, data: bytes, now_s: float) -> None:
        cmd = data[0]
        if cmd == 5:  # reset
            drone.blocks.clear()
            self.send(drone, LOG, 1, bytes([5, 0, 0]))
        elif cmd == 6:  # create block v2: id, then (storage/fetch, id lo, id hi) per variable
            block = data[1]
            variables = [struct.unpack("<H", data[3 + 3 * k:5 + 3 * k])[0] for k in range((len(data) - 2) // 3)]
            drone.blocks[block] = (variables, 0.1, math.inf)  # nothing until it is started
            self.send(drone, LOG, 1, bytes([6, block, 0]))
        elif cmd == 3:  # start: id, period in 10 ms
            block, period = data[1], data[2] * 0.01
            variables, _, _ = drone.blocks.get(block, ([], 0.1, now_s))
            period = max(period, 0.01)  # its first packet a period after it starts, as the firmware's timer does
            drone.blocks[block] = (variables, period, now_s + period + drone.first_reading_delay_s)
            self.send(drone, LOG, 1, bytes([3, block, 0]))
        elif cmd in (2, 4):  # delete, stop
            drone.blocks.pop(data[1], None)
            self.send(drone, LOG, 1, bytes([cmd, data[1], 0]))

    def _full_state(self, drone: FakeDrone, data: bytes, now_s: float) -> None:
        values = struct.unpack("<BhhhhhhhhhIhhh", data)
        position, velocity = np.array(values[1:4]) / 1000.0, np.array(values[4:7]) / 1000.0
        drone.received["full_state"] += 1
        drone.arrivals["full_state"].append(now_s)
        drone.streaming, drone.last_setpoint_s = True, now_s
        self.sim.set_setpoint(drone.drone_id, position, velocity)

    def _high_level(self, drone: FakeDrone, data: bytes, via: str) -> None:
        """``via``: "" on the drone's link, "_broadcast" in a broadcast (the counts' suffix)."""
        if drone.streaming:  # without a notify-stop first (crazyflie-firmware #1297)
            drone.received["hl_while_streaming" + via] += 1
        if data[0] == 7:  # takeoff 2: group mask, height, yaw, use current yaw, duration
            _, _, height, _, _, _ = struct.unpack("<BBff?f", data)
            drone.received["takeoff" + via] += 1
            i = self.sim.index[drone.drone_id]
            if not drone.armed:
                drone.received["takeoff_unarmed"] += 1  # the motors do not spin
            elif drone.battery_v >= 3.0:
                self.sim.altitude[i] = height
                self.sim.command("takeoff", [drone.drone_id])
        elif data[0] == 8:  # land 2
            drone.received["land" + via] += 1
            self.sim.command("land", [drone.drone_id])
        elif data[0] == 3:
            drone.received["hl_stop" + via] += 1

    # ---- the drones ----

    def log_values(self, drone: FakeDrone, variables: list[int]) -> bytes:
        i = self.sim.index[drone.drone_id]
        mode = int(self.sim.mode[i])
        flying_bits = (1 << 4) if mode not in (LANDED, EMERGENCY) else 0
        armed_bits = 0b1010 if drone.armed else 0  # armed, can fly
        values = {"pm.vbat": drone.battery_v, "pm.state": 0, "supervisor.info": 0b0001 | armed_bits | flying_bits,
                  "stateEstimate.x": self.sim.position[i, 0], "stateEstimate.y": self.sim.position[i, 1],
                  "stateEstimate.z": self.sim.position[i, 2]}
        entries = [self.log_toc[v] for v in variables]
        return b"".join(struct.pack(LOG_FORMATS[kind], values[f"{group}.{name}"]) for kind, group, name in entries)

    def tick(self, now_s: float) -> None:
        for drone in self.drones:
            if drone.crashed:
                continue
            # the firmware's streaming watchdog: no setpoint for 2 s while streaming cuts the motors
            if drone.streaming and drone.last_setpoint_s is not None and now_s - drone.last_setpoint_s > 2.0:
                i = self.sim.index[drone.drone_id]
                if self.sim.mode[i] == FLYING:
                    self.sim.command("estop", [drone.drone_id], "streaming watchdog")
                    drone.received["watchdog_cut"] += 1
            stamp = int((now_s - self.started) * 1000) & 0xFFFFFF
            for block, (variables, period, due) in list(drone.blocks.items()):
                if now_s >= due and variables:
                    self.send(drone, LOG, 2, bytes([block]) + struct.pack("<I", stamp)[:3]
                              + self.log_values(drone, variables))
                    drone.blocks[block] = (variables, period, now_s + period)

    def crash(self, drone_id: str) -> None:
        for drone in self.drones:
            if drone.drone_id == drone_id:
                drone.crashed = True
                self.sim.command("estop", [drone_id], "crashed")

    def rates(self, drone: FakeDrone) -> dict[str, float]:
        """External poses and setpoints a second [Hz] while setpoints streamed (first to last setpoint)."""
        streamed = drone.arrivals["full_state"]
        if len(streamed) < 2:
            return {}
        first, last = streamed[0], streamed[-1]
        return {kind: sum(first <= t <= last for t in times) / (last - first)
                for kind, times in drone.arrivals.items()}

    def report(self) -> dict:
        drones = self._drone_reports()
        return {**drones, "_dongles": self.dongles} if self.dongles else drones

    def _drone_reports(self) -> dict:
        return {d.drone_id: {**d.received, "hl_while_streaming": d.received["hl_while_streaming"], "crashed": d.crashed,
                             "last_packed": d.last_packed,
                             "rates_hz": self.rates(d),
                             "armed": d.armed,
                             "params": {f"{group}.{name}": d.params[i]
                                        for i, (_, group, name) in enumerate(self.param_toc)},
                             "final_z": float(self.sim.position[self.sim.index[d.drone_id], 2]),
                             "final_state": self.sim.state(self.sim.index[d.drone_id])} for d in self.drones}


def above_the_services(who: str = "fake crazyflies") -> None:
    """This process and every thread it starts later (the air's, Zenoh's) at :data:`AIR_PRIORITY`, if permitted;
    else says so on stderr (the rates the drones get then measure this process's wait for a core, not the
    radio's)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(AIR_PRIORITY))
    except OSError as exc:
        print(f"{who}: normal priority, below the services ({exc.strerror})", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="fake Crazyflies on loopback UDP for cflib")
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--ports", default="", help="one UDP port per drone, in the scenario's order")
    parser.add_argument("--air", type=int, help="drones on the radio: the UDP port fake dongles send to")
    parser.add_argument("--uris", default="", help="with --air: each drone's radio:// URI, in the scenario's order")
    parser.add_argument("--connect", required=True)
    parser.add_argument("--namespace", default="swarm")
    parser.add_argument("--battery", default="", help="battery voltage per drone, comma-separated (default 4.1)")
    parser.add_argument("--crash", help="drone that SIGUSR1 crashes")
    parser.add_argument("--brushless", action="store_true", help="drones must be armed before they fly")
    parser.add_argument("--refuse-arming", metavar="ID", help="a drone that never arms")
    parser.add_argument("--protocol", type=int, default=PROTOCOL_VERSION, help="CRTP protocol version reported")
    parser.add_argument("--lacks", default="", help="parameters, log variables or log groups the firmware lacks, "
                                                    "comma-separated (pm.vbat, pm, pid_attitude.pitch_kd)")
    parser.add_argument("--first-reading-delay", default="", metavar="ID=S,...",
                        help="a drone's first log packet this much later than a period after its block starts")
    parser.add_argument("--silent-log", default="", metavar="ID,...", help="drones whose log blocks never deliver")
    parser.add_argument("--keeps-params", default="", metavar="ID,...",
                        help="drones that echo parameter writes but keep their old values")
    parser.add_argument("--report", required=True)
    args = parser.parse_args(argv)
    if args.air:  # the air answers each packet as a radio would, at once: hand the GIL over in 0.2 ms, not 5
        sys.setswitchinterval(AIR_SWITCH_INTERVAL_S)
        above_the_services()
    fleet = FakeFleet(args.scenario, [int(p) for p in args.ports.split(",") if p], args.namespace,
                      [float(v) for v in args.battery.split(",") if v], args.brushless, args.refuse_arming,
                      [u for u in args.uris.split(",") if u] if args.air else None, Firmware.from_args(args))
    stop = threading.Event()
    if args.air:
        air = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        air.bind(("127.0.0.1", args.air))
        threading.Thread(target=fleet.serve_air, args=(air, stop), name="air", daemon=True).start()
    crash = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGUSR1, lambda *_: crash.set())
    with zenoh.open(zenoh_config(connect=[args.connect], mode="client")) as session:
        truth = session.declare_publisher(fleet.keys.sim_truth)
        print("fake crazyflies ready", flush=True)
        seq, last = 0, time.monotonic()
        due = last
        while True:  # on a fixed 100 Hz schedule (waiting TICK_S after the work ran at ~87 Hz)
            due = max(due + TICK_S, time.monotonic() - TICK_S)
            if stop.wait(max(0.0, due - time.monotonic())):
                break
            now = time.monotonic()
            with fleet.lock:
                if crash.is_set() and args.crash:
                    fleet.crash(args.crash)
                    crash.clear()
                fleet.receive(now)
                fleet.sim.step(now - last)
                last = now
                fleet.tick(now)
            alive = [i for i, d in enumerate(fleet.drones) if not d.crashed]
            truth.put(m.encode(m.SimTruth(
                stamp_ns=time.time_ns(), seq=seq, ids=tuple(fleet.sim.ids[i] for i in alive),
                positions=tuple(tuple(fleet.sim.position[i].tolist()) for i in alive),
                velocities=tuple(tuple(fleet.sim.velocity[i].tolist()) for i in alive))))
            seq += 1
    with open(args.report, "w") as f:
        json.dump(fleet.report(), f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
