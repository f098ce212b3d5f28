"""APF leader: forces, motion at the configured speed, reaching the goal, commands."""

from __future__ import annotations

import numpy as np

from services.planner.core import ApfLeader, apf_force
from shared.scenario import load_scenario
from tests.conftest import SCENARIOS


def test_attraction_only_outside_every_r_apf() -> None:
    f = apf_force(np.array([0.0, 0.0]), np.array([3.0, 4.0]), np.array([[10.0, 10.0]]), np.array([0.3]), 1.0, 0.8)
    np.testing.assert_allclose(f, [3.0, 4.0])


def test_repulsion_inside_r_apf_matches_the_paper() -> None:
    goal = np.array([0.0, 0.0])
    p = np.array([1.0, 0.0])
    f = apf_force(p, goal, np.array([[1.2, 0.0]]), np.array([0.32]), 0.0, 0.8)
    expected = 0.8 * (1 / 0.2 - 1 / 0.32)
    np.testing.assert_allclose(f, [-expected, 0.0])


def test_leader_waits_for_start_then_moves_at_speed_and_reaches_goal() -> None:
    sc = load_scenario(SCENARIOS / "gate.yaml")
    leader = ApfLeader(sc)
    assert leader.step(0.01).phase == "idle"
    np.testing.assert_allclose(leader.position, sc.start)
    leader.command("start")
    tick = leader.step(0.01)
    assert tick.phase == "running"
    assert abs(np.linalg.norm(tick.velocity) - sc.planner.speed) < 1e-9
    leader.command("pause")
    paused = leader.step(0.01)
    assert paused.phase == "paused" and not paused.velocity.any()
    leader.command("start")
    for _ in range(5000):
        tick = leader.step(0.01)
        if tick.phase == "reached":
            break
    assert tick.phase == "reached"
    np.testing.assert_allclose(tick.position[:2], sc.goal)
    assert tick.position[2] == sc.altitude and tick.progress == 1.0


def test_leader_path_keeps_out_of_the_poles() -> None:
    for name in ("gate", "obstacles", "gate_and_obstacles", "cluttered"):
        sc = load_scenario(SCENARIOS / f"{name}.yaml")
        path = ApfLeader(sc).preview(step_m=0.02, max_points=2000)
        np.testing.assert_allclose(path[-1, :2], sc.goal, atol=1e-6)
        centers, radii, _, _ = sc.obstacle_array()
        gaps = np.linalg.norm(path[:, None, :2] - centers[None], axis=2) - radii
        assert gaps.min() > 0.1, name
