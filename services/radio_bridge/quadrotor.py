"""A Crazyflie 2.x under a firmware-like controller: the ``quadrotor`` model of the simulated drones.

Dynamics: the identified second-order roll-pitch-yaw model of ``drone-models`` (``so_rpy``, Crazyflie
2.x with L250 propellers), written here in NumPy for speed. The onboard attitude loop is part of the
fitted model: commanded roll, pitch, yaw drive the attitude as
``rpy_dd = rpy_coef * rpy + rpy_rates_coef * rpy_d + cmd_rpy_coef * cmd_rpy``; collective thrust is
``acc_coef + cmd_f_coef * cmd_thrust`` along the body z axis. ``tests/test_quadrotor.py`` checks these
derivatives against the library's own (when it is installed) to floating-point precision; this is about ten
times cheaper a call than the library and needs no casadi (docs/speed.md, "Choices in the code").

Control: the firmware's position controller runs at 100 Hz (one command per step), the attitude model
is integrated at 500 Hz (2 ms substeps). Position control is a PD on acceleration with velocity
feed-forward (natural frequency ``omega``, damping ``zeta``), tilt limited to ``max_tilt_rad`` (the
firmware's 20 degrees) and thrust limited to the motors' range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.units import GRAVITY


@dataclass(frozen=True)
class QuadrotorParams:
    """Identified Crazyflie 2.x (cf2x_L250) model coefficients and the position controller's gains."""

    mass: float = 0.0319                                   # [kg]
    acc_coef: float = 0.0                                  # [N]
    cmd_f_coef: float = 0.97605781                         # [-]
    rpy_coef: tuple[float, float, float] = (-245.67, -245.67, -227.78)        # [1/s^2]
    rpy_rates_coef: tuple[float, float, float] = (-17.32, -17.32, -25.63)     # [1/s]
    cmd_rpy_coef: tuple[float, float, float] = (196.18, 196.18, 390.27)       # [1/s^2]
    thrust_min: float = 4 * 0.012817578393224994            # all four motors at their least [N]
    thrust_max: float = 4 * 0.12                           # all four motors at their most [N]
    omega_xy: float = 4.0                                  # position loop natural frequency [rad/s]
    omega_z: float = 5.0
    zeta: float = 0.9                                      # position loop damping ratio
    max_tilt_rad: float = np.radians(20.0)
    attitude_substep_s: float = 0.002


def so_rpy_derivatives(rpy: np.ndarray, rpy_rate: np.ndarray, cmd_rpy: np.ndarray, cmd_thrust: np.ndarray,
                       p: QuadrotorParams) -> tuple[np.ndarray, np.ndarray]:
    """Linear acceleration (N, 3) [m/s^2, world] and roll-pitch-yaw acceleration (N, 3) [rad/s^2]."""
    thrust = p.acc_coef + p.cmd_f_coef * cmd_thrust
    roll, pitch, yaw = rpy[:, 0], rpy[:, 1], rpy[:, 2]
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    body_z = np.stack([cr * sp * cy + sr * sy, cr * sp * sy - sr * cy, cr * cp], axis=1)   # R = Rz Ry Rx
    accel = (thrust / p.mass)[:, None] * body_z
    accel[:, 2] -= GRAVITY
    rpy_acc = np.asarray(p.rpy_coef) * rpy + np.asarray(p.rpy_rates_coef) * rpy_rate \
        + np.asarray(p.cmd_rpy_coef) * cmd_rpy
    return accel, rpy_acc


def position_control(position: np.ndarray, velocity: np.ndarray, reference: np.ndarray,
                     reference_velocity: np.ndarray, yaw: np.ndarray,
                     p: QuadrotorParams) -> tuple[np.ndarray, np.ndarray]:
    """Attitude (N, 3) [rad] and collective thrust (N,) [command units] to track the references."""
    omega = np.array([p.omega_xy, p.omega_xy, p.omega_z])
    accel = omega**2 * (reference - position) + 2 * p.zeta * omega * (reference_velocity - velocity)
    accel[:, 2] += GRAVITY
    # keep the tilt within the limit by shortening the horizontal part
    horizontal = np.hypot(accel[:, 0], accel[:, 1])
    vertical = np.maximum(accel[:, 2], 0.1 * GRAVITY)
    limit = vertical * np.tan(p.max_tilt_rad)
    scale = np.minimum(1.0, limit / np.maximum(horizontal, 1e-12))
    accel[:, 0] *= scale
    accel[:, 1] *= scale
    accel[:, 2] = vertical
    norm = np.linalg.norm(accel, axis=1)
    z = accel / norm[:, None]
    cy, sy = np.cos(yaw), np.sin(yaw)
    x_in_yaw = cy * z[:, 0] + sy * z[:, 1]      # desired body z axis in the yaw frame
    y_in_yaw = -sy * z[:, 0] + cy * z[:, 1]
    roll = np.arcsin(np.clip(-y_in_yaw, -1.0, 1.0))
    pitch = np.arctan2(x_in_yaw, z[:, 2])
    thrust_force = np.clip(p.mass * norm, p.thrust_min, p.thrust_max)
    cmd_thrust = (thrust_force - p.acc_coef) / p.cmd_f_coef
    # the fitted attitude model settles at rpy = -cmd_rpy_coef / rpy_coef * cmd: command so it settles on target
    gain = -np.asarray(p.cmd_rpy_coef) / np.asarray(p.rpy_coef)
    return np.stack([roll, pitch, yaw], axis=1) / gain, cmd_thrust
