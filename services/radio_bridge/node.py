"""Zenoh wiring of the radio bridge: setpoints, poses and commands in; status and (sim) ground truth out.

The bridge is the last line before the drones and trusts nothing it receives: every input is size-
checked before it is read, decoded, checked for freshness (a pose, a command), and passed through the
safety rules. Told to stop (SIGTERM, SIGINT) with drones in the air, it lands them first and exits once
they are down; a second signal, or ``STOP_LANDING_TIMEOUT_S``, makes it exit at once.
"""

from __future__ import annotations

import time

import numpy as np

from services.radio_bridge.backend import DroneBackend, HasEstimates, HasReadiness, HasTruth
from services.radio_bridge.core import RadioCore
from services.radio_bridge.safety import SafetyLimits
from shared import keys as topics
from shared import messages as m
from shared.clock import wall_ns
from shared.freshness import COMMAND_MAX_AGE_S, FreshnessRule
from shared.runtime import RateLoop, ServiceContext
from shared.turns import Turns

STATUS_PERIOD_S = 1.0
"""A drone's status goes out when its state or reason changes, else at least this often [s] (its battery and
link readings); the drones' turns are spread over the period, not sent in one burst."""


NOT_READY_LOG_PERIOD_S = 5.0
REASON_IDS_SHOWN = 8
"""A reason shared by more drones names this many and counts the rest (a status string is short)."""


def group_reasons(waiting: list[str]) -> str:
    """``["cf1: no pose", "cf2: no pose"]`` as ``cf1, cf2: no pose``: one clause per reason, in order."""
    by_reason: dict[str, list[str]] = {}
    for item in waiting:
        drone_id, sep, reason = item.partition(": ")
        by_reason.setdefault(reason if sep else item, []).append(drone_id if sep else "")
    clauses = []
    for reason, ids in by_reason.items():
        named = [i for i in ids if i]
        shown = ", ".join(named[:REASON_IDS_SHOWN]) + (f" and {len(named) - REASON_IDS_SHOWN} more"
                                                     if len(named) > REASON_IDS_SHOWN else "")
        clauses.append(f"{shown}: {reason}" if named else reason)
    return "; ".join(clauses)


class _Rows:
    """Per-drone rows gathered from this tick's messages: drone index and two rows (N, 3) or (N, 4) each."""

    def __init__(self) -> None:
        self.idx: list[np.ndarray] = []
        self.first: list[np.ndarray] = []
        self.second: list[np.ndarray] = []

    def add(self, where: np.ndarray, first: np.ndarray, second: np.ndarray) -> None:
        """Rows whose drone index ``where`` gives (-1: a drone this bridge does not fly, ignored)."""
        ours = where >= 0
        if ours.all():
            self.idx.append(where)
            self.first.append(first)
            self.second.append(second)
        elif ours.any():
            self.idx.append(where[ours])
            self.first.append(first[ours])
            self.second.append(second[ours])

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if len(self.idx) == 1:
            return self.idx[0], self.first[0], self.second[0]
        return np.concatenate(self.idx), np.concatenate(self.first), np.concatenate(self.second)


ROWS_CACHE_KEYS = 64
"""Keys whose last list of drone ids the bridge keeps mapped to drone indices (more are forged: it starts over)."""


