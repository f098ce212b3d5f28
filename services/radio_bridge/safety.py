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

Every event carries a reason, which the bridge publishes in the drone's status. Vectorised over drones: the
radio bridge watches its N drones with it, the offline runner its R x N.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from shared.messages import SAFETY_REASON_PREFIX as REASON_PREFIX
from shared.messages import SafetyAction
from shared.numeric import clip, norm_along
from shared.scenario import Arena

ADJUST, HOLD, HOLD_AT, LAND = SafetyAction.ADJUST, SafetyAction.HOLD, SafetyAction.HOLD_AT, SafetyAction.LAND
"""The contract's actions, short (HOLD_AT holds at the event's ``target``, not where the drone is)."""
VELOCITY_CAPPED = f"{REASON_PREFIX}setpoint velocity capped at {{:g}} m/s"
VELOCITY_EDGE = f"{REASON_PREFIX}setpoint velocity toward the arena edge removed"


def _rows(mask: np.ndarray) -> list[int]:
    """Indices where ``mask`` holds (cheap when none does, the usual case)."""
    return np.flatnonzero(mask).tolist() if mask.any() else []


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
    action: SafetyAction
    reason: str
    target: np.ndarray | None = None
    """Where to hold [m, world] for HOLD_AT."""


class SafetyMonitor:
    """Watches every drone's setpoints and poses; says when to hold or land. Times [s] on one clock
    passed in; per-drone state in (N,) and (N, 3) arrays (NaN: never)."""

    def __init__(self, count: int, limits: SafetyLimits, arenas: Sequence[Arena] | None = None) -> None:
        """``arenas``: one per drone where drones fly in different arenas (offline runs), else ``limits.arena``."""
        self.limits = limits
        boxes = arenas if arenas is not None else [limits.arena] * count
        self.lo = np.array([a.min for a in boxes], dtype=float).reshape(count, 3)
        self.hi = np.array([a.max for a in boxes], dtype=float).reshape(count, 3)
        self.count = count
        self.last_setpoint_s = np.full(count, np.nan)
        self.last_pose_s = np.full(count, np.nan)
        self.airborne_since_s = np.full(count, np.nan)
        self.last_accepted = np.full((count, 3), np.nan)
        self.holding = np.zeros(count, bool)
        self.landing = np.zeros(count, bool)
        self.breach_since_s = np.full(count, np.nan)
        self.breach_position = np.full((count, 3), np.nan)

    def _forget(self, which: np.ndarray) -> None:
        for array in (self.last_setpoint_s, self.last_pose_s, self.airborne_since_s, self.breach_since_s):
            array[which] = np.nan
        self.last_accepted[which] = np.nan
        self.breach_position[which] = np.nan
        self.holding[which] = False
        self.landing[which] = False

    def poses_seen(self, idx: np.ndarray, now_s: float, positions: np.ndarray | None = None) -> None:
        """Fresh mocap poses of drones ``idx`` at ``now_s``; ``positions`` (k, 3) [m, world] are checked
        against the arena (the first breach is kept)."""
        idx = np.asarray(idx, dtype=int)
        self.last_pose_s[idx] = now_s
        if positions is None:
            return
        outside = np.maximum(self.lo[idx] - positions, 0.0) + np.maximum(positions - self.hi[idx], 0.0)
        new = (outside.max(axis=1) > self.limits.breach_margin_m) & np.isnan(self.breach_position[idx, 0])
        self.breach_position[idx[new]] = positions[new]

    def set_airborne(self, now_s: float, airborne: np.ndarray) -> None:
        """(N,) bool: which drones are in the air (taking off, flying or landing); a drone on the ground is
        forgotten (its next flight starts afresh)."""
        self.airborne_since_s[airborne & np.isnan(self.airborne_since_s)] = now_s
        if not airborne.all():
            self._forget(~airborne)

    def safe_velocities(self, idx: np.ndarray, positions: np.ndarray,
                        velocities: np.ndarray) -> tuple[np.ndarray, list[SafetyEvent]]:
        """``velocities`` (k, 3) [m/s, world] of drones ``idx`` capped at ``max_speed_mps``, without their
        outward part on any axis where ``positions`` (k, 3) [m, world] are within ``edge_margin_m`` of the
        arena's face; plus why each changed (a fixed text: a stream of varying attacks makes one status
        change and one log line, not one each)."""
        lim = self.limits
        safe = np.array(velocities, dtype=float)
        speed = norm_along(safe, axis=1)
        capped = speed > lim.max_speed_mps
        if capped.any():
            safe[capped] *= (lim.max_speed_mps / speed[capped])[:, None]
        near_hi = positions >= self.hi[idx] - lim.edge_margin_m
        near_lo = positions <= self.lo[idx] + lim.edge_margin_m
        outward = (near_hi & (safe > 0)) | (near_lo & (safe < 0))
        safe[outward] = 0.0
        edge = outward.any(axis=1)
        capped_reason = VELOCITY_CAPPED.format(lim.max_speed_mps)
        events = [SafetyEvent(int(idx[k]), ADJUST, capped_reason) for k in _rows(capped)]
        events += [SafetyEvent(int(idx[k]), ADJUST, VELOCITY_EDGE) for k in _rows(edge & ~capped)]
        return safe, events

    def filter_setpoints(self, idx: np.ndarray, positions: np.ndarray,
                         now_s: float) -> tuple[np.ndarray, np.ndarray, list[SafetyEvent]]:
        """Setpoints ``positions`` (k, 3) [m, world] for drones ``idx`` (distinct): which rows are accepted
        (k,) bool, the positions to track (clamped into the arena) and the events. A landing or breached
        drone takes none; a jump of more than ``max_jump_m`` from the last accepted one is refused."""
        idx = np.asarray(idx, dtype=int)
        blocked = self.landing[idx] | ~np.isnan(self.breach_position[idx, 0])
        clamped = clip(positions, self.lo[idx], self.hi[idx])
        outside = (clamped != positions).any(axis=1)
        jump = norm_along(clamped - self.last_accepted[idx], axis=1)  # NaN: nothing accepted yet
        refused = ~blocked & (jump > self.limits.max_jump_m)
        accepted = ~blocked & ~refused
        taken = idx[accepted]
        self.last_accepted[taken] = clamped[accepted]
        self.last_setpoint_s[taken] = now_s
        resumed = accepted & self.holding[idx]
        self.holding[idx[resumed]] = False
        events = [SafetyEvent(int(idx[k]), ADJUST, f"{REASON_PREFIX}setpoint jump of {jump[k]:.2f} m refused")
                  for k in _rows(refused)]
        events += [SafetyEvent(int(idx[k]), ADJUST, f"{REASON_PREFIX}setpoint outside the arena, clamped")
                   for k in _rows(accepted & outside)]
        events += [SafetyEvent(int(idx[k]), ADJUST, f"{REASON_PREFIX}setpoints back, tracking again")
                   for k in _rows(resumed & ~outside)]
        return accepted, clamped, events

    def check(self, now_s: float) -> list[SafetyEvent]:
        """Hold or land decisions due at ``now_s`` for airborne drones (each decision once), in drone order."""
        lim = self.limits
        watched = ~np.isnan(self.airborne_since_s) & ~self.landing
        if not watched.any():
            return []
        events: list[SafetyEvent] = []
        breached = watched & ~np.isnan(self.breach_position[:, 0])
        new_breach = breached & np.isnan(self.breach_since_s)
        for i in _rows(new_breach):
            self.breach_since_s[i] = now_s
            where = ", ".join(f"{v:.2f}" for v in self.breach_position[i])
            inside = np.clip(self.breach_position[i], self.lo[i], self.hi[i])
            events.append(SafetyEvent(i, HOLD_AT, f"{REASON_PREFIX}measured position ({where}) outside the arena, "
                                      "holding inside", target=inside))
        left = breached & ~new_breach & (now_s - self.breach_since_s >= lim.breach_hold_s)
        events += [SafetyEvent(i, LAND, f"{REASON_PREFIX}left the arena, landing") for i in _rows(left)]
        self.landing |= left
        rest = watched & ~breached
        pose_since = np.where(np.isnan(self.last_pose_s), self.airborne_since_s, self.last_pose_s)
        stale = rest & (now_s - pose_since > lim.pose_stale_s)
        events += [SafetyEvent(i, LAND, f"{REASON_PREFIX}mocap lost for {now_s - pose_since[i]:.2f} s, landing")
                   for i in _rows(stale)]
        self.landing |= stale
        silent = now_s - self.last_setpoint_s  # NaN (no comparison holds) while hovering before any mission
        timed = rest & ~stale
        land = timed & (silent > lim.land_after_s)
        hold = timed & ~land & (silent > lim.hold_after_s) & ~self.holding
        events += [SafetyEvent(i, LAND, f"{REASON_PREFIX}no setpoint for {silent[i]:.1f} s, landing")
                   for i in _rows(land)]
        events += [SafetyEvent(i, HOLD, f"{REASON_PREFIX}no setpoint for {silent[i]:.2f} s, holding position")
                   for i in _rows(hold)]
        self.landing |= land
        self.holding |= hold
        events.sort(key=lambda e: e.drone)
        return events
