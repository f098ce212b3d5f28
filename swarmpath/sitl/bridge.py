"""The physics bridge between the real firmware (``cf2``) and cflib: per drone two loopback UDP ports, the
firmware's (``cf2 PORT`` is a client of it) and cflib's (``udp://127.0.0.1:PORT2``), and a rigid body
(swarmpath/sitl/physics.py) in between, stepped at 1 kHz on the wall clock.

Each step sends the firmware one IMU packet (which releases one stabilizer step) computed from the body's
state, and every 20th a barometer packet; the firmware's motor packets set the PWM the next steps fly. CRTP
is relayed both ways, except the simulator's port 9: from the firmware it is the motors and the gyro's
"calibrated" word, never cflib's; from cflib it is dropped (newer firmware calls port 9 the supervisor's,
this fork its simulator's). cflib's UDP driver sends no handshake: its address is whoever last sent on its
port. The truth of every body is handed to ``on_truth`` every 10 steps (100 Hz) for the simulated mocap.
"""

from __future__ import annotations

import dataclasses
import logging
import select
import socket
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from swarmpath.sitl.physics import STEP_S, BodyParams, RigidBody, baro_packet, imu_packet, motors_of

log = logging.getLogger("swarmpath.sitl")

HANDSHAKE = b"\xf3"
"""The firmware's hello on its port, answered in kind: then every datagram is one CRTP packet."""
NULL_PACKET = b"\xff"
"""cflib's scan probe: answered with a null packet, never passed on."""
SIM_PORT = 9
BARO_EVERY = 20
TRUTH_EVERY = 10
MAX_CATCH_UP = 20
"""Steps sent at once when the loop woke late; later than that, the missed time is skipped (and counted), not
flown in a burst the firmware would take as a jolt."""
DATAGRAM = 64


def crtp_port(header: int) -> int:
    return (header >> 4) & 0x0F


@dataclass
class LinkCounts:
    """What one drone's bridge passed and dropped."""

    to_firmware: int = 0
    to_cflib: int = 0
    motors: int = 0
    dropped_sim_from_cflib: int = 0
    dropped_before_cflib: int = 0
    imu: int = 0


@dataclass
class SitlDrone:
    """One firmware process's bridge: its id, start position [m, world], ports and rigid body."""

    drone_id: str
    start: np.ndarray
    firmware_port: int = 0
    """UDP port the firmware sends to (0: any free one, bound at once and read back)."""
    cflib_port: int = 0
    """UDP port cflib's ``udp://`` link connects to (0: as above)."""
    seed: int = 0
    params: BodyParams = field(default_factory=BodyParams)
    host: str = "127.0.0.1"

    def __post_init__(self) -> None:
        start = np.asarray(self.start, dtype=float)
        self.body = RigidBody(dataclasses.replace(self.params, ground_z=float(start[2])), start, self.seed)
        self.pwm = np.zeros(4)
        self.calibrated = False
        self.firmware_addr: tuple[str, int] | None = None
        self.cflib_addr: tuple[str, int] | None = None
        self.counts = LinkCounts()
        # bound here and the ports read back: a port found free and bound later may be taken in between
        # (by the other socket, or any process), and then the bind fails
        self.firmware = self._bind(self.firmware_port)
        try:
            self.cflib = self._bind(self.cflib_port)
        except OSError:
            self.firmware.close()
            raise
        self.firmware_port = self.firmware.getsockname()[1]
        self.cflib_port = self.cflib.getsockname()[1]

    def _bind(self, port: int) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.host, port))
        except OSError as exc:
            sock.close()
            problem = OSError(f"{self.drone_id}: cannot bind UDP {self.host}:{port}: {exc.strerror}")
            problem.errno = exc.errno
            raise problem from None
        sock.setblocking(False)
        return sock

    @property
    def uri(self) -> str:
        return f"udp://{self.host}:{self.cflib_port}"

    def on_firmware(self, data: bytes, addr: tuple[str, int]) -> None:
        if data == HANDSHAKE:
            self.firmware_addr = addr
            self.firmware.sendto(HANDSHAKE, addr)
            return
        if not data or self.firmware_addr is None:
            return
        if crtp_port(data[0]) == SIM_PORT:
            pwm = motors_of(data)
            if pwm is not None:
                self.pwm = pwm
                self.counts.motors += 1
            elif len(data) == 2:
                self.calibrated = bool(data[1])
            return
        if self.cflib_addr is None:
            self.counts.dropped_before_cflib += 1
            return
        self.cflib.sendto(data, self.cflib_addr)
        self.counts.to_cflib += 1

    def on_cflib(self, data: bytes, addr: tuple[str, int]) -> None:
        self.cflib_addr = addr  # a new cflib (check, then run) takes over the link
        if data == NULL_PACKET:
            self.cflib.sendto(NULL_PACKET, addr)
            return
        if not data or crtp_port(data[0]) == SIM_PORT:
            self.counts.dropped_sim_from_cflib += 1
            return
        if self.firmware_addr is not None:
            self.firmware.sendto(data, self.firmware_addr)
            self.counts.to_firmware += 1

    def step(self, index: int) -> None:
        """One 1 ms step: the body flies the last PWM, the firmware gets the IMU it then reads."""
        self.body.step(self.pwm, STEP_S)
        if self.firmware_addr is None:
            return
        self.firmware.sendto(imu_packet(*self.body.imu()), self.firmware_addr)
        self.counts.imu += 1
        if index % BARO_EVERY == 0:
            self.firmware.sendto(baro_packet(float(self.body.position[2])), self.firmware_addr)

    def close(self) -> None:
        self.firmware.close()
        self.cflib.close()


@dataclass
class BridgeTiming:
    steps: int = 0
    late_wakes: int = 0
    skipped_steps: int = 0


def _drain(sock: socket.socket, handle: Callable[[bytes, tuple[str, int]], None]) -> None:
    while True:
        try:
            data, addr = sock.recvfrom(DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return
        except ConnectionRefusedError:  # an ICMP for a datagram to a peer that has gone: it may come back
            continue
        handle(data, addr)


def run_bridge(drones: Sequence[SitlDrone], stop: threading.Event,
               on_truth: Callable[[Sequence[SitlDrone]], None] | None = None) -> BridgeTiming:
    """Relay and step every drone until ``stop`` is set (one thread: the bodies and the relays never race)."""
    handlers: dict[socket.socket, Callable[[bytes, tuple[str, int]], None]] = {}
    for drone in drones:
        handlers[drone.firmware] = drone.on_firmware
        handlers[drone.cflib] = drone.on_cflib
    sockets = list(handlers)
    timing = BridgeTiming()
    next_step = time.monotonic()
    while not stop.is_set():
        wait = next_step - time.monotonic()
        readable, _, _ = select.select(sockets, [], [], max(0.0, wait))
        for sock in readable:
            _drain(sock, handlers[sock])
        now = time.monotonic()
        if now < next_step:
            continue
        due = int((now - next_step) / STEP_S) + 1
        if due > MAX_CATCH_UP:
            timing.late_wakes += 1
            timing.skipped_steps += due - MAX_CATCH_UP
            next_step = now - (MAX_CATCH_UP - 1) * STEP_S
            due = MAX_CATCH_UP
        for _ in range(due):
            for drone in drones:
                drone.step(timing.steps)
            timing.steps += 1
            if on_truth is not None and timing.steps % TRUTH_EVERY == 0:
                on_truth(drones)
        next_step += due * STEP_S
    return timing
