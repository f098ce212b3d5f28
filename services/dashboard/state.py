"""The dashboard's picture of the swarm: latest message per drone and topic, leader, liveliness.

Only the scenario's drones are kept (or, with no scenario, the first ``MAX_DRONES`` ids seen): forged ids
cannot grow the state or the page. One JSON snapshot is built per update period, however many clients ask.
"""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from collections.abc import Iterable
from typing import Any

from shared import messages as m
from shared.clock import wall_ns
from shared.keys import Keys
from shared.scenario import MAX_DRONES, Scenario
from shared.units import NS_PER_S

"""Most drones a dashboard without a scenario keeps (a scenario's own limit)."""
MAX_SERVICES = 1000
"""Most service instances listed (liveliness tokens beyond it are not shown)."""


class SwarmState:
    """Fed from the ingest thread (samples) and the liveliness callback; read by HTTP handlers."""

    def __init__(self, keys: Keys, drone_ids: Iterable[str] | None = None, snapshot_period_s: float = 0.04,
                 pole_names: Iterable[str] = ()) -> None:
        """``drone_ids``: the only drones to keep (None: the first ``MAX_DRONES`` seen); ``snapshot_period_s``:
        how long one JSON snapshot is served before the next is built [s]; ``pole_names``: the scenario's
        poles, whose mocap bodies are shown besides the drones'."""
        self.keys = keys
        self.drone_ids = frozenset(drone_ids) if drone_ids is not None else None
        self.body_names = self.drone_ids | frozenset(pole_names) if self.drone_ids is not None else None
        self._mocap: dict[str, tuple[m.MocapStatus, int]] = {}
        self.snapshot_period_s = snapshot_period_s
        self._snapshot: tuple[float, str] | None = None
        self._snapshot_lock = threading.Lock()
        self.ignored = 0
        """Valid samples not kept: drone ids outside the scenario, or past ``MAX_DRONES``."""
        self._lock = threading.Lock()
        self._drones: dict[str, dict[str, tuple[m.Message, int]]] = {}
        """Per drone, per topic: its latest per-drone message and when it arrived [ns, wall]."""
        self._frames: dict[str, tuple[m.MocapFrame, int]] = {}
        self._batches: dict[str, tuple[m.SetpointBatch, int]] = {}
        """Latest swarm-wide frame per mocap bridge and setpoint batch per follower process, kept whole and
        shown per drone only when a snapshot is built (25 times a second, not 100 times 50)."""
        self._leader: m.LeaderState | None = None
        self._path: m.LeaderPath | None = None
        self._alive: dict[tuple[str, str], bool] = {}
        self._started_ns: int | None = None
        self._last_command: str | None = None
        self.bad_inputs = 0
        self.samples = 0

    def _drone_known(self, drone_id: str) -> bool:
        if self.drone_ids is not None:
            return drone_id in self.drone_ids
        return drone_id in self._drones or len(self._drones) < MAX_DRONES

    def ingest(self, key: str, payload: bytes, recv_ns: int) -> bool:
        """Decode one sample into the state; True if it was a valid contract message kept (the recorder
        records only those). A bad payload is counted in ``bad_inputs``, a drone not flown in ``ignored``."""
        cls = self.keys.message_type(key)
        if cls is None:
            with self._lock:
                self.ignored += 1
            return False
        try:
            msg = m.decode(cls, payload)
        except m.DecodeError:
            with self._lock:
                self.bad_inputs += 1
            return False
        parsed = self.keys.drone_topic(key)
        with self._lock:
            if parsed is not None and not self._drone_known(parsed[0]):
                self.ignored += 1
                return False
            self.samples += 1
            if parsed is not None:
                self._drones.setdefault(parsed[0], {})[parsed[1]] = (msg, recv_ns)
            elif isinstance(msg, (m.MocapFrame, m.SetpointBatch)):  # shown per drone, as if each had come alone
                kept = self._frames if isinstance(msg, m.MocapFrame) else self._batches
                if key in kept or len(kept) < MAX_SERVICES:
                    kept[key] = (msg, recv_ns)
                if self.drone_ids is None:  # no scenario: the ids seen first are the ones shown
                    for drone_id in msg.ids:
                        if drone_id not in self._drones and self._drone_known(drone_id):
                            self._drones[drone_id] = {}
            elif isinstance(msg, m.LeaderState):
                self._leader = msg
            elif isinstance(msg, m.LeaderPath):
                self._path = msg
            elif isinstance(msg, m.MocapStatus):
                instance = self.keys.name_in(key)
                if instance in self._mocap or len(self._mocap) < MAX_SERVICES:
                    self._mocap[instance] = (msg, recv_ns)
            elif isinstance(msg, m.Command):
                self._last_command = msg.command
                if msg.command == m.MissionCommand.START and self._started_ns is None:
                    self._started_ns = recv_ns
        return True

    def set_alive(self, key: str, alive: bool) -> None:
        parts = self.keys.alive_parts(key)
        if parts is not None:
            with self._lock:
                if parts in self._alive or len(self._alive) < MAX_SERVICES:
                    self._alive[parts] = alive

    def services(self) -> list[dict[str, Any]]:
        with self._lock:
            return [{"service": s, "instance": i, "alive": a} for (s, i), a in sorted(self._alive.items())]

    def _bodies(self, now: int) -> dict[str, dict[str, Any]]:
        """Per mocap body (the scenario's drones and poles only): its state, rate [Hz] and age [s] as its mocap
        bridge last said, the bridge's source and how old that word is [s]. Call with the lock held."""
        bodies: dict[str, dict[str, Any]] = {}
        for status, recv in self._mocap.values():
            for name, state, rate, age in zip(status.bodies, status.states, status.rates_hz, status.ages_s,
                                              strict=True):
                if self.body_names is not None and name not in self.body_names:
                    continue
                if self.body_names is None and name not in bodies and len(bodies) >= MAX_DRONES:
                    continue
                bodies[name] = {"state": state, "rate_hz": rate, "age_s": age, "source": status.source,
                                "status_age_s": (now - recv) / NS_PER_S}
        return dict(sorted(bodies.items()))

    def _per_drone(self) -> dict[str, dict[str, tuple[dict[str, Any], int]]]:
        """Per shown drone, per topic: its latest message as a dict and its arrival [ns], from per-drone
        messages and swarm-wide frames and batches, the newest winning. Call with the lock held."""
        views = {drone_id: {topic: (m.to_dict(msg), recv) for topic, (msg, recv) in topics.items()}
                 for drone_id, topics in self._drones.items()}
        known = self.drone_ids if self.drone_ids is not None else views.keys()
        for topic, kept in (("pose", self._frames), ("setpoint", self._batches)):
            for msg, recv in kept.values():
                rows = msg.poses() if isinstance(msg, m.MocapFrame) else msg.setpoints()
                for drone_id, row in rows:
                    if drone_id not in known:
                        continue
                    view = views.setdefault(drone_id, {})
                    if topic not in view or view[topic][1] < recv:
                        view[topic] = (m.to_dict(row), recv)
        return views

    def swarm(self) -> dict[str, Any]:
        """JSON-ready snapshot: per-drone latest messages with their age [s], the leader and its path,
        the mission (last command, elapsed time since start [s]), the mocap bodies and services, and when
        it was built (``built_s`` [s since the Unix epoch], so a page can tell how old what it shows is)."""
        now = wall_ns()
        with self._lock:
            per_drone = self._per_drone()
            leader = m.to_dict(self._leader) if self._leader else None
            path = [list(p) for p in self._path.points] if self._path else []
            mission = {"last_command": self._last_command, "phase": leader["phase"] if leader else None,
                       "elapsed_s": (now - self._started_ns) / NS_PER_S if self._started_ns else None}
            bodies = self._bodies(now)
        drones = {
            drone_id: {
                **{topic: row for topic, (row, _) in topics.items()},
                **{f"{topic}_age_s": (now - recv) / NS_PER_S for topic, (_, recv) in topics.items()},
            }
            for drone_id, topics in sorted(per_drone.items())
        }
        return {"drones": drones, "leader": leader, "path": path, "mission": mission, "mocap": bodies,
                "services": self.services(), "built_s": now / NS_PER_S}

    def snapshot_since(self, asked_s: float, now_s: float | None = None) -> str | float:
        """The JSON snapshot for a client that asked at ``asked_s`` [s, monotonic]: the shared one if it was built
        since, a new one if the last is a period old; else how long to wait for the next build [s]. Snapshots
        are still built at most once per ``snapshot_period_s`` however many clients ask, but a client never
        gets one built before it asked: clients asking within a period all get the next build, fresh, instead
        of one up to a period old (which was most of the age a page showed)."""
        now_s = time.monotonic() if now_s is None else now_s
        with self._snapshot_lock:
            if self._snapshot is not None and self._snapshot[0] >= asked_s:
                return self._snapshot[1]
            if self._snapshot is None or now_s - self._snapshot[0] >= self.snapshot_period_s:
                self._snapshot = (now_s, json.dumps(self.swarm()))
                return self._snapshot[1]
            return self._snapshot[0] + self.snapshot_period_s - now_s


def scenario_view(scenario: Scenario) -> dict[str, Any]:
    """What the page draws: arena, obstacles with their radii, formation slots, start and goal."""
    return {"name": scenario.name, "drones": list(scenario.drone_ids), "altitude": scenario.altitude,
            "start": list(scenario.start), "goal": list(scenario.goal),
            "arena": {"min": list(scenario.arena.min), "max": list(scenario.arena.max)},
            "obstacles": [dataclasses.asdict(o) for o in scenario.obstacles],
            "slots": scenario.slot_offsets().tolist()}
