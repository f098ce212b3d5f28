"""The ROS 2 bridge's core: what to publish to ROS 2 for each SwarmPath message, and when. Pure: no rclpy, no
Zenoh, time passed in (every decision is on the messages' own stamps), deterministic.

Each input returns the records to publish (:class:`Out`: a topic of :data:`~services.ros2_bridge.mapping.TOPICS`,
the drone it is for, a record of :mod:`~services.ros2_bridge.mapping`). Per-drone streams are thinned to
``pose_rate_hz`` on their stamps; the markers go out when a link changes and every ``MARKER_PERIOD_S``, the
diagnostics every ``STATUS_PERIOD_S``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.ros2_bridge.mapping import (
    IDENTITY,
    POSES,
    DiagnosticArray,
    DiagnosticLevel,
    DiagnosticStatus,
    Header,
    Marker,
    MarkerArray,
    MarkerType,
    Path,
    PoseArray,
    PoseData,
    PoseStamped,
    ring,
)
from shared import messages as m
from shared.scenario import Scenario
from shared.units import NS_PER_S

MARKER_PERIOD_S = 0.5
STATUS_PERIOD_S = 1.0
DRONE_POSE = "{id}/pose"
RATE_SLACK = 0.2
"""A per-drone message is due a fifth of its period early: mocap frames jitter, and at exactly the period a frame
1 ms early would halve the rate."""
POLE_COLOR, RING_APF_COLOR, RING_IMP_COLOR = (0.6, 0.6, 0.6, 1.0), (0.2, 0.5, 1.0, 0.8), (1.0, 0.5, 0.1, 0.8)
DRONE_COLOR, LEADER_COLOR, GOAL_COLOR = (0.1, 0.8, 0.2, 1.0), (1.0, 0.9, 0.1, 1.0), (0.9, 0.1, 0.9, 0.6)
LEADER_LINK_COLOR, POLE_LINK_COLOR = (0.8, 0.8, 0.2, 0.8), (1.0, 0.3, 0.2, 0.9)
DRONE_DIAMETER_M = 0.1
LINE_WIDTH_M = 0.02


@dataclass(frozen=True)
class Out:
    """One message to publish: ``topic`` (a pattern of mapping.TOPICS), ``drone_id`` for ``{id}``, the record."""

    topic: str
    record: object
    drone_id: str = ""


class _Thinner:
    """Per key, on a schedule of one every ``period_ns`` by stamp: due from a fifth of a period before its slot
    (inputs jitter), the next slot a period after this one, so the average is the rate whatever the input's
    period; after a gap, or a stamp gone back, the schedule starts again."""

    def __init__(self, rate_hz: float) -> None:
        self.period_ns = int(NS_PER_S / rate_hz)
        self.slot: dict[str, int] = {}

    def due(self, key: str, stamp_ns: int) -> bool:
        slot = self.slot.get(key)
        if slot is not None and slot - self.period_ns <= stamp_ns < slot - RATE_SLACK * self.period_ns:
            return False
        on_schedule = slot is not None and slot - self.period_ns <= stamp_ns < slot + self.period_ns
        self.slot[key] = (slot if on_schedule else stamp_ns) + self.period_ns
        return True


def _pose(position: object, orientation: object = IDENTITY) -> PoseData:
    p, q = np.asarray(position, dtype=float), np.asarray(orientation, dtype=float)
    return (float(p[0]), float(p[1]), float(p[2])), (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


class Ros2BridgeCore:
    """What ROS 2 sees of one scenario's swarm."""

    def __init__(self, scenario: Scenario, pose_rate_hz: float = 30.0) -> None:
        self.scenario = scenario
        self.order = {d: i for i, d in enumerate(scenario.drone_ids)}
        self.thin = _Thinner(pose_rate_hz)
        self.positions: dict[str, np.ndarray] = {}
        """Per drone: its latest pose as a row (x, y, z [m, world], qx, qy, qz, qw)."""
        self.read: frozenset[str] | None = None
        """The streams (mapping.STREAMS) something reads now; None: all (a recording's export, a test)."""
        self._frame_ids: tuple[str, ...] = ()
        self._taken: list[int] = []
        self._taken_ids: list[str] = []
        self.leader: PoseData | None = None
        self.links: dict[str, tuple[str, str]] = {}
        """Per drone: its link's kind and target (the leader, or a pole's name)."""
        self.statuses: dict[str, m.DroneStatus] = {}
        self.services: dict[str, bool] = {}
        """``service/instance``: alive (False: it was, and vanished)."""
        self.poles = {o.name: o for o in scenario.obstacles}
        self._markers_due_ns = 0
        self._status_due_ns = 0
        self._markers_changed = True

    # ---- from the bus ----

    def take(self, msg: m.Message, key: str, name: str = "") -> list[Out]:
        """What to publish for any message the bridge shows (live, or from a recording): ``key`` is where it came
        from (each source of setpoints keeps its own schedule), ``name`` the drone its key names."""
        if isinstance(msg, m.MocapFrame):
            return self.frame(msg)
        if isinstance(msg, m.LeaderState):
            return self.leader_state(msg)
        if isinstance(msg, m.LeaderPath):
            return self.leader_path(msg)
        if isinstance(msg, m.SetpointBatch):
            return self.setpoints(msg.stamp_ns, msg.ids, msg.positions, key)
        if isinstance(msg, m.Setpoint):
            return self.setpoints(msg.stamp_ns, (name,), np.array([msg.position]), key)
        if isinstance(msg, m.DroneStatus):
            self.status(name, msg)
        elif isinstance(msg, m.Link):
            self.link(name, msg)
        return []

    def frame(self, frame: m.MocapFrame) -> list[Out]:
        """A mocap frame: one PoseArray of its drones in the scenario's order, and, when due, each drone's own pose
        (one schedule for the frames: their drones share a stamp). A stream nobody reads (:attr:`read`) is not
        built; the poses are kept for the markers either way."""
        if frame.ids != self._frame_ids:  # a frame's bodies rarely change: their order is worked out once
            self._frame_ids = frame.ids
            self._taken = [k for _, k in sorted((self.order[d], k) for k, d in enumerate(frame.ids) if d in self.order)]
            self._taken_ids = [frame.ids[k] for k in self._taken]
        rows = np.concatenate((frame.positions[self._taken], frame.orientations[self._taken]), axis=1)
        self.positions.update(zip(self._taken_ids, rows, strict=True))
        header = Header(frame.stamp_ns)
        out = [Out(POSES, PoseArray(header, rows))] if self._reads(POSES) else []
        if self._reads(DRONE_POSE) and self.thin.due("poses", frame.stamp_ns):
            out += [Out(DRONE_POSE, PoseStamped(header, ((r[0], r[1], r[2]), (r[3], r[4], r[5], r[6]))), drone)
                    for drone, r in zip(self._taken_ids, rows.tolist(), strict=True)]
        return out

    def _reads(self, topic: str) -> bool:
        return self.read is None or topic in self.read

    def leader_state(self, state: m.LeaderState) -> list[Out]:
        self.leader = _pose(state.position)
        if not self._reads("leader/pose") or not self.thin.due("leader", state.stamp_ns):
            return []
        return [Out("leader/pose", PoseStamped(Header(state.stamp_ns), self.leader))]

    def leader_path(self, path: m.LeaderPath) -> list[Out]:
        header = Header(path.stamp_ns)
        return [Out("leader/path", Path(header, tuple(PoseStamped(header, _pose(p)) for p in path.points)))]

    def setpoints(self, stamp_ns: int, ids: tuple[str, ...], positions: np.ndarray, source: str = "") -> list[Out]:
        """A follower's setpoints (a batch, or one drone's; ``source``: where they came from, each on its own
        schedule): each drone's when due."""
        if not self._reads("{id}/setpoint") or not self.thin.due(f"setpoints/{source}", stamp_ns):
            return []
        header = Header(stamp_ns)
        return [Out("{id}/setpoint", PoseStamped(header, _pose(p)), d)
                for d, p in zip(ids, positions.tolist(), strict=True) if d in self.order]

    def link(self, drone_id: str, link: m.Link) -> None:
        now = (str(link.kind), link.target)
        if drone_id in self.order and self.links.get(drone_id) != now:
            self.links[drone_id] = now
            self._markers_changed = True

    def status(self, drone_id: str, status: m.DroneStatus) -> None:
        if drone_id in self.order:
            self.statuses[drone_id] = status

    def presence(self, alive: set[str]) -> None:
        """The services alive now (``service/instance``); one seen before and gone now is kept as vanished."""
        self.services = {**dict.fromkeys(self.services, False), **dict.fromkeys(alive, True)}

    # ---- on the clock ----

    def tick(self, now_ns: int) -> list[Out]:
        """The markers (a link changed, or every ``MARKER_PERIOD_S``) and diagnostics (``STATUS_PERIOD_S``) due."""
        out = []
        if self._markers_changed or now_ns >= self._markers_due_ns:
            out.append(Out("markers", self.markers(now_ns)))
            self._markers_changed = False
            self._markers_due_ns = now_ns + int(MARKER_PERIOD_S * NS_PER_S)
        if now_ns >= self._status_due_ns:
            out.append(Out("status", self.diagnostics(now_ns)))
            self._status_due_ns = now_ns + int(STATUS_PERIOD_S * NS_PER_S)
        return out

    def markers(self, now_ns: int) -> MarkerArray:
        """Poles (a cylinder to the arena's ceiling, an r_apf and an r_imp ring), goal, leader, drones, links."""
        header = Header(now_ns)
        sc = self.scenario
        height = float(sc.arena.max[2])
        found: list[Marker] = []
        for k, pole in enumerate(sc.obstacles):
            cx, cy = pole.center
            found.append(Marker(header, "poles", k, MarkerType.CYLINDER, _pose((cx, cy, height / 2)),
                                (2 * pole.radius, 2 * pole.radius, height), POLE_COLOR, text=pole.name))
            found.append(Marker(header, "r_apf", k, MarkerType.LINE_STRIP, _pose((0, 0, 0)), (LINE_WIDTH_M, 0, 0),
                                RING_APF_COLOR, ring(pole.center, pole.r_apf, sc.altitude)))
            found.append(Marker(header, "r_imp", k, MarkerType.LINE_STRIP, _pose((0, 0, 0)), (LINE_WIDTH_M, 0, 0),
                                RING_IMP_COLOR, ring(pole.center, pole.r_imp, sc.altitude)))
        found.append(Marker(header, "goal", 0, MarkerType.CYLINDER, _pose((*sc.goal, 0.01)),
                            (2 * sc.formation.radius, 2 * sc.formation.radius, 0.02), GOAL_COLOR))
        if self.leader is not None:
            found.append(Marker(header, "leader", 0, MarkerType.SPHERE, self.leader, (0.15, 0.15, 0.15),
                                LEADER_COLOR))
        to_leader, to_pole = [], []
        for drone in sc.drone_ids:
            row = self.positions.get(drone)
            if row is None:
                continue
            x, y, z, qx, qy, qz, qw = row.tolist()
            pose = ((x, y, z), (qx, qy, qz, qw))
            found.append(Marker(header, "drones", self.order[drone], MarkerType.SPHERE, pose,
                                (DRONE_DIAMETER_M,) * 3, DRONE_COLOR, text=drone))
            kind, target = self.links.get(drone, (m.LinkKind.LEADER, ""))
            if kind == m.LinkKind.OBSTACLE and target in self.poles:
                pole = self.poles[target]
                to_pole += [pose[0], (*pole.center, pose[0][2])]
            elif self.leader is not None:
                to_leader += [pose[0], self.leader[0]]
        found.append(Marker(header, "links", 0, MarkerType.LINE_LIST, _pose((0, 0, 0)), (LINE_WIDTH_M, 0, 0),
                            LEADER_LINK_COLOR, tuple(to_leader)))
        found.append(Marker(header, "links", 1, MarkerType.LINE_LIST, _pose((0, 0, 0)), (LINE_WIDTH_M, 0, 0),
                            POLE_LINK_COLOR, tuple(to_pole)))
        return MarkerArray(tuple(found))

    def diagnostics(self, now_ns: int) -> DiagnosticArray:
        """Each service's presence, then each drone's state, battery, link quality and reason."""
        status = [DiagnosticStatus(DiagnosticLevel.OK if alive else DiagnosticLevel.ERROR,
                                   f"swarmpath/service/{name}", "alive" if alive else "vanished")
                  for name, alive in sorted(self.services.items())]
        for drone in self.scenario.drone_ids:
            s = self.statuses.get(drone)
            if s is None:
                status.append(DiagnosticStatus(DiagnosticLevel.STALE, f"swarmpath/drone/{drone}", "no status yet",
                                               drone))
                continue
            level = (DiagnosticLevel.ERROR if s.state == m.DroneState.EMERGENCY else
                     DiagnosticLevel.WARN if s.reason.startswith(m.SAFETY_REASON_PREFIX) else DiagnosticLevel.OK)
            battery = f"{s.battery_v:.2f}" if s.battery_v > 0 else "unknown"
            status.append(DiagnosticStatus(level, f"swarmpath/drone/{drone}", s.reason or str(s.state), drone, (
                ("state", str(s.state)), ("battery_v", battery), ("link_quality", f"{s.link_quality:.2f}"),
                ("link_latency_s", f"{s.link_latency_s:.4f}"), ("reason", s.reason))))
        return DiagnosticArray(Header(now_ns), tuple(status))
