"""Fake Crazyflies behind cflib's own seam, its UDP link: each drone answers CRTP on a loopback UDP port, so
**unmodified cflib** connects, fetches the log and parameter tables, writes parameters, streams log blocks
and sends commander, high-level, external-pose and supervisor packets. The drones are our simulator
(``SimDrones``, point model); their ground truth goes out on ``{ns}/sim/truth`` for the sim mocap source.

    python -m tests.support.fake_crazyflie --scenario S.yaml --ports 19850,19851,... --connect ROUTER --report OUT.json

On SIGTERM it writes ``--report``: per drone what it received (take-offs, landings, full-state setpoints,
external poses, parameters, notify-stops before high-level commands, emergency stops, arming). SIGUSR1
crashes the drone named by ``--crash`` (its radio goes silent, it falls): a drone lost mid-flight.
``--brushless``: every drone must be armed before its motors spin (a Brushless Crazyflie); ``--refuse-arming
ID`` never arms that one. Link-control echo packets (cflib's latency pings) are answered.
"""

from __future__ import annotations

import argparse
import json
import select
import signal
import socket
import struct
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import zenoh

from services.radio_bridge.sim_backend import EMERGENCY, FLYING, LANDED, SimDrones
from shared import messages as m
from shared.keys import Keys
from shared.scenario import load_scenario
from shared.zenoh_config import zenoh_config

PROTOCOL_VERSION = 12
TICK_S = 0.01
# CRTP ports and channels (cflib.crtp.crtpstack.CRTPPort and the services' modules)
PARAM, MEM, LOG, LOCALIZATION, GENERIC, HIGH_LEVEL, SUPERVISOR, PLATFORM, LINKCTRL = 2, 4, 5, 6, 7, 8, 9, 13, 15
TOC_CHANNEL = 0
LOG_TOC = [(0x07, "pm", "vbat"), (0x01, "pm", "state"), (0x02, "supervisor", "info"),
           (0x07, "stateEstimate", "x"), (0x07, "stateEstimate", "y"), (0x07, "stateEstimate", "z")]
PARAM_TOC = [(0x08, "stabilizer", "estimator"), (0x08, "commander", "enHighLevel"),
             (0x06, "locSrv", "extPosStdDev"), (0x06, "locSrv", "extQuatStdDev"),
             (0x08, "kalman", "resetEstimation"), (0x08, "supervisor", "infdmp"),
             (0x08, "stabilizer", "controller"), (0x06, "kalman", "pNAcc_xy"), (0x08, "ring", "effect")]
PARAM_FORMATS = {0x08: "<B", 0x06: "<f"}
LOG_FORMATS = {0x01: "<B", 0x02: "<H", 0x07: "<f"}


def _header(port: int, channel: int) -> int:
    return (port & 0x0F) << 4 | 0x0C | (channel & 0x03)


@dataclass
class FakeDrone:
    """One fake's radio side: its socket, the client's address, its parameters, log blocks, what it received."""

    drone_id: str
    sock: socket.socket
    battery_v: float
    client: tuple[str, int] | None = None
    params: dict[int, float] = field(default_factory=lambda: {i: 0.0 if kind == 0x06 else 0
                                                             for i, (kind, _, _) in enumerate(PARAM_TOC)})
    blocks: dict[int, tuple[list[int], float, float]] = field(default_factory=dict)  # id: vars, period, next
    received: Counter[str] = field(default_factory=Counter)
    last_setpoint_s: float | None = None
    streaming: bool = False
    crashed: bool = False
    armed: bool = True
    arms_on_request: bool = True
    hl_while_streaming: int = 0
    """High-level commands that came while streaming without a notify-stop first (firmware #1297)."""


