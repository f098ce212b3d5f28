"""Followers: formation, trailing, deflection around poles, no setpoint jumps, dt from stamps."""

from __future__ import annotations

import numpy as np

from services.follower.core import FollowerGroup
from services.planner.core import ApfLeader
from shared.scenario import DRONE_RADIUS_M, load_scenario
from tests.conftest import SCENARIOS, gate_scenario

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
    sc = gate_scenario()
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
    sc = gate_scenario()
    group = FollowerGroup(sc, ["cf1"])
    p = np.array([*sc.start, 1.0])
    assert group.update(100, 100, p, np.zeros(3)) is not None
    assert group.update(100, 110, p, np.zeros(3)) is None and "behind" in group.last_drop
    assert group.update(50, 120, p, np.zeros(3)) is None


def test_a_forged_far_future_tick_is_dropped_and_never_stalls_later_ticks() -> None:
    """Finding 2: one LeaderState stamped 2^63-1 used to make dt <= 0 for every later tick, for good."""
    sc = gate_scenario()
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
    sc = gate_scenario()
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
    sc = gate_scenario()
    group = FollowerGroup(sc, ["cf1"])
    p = np.array([*sc.start, 1.0])
    assert group.update(0, 10**9, p, np.zeros(3)) is None and "old" in group.last_drop


def test_same_ticks_give_the_same_setpoints_bit_for_bit() -> None:
    a, _, _ = fly("gate_and_obstacles", jitter=True)
    b, _, _ = fly("gate_and_obstacles", jitter=True)
    assert np.array_equal(a, b)


def _straight_through(poles: list[tuple[float, float]], r_imp: float, slots: list[tuple[float, float]],
                      others: np.ndarray | None = None) -> np.ndarray:
    """Setpoints (T, N, 3) of drones whose leader flies straight at 0.4 m/s along y = 0 through ``poles``
    (past ``others``, drones another process serves, (K, 3) [m])."""
    from services.follower.core import FollowerBatch
    from shared.obstacles import ObstacleField
    from shared.scenario import FollowerParams, ImpedanceParams, Obstacle

    obstacles = tuple(Obstacle(f"p{i}", c, 0.05, 0.3, r_imp) for i, c in enumerate(poles))
    batch = FollowerBatch(np.array([[(*s, 0.0) for s in slots]]), ObstacleField.from_runs([obstacles]),
                          [ImpedanceParams()], [FollowerParams()], np.array([[1.0, 0.0]]))
    leader, velocity, dt = np.array([[-1.0, 0.0, 1.0]]), np.array([[0.4, 0.0, 0.0]]), 0.01
    out = [batch.start(leader).setpoint[0]]
    for _ in range(800):
        leader = leader + velocity * dt
        out.append(batch.step(dt, leader, velocity, None if others is None else others[None]).setpoint[0])
    return np.array(out)


def test_the_last_filter_keeps_every_setpoint_off_every_pole_and_waits_at_a_wall() -> None:
    """With impedance links too small to deflect (r_imp 0.06), the leader flies straight through a single pole
    and through a wall: no setpoint ever enters a pole's keep-out (radius + drone radius); round the single
    pole the drone slides past, at the wall it waits."""
    from shared.scenario import DRONE_RADIUS_M

    single = _straight_through([(0.0, 0.01)], 0.06, [(0.0, 0.0)])
    gap = np.hypot(single[:, 0, 0] - 0.0, single[:, 0, 1] - 0.01) - 0.05
    assert gap.min() >= DRONE_RADIUS_M - 1e-9 and single[-1, 0, 0] > 1.5  # slid round it and flew on
    wall = [(0.5, y) for y in np.arange(-1.5, 1.51, 0.15)]
    held = _straight_through(wall, 0.06, [(0.0, 0.0)])
    centres = np.array(wall)
    gaps = np.linalg.norm(held[:, 0, None, :2] - centres[None], axis=2) - 0.05
    assert gaps.min() >= DRONE_RADIUS_M - 1e-9
    assert held[-1, 0, 0] < 0.5  # waited before the wall rather than pass through it


def test_the_last_filter_never_brings_a_drone_closer_than_the_least_separation_to_another() -> None:
    """A drone another process serves hovers on the course: ours never comes within min_separation of it."""
    from shared.scenario import FollowerParams

    other = np.array([[0.5, 0.0, 1.0]])
    path = _straight_through([], 0.06, [(0.0, 0.0)], others=other)
    distance = np.linalg.norm(path[:, 0] - other[0], axis=1)
    assert distance.min() >= FollowerParams().min_separation - 1e-9


def test_live_steps_are_rounded_to_10_us_and_their_discretisation_reused(monkeypatch) -> None:
    """Leader stamps jitter by microseconds; a live step is rounded to STEP_RESOLUTION_NS so the impedance
    link's matrix exponential is worked out once per distinct step, not once a tick, and the flight is the
    same to a tenth of a millimetre as with the exact steps (mocap noise is 0.5 mm)."""
    from services.follower import core, impedance
    from services.follower.core import STEP_RESOLUTION_NS, rounded_step_s

    assert rounded_step_s(0.01) == 0.01 and rounded_step_s(0.0100042) == 0.01
    assert rounded_step_s(0.0100051) == 0.01001 and rounded_step_s(3e-6) == 3e-6  # never a zero step

    sc = gate_scenario()
    rng = np.random.default_rng(1)
    stamps = np.cumsum(TICK_NS + rng.integers(-300_000, 300_000, 1500))  # +-0.3 ms, to the nanosecond

    def flight() -> np.ndarray:
        leader, group = ApfLeader(sc), FollowerGroup(sc, list(sc.drone_ids))
        leader.command("start")
        out, previous = [], 0
        for stamp in stamps:
            tick = leader.step((int(stamp) - previous) / 1e9)
            previous = int(stamp)
            out.append(group.update(int(stamp), int(stamp), tick.position, tick.velocity).setpoint)
        return np.array(out)

    exponentials = []
    real_expm = impedance.expm
    monkeypatch.setattr(impedance, "expm", lambda a: exponentials.append(1) or real_expm(a))
    rounded = flight()
    distinct = len({round(int(d) / STEP_RESOLUTION_NS) for d in np.diff(stamps)})
    assert len(exponentials) <= distinct + 1 < len(stamps) / 4, (len(exponentials), distinct)

    monkeypatch.setattr(core, "rounded_step_s", lambda dt: dt)
    exact = flight()
    assert np.abs(rounded - exact).max() < 1e-4  # 0.03 mm measured over 15 s: the link pulls it back


def test_a_ring_whose_slots_run_through_a_pole_gets_past_it() -> None:
    """The benchmark's rings put one pole on the ring line. Drones packed closer than min_separation round it
    each waited for the next (both drones of a closing pair stood), for good: bench-50 with a short course
    and bench-16 never reached the goal offline (a live flight got through on its noise, once with a
    collision). Now the drone behind waits and the one ahead goes on."""
    import yaml

    from shared.scenario import scenario_from_text
    from swarmpath.bench.live import bench_scenario
    from swarmpath.offline.runner import OfflineBatch

    for drones, seconds in ((16, 10.0), (50, 2.0)):
        scenario = scenario_from_text(yaml.safe_dump(bench_scenario(drones, seconds)), f"bench-{drones}")
        summary = OfflineBatch([scenario], time_limit_s=60.0).run()[0].summary
        assert summary["reached_goal"] and summary["collisions"] == 0, (drones, summary["collisions"])
        assert summary["completion_time_s"] < 20.0
