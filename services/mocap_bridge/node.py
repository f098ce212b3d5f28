"""Zenoh wiring of the mocap bridge: ground truth in, ``{ns}/drone/{id}/pose`` out."""

from __future__ import annotations

from services.mocap_bridge.core import IDENTITY_QUATERNION, SimMocap
from shared import messages as m
from shared.runtime import ServiceContext

WAIT_S = 0.05


class MocapNode:
    """Publishes each new frame; a pose's stamp is the capture time (the truth's stamp)."""

    def __init__(self, ctx: ServiceContext, rate_hz: float = 100.0) -> None:
        assert ctx.scenario is not None
        self.ctx = ctx
        self.source = SimMocap(rate_hz)
        self.known = set(ctx.scenario.drone_ids)
        ctx.subscribe_latest(ctx.keys.sim_truth)
        self.pose_out = {d: ctx.outlet(ctx.keys.pose(d)) for d in ctx.scenario.drone_ids}

    def run(self) -> None:
        while not self.ctx.stop.is_set():
            if not self.ctx.mailbox.arrived.wait(WAIT_S):
                continue
            latest, _ = self.ctx.mailbox.take()
            for key, payload in latest.items():
                truth = self.ctx.decode(m.SimTruth, payload, key)
                frame = self.source.frame(truth) if truth is not None else None
                for drone_id, position in frame or ():
                    if drone_id in self.known:
                        self.pose_out[drone_id].publish(m.Pose, truth.stamp_ns, position=position,
                                                        orientation=IDENTITY_QUATERNION)
