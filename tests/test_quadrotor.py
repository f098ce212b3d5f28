"""The quadrotor model: agreement with drone-models' identified so_rpy dynamics, hover, step response."""

from __future__ import annotations

import numpy as np
import pytest

from services.radio_bridge.quadrotor import QuadrotorParams, so_rpy_derivatives
from services.radio_bridge.sim_backend import FLYING, SimDrones
from swarmpath.offline.runner import OfflineBatch
from tests.conftest import gate_scenario


def test_derivatives_agree_with_drone_models() -> None:
    """Our NumPy so_rpy against the library's own, on random states and commands."""
    drone_models = pytest.importorskip("drone_models", reason="drone-models is a dev dependency (make test)")
    from drone_models.so_rpy import dynamics
    from scipy.spatial.transform import Rotation

    reference = drone_models.parametrize(dynamics, drone_model="cf2x_L250")
    rng = np.random.default_rng(0)
    n = 64
    rpy = rng.uniform(-0.4, 0.4, (n, 3))
    rpy_rate = rng.uniform(-2, 2, (n, 3))
    cmd = np.column_stack([rng.uniform(-0.3, 0.3, (n, 3)), rng.uniform(0.1, 0.45, n)])
    quat = Rotation.from_euler("xyz", rpy).as_quat()
    ang_vel = np.stack([_rpy_rates_to_body(r, d) for r, d in zip(rpy, rpy_rate, strict=True)])
    _, _, vel_dot, ang_vel_dot, _ = reference(np.zeros((n, 3)), quat, np.zeros((n, 3)), ang_vel, cmd)
    accel, rpy_acc = so_rpy_derivatives(rpy, rpy_rate, cmd[:, :3], cmd[:, 3], QuadrotorParams())
    np.testing.assert_allclose(accel, vel_dot, rtol=1e-9, atol=1e-9)
    ours = np.stack([_rpy_acc_to_body(r, d, a) for r, d, a in zip(rpy, rpy_rate, rpy_acc, strict=True)])
    np.testing.assert_allclose(ours, ang_vel_dot, rtol=1e-6, atol=1e-6)


def _euler_rate_matrix(rpy: np.ndarray) -> np.ndarray:
    """Body angular velocity = W(rpy) @ rpy rates, for R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, _ = rpy
    return np.array([[1.0, 0.0, -np.sin(p)],
                     [0.0, np.cos(r), np.sin(r) * np.cos(p)],
                     [0.0, -np.sin(r), np.cos(r) * np.cos(p)]])


def _rpy_rates_to_body(rpy: np.ndarray, rates: np.ndarray) -> np.ndarray:
    return _euler_rate_matrix(rpy) @ rates


def _rpy_acc_to_body(rpy: np.ndarray, rates: np.ndarray, acc: np.ndarray, h: float = 1e-7) -> np.ndarray:
    """d/dt (W(rpy) rates) = W acc + (dW/dt) rates, dW/dt by a central difference along the motion."""
    dw = (_euler_rate_matrix(rpy + h * rates) - _euler_rate_matrix(rpy - h * rates)) / (2 * h)
    return _euler_rate_matrix(rpy) @ acc + dw @ rates


def flying(n: int = 1) -> SimDrones:
    sim = SimDrones([f"cf{i}" for i in range(n)], np.zeros((n, 3)), 1.0, model="quadrotor")
    sim.command("takeoff")
    for _ in range(1000):
        sim.step(0.01)
        if (sim.mode == FLYING).all():
            break
    assert (sim.mode == FLYING).all()
    return sim


def test_hover_holds_within_2_cm_with_mocap_noise() -> None:
    sim = flying()
    rng = np.random.default_rng(2)
    worst = 0.0
    for k in range(1200):  # 12 s hovering on setpoints jittered by 0.5 mm mocap noise; judged after 2 s
        sim.set_setpoint("cf0", np.array([0.0, 0.0, 1.0]) + rng.normal(0, 0.0005, 3), np.zeros(3))
        sim.step(0.01)
        if k >= 200:
            worst = max(worst, float(np.linalg.norm(sim.position[0] - [0.0, 0.0, 1.0])))
    assert worst < 0.02


def test_step_response_follows_the_position_gains() -> None:
    """A 10 cm step: the PD's damping (zeta 0.9) allows a small overshoot; the attitude lag adds a little.
    Settling within 2% takes about 4 / (zeta omega) plus the lag."""
    sim = flying()
    q = sim.quad
    sim.set_setpoint("cf0", np.array([0.1, 0.0, 1.0]), np.zeros(3))
    xs = []
    for _ in range(400):
        sim.step(0.01)
        xs.append(sim.position[0, 0])
    xs = np.array(xs)
    overshoot = (xs.max() - 0.1) / 0.1
    assert overshoot < 0.05
    settle = 4 / (q.zeta * q.omega_xy)
    outside = np.flatnonzero(np.abs(xs - 0.1) > 0.002)
    assert 0.6 * settle < (outside[-1] + 1) * 0.01 < 1.6 * settle
    assert np.degrees(np.abs(sim.rpy[:, :2]).max()) < 1.0  # level again


def test_tilt_and_thrust_stay_within_limits_and_estop_drops() -> None:
    sim = flying()
    sim.set_setpoint("cf0", np.array([3.0, 0.0, 1.0]), np.zeros(3))  # far: saturates
    tilt = 0.0
    for _ in range(100):
        sim.step(0.01)
        tilt = max(tilt, float(np.abs(sim.rpy[0, :2]).max()))
    # commands are limited to 20 degrees; the identified attitude response (damping ratio 0.55) overshoots
    assert np.radians(19.0) <= tilt <= np.radians(25.0)
    sim.command("estop")
    for _ in range(100):
        sim.step(0.01)
    assert sim.position[0, 2] == 0.0


def test_the_paper_scenario_flies_on_the_quadrotor_model() -> None:
    summary = OfflineBatch([gate_scenario()], model="quadrotor").run()[0].summary
    assert summary["reached_goal"] and summary["collisions"] == 0
