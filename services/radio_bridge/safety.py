"""Ground-side flight safety, for every radio backend. Pure: time passed in, deterministic.

A real Crazyflie's streaming-setpoint watchdog levels out after 500 ms and cuts the motors after
2 s; its estimator drifts without mocap. The bridge acts earlier and lands instead of falling:

* setpoints missing for ``hold_after_s`` (300 ms): hold the current position;
* setpoints missing for ``land_after_s`` (2 s): land;
* mocap pose older than ``pose_stale_s`` (250 ms) while airborne: land;
* a setpoint outside the arena is clamped into it; one that jumps more than ``max_jump_m`` from the
  last accepted setpoint is refused (non-finite ones never get past the decoder);
* a setpoint's velocity is capped at ``max_speed_mps``, and within ``edge_margin_m`` of a face of the
  arena its part pointing out through that face is removed (a velocity feed-forward cannot fly a drone
  through the geofence while its position setpoint sits inside);
* the *measured* pose outside the arena by more than ``breach_margin_m``: hold at the nearest point
  inside, ignore every later setpoint, and land after ``breach_hold_s``.

Every event carries a reason, which the bridge publishes in the drone's status.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shared.messages import SAFETY_REASON_PREFIX as REASON_PREFIX
from shared.scenario import Arena

HOLD, LAND = "hold", "land"
HOLD_AT = "hold_at"
"""Hold at the event's ``target`` (a point inside the arena), not where the drone is."""


@dataclass(frozen=True)
class SafetyLimits:
    """Watchdog times [s], jump limit [m] and the arena [m, world]."""

    arena: Arena
    hold_after_s: float = 0.3
    land_after_s: float = 2.0
    pose_stale_s: float = 0.25
    max_jump_m: float = 0.5
    max_speed_mps: float = 1.5
    edge_margin_m: float = 0.3
    breach_margin_m: float = 0.1
    breach_hold_s: float = 1.0


@dataclass
class SafetyEvent:
    """What the monitor decided for one drone, and why."""

    drone: int
    action: str  # HOLD, HOLD_AT, LAND, or "" for a setpoint event (clamped or refused)
    reason: str
    target: np.ndarray | None = None
    """Where to hold [m, world] for HOLD_AT."""


@dataclass
class _DroneWatch:
    last_setpoint_s: float | None = None
    last_pose_s: float | None = None
    airborne_since_s: float | None = None
    last_accepted: np.ndarray | None = None
    holding: bool = False
    landing: bool = False
    breach_since_s: float | None = None
    breach_position: np.ndarray | None = None
    events: list[str] = field(default_factory=list)


