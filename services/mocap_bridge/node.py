"""Zenoh wiring of the mocap bridge: frames from a pose source out as one ``{ns}/mocap/{instance}/frame``
(every drone in the frame: what every service reads), ``{ns}/drone/{id}/pose`` (the same per drone, only
with ``--per-drone-poses``, for tools that want one key per drone) and ``{ns}/obstacle/{name}/pose``. A pose's
stamp is its frame's (capture time, or arrival for real systems).

Bodies are matched by name (:class:`~services.mocap_bridge.core.Tracker`): a tracked drone's id, or a
scenario pole's name (published with the pole's radius); any other body is ignored. A body not seen for
``VANISHED_AFTER_S`` is reported (logged once, and in the bridge's ``{ns}/mocap/{instance}/status``) and
nothing is published for it: its drone's watchdog on the radio bridge lands it, never a silently held pose.
That status, twice a second, gives every expected body's state (tracked, vanished, never seen), its frame
rate over the last second and its age. A body whose position or orientation no message may carry (not
finite, or beyond the contract's bounds: a system's glitch) is dropped from its frame and counted as a bad
input; the frame's other bodies still go out.
"""

from __future__ import annotations

from services.mocap_bridge.core import POSITION_LIMIT_M, Tracker
from services.mocap_bridge.source import Frame, PoseSource, SourceError
from shared import keys as topics
from shared import messages as m
from shared.clock import wall_ns
from shared.freshness import FreshnessRule
from shared.runtime import ServiceContext
from shared.units import NS_PER_S

TRUTH_RULE = FreshnessRule(max_age_s=0.1, max_future_s=0.02)
"""The simulator's truth comes from the radio bridge on this host: a stamp 20 ms ahead is already a lie (it
would hold back the capture grid and starve the drones of poses), one 100 ms old is no longer the truth."""
STATUS_PERIOD_S = 0.5
VANISHED_LISTED = 10
"""Most names one "vanished" line lists (a whole swarm's vanish at once when the source stops)."""
REFUSED_LISTED = 5


class MocapNode:
    """Publishes each frame's bodies as they become ready; reports bodies that vanish."""

    def __init__(self, ctx: ServiceContext, drone_ids: list[str], source: PoseSource,
                 per_drone_poses: bool = False) -> None:
        assert ctx.scenario is not None
        self.ctx, self.source = ctx, source
        if source.needs_truth:
            ctx.subscribe(topics.SIM_TRUTH)
        self.poles = {o.name: o for o in ctx.scenario.obstacles}
        self.tracker = Tracker(drone_ids, list(self.poles), drones_only=source.needs_truth)  # sim: no poles
        self.pose_out = {d: ctx.outlet(ctx.keys.pose(d)) for d in drone_ids} if per_drone_poses else {}
        self.frame_out = ctx.outlet(ctx.keys.mocap_frame(ctx.instance))
        self.pole_out = {name: ctx.outlet(ctx.keys.obstacle_pose(name)) for name in self.poles}
        self.status_out = ctx.outlet(ctx.keys.mocap_status(ctx.instance))
        self._next_status_ns = 0

    def _publish(self, frame: Frame) -> None:
        bodies = self.tracker.sort(frame)
        if bodies.refused:
            self.ctx.drop_bad("bodies", f"the {self.source.name} source",
                              f"{', '.join(bodies.refused[:REFUSED_LISTED])}: position not finite or beyond "
                              f"{POSITION_LIMIT_M:g} m, or orientation not a unit quaternion",
                              count=len(bodies.refused))
        if bodies.drone_ids:  # the one message every service reads
            self.frame_out.publish(m.MocapFrame, frame.stamp_ns, ids=bodies.drone_ids, positions=bodies.positions,
                                   orientations=bodies.orientations)
            if self.pose_out:
                for drone_id, position, orientation in zip(bodies.drone_ids, bodies.positions.tolist(),
                                                           bodies.orientations.tolist(), strict=True):
                    self.pose_out[drone_id].publish(m.Pose, frame.stamp_ns, position=tuple(position),
                                                    orientation=tuple(orientation))
        for name, position in bodies.poles:
            self.pole_out[name].publish(m.ObstaclePose, frame.stamp_ns, position=tuple(position.tolist()),
                                        radius=self.poles[name].radius)
        for name in bodies.back:
            self.ctx.log.info("body %s is back", name)

    def _report_vanished(self, now_ns: int) -> None:
        """Log, in one line per step, the bodies that just vanished (a whole swarm's, when the source stops)."""
        gone = self.tracker.newly_vanished(now_ns)
        if gone is None:
            return
        names = gone.names
        listed = ", ".join(names[:VANISHED_LISTED]) + (
            f" and {len(names) - VANISHED_LISTED} more" if len(names) > VANISHED_LISTED else "")
        self.ctx.log.warning("%s %s vanished: not seen for %.2f s", "body" if len(names) == 1 else "bodies", listed,
                             gone.unseen_for_s)

    def _publish_status(self, now_ns: int) -> None:
        if now_ns < self._next_status_ns:
            return
        self._next_status_ns = now_ns + int(STATUS_PERIOD_S * NS_PER_S)
        states, rates, ages = self.tracker.body_states(now_ns)
        self.status_out.publish(m.MocapStatus, now_ns, source=self.source.name, bodies=tuple(self.tracker.expected),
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
        self.tracker.forget_before(now_ns)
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
