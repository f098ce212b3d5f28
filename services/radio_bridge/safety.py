"""Ground-side flight safety, for every radio backend. Pure: time passed in, deterministic.

A real Crazyflie's streaming-setpoint watchdog levels out after 500 ms and cuts the motors after
2 s; its estimator drifts without mocap. The bridge acts earlier and lands instead of falling:

* setpoints missing for ``hold_after_s`` (300 ms): hold the current position;
* setpoints missing for ``land_after_s`` (2 s): land;
* mocap pose older than ``pose_stale_s`` (250 ms) while airborne: land;
* a setpoint outside the arena is clamped into it; one that jumps more than ``max_jump_m`` from the
  last accepted setpoint is refused (non-finite ones never get past the decoder).

Every event carries a reason, which the bridge publishes in the drone's status.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shared.messages import SAFETY_REASON_PREFIX as REASON_PREFIX
from shared.scenario import Arena

HOLD, LAND = "hold", "land"


@dataclass(frozen=True)
class SafetyLimits:
    """Watchdog times [s], jump limit [m] and the arena [m, world]."""

    arena: Arena
    hold_after_s: float = 0.3
    land_after_s: float = 2.0
    pose_stale_s: float = 0.25
    max_jump_m: float = 0.5


@dataclass
class SafetyEvent:
    """What the monitor decided for one drone, and why."""

    drone: int
    action: str  # HOLD, LAND, or "" for a setpoint event (clamped or refused)
    reason: str


@dataclass
class _DroneWatch:
    last_setpoint_s: float | None = None
    last_pose_s: float | None = None
    airborne_since_s: float | None = None
    last_accepted: np.ndarray | None = None
    holding: bool = False
    landing: bool = False
    events: list[str] = field(default_factory=list)


class SafetyMonitor:
    """Watches each drone's setpoints and poses; says when to hold or land."""

    def __init__(self, count: int, limits: SafetyLimits) -> None:
        self.limits = limits
        self.lo = np.array(limits.arena.min, dtype=float)
        self.hi = np.array(limits.arena.max, dtype=float)
        self.drones = [_DroneWatch() for _ in range(count)]

    def pose_seen(self, i: int, now_s: float) -> None:
        self.drones[i].last_pose_s = now_s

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
        if watch.landing:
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