class SafetyMonitor:
    """Watches each drone's setpoints and poses; says when to hold or land."""

    def __init__(self, count: int, limits: SafetyLimits) -> None:
        self.limits = limits
        self.lo = np.array(limits.arena.min, dtype=float)
        self.hi = np.array(limits.arena.max, dtype=float)
        self.drones = [_DroneWatch() for _ in range(count)]

    def pose_seen(self, i: int, now_s: float, position: np.ndarray | None = None) -> None:
        """A fresh mocap pose of drone ``i`` at ``now_s``; ``position`` [m, world] is checked against the arena."""
        watch = self.drones[i]
        watch.last_pose_s = now_s
        if position is None or watch.breach_position is not None:
            return
        outside = np.maximum(self.lo - position, 0.0) + np.maximum(position - self.hi, 0.0)
        if float(np.max(outside)) > self.limits.breach_margin_m:
            watch.breach_position = np.asarray(position, dtype=float).copy()

    def safe_velocity(self, position: np.ndarray, velocity: np.ndarray) -> tuple[np.ndarray, str | None]:
        """``velocity`` [m/s, world] capped at ``max_speed_mps``, without its outward part on any axis
        where ``position`` [m, world] is within ``edge_margin_m`` of the arena's face; and why it changed
        (a fixed text: a stream of varying attacks makes one status change and one log line, not one each)."""
        safe = np.asarray(velocity, dtype=float).copy()
        reason = None
        speed = float(np.linalg.norm(safe))
        if speed > self.limits.max_speed_mps:
            safe *= self.limits.max_speed_mps / speed
            reason = f"{REASON_PREFIX}setpoint velocity capped at {self.limits.max_speed_mps:g} m/s"
        margin = self.limits.edge_margin_m
        outward = ((position >= self.hi - margin) & (safe > 0)) | ((position <= self.lo + margin) & (safe < 0))
        if outward.any():
            safe[outward] = 0.0
            reason = reason or f"{REASON_PREFIX}setpoint velocity toward the arena edge removed"
        return safe, reason

    def airborne(self, i: int, now_s: float, airborne: bool) -> None:
        """Tell the monitor whether drone ``i`` is in the air (taking off, flying or landing)."""
        watch = self.drones[i]
        if airborne and watch.airborne_since_s is None:
            watch.airborne_since_s = now_s
        elif not airborne:
            self.drones[i] = _DroneWatch()

    def filter_setpoint(self, i: int, position: np.ndarray,
                        now_s: float) -> tuple[np.ndarray | None, SafetyEvent | None]:
        """The position to track (clamped into the arena), or None if refused; plus any event."""
        watch = self.drones[i]
        event = None
        if watch.landing or watch.breach_position is not None:
            return None, None
        clamped = np.clip(position, self.lo, self.hi)
        if not np.array_equal(clamped, position):
            event = SafetyEvent(i, "", f"{REASON_PREFIX}setpoint outside the arena, clamped")
        if watch.last_accepted is not None:
            jump = float(np.linalg.norm(clamped - watch.last_accepted))
            if jump > self.limits.max_jump_m:
                return None, SafetyEvent(i, "", f"{REASON_PREFIX}setpoint jump of {jump:.2f} m refused")
        watch.last_accepted = clamped
        watch.last_setpoint_s = now_s
        if watch.holding:
            watch.holding = False
            event = event or SafetyEvent(i, "", f"{REASON_PREFIX}setpoints back, tracking again")
        return clamped, event

    def check(self, now_s: float) -> list[SafetyEvent]:
        """Hold or land decisions due at ``now_s`` for airborne drones (each decision once)."""
        events = []
        lim = self.limits
        for i, watch in enumerate(self.drones):
            if watch.airborne_since_s is None or watch.landing:
                continue
            if watch.breach_position is not None:
                if watch.breach_since_s is None:
                    watch.breach_since_s = now_s
                    inside = np.clip(watch.breach_position, self.lo, self.hi)
                    where = ", ".join(f"{v:.2f}" for v in watch.breach_position)
                    events.append(SafetyEvent(i, HOLD_AT, f"{REASON_PREFIX}measured position ({where}) outside "
                                              "the arena, holding inside", target=inside))
                elif now_s - watch.breach_since_s >= lim.breach_hold_s:
                    watch.landing = True
                    events.append(SafetyEvent(i, LAND, f"{REASON_PREFIX}left the arena, landing"))
                continue
            pose_since = watch.last_pose_s if watch.last_pose_s is not None else watch.airborne_since_s
            if now_s - pose_since > lim.pose_stale_s:
                watch.landing = True
                lost = now_s - pose_since
                events.append(SafetyEvent(i, LAND, f"{REASON_PREFIX}mocap lost for {lost:.2f} s, landing"))
                continue
            if watch.last_setpoint_s is None:
                continue  # hovering after take-off, no mission yet: nothing to time out
            silent = now_s - watch.last_setpoint_s
            if silent > lim.land_after_s:
                watch.landing = True
                events.append(SafetyEvent(i, LAND, f"{REASON_PREFIX}no setpoint for {silent:.1f} s, landing"))
            elif silent > lim.hold_after_s and not watch.holding:
                watch.holding = True
                events.append(SafetyEvent(i, HOLD, f"{REASON_PREFIX}no setpoint for {silent:.2f} s, holding position"))
        return events
