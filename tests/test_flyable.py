"""Setpoints a quadrotor can fly (services/follower/flyable.py): bounded acceleration, no overshoot, braking
in time before poles and drones; and the quadrotor model following them in a dense forest."""

from __future__ import annotations

import numpy as np

from services.follower.flyable import BRAKE_MARGIN_M, brake_for_drones, brake_for_poles, neighbours, toward
from shared.numeric import row_norm
from shared.scenario import DRONE_RADIUS_M

DT = 0.01
MAX_SPEED, MAX_ACCEL, BRAKE = np.array([[1.0]]), np.array([[3.5]]), np.array([[1.0]])


def test_toward_a_still_target_accelerates_within_the_cap_and_stops_on_it_without_overshoot() -> None:
    position, velocity = np.zeros((1, 1, 3)), np.zeros((1, 1, 3))
    target = np.array([[[2.0, 0.0, 0.0]]])
    xs, vs = [], []
    for _ in range(600):
        new = toward(velocity, position, target, np.zeros_like(target), MAX_SPEED, MAX_ACCEL, DT)
        assert row_norm(new - velocity).max() <= MAX_ACCEL[0, 0] * DT + 1e-12
        velocity = new
        position = position + velocity * DT
        xs.append(position[0, 0, 0])
        vs.append(velocity[0, 0, 0])
    assert max(vs) <= 1.0 + 1e-12 and max(xs) <= 2.0 + 1e-3    # never faster than the cap, never past (1 mm)
    assert abs(xs[-1] - 2.0) < 1e-3 and abs(vs[-1]) < 1e-2


def test_toward_a_moving_target_keeps_its_velocity_once_on_it() -> None:
    target_velocity = np.array([[[0.4, 0.1, 0.0]]])
    position, velocity = np.zeros((1, 1, 3)), target_velocity.copy()
    target = position + target_velocity * DT
    out = toward(velocity, position, target, target_velocity, MAX_SPEED, MAX_ACCEL, DT)
    assert np.allclose(out, target_velocity)


def test_a_setpoint_flown_at_a_pole_stops_outside_its_keep_out_braking_gently() -> None:
    centers, radius = np.array([[[1.0, 0.0]]]), np.array([[0.05]])
    position, velocity = np.zeros((1, 1, 3)), np.array([[[1.0, 0.0, 0.0]]])
    speeds = []
    for _ in range(500):
        velocity = brake_for_poles(np.array([[[1.0, 0.0, 0.0]]]), position, centers, radius, BRAKE)
        position = position + velocity * DT
        speeds.append(velocity[0, 0, 0])
    gap = 1.0 - position[0, 0, 0] - radius[0, 0] - DRONE_RADIUS_M
    assert gap > 0.0 and abs(gap - BRAKE_MARGIN_M) < 0.01       # stopped at the margin, not in the keep-out
    decel = -np.diff(speeds) / DT
    assert decel.max() <= 2.0 * BRAKE[0, 0]     # brake_accel; 1.7x in the last step, where sqrt(gap) falls fastest


def test_a_setpoint_beside_a_pole_keeps_its_speed_along_it() -> None:
    centers, radius = np.array([[[0.0, 0.2]]]), np.array([[0.05]])
    velocity = np.array([[[0.8, 0.0, 0.0]]])
    out = brake_for_poles(velocity, np.zeros((1, 1, 3)), centers, radius, BRAKE)
    assert np.allclose(out, velocity)                            # passing tangentially: nothing to brake


def test_two_setpoints_flown_at_each_other_stop_at_min_separation_and_apart_at_max_spread() -> None:
    lo, hi = np.array([[0.25]]), np.array([[1.35]])
    for start, push, stop in ((1.0, 1.0, lo[0, 0]), (0.5, -1.0, hi[0, 0])):
        position = np.array([[[-start / 2, 0.0, 0.0], [start / 2, 0.0, 0.0]]])
        wanted = np.array([[[push, 0.0, 0.0], [-push, 0.0, 0.0]]])   # toward each other, or apart
        for _ in range(500):
            velocity = brake_for_drones(wanted, neighbours(position, lo, hi, BRAKE, None))
            position = position + velocity * DT
        gap = position[0, 1, 0] - position[0, 0, 0]
        assert abs(gap - stop) < 0.02, (start, gap)


def test_a_drone_closing_on_a_drone_of_another_process_stops_alone_at_min_separation() -> None:
    lo, hi = np.array([[0.25]]), np.array([[1.35]])
    others = np.array([[[1.0, 0.0, 1.0]]])
    position = np.array([[[0.0, 0.0, 1.0]]])
    for _ in range(500):
        velocity = brake_for_drones(np.array([[[1.0, 0.0, 0.0]]]), neighbours(position, lo, hi, BRAKE, others))
        position = position + velocity * DT
    assert abs((1.0 - position[0, 0, 0]) - 0.25) < 0.02
