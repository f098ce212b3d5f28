"""Zenoh wiring of a follower group: leader ticks in, one ``SetpointBatch`` per tick out (every drone it serves)."""

from __future__ import annotations

import numpy as np

from services.follower.core import FollowerGroup, fell_behind
from shared import keys as topics
from shared import messages as m
from shared.clock import wall_ns
from shared.freshness import FreshnessRule, PoleReports
from shared.runtime import ServiceContext
from shared.turns import Turns
from shared.units import NS_PER_S

LINK_PERIOD_S = 1.0
"""A drone's link goes out when it changes (leader or which pole), else at least this often [s] (its offset);
the drones' turns are spread over the period."""
WAIT_S = 0.05


class FollowerNode:
    """Leader ticks are processed in order (dt comes from the ticks' stamps); behind, only the newest."""

    def __init__(self, ctx: ServiceContext, drone_ids: list[str]) -> None:
        assert ctx.scenario is not None
        self.ctx = ctx
        self.group = FollowerGroup(ctx.scenario, drone_ids)
        self.obstacle_names = [o.name for o in ctx.scenario.obstacles]
        self.poles = PoleReports({o.name: o.center for o in ctx.scenario.obstacles}, wall_ns())
        self.pose_rule = FreshnessRule()
        """Poses and statuses of the other drones: acted on only while fresh."""
        self.others = [d for d in ctx.scenario.drone_ids if d not in drone_ids]
        ctx.subscribe(topics.LEADER_STATE)
        if self.others:  # where the drones other processes serve are, and whether they fly
            ctx.subscribe(topics.MOCAP_FRAME)
            ctx.subscribe(topics.DRONE_STATUS)
        ctx.subscribe(topics.OBSTACLE_POSE)
        ctx.measure("leader", *(("pose",) if self.others else ()))
        self.other_set = frozenset(self.others)
        self.other_positions: dict[str, np.ndarray] = {}
        """Per drone another process serves, its last position (3,) [m, world]."""
        self.other_flying: set[str] = set()
        self.setpoint_out = ctx.outlet(ctx.keys.setpoint_batch(ctx.instance))
        self.ids = tuple(drone_ids)
        self.yaws = np.zeros(len(drone_ids))
        self.yaws.flags.writeable = False  # shared by every batch (a message's rows are read-only)
        self.link_out = {d: ctx.outlet(ctx.keys.link(d)) for d in drone_ids}
        self._published_links = np.full(len(drone_ids), -2)
        self._link_turns = Turns(len(drone_ids), LINK_PERIOD_S)  # on the leader ticks' clock

    def _on_leader(self, leader: m.LeaderState, key: str) -> bool:
        """One leader tick: the group steps and its setpoints go out; False if the tick was refused."""
        others = np.array([self.other_positions[d] for d in self.others
                           if d in self.other_positions and d in self.other_flying])
        now = wall_ns()
        out = self.group.update(leader.stamp_ns, now, np.array(leader.position), np.array(leader.velocity),
                                others.reshape(-1, 3), skew_ns=self.ctx.skew_ns(key, leader.stamp_ns, now))
        if out is None:
            self.ctx.drop_stale("leader tick", key, self.group.last_drop or "")
            return False
        stamp = leader.stamp_ns  # a setpoint answers its leader tick: the radio bridge measures tick to setpoint
        self.setpoint_out.publish(m.SetpointBatch, stamp, ids=self.ids, positions=out.setpoint,
                                  velocities=out.velocity, yaws=self.yaws)
        self._publish_links(stamp, out.link, out.offset)
        return True

    def _publish_links(self, stamp: int, links: np.ndarray, offsets: np.ndarray) -> None:
        """The links of the drones whose link changed, or whose turn it is (``LINK_PERIOD_S``)."""
        due = self._link_turns.due(stamp / NS_PER_S)
        for i in np.flatnonzero(due | (links != self._published_links)):
            obstacle = int(links[i])
            self.link_out[self.group.ids[i]].publish(
                m.Link, stamp, kind=m.LinkKind.OBSTACLE if obstacle >= 0 else m.LinkKind.LEADER,
                target=self.obstacle_names[obstacle] if obstacle >= 0 else "", offset=tuple(offsets[i].tolist()))
        self._published_links = links.copy()

    def _on_latest(self, latest: dict[str, bytes], arrived: dict[str, tuple[int, int]]) -> None:
        """Poses and states of the drones other processes serve (to keep spacing with those still
        flying) and poses of moving poles."""
        now = wall_ns()
        for key, payload in latest.items():
            cls = self.ctx.keys.message_type(key)
            if cls is m.DroneStatus:
                drone = self.ctx.keys.name_in(key)
                if drone not in self.other_set:
                    continue
                status = self.ctx.decode_fresh(m.DroneStatus, payload, key, self.pose_rule, now)
                if status is not None:
                    (self.other_flying.add if status.state == m.DroneState.FLYING else self.other_flying.discard)(drone)
            elif cls is m.MocapFrame:
                frame = self.ctx.decode_fresh(m.MocapFrame, payload, key, self.pose_rule, now)
                if frame is None:
                    continue
                self.ctx.observe("pose", key, frame, arrived[key])
                for drone, position in zip(frame.ids, frame.positions, strict=True):
                    if drone in self.other_set:
                        self.other_positions[drone] = position
            elif (pole := self.ctx.believed_pole(self.poles, key, payload, now)) is not None:
                self.group.field.move(0, *pole)

    def run(self) -> None:
        while not self.ctx.stop.is_set():
            # paced by the leader's ticks: the other drones' poses (thousands a second in a large swarm) are
            # read with each tick, not each woken for; poles and statuses without ticks every WAIT_S
            self.ctx.mailbox.queued_arrived.wait(WAIT_S)
            self.serve_inbox()

    def serve_inbox(self) -> None:
        """Everything that arrived since the last call: the latest poses and statuses, then the leader ticks."""
        latest, queued, arrived, queue_arrived = self.ctx.mailbox.take_timed()
        self._on_latest(latest, arrived)
        ticks = []
        for (key, payload), arrival in zip(queued, queue_arrived, strict=True):
            leader = self.ctx.decode(m.LeaderState, payload, key)
            if leader is not None:
                self.ctx.observe("leader", key, leader, arrival)
                ticks.append((leader, key))
        self._on_ticks(ticks)

    def _on_ticks(self, ticks: list[tuple[m.LeaderState, str]]) -> None:
        """Answer each tick in turn (a replay then recomputes a recording's setpoints exactly), unless the
        waiting ticks span more than ``CATCH_UP_AFTER_S``: this process fell behind (starved of CPU, stopped),
        and answering each in turn would keep every setpoint that far behind the leader until the backlog is
        stale. Then only the newest tick the group accepts is answered, one step spanning the skipped ones (at
        most ``MAX_STEP_S``), and they count as loop overruns; a newest tick refused (forged, out of order)
        leaves the one before it to act on."""
        if not fell_behind([leader.stamp_ns for leader, _ in ticks]):
            for tick in ticks:
                self._on_leader(*tick)
            return
        for index in range(len(ticks) - 1, -1, -1):
            if self._on_leader(*ticks[index]):
                self.ctx.counters.loop_overruns += index
                return
