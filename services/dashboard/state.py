"""The dashboard's picture of the swarm: latest message per drone and topic, leader, liveliness."""

from __future__ import annotations

import dataclasses
import threading
import time
from typing import Any

from shared import messages as m
from shared.keys import Keys


class SwarmState:
    """Fed from the ingest thread (samples) and the liveliness callback; read by HTTP handlers."""

    def __init__(self, keys: Keys) -> None:
        self.keys = keys
        self._lock = threading.Lock()
        self._drones: dict[str, dict[str, tuple[m.Message, int]]] = {}
        self._leader: m.LeaderState | None = None
        self._path: m.LeaderPath | None = None
        self._alive: dict[tuple[str, str], bool] = {}
        self._started_ns: int | None = None
        self._last_command: str | None = None
        self.bad_inputs = 0
        self.samples = 0

    def ingest(self, key: str, payload: bytes, recv_ns: int) -> None:
        """Decode one sample into the state; a bad payload is counted and ignored."""
        cls = self.keys.message_type(key)
        if cls is None:
            return
        try:
            msg = m.decode(cls, payload)
        except m.DecodeError:
            with self._lock:
                self.bad_inputs += 1
            return
        parsed = self.keys.drone_topic(key)
        with self._lock:
            self.samples += 1
            if parsed is not None:
                self._drones.setdefault(parsed[0], {})[parsed[1]] = (msg, recv_ns)
            elif isinstance(msg, m.LeaderState):
                self._leader = msg
            elif isinstance(msg, m.LeaderPath):
                self._path = msg
            elif isinstance(msg, m.Command):
                self._last_command = msg.command
                if msg.command == "start" and self._started_ns is None:
                    self._started_ns = recv_ns

    def set_alive(self, key: str, alive: bool) -> None:
        parts = self.keys.alive_parts(key)
        if parts is not None:
            with self._lock:
                self._alive[parts] = alive

    def services(self) -> list[dict[str, Any]]:
        with self._lock:
            return [{"service": s, "instance": i, "alive": a} for (s, i), a in sorted(self._alive.items())]

    def swarm(self) -> dict[str, Any]:
        """JSON-ready snapshot: per-drone latest messages with their age [s], the leader and its path,
        the mission (last command, elapsed time since start [s]) and services."""
        now = time.time_ns()
        with self._lock:
            drones = {
                drone_id: {
                    **{topic: dataclasses.asdict(msg) for topic, (msg, _) in topics.items()},
                    **{f"{topic}_age_s": (now - recv) / 1e9 for topic, (_, recv) in topics.items()},
                }
                for drone_id, topics in sorted(self._drones.items())
            }
            leader = dataclasses.asdict(self._leader) if self._leader else None
            path = [list(p) for p in self._path.points] if self._path else []
            mission = {"last_command": self._last_command, "phase": leader["phase"] if leader else None,
                       "elapsed_s": (now - self._started_ns) / 1e9 if self._started_ns else None}
        return {"drones": drones, "leader": leader, "path": path, "mission": mission, "services": self.services()}
