"""The physics bridge's pure parts (swarmpath/sitl/physics.py) and its relay rules (swarmpath/sitl/bridge.py), on
loopback sockets of the test's own."""

from __future__ import annotations

import math
import socket
import struct

import numpy as np
import pytest

from swarmpath.sitl.bridge import HANDSHAKE, NULL_PACKET, SitlDrone
from swarmpath.sitl.physics import (
    ACC_G_PER_LSB,
    BodyParams,
    RigidBody,
    imu_packet,
    motors_of,
    rotation,
    thrust_of_pwm,
)


def hover_pwm(p: BodyParams) -> float:
    share = p.mass * 9.81 / 4
    a, b = p.pwm_to_thrust_a, p.pwm_to_thrust_b
    return (-b + math.sqrt(b * b + 4 * a * share)) / (2 * a) * 65535


def test_the_firmware_s_thrust_constants_lift_the_body_at_a_plausible_pwm() -> None:
    p = BodyParams()
    pwm = hover_pwm(p)
    assert 30000 < pwm < 50000  # a Crazyflie hovers at 55-70% of full PWM
    assert math.isclose(float(thrust_of_pwm(np.full(4, pwm), p).sum()), p.mass * 9.81, rel_tol=1e-9)


def test_the_body_rests_on_the_floor_until_lifted_and_climbs_above_hover_pwm() -> None:
    p = BodyParams()
    body = RigidBody(p, np.zeros(3))
    for _ in range(500):
        body.step(np.full(4, 0.9 * hover_pwm(p)))
    assert body.on_ground and body.position[2] == 0.0
    for _ in range(1000):
        body.step(np.full(4, 1.1 * hover_pwm(p)))
    assert not body.on_ground and body.position[2] > 0.05 and body.velocity[2] > 0.0


def test_more_thrust_on_the_right_motors_rolls_the_body_to_its_left() -> None:
    """M1 and M2 are the right-hand motors (the firmware's mixing): their extra thrust tips the body's z axis
    toward +y, its left."""
    p = BodyParams()
    body = RigidBody(p, np.array([0.0, 0.0, 1.0]), on_ground=False)  # in the air: the floor at 0
    level = hover_pwm(p)
    for _ in range(20):
        body.step(np.array([level + 2000, level + 2000, level - 2000, level - 2000]))
    assert rotation(body.attitude)[1, 2] > 1e-4 and body.rates[0] < 0.0


def test_a_still_imu_reads_one_g_up_and_no_rate() -> None:
    body = RigidBody(BodyParams(acc_noise=0.0, gyro_noise=0.0), np.zeros(3))
    force, rates = body.imu()
    packet = imu_packet(force, rates)
    header, kind, ax, ay, az, gx, gy, gz = struct.unpack("<BB6h", packet)
    assert (header, kind) == (0x90, 0) and (ax, ay, gx, gy, gz) == (0, 0, 0, 0, 0)
    assert abs(az * ACC_G_PER_LSB - 1.0) < 1e-3


def test_motor_datagrams_are_read_and_anything_else_is_not() -> None:
    assert list(motors_of(struct.pack("<B4H", 0x90, 1, 2, 3, 65535))) == [1, 2, 3, 65535]
    assert motors_of(b"\x90\x01") is None and motors_of(struct.pack("<B4H", 0x30, 1, 2, 3, 4)) is None


def test_the_bridge_relays_crtp_but_keeps_the_simulator_port_to_itself() -> None:
    drone = SitlDrone("cf1", np.zeros(3))
    firmware, cflib = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    try:
        for s in (firmware, cflib):
            s.bind(("127.0.0.1", 0))
            s.settimeout(2.0)
        fw_port, lib_port = drone.firmware_port, drone.cflib_port  # bound at once, read back
        assert (fw_port, lib_port) == (drone.firmware.getsockname()[1], drone.cflib.getsockname()[1])
        firmware.sendto(HANDSHAKE, ("127.0.0.1", fw_port))
        drone.on_firmware(*drone.firmware.recvfrom(64))
        assert firmware.recv(64) == HANDSHAKE  # the hello answered in kind
        cflib.sendto(NULL_PACKET, ("127.0.0.1", lib_port))
        drone.on_cflib(*drone.cflib.recvfrom(64))
        assert cflib.recv(64) == NULL_PACKET  # cflib's scan probe answered, not passed on
        cflib.sendto(b"\x90\x00", ("127.0.0.1", lib_port))  # port 9 from cflib: dropped
        drone.on_cflib(*drone.cflib.recvfrom(64))
        cflib.sendto(b"\x3c\x01\x02", ("127.0.0.1", lib_port))  # a parameter packet: to the firmware
        drone.on_cflib(*drone.cflib.recvfrom(64))
        assert firmware.recv(64) == b"\x3c\x01\x02" and drone.counts.dropped_sim_from_cflib == 1
        firmware.sendto(struct.pack("<B4H", 0x90, 40000, 40000, 40000, 40000), ("127.0.0.1", fw_port))
        drone.on_firmware(*drone.firmware.recvfrom(64))
        firmware.sendto(b"\x90\x01", ("127.0.0.1", fw_port))  # the gyro's bias found
        drone.on_firmware(*drone.firmware.recvfrom(64))
        firmware.sendto(b"\x5c\x07", ("127.0.0.1", fw_port))  # a log packet: to cflib
        drone.on_firmware(*drone.firmware.recvfrom(64))
        assert cflib.recv(64) == b"\x5c\x07"
        assert list(drone.pwm) == [40000] * 4 and drone.calibrated and drone.counts.to_cflib == 1
        drone.step(0)
        assert len(firmware.recv(64)) == 14  # each step: one IMU packet
    finally:
        drone.close()
        firmware.close()
        cflib.close()


def test_a_port_already_taken_is_one_line_naming_the_drone_and_the_port() -> None:
    """``swarmpath sitl`` found ports free and bound them later, and CI once saw it exit before its firmware
    started: the ports are now bound at once, and a port taken anyway is an OSError of one line."""
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    try:
        with pytest.raises(OSError, match=rf"^cf3: cannot bind UDP 127.0.0.1:{taken.getsockname()[1]}: "):
            SitlDrone("cf3", np.zeros(3), cflib_port=taken.getsockname()[1])
    finally:
        taken.close()
