"""Setpoints a quadrotor can fly (services/follower/flyable.py): bounded acceleration, no overshoot, braking
in time before poles and drones; and the quadrotor model following them in a dense forest."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from services.follower.flyable import (
    BRAKE_MARGIN_M,
    brake_for_drones,
    brake_for_poles,
    neighbours,
    poles_around,
    toward,
)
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
        velocity = brake_for_poles(np.array([[[1.0, 0.0, 0.0]]]), poles_around(position, centers, radius, BRAKE))
        position = position + velocity * DT
        speeds.append(velocity[0, 0, 0])
    gap = 1.0 - position[0, 0, 0] - radius[0, 0] - DRONE_RADIUS_M
    assert gap > 0.0 and abs(gap - BRAKE_MARGIN_M) < 0.01       # stopped at the margin, not in the keep-out
    decel = -np.diff(speeds) / DT
    assert decel.max() <= 2.0 * BRAKE[0, 0]     # brake_accel; 1.7x in the last step, where sqrt(gap) falls fastest


def test_a_setpoint_beside_a_pole_keeps_its_speed_along_it() -> None:
    centers, radius = np.array([[[0.0, 0.2]]]), np.array([[0.05]])
    velocity = np.array([[[0.8, 0.0, 0.0]]])
    out = brake_for_poles(velocity, poles_around(np.zeros((1, 1, 3)), centers, radius, BRAKE))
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


def _brake_every_pair(velocity: np.ndarray, position: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                      others: np.ndarray | None) -> np.ndarray:
    """The drone braking computed for every pair, as the rule states it: the reference the fast version
    (which skips drones no cut can reach) must match."""
    for partner, in_group in ((position, True), (others, False)):
        if partner is None:
            continue
        apart = position[:, :, None] - partner[:, None]
        dist = np.linalg.norm(apart, axis=-1)
        apart = apart / np.maximum(dist, 1e-12)[..., None]
        closing_limit = np.sqrt(2 * 1.0 * np.maximum(dist - lo[..., None], 0.0))
        relative = velocity[:, :, None] - velocity[:, None] if in_group else velocity[:, :, None]
        opening = (apart * relative).sum(axis=-1)
        push = np.maximum(-opening - closing_limit, 0.0)
        if in_group:
            opening_limit = np.sqrt(2 * 1.0 * np.maximum(hi[..., None] - dist, 0.0))
            push = push - np.maximum(opening - opening_limit, 0.0)
            n = position.shape[1]
            push[:, np.arange(n), np.arange(n)] = 0.0
        velocity = velocity + (0.5 if in_group else 1.0) * (push[..., None] * apart).sum(axis=2)
    return velocity


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), drones=st.integers(2, 30), spread=st.floats(0.3, 4.0),
       speed=st.floats(0.0, 2.0), with_others=st.booleans())
def test_braking_only_the_drones_a_cut_can_reach_equals_braking_every_pair(seed: int, drones: int, spread: float,
                                                                            speed: float, with_others: bool) -> None:
    rng = np.random.default_rng(seed)
    lo, hi = np.array([[0.25], [0.3]]), np.array([[1.35], [2.0]])
    position = rng.uniform(-spread, spread, (2, drones, 3))
    common = rng.normal(0, 1, (2, 1, 3))  # formation flight: a shared velocity and small deviations from it
    velocity = common + speed * rng.normal(0, 1, (2, drones, 3))
    others = rng.uniform(-spread, spread, (2, 5, 3)) if with_others else None
    brake = np.array([[1.0], [1.0]])
    fast = brake_for_drones(velocity, neighbours(position, lo, hi, brake, others))
    assert np.allclose(fast, _brake_every_pair(velocity, position, lo, hi, others), rtol=0, atol=1e-12)
