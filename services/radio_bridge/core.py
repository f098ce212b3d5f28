"""The radio bridge's decisions over any backend, on a clock passed in. Pure: no Zenoh, deterministic.

Commands, fresh mocap poses and setpoints go through the safety rules (``safety.py``) into the backend;
what the rules decide is put in the drones' status reasons and reported to ``on_event``. Before take-off,
a drone whose last mocap pose does not look like a drone on the floor of a Z-up world (more than
``GROUND_Z_TOLERANCE_M`` from z = 0, or tilted more than ``MAX_GROUND_TILT_DEG``) stays down: a Y-up
system puts the height in y, a body defined upside down flips z, and either would fly the drone wrong. The radio node
drives it from the bus on the wall clock; the offline runner drives the same core, with the ``sim``
backend, on its virtual clock.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from services.radio_bridge.backend import DroneBackend
from services.radio_bridge.safety import ADJUST, HOLD, HOLD_AT, LAND, SafetyEvent, SafetyLimits, SafetyMonitor
from shared.messages import IDENTITY_QUATERNION, DroneState, MissionCommand
from shared.messages import SAFETY_REASON_PREFIX as REASON_PREFIX
from shared.scenario import Arena

GROUND_Z_TOLERANCE_M = 0.15
MAX_GROUND_TILT_DEG = 30.0
STOP_LANDING_TIMEOUT_S = 20.0
"""Longest the bridge keeps landing its drones after it is told to stop [s] (docs/safety.md: a landing from
2 m takes about 8 s)."""
STOP_REASON = f"{REASON_PREFIX}radio bridge stopping, landing"
EventSink = Callable[[str, str, float], None]
"""Called with (drone id, reason, time [s]) when a safety rule changes what a drone does or why."""


class RadioCore:
    """``backend``'s drones behind one :class:`SafetyMonitor`; every method takes drone indices (the
    backend's order) and arrays, so a batch of many runs costs a few NumPy calls per tick."""

    def __init__(self, backend: DroneBackend, limits: SafetyLimits, arenas: Sequence[Arena] | None = None,
                 on_event: EventSink | None = None) -> None:
        self.drones = backend
        self.safety = SafetyMonitor(len(backend.ids), limits, arenas)
        self.on_event = on_event
        self.now_s = 0.0
        count = len(backend.ids)
        self.last_position = np.full((count, 3), np.nan)
        """Each drone's last fresh mocap position [m, world] (NaN: none yet)."""
        self.last_orientation = np.tile(np.array(IDENTITY_QUATERNION), (count, 1))
        self.stop_deadline_s: float | None = None
        """Set once the bridge is told to stop: it lands what is up and exits once all are down, or then [s]."""

    @property
    def stopping(self) -> bool:
        return self.stop_deadline_s is not None

    def accepts(self, name: str) -> bool:
        """Whether command ``name`` is carried out: while stopping (landing before exit) only an emergency stop."""
        return not self.stopping or name == MissionCommand.ESTOP

    def begin_stop(self, now_s: float) -> list[str]:
        """Told to stop at ``now_s`` [s]: land every drone in the air and not landing yet; those drones' ids."""
        self.stop_deadline_s = now_s + STOP_LANDING_TIMEOUT_S
        airborne = self.drones.airborne()
        up = [i for i in range(len(self.drones.ids)) if airborne[i]
              and self.drones.snapshot(i).state != DroneState.LANDING]
        if up:
            self.command_rows(MissionCommand.LAND, np.array(up, dtype=int), STOP_REASON)
        return [self.drones.ids[i] for i in up]

    def stop_over(self, now_s: float) -> bool:
        """Once stopping: True when every drone is down or the landing time is up."""
        return not self.drones.airborne().any() or (self.stop_deadline_s is not None
                                                    and now_s > self.stop_deadline_s)

    def command(self, name: str, drones: Sequence[str] = (), reason: str = "") -> None:
        """``takeoff``, ``land`` or ``estop`` for the listed drones (all if empty; ids not flown here are
        ignored); see :meth:`command_rows`."""
        index = self.drones.index
        self.command_rows(name, np.array([index[d] for d in drones if d in index], dtype=int) if drones
                          else np.arange(len(self.drones.ids)), reason)

    def command_rows(self, name: str, idx: np.ndarray, reason: str = "") -> None:
        """``takeoff``, ``land`` or ``estop`` for drones ``idx``; a take-off only for drones whose mocap pose
        passes :meth:`ground_problem`."""
        if name == MissionCommand.TAKEOFF:
            refused = {int(i): why for i in idx if (why := self.ground_problem(int(i))) is not None}
            for i, why in refused.items():
                self.report(SafetyEvent(i, ADJUST, why), self.now_s)
            if refused:
                idx = np.array([i for i in idx if int(i) not in refused], dtype=int)
                if not len(idx):
                    return
        self.drones.command(name, idx, reason)

    def ground_problem(self, i: int) -> str | None:
        """Why drone ``i``'s last mocap pose is not that of a drone standing on a Z-up floor, or None (also
        when there is no pose yet: the backend decides whether it can take off without one)."""
        position = self.last_position[i]
        if np.isnan(position[0]):
            return None
        if abs(position[2]) > GROUND_Z_TOLERANCE_M:
            return (f"{REASON_PREFIX}mocap says z = {position[2]:.2f} m before take-off: is the system Z-up? "
                    "take-off refused")
        qx, qy = self.last_orientation[i, 0], self.last_orientation[i, 1]
        up = 1.0 - 2.0 * (qx * qx + qy * qy)  # the body's z axis, seen along the world's
        tilt = float(np.degrees(np.arccos(np.clip(up, -1.0, 1.0))))
        if tilt > MAX_GROUND_TILT_DEG:
            return (f"{REASON_PREFIX}mocap says the drone is tilted {tilt:.0f} deg before take-off: is its body "
                    "defined Z-up? take-off refused")
        return None

    def poses(self, idx: np.ndarray, positions: np.ndarray, orientations: np.ndarray | None, now_s: float) -> None:
        """Fresh mocap poses of drones ``idx``: positions (k, 3) [m, world], orientations (k, 4) [x, y, z, w]
        (None: unknown, identity sent); seen by the watchdogs and forwarded to the drones' estimators."""
        self.safety.poses_seen(idx, now_s, positions)
        self.last_position[idx] = positions
        if orientations is None:
            orientations = np.broadcast_to(np.array(IDENTITY_QUATERNION), (len(idx), 4))
        else:
            self.last_orientation[idx] = orientations
        self.drones.forward_poses(idx, positions, orientations)

    def setpoints(self, idx: np.ndarray, positions: np.ndarray, velocities: np.ndarray, now_s: float) -> None:
        """Setpoints of drones ``idx`` (distinct): positions (k, 3) [m, world], velocities (k, 3) [m/s, world],
        clamped, jump-checked and velocity-limited before the backend sees them."""
        accepted, clamped, events = self.safety.filter_setpoints(idx, positions, now_s)
        taken = np.asarray(idx)[accepted]
        safe, velocity_events = self.safety.safe_velocities(taken, clamped[accepted], velocities[accepted])
        for event in events + velocity_events:
            self.report(event, now_s)
        self.drones.set_setpoints(taken, clamped[accepted], safe)

    def step(self, now_s: float, dt: float) -> None:
        """The watchdogs at ``now_s`` [s], then the backend advanced by ``dt`` [s]."""
        self.now_s = now_s
        self.safety.set_airborne(now_s, self.drones.airborne())
        for event in self.safety.check(now_s):
            self.report(event, now_s)
        self.drones.step(dt)

    def report(self, event: SafetyEvent, now_s: float) -> None:
        """Carry out ``event`` (hold, hold at, land, or just its reason) on its drone."""
        drone_id = self.drones.ids[event.drone]
        if self.on_event is not None and self.drones.snapshot(event.drone).reason != event.reason:
            self.on_event(drone_id, event.reason, now_s)
        if event.action == HOLD:
            self.drones.hold(event.drone, event.reason)
        elif event.action == HOLD_AT:
            self.drones.hold(event.drone, event.reason, at=event.target)
        elif event.action == LAND:
            self.drones.command(MissionCommand.LAND, [event.drone], event.reason)
        else:
            self.drones.set_reason(event.drone, event.reason)
