"""Zenoh key expressions of the SwarmPath contract, all under one namespace: the topic table.

Every topic is one row of :data:`TOPICS`: its pattern, message type, the roles that publish it, whether a
subscriber keeps only the latest message per key or every one in order, and whether it commands drones.
``Keys`` (the key expressions), the message-type lookup, the routers' access rules (swarmpath/secure/acl.py),
replay's control set and every service's subscriptions come from it. Keep a strict hierarchy: one chunk per
level; a ``*`` chunk is the name of a drone, an obstacle or a service instance.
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
class Topic:
    """One topic of the contract, under the namespace."""

    pattern: str
    """Chunks separated by ``/``; ``*`` where a name goes (at most one)."""
    message: type[m.Message]
    publishers: tuple[str, ...]
    """Roles (certificate common names, swarmpath/secure/acl.py) that may publish it."""
    latest: bool
    """A subscriber keeps only the newest message per key (a pose, a setpoint), else every one in order."""
    control: bool = False
    """It commands drones: replayed only when asked (``swarmpath replay --include-control``)."""
    readers: tuple[str, ...] | None = None
    """The only roles that may receive it (None: every role)."""


SETPOINT_READERS = ("radio", "dashboard", "ros2")
"""Setpoints reach the radio bridge, which flies them, the dashboard, which records them, and the ROS 2 bridge,
which shows them: no one else."""
LEADER_STATE = Topic("leader/state", m.LeaderState, ("planner",), latest=False)
LEADER_PATH = Topic("leader/path", m.LeaderPath, ("planner",), latest=True)
DRONE_POSE = Topic("drone/*/pose", m.Pose, ("mocap",), latest=True)
DRONE_SETPOINT = Topic("drone/*/setpoint", m.Setpoint, ("follower",), latest=True, control=True,
                       readers=SETPOINT_READERS)
DRONE_STATUS = Topic("drone/*/status", m.DroneStatus, ("radio",), latest=True)
DRONE_ESTIMATE = Topic("drone/*/estimate", m.Estimate, ("radio",), latest=True)
"""Where the drone's own estimator puts it (its firmware's ``stateEstimate``, logged with its status): beside
mocap's pose, how well the drone fuses it."""
DRONE_LINK = Topic("drone/*/link", m.Link, ("follower",), latest=True)
SETPOINT_BATCH = Topic("follower/*/setpoints", m.SetpointBatch, ("follower",), latest=True, control=True,
                       readers=SETPOINT_READERS)
MOCAP_FRAME = Topic("mocap/*/frame", m.MocapFrame, ("mocap",), latest=True)
MOCAP_STATUS = Topic("mocap/*/status", m.MocapStatus, ("mocap",), latest=True)
OBSTACLE_POSE = Topic("obstacle/*/pose", m.ObstaclePose, ("mocap",), latest=True)
COMMAND = Topic("cmd", m.Command, ("dashboard", "operator"), latest=False, control=True)
SIM_TRUTH = Topic("sim/truth", m.SimTruth, ("radio",), latest=True)
SERVICE_PRESENCE = Topic("presence/*/change", m.ServicePresence, (), latest=False)
"""Written by a recording dashboard (``*``: its instance) into its recording, never published: no role may."""
TOPICS: tuple[Topic, ...] = (LEADER_STATE, LEADER_PATH, DRONE_POSE, DRONE_SETPOINT, DRONE_STATUS, DRONE_ESTIMATE,
                             DRONE_LINK, SETPOINT_BATCH, MOCAP_FRAME, MOCAP_STATUS, OBSTACLE_POSE, COMMAND, SIM_TRUTH,
                             SERVICE_PRESENCE)
"""Every topic of the contract. Liveliness tokens (``alive/{service}/{instance}``) and status queryables
(``svc/{service}/{instance}/status``) are not topics: :class:`Keys` writes them too."""
_BY_SHAPE: dict[tuple[int, str, str], Topic] = {}
"""Each topic by its chunk count, first chunk and last chunk: all a key's topic is told by (a lookup per
message on every hot path)."""
for _topic in TOPICS:
    _chunks = _topic.pattern.split("/")
    assert all(c == "*" for c in _chunks[1:-1]) and "*" not in (_chunks[0], _chunks[-1]), _topic.pattern
    _BY_SHAPE[(len(_chunks), _chunks[0], _chunks[-1])] = _topic
assert len(_BY_SHAPE) == len(TOPICS), "two topics of one shape: message_type could not tell them apart"


def topic_table() -> str:
    """The topic table as markdown: docs/architecture.md holds it between ``<!-- topics -->`` markers and a
    test keeps the two equal (``python -m shared.keys`` prints it)."""
    rows = ["| topic | message | published by | subscribers keep | commands drones | received by |",
            "|---|---|---|---|---|---|"]
    for topic in TOPICS:
        publishers = ", ".join(topic.publishers) or "none (recorded only)"
        rows.append(f"| `{{ns}}/{topic.pattern}` | `{topic.message.TYPE}` | {publishers} | "
                    f"{'the latest per key' if topic.latest else 'every one, in order'} | "
                    f"{'yes' if topic.control else 'no'} | "
                    f"{', '.join(topic.readers) if topic.readers else 'every role'} |")
    return "\n".join(rows)


