"""A Crazyflie 2.x as a rigid body driven by its four motors' PWM, for the real firmware in the loop. Pure:
no sockets, time passed in as a fixed step.

The firmware computes PWM from its controller's thrust and torques with its own constants
(src/modules/src/power_distribution_sitl.c: ``thrust = a r^2 + b r`` per motor, ``r = pwm / 65535``; arm
0.046 m; torque per newton of thrust 0.005964552 m), so the same constants turn PWM back into forces here and
the firmware flies the body it was tuned for. Mass is the project's model's (services/radio_bridge/quadrotor.py:
a Crazyflie with its mocap markers); inertia the identified one of a Crazyflie 2.0 (Förster, ETH 2015).
Motors follow their command with a first-order lag, faster up than down. The ground is a plane the body rests
on, level, until its thrust lifts it.

The IMU it reports is what the firmware's SITL sensors expect (src/hal/src/sensors_sitl.c): specific force
[g] and body rates [deg/s] as int16 at 32/65536 g and 4000/65536 deg/s per LSB, with a little seeded noise
(a still drone's gyro must look still: the firmware's bias search wants its variance under 5000 LSB^2).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np

from services.radio_bridge.quadrotor import QuadrotorParams
from shared.units import GRAVITY

PWM_MAX = 65535
ACC_G_PER_LSB = 32.0 / 65536.0
GYRO_DEG_PER_LSB = 4000.0 / 65536.0
INT16 = (-32768, 32767)
SEA_LEVEL_MBAR = 1013.25
STEP_S = 0.001
"""One stabilizer step of the firmware: each IMU packet releases one, so the body is stepped at 1 kHz [s]."""


@dataclass(frozen=True)
class BodyParams:
    """The airframe: mass [kg], inertia [kg m^2, body], arm [m], PWM-to-thrust and thrust-to-torque constants
    (the firmware's), motor time constants [s], IMU noise (std: [m/s^2], [rad/s])."""

    mass: float = QuadrotorParams().mass
    inertia: tuple[float, float, float] = (16.571710e-6, 16.655602e-6, 29.261652e-6)
    arm: float = 0.046
    pwm_to_thrust_a: float = 0.091492681
    pwm_to_thrust_b: float = 0.067673604
    thrust_to_torque: float = 0.005964552
    motor_tau_up_s: float = 0.0125
    motor_tau_down_s: float = 0.025
    acc_noise: float = 0.02
    gyro_noise: float = 0.002
    ground_z: float = 0.0


def thrust_of_pwm(pwm: np.ndarray, p: BodyParams) -> np.ndarray:
    """Each motor's thrust [N] at its PWM command (0-65535), as the firmware models it."""
    r = np.clip(pwm, 0, PWM_MAX) / PWM_MAX
    return p.pwm_to_thrust_a * r * r + p.pwm_to_thrust_b * r


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def rotation(q: np.ndarray) -> np.ndarray:
    """Body-to-world rotation matrix of the unit quaternion ``q`` (w, x, y, z)."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@dataclass
class RigidBody:
    """One Crazyflie: position [m, world], velocity [m/s, world], attitude (w, x, y, z; body to world), body rates
    [rad/s, body], the motors' thrust [N] (M1 front right, M2 back right, M3 back left, M4 front left)."""

    params: BodyParams
    position: np.ndarray
    seed: int = 0
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    attitude: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    rates: np.ndarray = field(default_factory=lambda: np.zeros(3))
    motors: np.ndarray = field(default_factory=lambda: np.zeros(4))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    on_ground: bool = True

    def __post_init__(self) -> None:
        self.position = np.asarray(self.position, dtype=float).copy()
        self._rng = np.random.default_rng(self.seed)
        self._inertia = np.asarray(self.params.inertia)
        half_diagonal = self.params.arm * math.sqrt(0.5)
        # rows: roll, pitch, yaw torque per motor thrust (the firmware's force-torque mixing, inverted)
        self._torque_of_thrust = np.array([[-half_diagonal, -half_diagonal, half_diagonal, half_diagonal],
                                           [-half_diagonal, half_diagonal, half_diagonal, -half_diagonal],
                                           [-1.0, 1.0, -1.0, 1.0]])
        self._torque_of_thrust[2] *= self.params.thrust_to_torque

    def step(self, pwm: np.ndarray, dt: float = STEP_S) -> None:
        """Advance ``dt`` [s] with the motors commanded to ``pwm`` (4, 0-65535)."""
        p = self.params
        target = thrust_of_pwm(np.asarray(pwm, dtype=float), p)
        tau = np.where(target > self.motors, p.motor_tau_up_s, p.motor_tau_down_s)
        self.motors += (target - self.motors) * (1.0 - np.exp(-dt / tau))  # exact for any dt > 0
        thrust = float(self.motors.sum())
        torque = self._torque_of_thrust @ self.motors
        body_to_world = rotation(self.attitude)
        accel = body_to_world[:, 2] * (thrust / p.mass)
        accel[2] -= GRAVITY
        if self.on_ground and accel[2] <= 0.0:  # resting: the ground pushes back, level, still
            self.acceleration = np.zeros(3)
            self.velocity[:] = 0.0
            self.rates[:] = 0.0
            self._level()
            return
        self.on_ground = False
        self.acceleration = accel
        self.velocity += accel * dt
        self.position += self.velocity * dt
        omega = self.rates
        self.rates = omega + dt * (torque - np.cross(omega, self._inertia * omega)) / self._inertia
        self._rotate(self.rates * dt)
        if self.position[2] <= p.ground_z and self.velocity[2] <= 0.0:  # touched down
            self.position[2] = p.ground_z
            self.on_ground = True
            self.velocity[:] = 0.0
            self.rates[:] = 0.0
            self.acceleration = np.zeros(3)
            self._level()

    def _rotate(self, angle: np.ndarray) -> None:
        """Turn the attitude by the body-frame rotation vector ``angle`` [rad] (exact exponential map)."""
        norm = float(np.linalg.norm(angle))
        if norm < 1e-12:
            return
        half = 0.5 * norm
        turn = np.concatenate([[math.cos(half)], angle / norm * math.sin(half)])
        q = _quat_mul(self.attitude, turn)
        self.attitude = q / np.linalg.norm(q)

    def _level(self) -> None:
        """Keep only the yaw of the attitude (a drone on the ground sits flat)."""
        w, x, y, z = self.attitude
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        self.attitude = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])

    def imu(self) -> tuple[np.ndarray, np.ndarray]:
        """Specific force [m/s^2, body] and body rates [rad/s] as the IMU measures them now, noise included."""
        world_to_body = rotation(self.attitude).T
        specific_force = world_to_body @ (self.acceleration + np.array([0.0, 0.0, GRAVITY]))
        return (specific_force + self._rng.normal(0.0, self.params.acc_noise, 3),
                self.rates + self._rng.normal(0.0, self.params.gyro_noise, 3))


