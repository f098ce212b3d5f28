"""Zenoh wiring of the mocap bridge: frames from a pose source out as one ``{ns}/mocap/{instance}/frame``
(every drone in the frame: what every service reads), ``{ns}/drone/{id}/pose`` (the same per drone, only
with ``--per-drone-poses``, for tools that want one key per drone) and ``{ns}/obstacle/{name}/pose``. A pose's
stamp is its frame's (capture time, or arrival for real systems).

Bodies are matched by name: a tracked drone's id, or a scenario pole's name (published with the pole's
radius); any other body is ignored. A body not seen for ``VANISHED_AFTER_S`` is reported (logged once, and
in the bridge's ``{ns}/mocap/{instance}/status``) and nothing is published for it: its drone's watchdog on
the radio bridge lands it, never a silently held pose. That status, twice a second, gives every expected
body's state (tracked, vanished, never seen), its frame rate over the last second and its age.
"""

from __future__ import annotations

import collections

from services.mocap_bridge.source import Frame, PoseSource, SourceError
from shared import messages as m
from shared.clock import wall_ns
from shared.freshness import FreshnessRule
from shared.runtime import ServiceContext

TRUTH_RULE = FreshnessRule(max_age_s=0.1, max_future_s=0.02)
"""The simulator's truth comes from the radio bridge on this host: a stamp 20 ms ahead is already a lie (it
would hold back the capture grid and starve the drones of poses), one 100 ms old is no longer the truth."""
VANISHED_AFTER_S = 0.1
STATUS_PERIOD_S = 0.5
RATE_WINDOW_S = 1.0
"""A body's rate is the number of frames it was in over this window, divided by it [s]."""


class MocapNode:
    """Publishes each frame's bodies as they become ready; reports bodies that vanish."""

    def __init__(self, ctx: ServiceContext, drone_ids: list[str], source: PoseSource,
                 per_drone_poses: bool = False) -> None:
        assert ctx.scenario is not None
        self.ctx, self.source = ctx, source
        if source.needs_truth:
            ctx.subscribe_latest(ctx.keys.sim_truth, m.SimTruth)
        self.tracked = frozenset(drone_ids)
        self.pose_out = {d: ctx.outlet(ctx.keys.pose(d)) for d in drone_ids} if per_drone_poses else {}
        self.frame_out = ctx.outlet(ctx.keys.mocap_frame(ctx.instance))
        self.poles = {o.name: o for o in ctx.scenario.obstacles}
        self.pole_out = {name: ctx.outlet(ctx.keys.obstacle_pose(name)) for name in self.poles}
        self.last_seen_ns: dict[str, int] = {}
        self.vanished: set[str] = set()
        self.expected = [*drone_ids, *([] if source.needs_truth else self.poles)]  # the simulator tracks drones only
        self.recent: dict[str, collections.deque[int]] = {name: collections.deque() for name in self.expected}
        """Per body, the stamps [ns] of the frames it was in over the last ``RATE_WINDOW_S``."""
        self.status_out = ctx.outlet(ctx.keys.mocap_status(ctx.instance))
        self._next_status_ns = 0

    def _publish(self, frame: Frame) -> None:
        drones = [body for body in frame.bodies if body.name in self.tracked]
        if drones:  # the one message every service reads
            self.frame_out.publish(m.MocapFrame, frame.stamp_ns, ids=tuple(b.name for b in drones),
                                   positions=tuple(b.position for b in drones),
                                   orientations=tuple(b.orientation for b in drones))
        for body in frame.bodies:
            if body.name in self.tracked:
                if self.pose_out:
                    self.pose_out[body.name].publish(m.Pose, frame.stamp_ns, position=body.position,
                                                     orientation=body.orientation)
            elif body.name in self.pole_out:
                self.pole_out[body.name].publish(m.ObstaclePose, frame.stamp_ns, position=body.position,
                                                 radius=self.poles[body.name].radius)
            else:
                continue
            self.last_seen_ns[body.name] = frame.stamp_ns
            self.recent[body.name].append(frame.stamp_ns)
            if body.name in self.vanished:
                self.vanished.discard(body.name)
                self.ctx.log.info("body %s is back", body.name)

    def _report_vanished(self, now_ns: int) -> None:
        """Log, in one line per step, the bodies that just vanished (a whole swarm's, when the source stops)."""
        gone = [(name, seen) for name, seen in self.last_seen_ns.items()
                if name not in self.vanished and now_ns - seen > VANISHED_AFTER_S * 1e9]
        if not gone:
            return
        self.vanished.update(name for name, _ in gone)
        names = ", ".join(name for name, _ in gone[:10]) + (f" and {len(gone) - 10} more" if len(gone) > 10 else "")
        self.ctx.log.warning("%s %s vanished: not seen for %.2f s", "body" if len(gone) == 1 else "bodies", names,
                             (now_ns - max(seen for _, seen in gone)) / 1e9)

    def body_states(self, now_ns: int) -> tuple[tuple[str, ...], tuple[float, ...], tuple[float, ...]]:
        """Per expected body: state (one of ``BODY_STATES``), rate [Hz] over the last window, age [s] (-1: never)."""
        states, rates, ages = [], [], []
        horizon = now_ns - int(RATE_WINDOW_S * 1e9)
        for name in self.expected:
            recent = self.recent[name]
            while recent and recent[0] < horizon:
                recent.popleft()
            seen = self.last_seen_ns.get(name)
            states.append("unseen" if seen is None else "vanished" if name in self.vanished else "tracked")
            rates.append(round(len(recent) / RATE_WINDOW_S, 1))
            ages.append(-1.0 if seen is None else round(max(now_ns - seen, 0) / 1e9, 3))
        return tuple(states), tuple(rates), tuple(ages)

    def _publish_status(self, now_ns: int) -> None:
        if now_ns < self._next_status_ns:
            return
        self._next_status_ns = now_ns + int(STATUS_PERIOD_S * 1e9)
        states, rates, ages = self.body_states(now_ns)
        self.status_out.publish(m.MocapStatus, now_ns, source=self.source.name, bodies=tuple(self.expected),
                                states=states, rates_hz=rates, ages_s=ages)

    def step(self, now_ns: int) -> None:
        """Feed the source what arrived, publish what is ready at ``now_ns`` [ns, wall clock]."""
        latest, _ = self.ctx.mailbox.take()
        for key, payload in latest.items():
            truth = self.ctx.decode_fresh(m.SimTruth, payload, key, TRUTH_RULE, now_ns)
            if truth is not None:  # captured on this host's clock, as a real system stamps its frames
                capture_ns = truth.stamp_ns + self.ctx.skew_ns(key, truth.stamp_ns, now_ns)
                self.source.capture(capture_ns, truth.ids, truth.positions)
        for frame in self.source.frames(now_ns):
            self._publish(frame)
        self._report_vanished(now_ns)
        self._publish_status(now_ns)

    def run(self) -> None:
        try:
            while not self.ctx.stop.is_set():
                self.ctx.mailbox.arrived.wait(self.source.wait_s(wall_ns()))
                self.step(wall_ns())
        except SourceError as exc:
            self.ctx.log.error("%s; stopping (the radio bridge lands drones without poses)", exc)
            raise SystemExit(1) from None
        finally:
            self.source.close()