class FakeFleet:
    def __init__(self, scenario_path: str, ports: list[int], ns: str, battery_v: list[float],
                 brushless: bool = False, refuse_arming: str | None = None) -> None:
        self.scenario = load_scenario(scenario_path)
        ids = list(self.scenario.drone_ids)[:len(ports)]
        self.sim = SimDrones(ids, self.scenario.start_slots()[:len(ports)], self.scenario.altitude)
        self.drones = []
        for i, (drone_id, port) in enumerate(zip(ids, ports, strict=True)):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind(("127.0.0.1", port))
            sock.setblocking(False)
            self.drones.append(FakeDrone(drone_id, sock, battery_v[i] if i < len(battery_v) else 4.1,
                                         armed=not brushless, arms_on_request=drone_id != refuse_arming))
        self.keys = Keys(ns)
        self.started = time.monotonic()

    # ---- the radio ----

    def send(self, drone: FakeDrone, port: int, channel: int, data: bytes) -> None:
        if drone.client is not None and not drone.crashed:
            drone.sock.sendto(bytes([_header(port, channel)]) + data, drone.client)

    def receive(self, now_s: float) -> None:
        ready, _, _ = select.select([d.sock for d in self.drones], [], [], 0)
        for drone in self.drones:
            if drone.sock not in ready:
                continue
            while True:
                try:
                    datagram, addr = drone.sock.recvfrom(64)
                except BlockingIOError:
                    break
                if drone.crashed or not datagram:
                    continue
                drone.client = addr
                self.handle(drone, datagram[0], datagram[1:], now_s)

    def handle(self, drone: FakeDrone, header: int, data: bytes, now_s: float) -> None:
        port, channel = (header & 0xF0) >> 4, header & 0x03
        if header == 0xFF:  # a scan's null probe
            drone.sock.sendto(b"\xff", drone.client)
        elif port == LINKCTRL and channel == 0:  # echo: cflib's latency ping
            self.send(drone, LINKCTRL, 0, data)
        elif port == LINKCTRL and channel == 1:
            self.send(drone, LINKCTRL, 1, b"Bitcraze Crazyflie" + bytes(12))
        elif port == PLATFORM and channel == 1 and data[:1] == b"\x00":
            self.send(drone, PLATFORM, 1, bytes([0, PROTOCOL_VERSION]))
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
            fmt = PARAM_FORMATS[PARAM_TOC[ident][0]]
            self.send(drone, PARAM, 1, data[:2] + b"\x00" + struct.pack(fmt, drone.params[ident]))
        elif port == PARAM and channel == 2:  # write: id, value (echoed)
            ident = struct.unpack("<H", data[:2])[0]
            drone.params[ident] = struct.unpack(PARAM_FORMATS[PARAM_TOC[ident][0]], data[2:])[0]
            drone.received[f"param {PARAM_TOC[ident][1]}.{PARAM_TOC[ident][2]}"] += 1
            self.send(drone, PARAM, 2, data)
        elif port == GENERIC and channel == 0 and data[:1] == bytes([6]):
            self._full_state(drone, data, now_s)
        elif port == GENERIC and channel == 1 and data[:1] == b"\x00":
            drone.received["notify_setpoint_stop"] += 1
            drone.streaming = False
        elif port == HIGH_LEVEL:
            self._high_level(drone, data)
        elif port == LOCALIZATION and channel == 1 and data[:1] == bytes([8]):
            drone.received["extpose"] += 1
        elif port == SUPERVISOR and channel == 1 and data[:1] == bytes([3]):
            drone.received["estop"] += 1
            self.sim.command("estop", [drone.drone_id], "emergency stop")
        elif port == SUPERVISOR and channel == 1 and data[:1] == bytes([1]):
            drone.received["arm"] += 1
            drone.armed = drone.armed or (drone.arms_on_request and data[1:2] == b"\x01")

    def _toc(self, drone: FakeDrone, port: int, data: bytes) -> None:
        toc = LOG_TOC if port == LOG else PARAM_TOC
        if data[:1] == b"\x03":  # info v2: count, crc
            self.send(drone, port, 0, struct.pack("<BHI", 3, len(toc), 0x5A5A0000 + port * 16 + len(toc))
                      + bytes([8, 8]))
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
            drone.blocks[block] = (variables, 0.1, now_s)
            self.send(drone, LOG, 1, bytes([6, block, 0]))
        elif cmd == 3:  # start: id, period in 10 ms
            block, period = data[1], data[2] * 0.01
            variables, _, _ = drone.blocks.get(block, ([], 0.1, now_s))
            drone.blocks[block] = (variables, max(period, 0.01), now_s)
            self.send(drone, LOG, 1, bytes([3, block, 0]))
        elif cmd in (2, 4):  # delete, stop
            drone.blocks.pop(data[1], None)
            self.send(drone, LOG, 1, bytes([cmd, data[1], 0]))

    def _full_state(self, drone: FakeDrone, data: bytes, now_s: float) -> None:
        values = struct.unpack("<BhhhhhhhhhIhhh", data)
        position, velocity = np.array(values[1:4]) / 1000.0, np.array(values[4:7]) / 1000.0
        drone.received["full_state"] += 1
        drone.streaming, drone.last_setpoint_s = True, now_s
        self.sim.set_setpoint(drone.drone_id, position, velocity)

    def _high_level(self, drone: FakeDrone, data: bytes) -> None:
        if drone.streaming:
            drone.hl_while_streaming += 1
        if data[0] == 7:  # takeoff 2: group mask, height, yaw, use current yaw, duration
            _, _, height, _, _, _ = struct.unpack("<BBff?f", data)
            drone.received["takeoff"] += 1
            i = self.sim.index[drone.drone_id]
            if not drone.armed:
                drone.received["takeoff_unarmed"] += 1  # the motors do not spin
            elif drone.battery_v >= 3.0:
                self.sim.altitude[i] = height
                self.sim.command("takeoff", [drone.drone_id])
        elif data[0] == 8:  # land 2
            drone.received["land"] += 1
            self.sim.command("land", [drone.drone_id])
        elif data[0] == 3:
            drone.received["hl_stop"] += 1

    # ---- the drones ----

    def log_values(self, drone: FakeDrone, variables: list[int]) -> bytes:
        i = self.sim.index[drone.drone_id]
        mode = int(self.sim.mode[i])
        flying_bits = (1 << 4) if mode not in (LANDED, EMERGENCY) else 0
        armed_bits = 0b1010 if drone.armed else 0  # armed, can fly
        values = {0: drone.battery_v, 1: 0, 2: 0b0001 | armed_bits | flying_bits,
                  3: self.sim.position[i, 0], 4: self.sim.position[i, 1], 5: self.sim.position[i, 2]}
        return b"".join(struct.pack(LOG_FORMATS[LOG_TOC[v][0]], values[v]) for v in variables)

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

    def report(self) -> dict:
        return {d.drone_id: {**d.received, "hl_while_streaming": d.hl_while_streaming, "crashed": d.crashed,
                             "armed": d.armed,
                             "params": {f"{group}.{name}": d.params[i] for i, (_, group, name) in enumerate(PARAM_TOC)},
                             "final_z": float(self.sim.position[self.sim.index[d.drone_id], 2]),
                             "final_state": self.sim.state(self.sim.index[d.drone_id])} for d in self.drones}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="fake Crazyflies on loopback UDP for cflib")
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--ports", required=True, help="one UDP port per drone, in the scenario's order")
    parser.add_argument("--connect", required=True)
    parser.add_argument("--namespace", default="swarm")
    parser.add_argument("--battery", default="", help="battery voltage per drone, comma-separated (default 4.1)")
    parser.add_argument("--crash", help="drone that SIGUSR1 crashes")
    parser.add_argument("--brushless", action="store_true", help="drones must be armed before they fly")
    parser.add_argument("--refuse-arming", metavar="ID", help="a drone that never arms")
    parser.add_argument("--report", required=True)
    args = parser.parse_args(argv)
    fleet = FakeFleet(args.scenario, [int(p) for p in args.ports.split(",")], args.namespace,
                      [float(v) for v in args.battery.split(",") if v], args.brushless, args.refuse_arming)
    stop = threading.Event()
    crash = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGUSR1, lambda *_: crash.set())
    with zenoh.open(zenoh_config(connect=[args.connect], mode="client")) as session:
        truth = session.declare_publisher(fleet.keys.sim_truth)
        print("fake crazyflies ready", flush=True)
        seq, last = 0, time.monotonic()
        while not stop.wait(TICK_S):
            now = time.monotonic()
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
