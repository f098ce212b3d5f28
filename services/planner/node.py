"""Zenoh wiring of the APF leader: commands in, leader state and path preview out."""

from __future__ import annotations

from services.planner.core import ApfLeader
from shared import keys as topics
from shared import messages as m
from shared.clock import wall_ns
from shared.freshness import COMMAND_MAX_AGE_S, FreshnessRule, PoleReports, bounded_step_s
from shared.runtime import RateLoop, ServiceContext
from shared.units import NS_PER_S

PATH_PERIOD_S = 1.0


class PlannerNode:
    """Steps the leader at ``planner.rate_hz``; dt is the difference of its own published stamps,
    bounded (a clock that jumps back or ahead never makes a step of less than 0 or more than 0.1 s)."""

    def __init__(self, ctx: ServiceContext) -> None:
        assert ctx.scenario is not None
        self.ctx = ctx
        self.leader = ApfLeader(ctx.scenario)
        self.command_rule = FreshnessRule(max_age_s=COMMAND_MAX_AGE_S)
        self.poles = PoleReports({o.name: o.center for o in ctx.scenario.obstacles}, wall_ns())
        ctx.subscribe(topics.COMMAND)
        ctx.subscribe(topics.OBSTACLE_POSE)
        self.state_out = ctx.outlet(ctx.keys.leader_state)
        self.path_out = ctx.outlet(ctx.keys.leader_path)

    def _apply_inputs(self) -> bool:
        """Move poles that reported a believable pose and apply fresh commands; True if the phase changed."""
        before = self.leader.phase
        latest, queued = self.ctx.mailbox.take()
        now = wall_ns()
        for key, payload in latest.items():
            if (pole := self.ctx.believed_pole(self.poles, key, payload, now)) is not None:
                self.leader.move_obstacle(*pole)
        for key, payload in queued:
            cmd = self.ctx.decode_fresh(m.Command, payload, key, self.command_rule, now)
            if cmd is not None:
                self.leader.command(cmd.command)
        if self.leader.phase != before:
            self.ctx.log.info("phase %s -> %s", before, self.leader.phase)
            return True
        return False

    def _publish_path(self, stamp_ns: int) -> None:
        points = tuple(tuple(map(float, p)) for p in self.leader.preview())
        self.path_out.publish(m.LeaderPath, stamp_ns, points=points)

    def run(self) -> None:
        loop = RateLoop(self.ctx.scenario.planner.rate_hz, self.ctx)
        last_stamp = wall_ns()
        last_path = 0
        while loop.sleep():
            changed = self._apply_inputs()
            stamp = wall_ns()
            tick = self.leader.step(bounded_step_s(last_stamp, stamp))
            last_stamp = stamp
            self.state_out.publish(m.LeaderState, stamp, position=tuple(map(float, tick.position)),
                                   velocity=tuple(map(float, tick.velocity)), phase=tick.phase,
                                   progress=tick.progress)
            if changed or abs(stamp - last_path) >= PATH_PERIOD_S * NS_PER_S:
                self._publish_path(stamp)
                last_path = stamp
