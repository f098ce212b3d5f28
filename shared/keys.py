"""Zenoh key expressions of the SwarmPath contract, all under one namespace.

Who publishes what is in docs/architecture.md. Keep a strict hierarchy: one chunk per level.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from shared import messages as m

DEFAULT_NAMESPACE = "swarm"
_NAME = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")


def check_name(kind: str, name: str) -> str:
    """Return ``name`` if it is usable as one key chunk (letters, digits, ``_``, ``-``), else raise."""
    if not _NAME.match(name):
        raise ValueError(f"{kind} {name!r} must be 1-64 letters, digits, '_' or '-'")
    return name


def group_instance(drone_ids: list[str] | tuple[str, ...]) -> str:
    """Instance name of a service serving ``drone_ids``: the id itself, or ``first_to_last``."""
    return drone_ids[0] if len(drone_ids) == 1 else f"{drone_ids[0]}_to_{drone_ids[-1]}"


@dataclass(frozen=True)
class Keys:
    """Key expressions for namespace ``ns``."""

    ns: str = DEFAULT_NAMESPACE

    def __post_init__(self) -> None:
        for chunk in self.ns.split("/"):
            check_name("namespace chunk", chunk)

    @property
    def all(self) -> str:
        return f"{self.ns}/**"

    @property
    def leader_state(self) -> str:
        return f"{self.ns}/leader/state"

    @property
    def leader_path(self) -> str:
        return f"{self.ns}/leader/path"

    def drone(self, drone_id: str, topic: str) -> str:
        return f"{self.ns}/drone/{drone_id}/{topic}"

    def pose(self, drone_id: str) -> str:
        return self.drone(drone_id, "pose")

    def setpoint(self, drone_id: str) -> str:
        return self.drone(drone_id, "setpoint")

    def status(self, drone_id: str) -> str:
        return self.drone(drone_id, "status")

    def link(self, drone_id: str) -> str:
        return self.drone(drone_id, "link")

    def obstacle_pose(self, name: str) -> str:
        return f"{self.ns}/obstacle/{name}/pose"

    @property
    def cmd(self) -> str:
        return f"{self.ns}/cmd"

    @property
    def sim_truth(self) -> str:
        return f"{self.ns}/sim/truth"

    def alive(self, service: str, instance: str) -> str:
        return f"{self.ns}/alive/{service}/{instance}"

    @property
    def alive_all(self) -> str:
        return f"{self.ns}/alive/**"

    def mocap_status(self, instance: str) -> str:
        return f"{self.ns}/mocap/{instance}/status"

    def setpoint_batch(self, instance: str) -> str:
        """A follower process's setpoints, one message a tick for the drones it serves."""
        return f"{self.ns}/follower/{instance}/setpoints"

    @property
    def setpoint_batches(self) -> str:
        return f"{self.ns}/follower/*/setpoints"

    def mocap_frame(self, instance: str) -> str:
        return f"{self.ns}/mocap/{instance}/frame"

    @property
    def mocap_frames(self) -> str:
        """Every mocap bridge's frames."""
        return f"{self.ns}/mocap/*/frame"

    def svc_status(self, service: str, instance: str) -> str:
        return f"{self.ns}/svc/{service}/{instance}/status"

    def relative(self, key: str) -> str | None:
        """``key`` without the namespace prefix, or None if it lies outside the namespace."""
        prefix = self.ns + "/"
        return key[len(prefix):] if key.startswith(prefix) else None

    def drone_topic(self, key: str) -> tuple[str, str] | None:
        """``(drone_id, topic)`` for a ``{ns}/drone/{id}/{topic}`` key, else None."""
        rel = self.relative(key)
        parts = rel.split("/") if rel else []
        if len(parts) == 3 and parts[0] == "drone":
            return parts[1], parts[2]
        return None

    def alive_parts(self, key: str) -> tuple[str, str] | None:
        """``(service, instance)`` for a liveliness key, else None."""
        rel = self.relative(key)
        parts = rel.split("/") if rel else []
        if len(parts) == 3 and parts[0] == "alive":
            return parts[1], parts[2]
        return None

    def message_type(self, key: str) -> type[m.Message] | None:
        """The message type carried on ``key``, or None for keys outside the contract."""
        rel = self.relative(key)
        if rel is None:
            return None
        parts = rel.split("/")
        if len(parts) == 3 and parts[0] == "drone":
            return _DRONE_TOPICS.get(parts[2])
        if len(parts) == 3 and parts[0] == "obstacle" and parts[2] == "pose":
            return m.ObstaclePose
        if len(parts) == 3 and parts[0] == "mocap" and parts[2] == "status":
            return m.MocapStatus
        if len(parts) == 3 and parts[0] == "mocap" and parts[2] == "frame":
            return m.MocapFrame
        if len(parts) == 3 and parts[0] == "follower" and parts[2] == "setpoints":
            return m.SetpointBatch
        return _FIXED_TOPICS.get(rel)


_DRONE_TOPICS: dict[str, type[m.Message]] = {
    "pose": m.Pose, "setpoint": m.Setpoint, "status": m.DroneStatus, "link": m.Link,
}
_FIXED_TOPICS: dict[str, type[m.Message]] = {
    "leader/state": m.LeaderState, "leader/path": m.LeaderPath, "cmd": m.Command, "sim/truth": m.SimTruth,
}
