"""Time you can trust (shared/freshness.py), and the nodes that apply it, on fake sessions."""

from __future__ import annotations

import time

import numpy as np

from services.follower.node import FollowerNode
from services.planner.node import PlannerNode
from shared import messages as m
from shared.freshness import FreshnessRule, OrderedStream, PoleReports, SenderClocks, bounded_step_s
from shared.units import NS_PER_S
from tests.conftest import gate_scenario
from tests.support.fake_context import fake_context

NOW = 1_800_000_000 * NS_PER_S


def test_the_rule_refuses_stamps_too_old_or_ahead() -> None:
    rule = FreshnessRule(max_age_s=0.5, max_future_s=0.5)
    assert rule.problem(NOW, NOW) is None
    assert rule.problem(NOW - NS_PER_S // 4, NOW) is None and rule.problem(NOW + NS_PER_S // 4, NOW) is None
    assert "old" in rule.problem(NOW - NS_PER_S, NOW)
    assert "ahead" in rule.problem(2**63 - 1, NOW)


MS = NS_PER_S // 1000


def test_a_sender_half_a_second_off_is_judged_on_our_clock_and_a_delayed_message_is_still_stale() -> None:
    pose_rule = FreshnessRule(max_age_s=0.25)
    for offset_ms in (-500, +500):
        clocks = SenderClocks()
        accepted = []
        for k in range(100):  # 1 s of poses at 100 Hz from a host whose clock is off, 2 ms in transit
            now = NOW + k * 10 * MS
            stamp = now - 2 * MS + offset_ms * MS
            accepted.append(pose_rule.problem(stamp + clocks.skew_ns("k", stamp, now), now) is None)
        assert all(accepted), offset_ms
        assert abs(clocks.offsets_s()["k"] - (2 - offset_ms) / 1000) < 1e-9
        now += 10 * MS  # a pose held 0.3 s in a queue on the way: stale, whatever the offset
        stamp = now - 300 * MS + offset_ms * MS
        assert "old" in pose_rule.problem(stamp + clocks.skew_ns("k", stamp, now), now)
        forged = 2**63 - 1  # a stamp no offset explains: judged raw, and it moves no estimate
        assert "ahead" in pose_rule.problem(forged + clocks.skew_ns("k", forged, now), now)
        assert abs(clocks.offsets_s()["k"] - (2 - offset_ms) / 1000) < 1e-9


def test_beyond_the_largest_correctable_offset_a_sender_is_refused_and_reported() -> None:
    clocks, rule = SenderClocks(max_skew_s=1.0), FreshnessRule()
    stamp = NOW - 1500 * MS  # a host 1.5 s behind
    assert clocks.skew_ns("far", stamp, NOW) == 0 and rule.problem(stamp, NOW) is not None
    assert clocks.beyond == {"far": 1.5} and "far" not in clocks.offsets_s()


def test_the_estimate_follows_the_last_window_only() -> None:
    clocks = SenderClocks(window_s=10.0, bucket_s=1.0)
    assert clocks.skew_ns("k", NOW - 5 * MS, NOW) == 5 * MS
    later = NOW + 20 * NS_PER_S  # 20 s on, the old best delay has left the window
    assert clocks.skew_ns("k", later - 40 * MS, later) == 40 * MS


def test_an_ordered_stream_steps_boundedly_and_recovers_from_a_forged_tick() -> None:
    stream = OrderedStream(max_step_s=0.1)
    assert stream.accept(NOW, NOW) == (None, None)
    assert stream.accept(NOW + 10**7, NOW + 10**7) == (0.01, None)
    dt, why = stream.accept(NOW + 4 * 10**8, NOW + 2 * 10**7)  # 0.39 s ahead of the last, inside the window
    assert dt == 0.1 and why is None  # the step is capped
    # later genuine ticks are behind the accepted one for at most the window, never for good
    dropped = 0
    t = NOW + 2 * 10**7
    while stream.accept(t, t)[0] is None:
        dropped += 1
        t += 10**7
    assert dropped <= 50


def test_a_loop_step_from_its_own_clock_is_bounded() -> None:
    assert bounded_step_s(NOW, NOW - 10**9) == 0.0
    assert bounded_step_s(NOW, NOW + 10**10) == 0.1
    assert bounded_step_s(NOW, NOW + 10**7) == 0.01


def test_a_pole_may_not_move_faster_than_its_stated_speed() -> None:
    """Finding 8: a spoofed ObstaclePose could teleport a pole through the planned path."""
    poles = PoleReports({"p1": (0.0, 0.0)}, start_ns=NOW)
    assert "more than" in poles.accept("p1", (3.0, 0.0), NOW + NS_PER_S, NOW + NS_PER_S)  # 3 m in 1 s
    assert poles.accept("p1", (0.3, 0.0), NOW + NS_PER_S, NOW + NS_PER_S) is None        # 0.3 m in 1 s
    assert "not after" in poles.accept("p1", (0.3, 0.0), NOW + NS_PER_S, NOW + NS_PER_S)
    assert "no pole" in poles.accept("ghost", (0.0, 0.0), NOW + 2 * NS_PER_S, NOW + 2 * NS_PER_S)
    assert "ahead" in poles.accept("p1", (0.3, 0.0), 2**63 - 1, NOW + 2 * NS_PER_S)


def test_the_planner_ignores_a_teleported_pole_and_stale_commands() -> None:
    scenario = gate_scenario()
    ctx, bus = fake_context("planner", scenario)
    node = PlannerNode(ctx)
    pole = scenario.obstacles[0]
    before = node.leader.batch.field.centers.copy()
    now = time.time_ns()
    bus.put(f"swarm/obstacle/{pole.name}/pose", m.encode(m.ObstaclePose(
        stamp_ns=now, seq=0, position=(scenario.start[0] + 0.5, scenario.start[1], 0.0), radius=pole.radius)))
    bus.put("swarm/cmd", m.encode(m.Command(stamp_ns=now - 60 * NS_PER_S, seq=0, command="start", drones=())))
    node._apply_inputs()
    assert np.array_equal(node.leader.batch.field.centers, before)
    assert node.leader.phase == "idle"
    assert ctx.counters.stale_inputs == 2


def test_a_forged_leader_tick_does_not_stop_a_live_follower_s_setpoints() -> None:
    """Finding 2 through the node: after one tick stamped 2^63-1, setpoints went from 100/s to 0/s, for good."""
    scenario = gate_scenario()
    ctx, bus = fake_context("follower", scenario)
    node = FollowerNode(ctx, ["cf1"])

    def tick(stamp_ns: int, seq: int) -> None:
        bus.put("swarm/leader/state", m.encode(m.LeaderState(
            stamp_ns=stamp_ns, seq=seq, position=(*scenario.start, 1.0), velocity=(0.0, 0.0, 0.0),
            phase="running", progress=0.0)))
        _, queued = ctx.mailbox.take()
        for key, payload in queued:
            leader = ctx.decode(m.LeaderState, payload, key)
            if leader is not None:
                node._on_leader(leader, key)

    tick(time.time_ns(), 0)
    tick(2**63 - 1, 1)
    for seq in range(2, 52):
        tick(time.time_ns(), seq)
    batches = bus.messages("swarm/follower/main/setpoints", m.SetpointBatch)
    assert len(batches) == 51 and all(b.ids == ("cf1",) for b in batches) and ctx.counters.stale_inputs == 1


def test_planner_and_follower_move_a_pole_that_moved_believably_and_not_one_that_jumped() -> None:
    scenario = gate_scenario()
    pole = scenario.obstacles[0]
    key = f"swarm/obstacle/{pole.name}/pose"
    planner_ctx, planner_bus = fake_context("planner", scenario)
    follower_ctx, follower_bus = fake_context("follower", scenario)
    planner, follower = PlannerNode(planner_ctx), FollowerNode(follower_ctx, ["cf1"])
    nudged = (pole.center[0] + 0.02, pole.center[1], 0.0)  # 2 cm: within what a pole may move
    jumped = (pole.center[0] + 3.0, pole.center[1], 0.0)
    for seq, (position, moved) in enumerate(((nudged, True), (jumped, False))):
        time.sleep(0.05)  # the next report is stamped later: 50 ms allow 2 cm, never 3 m
        report = m.encode(m.ObstaclePose(stamp_ns=time.time_ns(), seq=seq, position=position, radius=pole.radius))
        planner_bus.put(key, report)
        follower_bus.put(key, report)
        planner._apply_inputs()
        follower.serve_inbox()
        where = nudged[:2]
        assert np.allclose(planner.leader.batch.field.centers[0, 0], where), (position, moved)
        assert np.allclose(follower.group.field.centers[0, 0], where), (position, moved)
    assert planner_ctx.counters.stale_inputs == follower_ctx.counters.stale_inputs == 1
