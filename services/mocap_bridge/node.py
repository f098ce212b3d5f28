"""Zenoh wiring of the mocap bridge: ground truth in, ``{ns}/drone/{id}/pose`` out."""

from __future__ import annotations

import time

from services.mocap_bridge.core import IDENTITY_QUATERNION, SimMocap
from shared import messages as m
from shared.freshness import FreshnessRule
from shared.runtime import ServiceContext
from shared.scenario import MocapParams

IDLE_WAIT_S = 0.05
TRUTH_RULE = FreshnessRule(max_age_s=0.1, max_future_s=0.02)
"""The simulator's truth comes from the radio bridge on this host: a stamp 20 ms ahead is already a lie (it
would hold back the capture grid and starve the drones of poses), one 100 ms old is no longer the truth."""


class MocapNode:
    """Captures each new truth sample, publishes frames once their latency has passed; a pose's
    stamp is its capture time."""

    def __init__(self, ctx: ServiceContext, drone_ids: list[str], effects: MocapParams) -> None:
        self.ctx = ctx
        self.source = SimMocap(drone_ids, effects)
        ctx.subscribe_latest(ctx.keys.sim_truth, m.SimTruth)
        self.pose_out = {d: ctx.outlet(ctx.keys.pose(d)) for d in drone_ids}

    def _publish_due(self) -> None:
        for stamp, frame in self.source.due(time.time_ns()):
            for drone_id, position in frame:
                self.pose_out[drone_id].publish(m.Pose, stamp, position=position, orientation=IDENTITY_QUATERNION)

    def run(self) -> None:
        while not self.ctx.stop.is_set():
            release = self.source.next_release_ns()
            wait = IDLE_WAIT_S if release is None else max(0.0, (release - time.time_ns()) / 1e9)
            self.ctx.mailbox.arrived.wait(min(wait, IDLE_WAIT_S))
            latest, _ = self.ctx.mailbox.take()
            now = time.time_ns()
            for key, payload in latest.items():
                truth = self.ctx.decode_fresh(m.SimTruth, payload, key, TRUTH_RULE, now)
                if truth is not None:
                    self.source.capture(truth.stamp_ns, truth.ids, truth.positions)
            self._publish_due()
