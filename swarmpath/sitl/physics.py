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
from dataclasses import dataclass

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


def rotation(q: np.ndarray) -> np.ndarray:
    """Body-to-world rotation matrix of the unit quaternion ``q`` (w, x, y, z)."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


class RigidBody:
    """One Crazyflie: position [m, world], velocity [m/s, world], attitude (w, x, y, z; body to world), body rates
    [rad/s, body], the motors' thrust [N] (M1 front right, M2 back right, M3 back left, M4 front left).

    Stepped 1000 times a second per drone, so in plain floats: NumPy's per-call cost on 3-vectors made a step
    126 us, a third of a core for two drones. Read the state through the array properties."""

    def __init__(self, params: BodyParams, position: np.ndarray, seed: int = 0, on_ground: bool = True) -> None:
        self.params = params
        self._p = [float(v) for v in position]
        self._v = [0.0, 0.0, 0.0]
        self._q = [1.0, 0.0, 0.0, 0.0]
        self._w = [0.0, 0.0, 0.0]
        self._a = [0.0, 0.0, 0.0]
        self._f = [0.0, 0.0, 0.0, 0.0]
        self.on_ground = on_ground
        self._rng = np.random.default_rng(seed)
        self._noise = np.zeros((0, 6))
        self._arm = params.arm * math.sqrt(0.5)
        self._alpha_up = 1.0 - math.exp(-STEP_S / params.motor_tau_up_s)  # exact first-order lag per step
        self._alpha_down = 1.0 - math.exp(-STEP_S / params.motor_tau_down_s)

    position = property(lambda self: np.array(self._p))
    velocity = property(lambda self: np.array(self._v))
    attitude = property(lambda self: np.array(self._q))
    rates = property(lambda self: np.array(self._w))
    motors = property(lambda self: np.array(self._f))

    def step(self, pwm: np.ndarray, dt: float = STEP_S) -> None:
        """Advance ``dt`` [s] with the motors commanded to ``pwm`` (4, 0-65535)."""
        p = self.params
        up, down = (self._alpha_up, self._alpha_down) if dt == STEP_S else \
            (1.0 - math.exp(-dt / p.motor_tau_up_s), 1.0 - math.exp(-dt / p.motor_tau_down_s))
        f = self._f
        for i in range(4):
            r = min(max(float(pwm[i]), 0.0), PWM_MAX) / PWM_MAX
            target = p.pwm_to_thrust_a * r * r + p.pwm_to_thrust_b * r
            f[i] += (target - f[i]) * (up if target > f[i] else down)
        thrust = f[0] + f[1] + f[2] + f[3]
        w, x, y, z = self._q
        body_z = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
        accel = [body_z[0] * thrust / p.mass, body_z[1] * thrust / p.mass, body_z[2] * thrust / p.mass - GRAVITY]
        if self.on_ground and accel[2] <= 0.0:  # resting: the ground pushes back, level, still
            self._rest()
            return
        self.on_ground = False
        self._a = accel
        v, pos = self._v, self._p
        for k in range(3):
            v[k] += accel[k] * dt
            pos[k] += v[k] * dt
        arm, ixx, iyy, izz = self._arm, *p.inertia
        torque = (arm * (-f[0] - f[1] + f[2] + f[3]), arm * (-f[0] + f[1] + f[2] - f[3]),
                  p.thrust_to_torque * (-f[0] + f[1] - f[2] + f[3]))
        wx, wy, wz = self._w
        # Euler's equations: I w' = torque - w x (I w)
        self._w = [wx + dt * (torque[0] - (wy * izz * wz - wz * iyy * wy)) / ixx,
                   wy + dt * (torque[1] - (wz * ixx * wx - wx * izz * wz)) / iyy,
                   wz + dt * (torque[2] - (wx * iyy * wy - wy * ixx * wx)) / izz]
        self._rotate(self._w[0] * dt, self._w[1] * dt, self._w[2] * dt)
        if pos[2] <= p.ground_z and v[2] <= 0.0:  # touched down
            pos[2] = p.ground_z
            self.on_ground = True
            self._rest()

    def _rest(self) -> None:
        self._v, self._w, self._a = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        w, x, y, z = self._q  # only the yaw kept: a drone on the ground sits flat
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        self._q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]

    def _rotate(self, ax: float, ay: float, az: float) -> None:
        """Turn the attitude by the body-frame rotation vector (ax, ay, az) [rad] (exact exponential map)."""
        norm = math.sqrt(ax * ax + ay * ay + az * az)
        if norm < 1e-12:
            return
        s = math.sin(0.5 * norm) / norm
        bw, bx, by, bz = math.cos(0.5 * norm), ax * s, ay * s, az * s
        aw, qx, qy, qz = self._q
        q = [aw * bw - qx * bx - qy * by - qz * bz, aw * bx + qx * bw + qy * bz - qz * by,
             aw * by - qx * bz + qy * bw + qz * bx, aw * bz + qx * by - qy * bx + qz * bw]
        n = math.sqrt(sum(c * c for c in q))
        self._q = [c / n for c in q]

    def imu(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Specific force [m/s^2, body] and body rates [rad/s] as the IMU measures them now, noise included."""
        if not len(self._noise):  # drawn a second at a time: one draw per step cost more than the step
            p = self.params
            self._noise = self._rng.normal(0.0, 1.0, (1000, 6)) * np.array([p.acc_noise] * 3 + [p.gyro_noise] * 3)
        noise, self._noise = self._noise[0].tolist(), self._noise[1:]
        w, x, y, z = self._q
        a = (self._a[0], self._a[1], self._a[2] + GRAVITY)
        # world to body: the transpose of the attitude's rotation
        fx = (1 - 2 * (y * y + z * z)) * a[0] + 2 * (x * y + w * z) * a[1] + 2 * (x * z - w * y) * a[2]
        fy = 2 * (x * y - w * z) * a[0] + (1 - 2 * (x * x + z * z)) * a[1] + 2 * (y * z + w * x) * a[2]
        fz = 2 * (x * z + w * y) * a[0] + 2 * (y * z - w * x) * a[1] + (1 - 2 * (x * x + y * y)) * a[2]
        return ((fx + noise[0], fy + noise[1], fz + noise[2]),
                (self._w[0] + noise[3], self._w[1] + noise[4], self._w[2] + noise[5]))


def _int16(value: float) -> int:
    return min(max(round(value), INT16[0]), INT16[1])


SIM_HEADER = 0x90
"""CRTP port 9, channel 0: the firmware's simulator port (sensors in, motors out) in this fork."""
IMU_TYPE, BARO_TYPE = 0, 2


def imu_packet(specific_force: tuple[float, float, float], rates: tuple[float, float, float]) -> bytes:
    """The firmware's IMU datagram: header, type 0, acc x/y/z and gyro x/y/z as int16 LSBs."""
    acc = [_int16(v / GRAVITY / ACC_G_PER_LSB) for v in specific_force]
    gyro = [_int16(math.degrees(v) / GYRO_DEG_PER_LSB) for v in rates]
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
