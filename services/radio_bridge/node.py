"""Zenoh wiring of the radio bridge: setpoints and commands in; status and (sim) ground truth out."""

from __future__ import annotations

import time

import numpy as np

from services.radio_bridge.safety import HOLD, LAND, SafetyEvent, SafetyLimits, SafetyMonitor
from services.radio_bridge.sim_backend import SimDrones
from shared import messages as m
from shared.runtime import RateLoop, ServiceContext

STATUS_PERIOD_S = 0.1
FULL_BATTERY_V = 4.15
BATTERY_DRAIN_V_PER_S = 0.0015


class RadioNode:
    """Runs the backend at ``rate_hz``; the simulator's dt is the loop's measured period."""

    def __init__(self, ctx: ServiceContext, rate_hz: float = 100.0, model: str = "point") -> None:
        assert ctx.scenario is not None
        self.ctx, self.rate_hz = ctx, rate_hz
        sc = ctx.scenario
        self.drones = SimDrones(list(sc.drone_ids), sc.start_slots(), sc.altitude, model=model)
        self.safety = SafetyMonitor(len(sc.drone_ids), SafetyLimits(arena=sc.arena))
        ctx.subscribe_latest(f"{ctx.keys.ns}/drone/*/setpoint")
        ctx.subscribe_latest(f"{ctx.keys.ns}/drone/*/pose")
        ctx.subscribe_queued(ctx.keys.cmd)
        self.truth_out = ctx.outlet(ctx.keys.sim_truth)
        self.status_out = {d: ctx.outlet(ctx.keys.status(d)) for d in sc.drone_ids}

    def _apply_inputs(self, now_s: float) -> None:
        latest, queued = self.ctx.mailbox.take()
        for key, payload in queued:
            cmd = self.ctx.decode(m.Command, payload, key)
            if cmd is not None:
                self.ctx.log.info("command %s %s", cmd.command, ",".join(cmd.drones) or "all")
                self.drones.command(cmd.command, cmd.drones)
        for key, payload in latest.items():
            parsed = self.ctx.keys.drone_topic(key)
            if parsed is None or parsed[0] not in self.drones.index:
                continue
            drone_id, topic = parsed
            i = self.drones.index[drone_id]
            if topic == "pose":
                if self.ctx.decode(m.Pose, payload, key) is not None:
                    self.safety.pose_seen(i, now_s)
            elif topic == "setpoint":
                sp = self.ctx.decode(m.Setpoint, payload, key)
                if sp is None:
                    continue
                position, event = self.safety.filter_setpoint(i, np.array(sp.position), now_s)
                if event is not None:
                    self._report(event)
                if position is not None:
                    self.drones.set_setpoint(drone_id, position, np.array(sp.velocity))

    def _report(self, event: SafetyEvent) -> None:
        drone_id = self.drones.ids[event.drone]
        if self.drones.reason[event.drone] != event.reason:
            self.ctx.log.warning("%s: %s", drone_id, event.reason)
        if event.action == HOLD:
            self.drones.hold(drone_id, event.reason)
        elif event.action == LAND:
            self.drones.command("land", [drone_id], event.reason)
        else:
            self.drones.reason[event.drone] = event.reason

    def _watch(self, now_s: float) -> None:
        for i, up in enumerate(self.drones.airborne()):
            self.safety.airborne(i, now_s, bool(up))
        for event in self.safety.check(now_s):
            self._report(event)

    def _publish_status(self, stamp: int, elapsed_s: float) -> None:
        battery = FULL_BATTERY_V - BATTERY_DRAIN_V_PER_S * elapsed_s
        for i, drone_id in enumerate(self.drones.ids):
            self.status_out[drone_id].publish(m.DroneStatus, stamp, state=self.drones.state(i), battery_v=battery,
                                              link_quality=1.0, reason=self.drones.reason[i])

    def run(self) -> None:
        loop = RateLoop(self.rate_hz, self.ctx)
        started = last = time.monotonic()
        last_status = -1.0
        previous = (self.drones.mode.copy(), list(self.drones.reason))
        while loop.sleep():
            now = time.monotonic()
            self._apply_inputs(now)
            self._watch(now)
            self.drones.step(now - last)
            last = now
            stamp = time.time_ns()
            self.truth_out.publish(
                m.SimTruth, stamp, ids=tuple(self.drones.ids),
                positions=tuple(map(tuple, self.drones.position.tolist())),
                velocities=tuple(map(tuple, self.drones.velocity.tolist())),
            )
            changed = not np.array_equal(previous[0], self.drones.mode) or previous[1] != self.drones.reason
            if changed or now - last_status >= STATUS_PERIOD_S:
                self._publish_status(stamp, now - started)
                last_status = now
                previous = (self.drones.mode.copy(), list(self.drones.reason))