def _int16(values: np.ndarray) -> list[int]:
    return [int(v) for v in np.clip(np.rint(values), *INT16)]


SIM_HEADER = 0x90
"""CRTP port 9, channel 0: the firmware's simulator port (sensors in, motors out) in this fork."""
IMU_TYPE, BARO_TYPE = 0, 2


def imu_packet(specific_force: np.ndarray, rates: np.ndarray) -> bytes:
    """The firmware's IMU datagram: header, type 0, acc x/y/z and gyro x/y/z as int16 LSBs."""
    acc = _int16(np.asarray(specific_force) / GRAVITY / ACC_G_PER_LSB)
    gyro = _int16(np.degrees(np.asarray(rates)) / GYRO_DEG_PER_LSB)
    return struct.pack("<BB6h", SIM_HEADER, IMU_TYPE, *acc, *gyro)


def baro_packet(altitude_m: float, temperature_c: float = 25.0) -> bytes:
    """The firmware's barometer datagram: pressure [mbar] of the standard atmosphere at ``altitude_m``,
    temperature [deg C], altitude [m]."""
    pressure = SEA_LEVEL_MBAR * (1.0 - 2.25577e-5 * altitude_m) ** 5.25588
    return struct.pack("<BB3f", SIM_HEADER, BARO_TYPE, pressure, temperature_c, altitude_m)


MOTORS_LENGTH = 9


def motors_of(datagram: bytes) -> np.ndarray | None:
    """The four PWM values of a firmware motors datagram (None: not one)."""
    if len(datagram) != MOTORS_LENGTH or datagram[0] & 0xF3 != SIM_HEADER:
        return None
    return np.array(struct.unpack_from("<4H", datagram, 1), dtype=float)
