"""The follower node over a fake context: a backlog of leader ticks (the process starved of CPU) is answered
with the newest tick, not tick by tick; a tick or two of jitter is still answered tick by tick."""

from __future__ import annotations

import time

import numpy as np

from services.follower.core import CATCH_UP_AFTER_S, FollowerGroup
from services.follower.node import FollowerNode
from shared import messages as m
from tests.conftest import gate_scenario
from tests.support.fake_context import fake_context

MS = 1_000_000
TICK_NS = 10 * MS
SETPOINTS = "swarm/follower/main/setpoints"
LEADER = "swarm/leader/state"


def _tick(stamp_ns: int, seq: int, x: float) -> m.LeaderState:
    return m.LeaderState(stamp_ns=stamp_ns, seq=seq, position=(x, 0.0, 1.0), velocity=(0.4, 0.0, 0.0),
                         phase="running", progress=0.0)


def _ticks(count: int, start_ns: int) -> list[m.LeaderState]:
    return [_tick(start_ns + k * TICK_NS, k, 0.004 * k) for k in range(count)]


def test_a_backlog_of_leader_ticks_is_answered_once_with_the_newest_and_counted() -> None:
    """Measured in a starved run: the follower answered each waiting tick in turn, its setpoints stayed 0.5 s
    behind the leader for 6 s (until ticks went stale) and every drone held position. Behind by more than
    CATCH_UP_AFTER_S, it steps once to the newest tick, a step spanning the ones it skipped."""
    scenario = gate_scenario()
    ctx, bus = fake_context("follower", scenario)
    ids = list(scenario.drone_ids)
    node = FollowerNode(ctx, ids)
    waiting = int(CATCH_UP_AFTER_S * 1e9 / TICK_NS) + 5  # ticks spanning more than CATCH_UP_AFTER_S
    ticks = _ticks(waiting + 1, time.time_ns() - (waiting + 5) * TICK_NS)
    bus.put(LEADER, m.encode(ticks[0]))
    node.serve_inbox()
    for tick in ticks[1:]:  # all waiting at once
        bus.put(LEADER, m.encode(tick))
    node.serve_inbox()

    batches = bus.messages(SETPOINTS, m.SetpointBatch)
    assert [b.stamp_ns for b in batches] == [ticks[0].stamp_ns, ticks[-1].stamp_ns]
    assert ctx.counters.loop_overruns == waiting - 1 and ctx.counters.stale_inputs == 0
    assert ctx.meter is not None and ctx.meter.figures(time.time_ns())["leader"].lost == 0

    reference = FollowerGroup(scenario, ids)  # the same two ticks, one (capped) step between them
    now = time.time_ns()
    for tick in (ticks[0], ticks[-1]):
        out = reference.update(tick.stamp_ns, now, np.array(tick.position), np.array(tick.velocity))
    assert out is not None
    assert np.allclose(np.array(batches[-1].positions), out.setpoint)


def test_a_few_waiting_ticks_are_each_answered_as_one_at_a_time_would_be() -> None:
    """Jitter (ticks arriving two or three at once) must not change the flight: a replay recomputes a
    recording's setpoints to the bit, which skipping a tick would break."""
    scenario = gate_scenario()
    ids = list(scenario.drone_ids)
    ticks = _ticks(4, time.time_ns() - 10 * TICK_NS)
    one_by_one, bus_one = fake_context("follower", scenario)
    node = FollowerNode(one_by_one, ids)
    for tick in ticks:
        bus_one.put(LEADER, m.encode(tick))
        node.serve_inbox()
    together, bus_together = fake_context("follower", scenario)
    node = FollowerNode(together, ids)
    bus_together.put(LEADER, m.encode(ticks[0]))
    node.serve_inbox()
    for tick in ticks[1:]:
        bus_together.put(LEADER, m.encode(tick))
    node.serve_inbox()

    expected = bus_one.messages(SETPOINTS, m.SetpointBatch)
    assert bus_together.messages(SETPOINTS, m.SetpointBatch) == expected and len(expected) == 4
    assert together.counters.loop_overruns == 0


def test_a_refused_newest_tick_leaves_the_one_before_it_to_act_on() -> None:
    """Behind, a forged tick (stamped a second ago) arriving last in the backlog is dropped and counted; the
    newest good tick is still answered."""
    scenario = gate_scenario()
    ctx, bus = fake_context("follower", scenario)
    node = FollowerNode(ctx, list(scenario.drone_ids))
    waiting = int(CATCH_UP_AFTER_S * 1e9 / TICK_NS) + 5
    start = time.time_ns() - (waiting + 5) * TICK_NS
    good = _ticks(waiting, start)
    for tick in good:
        bus.put(LEADER, m.encode(tick))
    bus.put(LEADER, m.encode(_tick(start - 1_000 * MS, waiting, 5.0)))
    node.serve_inbox()

    batches = bus.messages(SETPOINTS, m.SetpointBatch)
    assert [b.stamp_ns for b in batches] == [good[-1].stamp_ns]
    assert ctx.counters.stale_inputs == 1 and ctx.counters.loop_overruns == waiting - 1