class RadioNode:
    """Runs the radio core over the backend at ``rate_hz``; its dt is the loop's measured period. Publishes
    ground truth only if the backend has one (a simulator). Ready (its liveliness token declared) once the
    backend says nothing keeps its drones from flying (real drones: connected and with live mocap)."""

    defers_ready = True

    def __init__(self, ctx: ServiceContext, backend: DroneBackend, rate_hz: float = 100.0) -> None:
        assert ctx.scenario is not None
        self.ctx, self.rate_hz = ctx, rate_hz
        sc = ctx.scenario
        self.drones = backend
        self.core = RadioCore(backend, SafetyLimits(arena=sc.arena), on_event=self._log_event)
        self.safety = self.core.safety
        self.pose_rule = FreshnessRule(max_age_s=self.safety.limits.pose_stale_s)
        self.command_rule = FreshnessRule(max_age_s=COMMAND_MAX_AGE_S)
        self.setpoint_rule = FreshnessRule()
        ctx.subscribe(topics.DRONE_SETPOINT)
        ctx.subscribe(topics.SETPOINT_BATCH)
        ctx.subscribe(topics.MOCAP_FRAME)
        ctx.subscribe(topics.COMMAND)
        ctx.measure("setpoint", "pose")
        self.simulated = backend if isinstance(backend, HasTruth) else None
        self.truth_out = ctx.outlet(ctx.keys.sim_truth) if self.simulated is not None else None
        self.status_out = {d: ctx.outlet(ctx.keys.status(d)) for d in sc.drone_ids}
        self.estimating = backend if isinstance(backend, HasEstimates) else None
        self.estimate_out = {d: ctx.outlet(ctx.keys.estimate(d)) for d in sc.drone_ids} if self.estimating else {}
        self._not_ready_logged_s = -1e9
        self._status_turns = Turns(len(backend.ids), STATUS_PERIOD_S)
        self._previous: list[tuple[str, str] | None] = [None] * len(backend.ids)  # the first tick tells all
        self._rows_for: dict[str, tuple[tuple[str, ...], np.ndarray]] = {}

    def _drone_rows(self, key: str, ids: tuple[str, ...]) -> np.ndarray:
        """Each of ``ids``' drone index (-1: not flown here), worked out once per key while its ids stay the same
        (a follower process or a mocap system sends the same list tick after tick)."""
        kept = self._rows_for.get(key)
        if kept is not None and kept[0] == ids:
            return kept[1]
        if len(self._rows_for) >= ROWS_CACHE_KEYS:
            self._rows_for.clear()
        where = np.fromiter((self.drones.index.get(drone_id, -1) for drone_id in ids), dtype=int, count=len(ids))
        where.flags.writeable = False  # handed on tick after tick: nothing downstream may change it
        self._rows_for[key] = (ids, where)
        return where

    def _log_event(self, drone_id: str, reason: str, _now_s: float) -> None:
        self.ctx.log.warning("%s: %s", drone_id, reason)

    def _apply_inputs(self, now_s: float, now_ns: int) -> None:
        latest, queued, arrived, _ = self.ctx.mailbox.take_timed()
        for key, payload in queued:
            cmd = self.ctx.decode_fresh(m.Command, payload, key, self.command_rule, now_ns)
            if cmd is None:
                continue
            if not self.core.accepts(cmd.command):
                continue  # landing before exit: only an emergency stop may still change that
            self.ctx.log.info("command %s %s", cmd.command, ",".join(cmd.drones)[:200] or "all")
            self.core.command(cmd.command, cmd.drones)
        poses = _Rows()
        setpoints = _Rows()
        for key, payload in latest.items():
            cls = self.ctx.keys.message_type(key)
            if cls is m.MocapFrame:  # a stale frame is not seen: the mocap watchdog keeps counting
                frame = self.ctx.decode_fresh(m.MocapFrame, payload, key, self.pose_rule, now_ns)
                if frame is not None:
                    self.ctx.observe("pose", key, frame, arrived[key])
                    poses.add(self._drone_rows(key, frame.ids), frame.positions, frame.orientations)
                continue
            # a stale setpoint is no setpoint: the hold and land watchdogs keep counting
            if cls is m.SetpointBatch:  # a follower process's drones
                batch = self.ctx.decode_fresh(m.SetpointBatch, payload, key, self.setpoint_rule, now_ns)
                if batch is not None:
                    self.ctx.observe("setpoint", key, batch, arrived[key])
                    setpoints.add(self._drone_rows(key, batch.ids), batch.positions, batch.velocities)
            elif cls is m.Setpoint:  # one drone (tools, tests)
                drone_id = self.ctx.keys.name_in(key)
                sp = self.ctx.decode_fresh(m.Setpoint, payload, key, self.setpoint_rule, now_ns)
                if sp is not None:
                    self.ctx.observe("setpoint", key, sp, arrived[key])
                    setpoints.add(np.array([self.drones.index.get(drone_id, -1)]), np.array([sp.position]),
                                  np.array([sp.velocity]))
        if poses.idx:
            self.core.poses(*poses.arrays(), now_s)
        if setpoints.idx:
            self.core.setpoints(*setpoints.arrays(), now_s)

    def _publish_status(self, now_s: float, stamp: int) -> None:
        """Each drone whose state or reason changed, or whose turn it is (``STATUS_PERIOD_S``)."""
        due = self._status_turns.due(now_s)  # a change does not move a drone's turn: the turns stay spread
        states = self.drones.states()
        changed = [] if states == self._previous else \
            [i for i, (now, before) in enumerate(zip(states, self._previous, strict=True)) if now != before]
        for i in sorted({*changed, *np.flatnonzero(due).tolist()}):
            snap = self.drones.snapshot(i)
            self.status_out[self.drones.ids[i]].publish(m.DroneStatus, stamp, state=snap.state,
                                                        battery_v=snap.battery_v, link_quality=snap.link_quality,
                                                        link_latency_s=snap.link_latency_s, reason=snap.reason)
        self._previous = states

    def _declare_ready_when_backend_is(self, now_s: float) -> None:
        waiting = self.drones.not_ready() if isinstance(self.drones, HasReadiness) else []
        if not waiting:
            self.ctx.declare_ready()
            return
        self.ctx.waiting_for = group_reasons(waiting)
        if now_s - self._not_ready_logged_s >= NOT_READY_LOG_PERIOD_S:
            self._not_ready_logged_s = now_s
            self.ctx.log.info("not ready yet: %s", self.ctx.waiting_for)

    def _land_all_before_stopping(self) -> bool:
        """Called once stopping: land every drone still up; True if any is in the air."""
        up = self.core.begin_stop(time.monotonic())
        if up:
            self.ctx.log.warning("stopping with %d drone(s) in the air: landing them first "
                                 "(signal again to stop at once)", len(up))
        return bool(self.drones.airborne().any())

    def tick(self, now_s: float, now_ns: int, dt: float) -> None:
        """One loop iteration at ``now_s`` [s, monotonic] / ``now_ns`` [ns, wall clock]: read inputs, apply
        the safety rules, advance the backend by ``dt`` [s], publish truth and the statuses due."""
        self._apply_inputs(now_s, now_ns)
        self.core.step(now_s, dt)
        if not self.ctx.ready:
            self._declare_ready_when_backend_is(now_s)
        if self.simulated is not None and self.truth_out is not None:
            truth = self.simulated.truth()
            self.truth_out.publish(m.SimTruth, now_ns, ids=truth.ids, positions=truth.positions,
                                   velocities=truth.velocities)
        self._publish_status(now_s, now_ns)
        if self.estimating is not None:
            for i, position in self.estimating.estimates():
                self.estimate_out[self.drones.ids[i]].publish(m.Estimate, now_ns, position=tuple(position.tolist()))

    def run(self) -> None:
        loop = RateLoop(self.rate_hz, self.ctx)
        last = time.monotonic()
        while True:
            if not self.core.stopping:
                if not loop.sleep() and not self._land_all_before_stopping():
                    break
            elif self.core.stop_over(time.monotonic()) or not loop.sleep(self.ctx.stop.forced):
                if self.drones.airborne().any():
                    self.ctx.log.error("exiting with drones still in the air")
                else:
                    self.ctx.log.info("every drone is down")
                break
            now = time.monotonic()
            self.tick(now, wall_ns(), now - last)
            last = now
        self.drones.close()
