"""APF leader: forces, motion at the configured speed, reaching the goal, commands."""

from __future__ import annotations

import numpy as np

from services.planner.core import ApfBatch, ApfLeader
from shared.obstacles import ObstacleField
from shared.scenario import Obstacle, PlannerParams, load_scenario
from tests.conftest import SCENARIOS, gate_scenario


def batch(start, goal, obstacles, k_att=1.0, k_rep=0.8, repulsion="paper") -> ApfBatch:
    return ApfBatch(np.array([start]), np.array([goal]), ObstacleField.from_runs([tuple(obstacles)]),
                    [PlannerParams(k_att=k_att, k_rep=k_rep, repulsion=repulsion)], np.array([1.0]))


def test_attraction_only_outside_every_r_apf() -> None:
    b = batch([0.0, 0.0], [3.0, 4.0], [Obstacle("p", (10.0, 10.0), 0.05, 0.3, 0.2)])
    np.testing.assert_allclose(b.force(b.position), [[3.0, 4.0]])


def test_repulsion_inside_r_apf_matches_the_paper() -> None:
    b = batch([1.0, 0.0], [0.0, 0.0], [Obstacle("p", (1.2, 0.0), 0.05, 0.32, 0.2)], k_att=1e-12)
    expected = 0.8 * (1 / 0.2 - 1 / 0.32)
    np.testing.assert_allclose(b.force(b.position), [[-expected, 0.0]], atol=1e-9)


def test_runs_in_a_batch_are_independent() -> None:
    sc = gate_scenario()
    other = load_scenario(SCENARIOS / "cluttered.yaml")
    field = ObstacleField.from_runs([sc.obstacles, other.obstacles])
    b = ApfBatch(np.array([sc.start, other.start]), np.array([sc.goal, other.goal]), field,
                 [sc.planner, other.planner], np.array([1.0, 1.0]))
    b.command("start", np.array([1]))
    single = ApfLeader(other)
    single.command("start")
    for _ in range(300):
        positions, _ = b.step(0.01)
        tick = single.step(0.01)
    np.testing.assert_allclose(positions[0, :2], sc.start)  # run 0 was never started
    np.testing.assert_array_equal(positions[1], tick.position)


def test_leader_waits_for_start_then_moves_at_speed_and_reaches_goal() -> None:
    sc = gate_scenario()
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


def test_goal_scaled_repulsion_matches_ge_and_cui() -> None:
    """At (1, 0.1) with the goal at the origin and a pole at (1.2, 0): the gradient part away from the
    pole, scaled by the squared goal distance, plus the part toward the goal."""
    p, pole, r_apf, k_rep = np.array([1.0, 0.1]), np.array([1.2, 0.0]), 0.32, 0.8
    b = batch(p, [0.0, 0.0], [Obstacle("p", tuple(pole), 0.05, r_apf, 0.2)], k_att=0.0, repulsion="goal_scaled")
    d_o, d_g = np.linalg.norm(p - pole), np.linalg.norm(p)
    closeness = 1 / d_o - 1 / r_apf
    expected = (k_rep * closeness * d_g**2 / d_o**2 * (p - pole) / d_o
                + k_rep * closeness**2 * d_g * (-p / d_g))
    np.testing.assert_allclose(b.force(b.position)[0], expected, rtol=1e-12)


def test_goal_scaled_repulsion_holds_a_point_off_a_pole_where_the_papers_law_does_not() -> None:
    """Heading straight at a pole 3 m from the goal: the paper's law lets the attraction push the
    point close to the pole; the goal-scaled law stops it near the edge of r_apf."""
    stop = {}
    for law in ("paper", "goal_scaled"):
        b = batch([-3.0, 0.0], [3.0, 0.0], [Obstacle("p", (0.0, 0.0), 0.05, 0.6, 0.3)], repulsion=law)
        b.escape = False
        b.command("start")
        for _ in range(2000):
            b.step(0.01)
        stop[law] = float(np.linalg.norm(b.position[0]))
    assert stop["paper"] < 0.2 and stop["goal_scaled"] > 0.5


def _distance_to_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Each point's distance [m] to the nearest point of ``path`` (both (K, 3))."""
    return np.linalg.norm(points[:, None, :2] - path[None, :, :2], axis=2).min(axis=1)


def test_a_path_preview_reuses_what_is_still_ahead_and_stays_the_fields_path() -> None:
    """Once a second along whole flights the planner's preview is the part of the last plan still ahead
    (planning costs ~a hundred probe steps): the same route as a fresh plan, to within the reuse tolerance,
    ending on the goal, with few fresh plans."""
    from services.planner.core import PATH_REUSE_TOLERANCE_M

    for name in ("gate", "cluttered"):
        sc = load_scenario(SCENARIOS / f"{name}.yaml")
        leader, fresh = ApfLeader(sc), ApfLeader(sc)
        leader.command("start")
        tick, previews = leader.step(0.0), 0
        for step in range(6000):
            if step % 100 == 0:
                shown = leader.preview()
                fresh.batch.position[:] = leader.batch.position
                planned = fresh.batch.preview(0, 0.05, 400)
                np.testing.assert_allclose(shown[0], leader.batch.positions3()[0])
                np.testing.assert_allclose(shown[-1, :2], sc.goal, atol=1e-6)
                assert _distance_to_path(shown, planned).max() <= 2 * PATH_REUSE_TOLERANCE_M, (name, step)
                previews += 1
            tick = leader.step(0.01)
            if tick.phase == "reached":
                break
        assert tick.phase == "reached", name
        assert previews >= 10 and leader.plans <= previews // 2, (name, leader.plans, previews)


def test_a_leader_off_its_previewed_path_or_a_moved_pole_gets_a_fresh_plan() -> None:
    sc = gate_scenario()
    leader = ApfLeader(sc)
    leader.preview()
    leader.preview()
    assert leader.plans == 1  # nothing changed: reused
    leader.batch.position[0] += [0.0, 0.5]  # half a metre off the path (as after an escape round a pole)
    shown = leader.preview()
    assert leader.plans == 2 and _distance_to_path(shown[:1], shown[1:]).max() < 0.06  # planned from here
    assert leader.move_obstacle("gate_left", (sc.obstacles[0].center[0], sc.obstacles[0].center[1] + 0.2))
    leader.preview()
    assert leader.plans == 3
