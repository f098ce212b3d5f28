"""Followers: formation, trailing, deflection around poles, no setpoint jumps, dt from stamps."""

from __future__ import annotations

import numpy as np

from services.follower.core import FollowerGroup
from services.planner.core import ApfLeader
from shared.scenario import DRONE_RADIUS_M, load_scenario
from tests.conftest import SCENARIOS

TICK_NS = 10_000_000


def fly(name: str, jitter: bool = False) -> tuple[np.ndarray, list[np.ndarray], FollowerGroup]:
    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    leader, group = ApfLeader(sc), FollowerGroup(sc, list(sc.drone_ids))
    leader.command("start")
    rng = np.random.default_rng(0)
    stamp, setpoints, links = 0, [], []
    for _ in range(3000):
        dt_ns = TICK_NS + (int(rng.integers(-3, 4)) * 1_000_000 if jitter else 0)
        stamp += dt_ns
        tick = leader.step(dt_ns / 1e9)
        out = group.update(stamp, stamp, tick.position, tick.velocity)
        setpoints.append(out.setpoint)
        links.append(out.link)
        if tick.phase == "reached" and np.linalg.norm(out.offset, axis=1).max() < 1e-3:
            break
    return np.array(setpoints), links, group


def test_first_tick_puts_drones_on_their_slots() -> None:
    sc = load_scenario(SCENARIOS / "gate.yaml")
    group = FollowerGroup(sc, ["cf2", "cf1"])
    leader = np.array([*sc.start, sc.altitude])
    out = group.update(1, 1, leader, np.zeros(3))
    np.testing.assert_allclose(out.setpoint, leader + sc.slot_offsets()[[1, 0]])


def test_drones_trail_the_moving_leader_by_the_documented_gain() -> None:
    sc = load_scenario(SCENARIOS / "obstacles.yaml")
    group = FollowerGroup(sc, ["cf1"])
    v = np.array([0.4, 0.0, 0.0])
    p = np.array([-3.0, -2.5, 1.0])  # far from every obstacle
    for i in range(1000):
        out = group.update(i * TICK_NS, i * TICK_NS, p + v * i * 0.01, v)
    expected = -(sc.follower.trail_gain / sc.impedance.stiffness) * v
    np.testing.assert_allclose(out.offset[0], expected, atol=1e-6)


def test_setpoints_never_jump_and_drones_clear_every_pole() -> None:
    for name in ("gate", "obstacles", "gate_and_obstacles", "cluttered"):
        setpoints, _, group = fly(name, jitter=True)
        steps = np.linalg.norm(np.diff(setpoints, axis=0), axis=2)
        assert steps.max() <= group.max_speed * 0.013 + 1e-9, name  # max speed times the largest dt
        sc = load_scenario(SCENARIOS / f"{name}.yaml")
        centers, radii, _, _ = sc.obstacle_array()
        gaps = np.linalg.norm(setpoints[:, :, None, :2] - centers[None, None], axis=3) - radii
        assert gaps.min() > DRONE_RADIUS_M + 0.03, name
        np.testing.assert_allclose(setpoints[-1], sc.goal_slots(), atol=0.01)


def test_a_drone_links_to_the_obstacle_it_passes_then_reconnects() -> None:
    _, links, _ = fly("cluttered")
    linked = np.array(links)
    assert (linked >= 0).any(), "some drone must have linked to an obstacle"
    assert (linked[-1] == -1).all(), "every drone is back on its leader link at the goal"


def test_stale_or_repeated_stamps_are_ignored() -> None:
    sc = load_scenario(SCENARIOS / "gate.yaml")
    group = FollowerGroup(sc, ["cf1"])
    p = np.array([*sc.start, 1.0])
    assert group.update(100, 100, p, np.zeros(3)) is not None
    assert group.update(100, 110, p, np.zeros(3)) is None and "behind" in group.last_drop
    assert group.update(50, 120, p, np.zeros(3)) is None


def test_a_forged_far_future_tick_is_dropped_and_never_stalls_later_ticks() -> None:
    """Finding 2: one LeaderState stamped 2^63-1 used to make dt <= 0 for every later tick, for good."""
    sc = load_scenario(SCENARIOS / "gate.yaml")
    group = FollowerGroup(sc, ["cf1"])
    p, v = np.array([*sc.start, 1.0]), np.array([0.4, 0.0, 0.0])
    now = 1_000 * TICK_NS
    assert group.update(now, now, p, v) is not None
    assert group.update(2**63 - 1, now + TICK_NS // 2, p, v) is None
    assert "ahead of this clock" in group.last_drop
    for i in range(1, 50):  # every genuine tick after it is used
        now += TICK_NS
        assert group.update(now, now, p + v * i * 0.01, v) is not None, group.last_drop


def test_a_tick_100_s_ahead_cannot_lift_the_step_cap() -> None:
    """Finding 2: a stamp 100 s ahead made dt = 100 s, so the setpoint could move max_speed x 100 s at once."""
    sc = load_scenario(SCENARIOS / "gate.yaml")
    group = FollowerGroup(sc, ["cf1"])
    p = np.array([*sc.start, 1.0])
    now = 1_000 * TICK_NS
    first = group.update(now, now, p, np.zeros(3)).setpoint
    assert group.update(now + 100 * 10**9, now + TICK_NS, p + np.array([5.0, 0, 0]), np.zeros(3)) is None
    # a tick just inside the clock window, far ahead of the last one, still steps at most MAX_STEP_S
    out = group.update(now + 400_000_000, now + TICK_NS, p + np.array([5.0, 0, 0]), np.zeros(3))
    assert out is not None
    assert np.linalg.norm(out.setpoint - first) <= sc.follower.max_speed * 0.1 + 1e-9


def test_stale_ticks_are_dropped() -> None:
    sc = load_scenario(SCENARIOS / "gate.yaml")
    group = FollowerGroup(sc, ["cf1"])
    p = np.array([*sc.start, 1.0])
    assert group.update(0, 10**9, p, np.zeros(3)) is None and "old" in group.last_drop


def test_same_ticks_give_the_same_setpoints_bit_for_bit() -> None:
    a, _, _ = fly("gate_and_obstacles", jitter=True)
    b, _, _ = fly("gate_and_obstacles", jitter=True)
    assert np.array_equal(a, b)