@dataclass(frozen=True)
class Keys:
    """Key expressions for namespace ``ns``."""

    ns: str = DEFAULT_NAMESPACE

    def __post_init__(self) -> None:
        for chunk in self.ns.split("/"):
            check_name("namespace chunk", chunk)

    def every(self, topic: Topic) -> str:
        """The key expression of ``topic`` for every name (``swarm/drone/*/pose``)."""
        return f"{self.ns}/{topic.pattern}"

    def of(self, topic: Topic, name: str) -> str:
        """``topic``'s key for one drone, obstacle or instance (``swarm/drone/cf1/pose``)."""
        if "*" not in topic.pattern:
            raise ValueError(f"topic {topic.pattern} has no name")
        return f"{self.ns}/{topic.pattern.replace('*', name)}"

    def topic(self, key: str) -> Topic | None:
        """The topic ``key`` belongs to, or None for keys outside the contract."""
        rel = self.relative(key)
        if rel is None:
            return None
        chunks = rel.split("/")
        return _BY_SHAPE.get((len(chunks), chunks[0], chunks[-1]))

    def message_type(self, key: str) -> type[m.Message] | None:
        """The message type carried on ``key``, or None for keys outside the contract."""
        found = self.topic(key)
        return found.message if found is not None else None

    def name_in(self, key: str) -> str:
        """The name a topic's ``*`` stands for in ``key`` (``cf1`` in ``swarm/drone/cf1/pose``); raises
        ``ValueError`` for a key of no named topic."""
        found = self.topic(key)
        if found is None or "*" not in found.pattern:
            raise ValueError(f"{key!r} is not a key of a named topic")
        return key[len(self.ns) + 1:].split("/")[1]  # every named topic is chunk, name[, chunk]

    @property
    def all(self) -> str:
        return f"{self.ns}/**"

    @property
    def leader_state(self) -> str:
        return self.every(LEADER_STATE)

    @property
    def leader_path(self) -> str:
        return self.every(LEADER_PATH)

    def pose(self, drone_id: str) -> str:
        return self.of(DRONE_POSE, drone_id)

    def setpoint(self, drone_id: str) -> str:
        return self.of(DRONE_SETPOINT, drone_id)

    def status(self, drone_id: str) -> str:
        return self.of(DRONE_STATUS, drone_id)

    def link(self, drone_id: str) -> str:
        return self.of(DRONE_LINK, drone_id)

    def estimate(self, drone_id: str) -> str:
        return self.of(DRONE_ESTIMATE, drone_id)

    def obstacle_pose(self, name: str) -> str:
        return self.of(OBSTACLE_POSE, name)

    @property
    def cmd(self) -> str:
        return self.every(COMMAND)

    @property
    def sim_truth(self) -> str:
        return self.every(SIM_TRUTH)

    def alive(self, service: str, instance: str) -> str:
        return f"{self.ns}/alive/{service}/{instance}"

    @property
    def alive_all(self) -> str:
        return f"{self.ns}/alive/**"

    def mocap_status(self, instance: str) -> str:
        return self.of(MOCAP_STATUS, instance)

    def setpoint_batch(self, instance: str) -> str:
        """A follower process's setpoints, one message a tick for the drones it serves."""
        return self.of(SETPOINT_BATCH, instance)

    @property
    def setpoint_batches(self) -> str:
        return self.every(SETPOINT_BATCH)

    def mocap_frame(self, instance: str) -> str:
        return self.of(MOCAP_FRAME, instance)

    @property
    def mocap_frames(self) -> str:
        """Every mocap bridge's frames."""
        return self.every(MOCAP_FRAME)

    def presence(self, recorder_instance: str) -> str:
        """Where a recording dashboard writes the services' comings and goings (in its recording only)."""
        return self.of(SERVICE_PRESENCE, recorder_instance)

    def svc_status(self, service: str, instance: str) -> str:
        return f"{self.ns}/svc/{service}/{instance}/status"

    @property
    def svc_status_all(self) -> str:
        """Every service's status queryable."""
        return f"{self.ns}/svc/*/*/status"

    @property
    def svc_all(self) -> str:
        return f"{self.ns}/svc/**"

    def relative(self, key: str) -> str | None:
        """``key`` without the namespace prefix, or None if it lies outside the namespace."""
        prefix = self.ns + "/"
        return key[len(prefix):] if key.startswith(prefix) else None

    def drone_in(self, key: str) -> str:
        """The drone a ``{ns}/drone/{id}/{topic}`` key names, else empty."""
        parsed = self.drone_topic(key)
        return parsed[0] if parsed else ""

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


if __name__ == "__main__":
    print(topic_table())
