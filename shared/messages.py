"""Every message SwarmPath puts on the wire, defined once.

Each type is a frozen dataclass whose fields carry their kind, unit, frame and bound
in ``dataclasses.field`` metadata. From that one definition come:

* ``encode(msg)``: a msgpack map ``{"v": SCHEMA_VERSION, "stamp_ns": ..., "seq": ..., <fields>}``;
  the swarm-wide messages' per-drone rows (frames, setpoint batches, simulator truth) go as one block of
  little-endian float64 each (``*_rows`` kinds: msgpack ``bin``, row-major), and are NumPy arrays in Python
  (read-only, float64, one row per drone);
* ``decode(cls, payload)``: validation of untrusted bytes (wrong types, missing fields,
  NaN/inf, absurd magnitudes, non-msgpack) raising :class:`DecodeError`, never anything else;
* ``json_schema(cls)``: the JSON schema the recorder stores in MCAP for that type.

Units are SI; the world frame is x forward, y left, z up. ``stamp_ns`` is the sender's clock
(nanoseconds since the Unix epoch) at the moment the message content was valid.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, ClassVar, TypeVar

import msgpack
import numpy as np

SCHEMA_VERSION = 2
"""Version 2 carries the swarm-wide messages' rows as float64 blocks (version 1: nested lists; still read,
so recordings made before stay readable)."""
READABLE_VERSIONS = (1, 2)

MAX_STRING = 256
MAX_LIST = 10_000
MAX_INT = 2**63 - 1
MAX_MAP_KEYS = 32
"""No message has more fields than this (the header and ``v`` included)."""
DEFAULT_MAX_BYTES = 1024
"""Wire size limit [bytes] of a message type that does not state its own ``MAX_BYTES``."""
POSITION_LIMIT_M = 1_000.0
VELOCITY_LIMIT_MPS = 100.0

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
IDENTITY_QUATERNION: Quat = (0.0, 0.0, 0.0, 1.0)
"""No rotation, in the contract's (x, y, z, w) order."""


class DecodeError(ValueError):
    """A payload that is not a valid message of the expected type."""


def _spec(kind: str, doc: str, limit: float | None = None, choices: tuple[str, ...] = ()) -> Any:
    """Field metadata: ``kind`` drives validation, ``doc`` states meaning and unit."""
    return field(metadata={"kind": kind, "doc": doc, "limit": limit, "choices": choices})


@dataclass(frozen=True, slots=True)
class Message:
    """Header every message carries."""

    stamp_ns: int = _spec("uint", "sender's clock when the content was valid [ns since Unix epoch]")
    seq: int = _spec("uint", "per-publisher sequence number, starting at 0")

    TYPE: ClassVar[str] = "Message"
    MAX_BYTES: ClassVar[int] = DEFAULT_MAX_BYTES
    """Largest valid payload of this type [bytes]: anything longer is refused before unpacking."""


class LeaderPhase(StrEnum):
    """The virtual leader's mission phase, as the planner publishes it (its index in ``LEADER_PHASES`` is its
    code in the planner's arrays)."""

    IDLE = "idle"
    RUNNING = "running"
    PAUSED = "paused"
    REACHED = "reached"


LEADER_PHASES: tuple[LeaderPhase, ...] = tuple(LeaderPhase)


@dataclass(frozen=True, slots=True)
class LeaderState(Message):
    """The virtual leader, published by the planner at ``planner.rate_hz``."""

    position: Vec3 = _spec("vec3", "leader position [m, world]", POSITION_LIMIT_M)
    velocity: Vec3 = _spec("vec3", "leader velocity [m/s, world]", VELOCITY_LIMIT_MPS)
    phase: str = _spec("enum", "mission phase of the leader", choices=LEADER_PHASES)
    progress: float = _spec("float", "fraction of the start-goal distance covered [0..1]", 1.0)

    TYPE: ClassVar[str] = "LeaderState"


@dataclass(frozen=True, slots=True)
class LeaderPath(Message):
    """Preview of the path the leader's APF will follow from where it is now."""

    points: tuple[Vec3, ...] = _spec("vec3_list", "path points [m, world], first = current position",
                                     POSITION_LIMIT_M)

    TYPE: ClassVar[str] = "LeaderPath"
    MAX_BYTES: ClassVar[int] = 64 * 1024


@dataclass(frozen=True, slots=True)
class Pose(Message):
    """A drone pose as motion capture measured it."""

    position: Vec3 = _spec("vec3", "drone position [m, world]", POSITION_LIMIT_M)
    orientation: Quat = _spec("quat", "attitude quaternion (x, y, z, w) [world from body]", 1.0 + 1e-6)

    TYPE: ClassVar[str] = "Pose"


ROW_WIDTHS = {"vec3_rows": 3, "quat_rows": 4, "float_rows": 1}
"""Field kinds carried as a float64 block, and how many numbers make one drone's row."""
_ROW_DTYPE = np.dtype("<f8")


def as_rows(value: Any, width: int) -> np.ndarray:
    """``value`` (an array or a sequence of rows) as a read-only float64 array, (N, width) or (N,) if 1."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64 and not value.flags.writeable \
            and value.ndim == (1 if width == 1 else 2):
        return value  # decoded, or already a message's
    rows = np.array(value, dtype=np.float64)  # a copy: the message owns its rows
    rows = rows.reshape(-1) if width == 1 else rows.reshape(-1, width)
    rows.flags.writeable = False
    return rows


class _RowsMessage:
    """For messages with ``*_rows`` fields: rows become read-only arrays, and equality compares them."""

    __slots__ = ()

    def __post_init__(self) -> None:
        for name, width in _row_fields(type(self)):
            object.__setattr__(self, name, as_rows(getattr(self, name), width))

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        rows = dict(_row_fields(type(self)))
        return all(np.array_equal(getattr(self, n), getattr(other, n)) if n in rows
                   else getattr(self, n) == getattr(other, n) for n in _field_order(type(self)))

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, slots=True, eq=False)
class MocapFrame(_RowsMessage, Message):
    """One motion-capture frame: every drone seen in it, at one capture time (the stamp). A drone not seen
    is not listed. Every service reads poses from frames (one message per frame, not one per drone); the
    mocap bridge also publishes them per drone as ``Pose`` only when asked (``--per-drone-poses``)."""

    ids: tuple[str, ...] = _spec("str_list", "drone ids, same order as positions and orientations")
    positions: np.ndarray = _spec("vec3_rows", "drone positions (N, 3) [m, world]", POSITION_LIMIT_M)
    orientations: np.ndarray = _spec("quat_rows", "attitude quaternions (x, y, z, w) (N, 4) [world from body]",
                                     1.0 + 1e-6)

    TYPE: ClassVar[str] = "MocapFrame"
    MAX_BYTES: ClassVar[int] = MAX_LIST * 192

    def _check(self) -> None:
        if not len(self.ids) == len(self.positions) == len(self.orientations):
            raise DecodeError("ids, positions and orientations differ in length")
        if len(set(self.ids)) != len(self.ids):
            raise DecodeError("a drone id appears twice")

    def poses(self) -> list[tuple[str, Pose]]:
        """Each drone's ``Pose`` (with this frame's stamp and seq)."""
        return [(d, Pose(stamp_ns=self.stamp_ns, seq=self.seq, position=tuple(p), orientation=tuple(q)))
                for d, p, q in zip(self.ids, self.positions.tolist(), self.orientations.tolist(), strict=True)]


@dataclass(frozen=True, slots=True)
class Setpoint(Message):
    """What a follower asks its drone to be at now."""

    position: Vec3 = _spec("vec3", "desired position [m, world]", POSITION_LIMIT_M)
    velocity: Vec3 = _spec("vec3", "desired velocity [m/s, world]", VELOCITY_LIMIT_MPS)
    yaw: float = _spec("float", "desired yaw [rad, world, about z]", 4 * math.pi)

    TYPE: ClassVar[str] = "Setpoint"


@dataclass(frozen=True, slots=True, eq=False)
class SetpointBatch(_RowsMessage, Message):
    """What a follower process asks each of its drones to be at now: one message per leader tick for the
    drones it serves, on ``{ns}/follower/{instance}/setpoints`` (the radio bridge also takes a single
    ``Setpoint`` per drone, from tools and tests)."""

    ids: tuple[str, ...] = _spec("str_list", "drone ids, same order as the other lists")
    positions: np.ndarray = _spec("vec3_rows", "desired positions (N, 3) [m, world]", POSITION_LIMIT_M)
    velocities: np.ndarray = _spec("vec3_rows", "desired velocities (N, 3) [m/s, world]", VELOCITY_LIMIT_MPS)
    yaws: np.ndarray = _spec("float_rows", "desired yaws (N,) [rad, world, about z]", 4 * math.pi)

    TYPE: ClassVar[str] = "SetpointBatch"
    MAX_BYTES: ClassVar[int] = MAX_LIST * 192

    def _check(self) -> None:
        if not len(self.ids) == len(self.positions) == len(self.velocities) == len(self.yaws):
            raise DecodeError("ids, positions, velocities and yaws differ in length")
        if len(set(self.ids)) != len(self.ids):
            raise DecodeError("a drone id appears twice")

    def setpoints(self) -> list[tuple[str, Setpoint]]:
        """Each drone's ``Setpoint`` (with this batch's stamp and seq)."""
        return [(d, Setpoint(stamp_ns=self.stamp_ns, seq=self.seq, position=tuple(p), velocity=tuple(v), yaw=y))
                for d, p, v, y in zip(self.ids, self.positions.tolist(), self.velocities.tolist(),
                                      self.yaws.tolist(), strict=True)]


class DroneState(StrEnum):
    """A drone's flight state, as the radio bridge reports it (its index in ``DRONE_STATES`` is its code in
    arrays)."""

    LANDED = "landed"
    TAKING_OFF = "taking_off"
    FLYING = "flying"
    LANDING = "landing"
    EMERGENCY = "emergency"


DRONE_STATES: tuple[DroneState, ...] = tuple(DroneState)
SAFETY_REASON_PREFIX = "safety: "
"""A ``DroneStatus.reason`` starting with this is an event of the radio bridge's safety rules."""


@dataclass(frozen=True, slots=True)
class DroneStatus(Message):
    """Onboard state of one drone, published by the radio bridge."""

    state: str = _spec("enum", "flight state", choices=DRONE_STATES)
    battery_v: float = _spec("float", "battery voltage [V]; 0 while there is no fresh reading (none yet, or the "
                                      "link is late): unknown, not low", 20.0)
    link_quality: float = _spec("float", "radio link quality [0..1]", 1.0)
    link_latency_s: float = _spec("float", "radio round trip, 95th percentile of recent pings [s]; 0 if unknown "
                                           "(a simulated drone)", 10.0)
    reason: str = _spec("str", "why the state last changed (empty if commanded normally)")

    TYPE: ClassVar[str] = "DroneStatus"
    MAX_BYTES: ClassVar[int] = 2048


@dataclass(frozen=True, slots=True)
class Estimate(Message):
    """Where a drone's own estimator puts it (its firmware's ``stateEstimate``), published by the radio bridge."""

    position: Vec3 = _spec("vec3", "estimated position [m, world]", POSITION_LIMIT_M)

    TYPE: ClassVar[str] = "Estimate"


class LinkKind(StrEnum):
    """What a drone's impedance link ties it to."""

    LEADER = "leader"
    OBSTACLE = "obstacle"


class SafetyAction(StrEnum):
    """What the radio bridge's safety rules do to a drone (its status's reason says why)."""

    ADJUST = "adjust"
    """The setpoint was clamped or refused; the drone flies on."""
    HOLD = "hold"
    HOLD_AT = "hold_at"
    """Hold at a given point (back inside the arena)."""
    LAND = "land"


@dataclass(frozen=True, slots=True)
class Link(Message):
    """Which impedance link a drone's follower is using now."""

    kind: str = _spec("enum", "link partner kind", choices=tuple(LinkKind))
    target: str = _spec("str", "obstacle name when kind is obstacle, else empty")
    offset: Vec3 = _spec("vec3", "impedance offset from the formation slot [m, world]", POSITION_LIMIT_M)

    TYPE: ClassVar[str] = "Link"
    MAX_BYTES: ClassVar[int] = 2048


@dataclass(frozen=True, slots=True)
class ObstaclePose(Message):
    """A (possibly moving) vertical pole."""

    position: Vec3 = _spec("vec3", "pole axis position at ground [m, world]", POSITION_LIMIT_M)
    radius: float = _spec("float", "pole radius [m]", 100.0)

    TYPE: ClassVar[str] = "ObstaclePose"


class MissionCommand(StrEnum):
    """What an operator (``swarmpath cmd``, the dashboard, ``swarmpath run``) tells the swarm."""

    TAKEOFF = "takeoff"
    START = "start"
    PAUSE = "pause"
    LAND = "land"
    ESTOP = "estop"


COMMANDS: tuple[MissionCommand, ...] = tuple(MissionCommand)


@dataclass(frozen=True, slots=True)
class Command(Message):
    """A mission command for all drones (empty ``drones``) or for the listed ones."""

    command: str = _spec("enum", "mission command", choices=COMMANDS)
    drones: tuple[str, ...] = _spec("str_list", "drone ids the command is for; empty means all")

    TYPE: ClassVar[str] = "Command"
    MAX_BYTES: ClassVar[int] = 64 * 1024


@dataclass(frozen=True, slots=True, eq=False)
class SimTruth(_RowsMessage, Message):
    """Ground truth of every simulated drone, one message per simulator step."""

    ids: tuple[str, ...] = _spec("str_list", "drone ids, same order as positions and velocities")
    positions: np.ndarray = _spec("vec3_rows", "true positions (N, 3) [m, world]", POSITION_LIMIT_M)
    velocities: np.ndarray = _spec("vec3_rows", "true velocities (N, 3) [m/s, world]", VELOCITY_LIMIT_MPS)

    TYPE: ClassVar[str] = "SimTruth"
    MAX_BYTES: ClassVar[int] = MAX_LIST * 128

    def _check(self) -> None:
        if not len(self.ids) == len(self.positions) == len(self.velocities):
            raise DecodeError("ids, positions and velocities differ in length")


BODY_STATES = ("tracked", "vanished", "unseen")
"""A rigid body as the mocap bridge sees it: in recent frames, gone from them, or never in one."""


@dataclass(frozen=True, slots=True)
class MocapStatus(Message):
    """What the mocap bridge sees of each body it expects, published twice a second."""

    source: str = _spec("str", "pose source: sim, or the motion-capture system's type")
    bodies: tuple[str, ...] = _spec("str_list", "bodies expected: the drones tracked, then the scenario's poles")
    states: tuple[str, ...] = _spec("enum_list", "each body's state", choices=BODY_STATES)
    rates_hz: tuple[float, ...] = _spec("float_list", "frames each body was in over the last second [Hz]", 1e4)
    ages_s: tuple[float, ...] = _spec("float_list", "time since each body was last seen [s]; -1 if never", 1e9)

    TYPE: ClassVar[str] = "MocapStatus"
    MAX_BYTES: ClassVar[int] = 256 * 1024

    def _check(self) -> None:
        if not len(self.bodies) == len(self.states) == len(self.rates_hz) == len(self.ages_s):
            raise DecodeError("bodies, states, rates_hz and ages_s differ in length")


class PresenceChange(StrEnum):
    """A service instance's liveliness token appearing or vanishing."""

    APPEARED = "appeared"
    VANISHED = "vanished"


@dataclass(frozen=True, slots=True)
class ServicePresence(Message):
    """A service instance came or went, as the dashboard saw its liveliness token; written into the
    recording (never published) so that a review can show when services appeared and vanished."""

    service: str = _spec("str", "service name (planner, follower, mocap, radio, dashboard)")
    instance: str = _spec("str", "its instance name")
    change: str = _spec("enum", "what happened to its token", choices=tuple(PresenceChange))

    TYPE: ClassVar[str] = "ServicePresence"
    MAX_BYTES: ClassVar[int] = 2048


MAX_INPUT_TOPICS = 8
"""A service measures the timeliness of at most this many input topics."""


@dataclass(frozen=True, slots=True)
class ServiceStatus(Message):
    """A service's counters, the answer of its status queryable."""

    service: str = _spec("str", "service name")
    instance: str = _spec("str", "instance name")
    msgs_in: int = _spec("uint", "valid messages received")
    msgs_out: int = _spec("uint", "messages published")
    bad_inputs: int = _spec("uint", "malformed or oversized messages dropped")
    stale_inputs: int = _spec("uint", "messages dropped for their stamp (too old, ahead of this clock, out of "
                                      "order) or for what they claim (a pole moving too fast)")
    dropped_inputs: int = _spec("uint", "messages dropped unread because an inbox was full (count or bytes)")
    loop_overruns: int = _spec("uint", "control loop iterations that missed their deadline")
    uptime_s: float = _spec("float", "time since the service started [s]", 1e9)
    waiting_for: str = _spec("str", "what keeps the service from being ready, in its own words (empty once ready)")
    clock_skew_s: float = _spec("float", "largest sender clock offset this service corrects for (smallest delay "
                                         "of a key, shared/freshness.py) [s]", 1e9)
    input_topics: tuple[str, ...] = _spec("str_list", "inputs whose timeliness is measured (shared/latency.py), "
                                                      "e.g. setpoint, pose, leader")
    latency_p50_s: tuple[float, ...] = _spec("float_list", "per input topic: median stamp-to-arrival latency over "
                                                           "the last 2 s [s, this host's clock]", 1e9)
    latency_p99_s: tuple[float, ...] = _spec("float_list", "per input topic: 99th percentile of that [s]", 1e9)
    latency_max_s: tuple[float, ...] = _spec("float_list", "per input topic: the largest of that [s]", 1e9)
    late_inputs: tuple[int, ...] = _spec("uint_list", "per input topic: messages arrived over 20 ms after their "
                                                      "stamp, since the start")
    lost_inputs: tuple[int, ...] = _spec("uint_list", "per input topic: messages lost on the way (gaps in seq, "
                                                      "less those the inbox replaced unread), since the start")
    gap_max_s: tuple[float, ...] = _spec("float_list", "per input topic: the longest time between two arrivals on "
                                                       "one key over the last 2 s [s]", 1e9)

    TYPE: ClassVar[str] = "ServiceStatus"
    MAX_BYTES: ClassVar[int] = 4096

    def _check(self) -> None:
        lists = (self.latency_p50_s, self.latency_p99_s, self.latency_max_s, self.late_inputs, self.lost_inputs,
                 self.gap_max_s)
        if any(len(x) != len(self.input_topics) for x in lists):
            raise DecodeError("input_topics and the latency, late and lost lists differ in length")
        if len(self.input_topics) > MAX_INPUT_TOPICS:
            raise DecodeError(f"more than {MAX_INPUT_TOPICS} input topics")


ALL_TYPES: tuple[type[Message], ...] = (
    LeaderState, LeaderPath, Pose, MocapFrame, Setpoint, SetpointBatch, DroneStatus, Link, ObstaclePose, Command,
    SimTruth, MocapStatus, ServiceStatus, ServicePresence, Estimate,
)

M = TypeVar("M", bound=Message)


@functools.cache
def _field_order(cls: type[Message]) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


@functools.cache
def _field_names(cls: type[Message]) -> frozenset[str]:
    return frozenset(_field_order(cls))


@functools.cache
def _row_fields(cls: type) -> tuple[tuple[str, int], ...]:
    """``cls``'s fields carried as float64 blocks, with their row widths."""
    return tuple((f.name, ROW_WIDTHS[f.metadata["kind"]]) for f in dataclasses.fields(cls)
                 if f.metadata["kind"] in ROW_WIDTHS)


def to_dict(msg: Message) -> dict[str, Any]:
    """Field name -> value (lists stay tuples): what ``dataclasses.asdict`` gives for these flat messages,
    without its deep copy (docs/speed.md, "Choices in the code")."""
    return {name: getattr(msg, name) for name in _field_order(type(msg))}


def encode(msg: Message) -> bytes:
    """Serialise ``msg`` to its msgpack wire form (rows as float64 blocks)."""
    body = {"v": SCHEMA_VERSION, **to_dict(msg)}
    for name, _ in _row_fields(type(msg)):
        body[name] = body[name].astype(_ROW_DTYPE, copy=False).tobytes()
    return msgpack.packb(body, use_bin_type=True)


class OversizeError(DecodeError):
    """A payload longer than its type's ``MAX_BYTES``: refused before it is unpacked."""


def check_size(cls: type[Message], size: int) -> None:
    """Raise :class:`OversizeError` if a ``cls`` payload of ``size`` bytes is too long to be valid."""
    if size > cls.MAX_BYTES:
        raise OversizeError(f"{size} bytes, more than the {cls.MAX_BYTES} a {cls.TYPE} may have")


def decode(cls: type[M], payload: bytes) -> M:
    """Parse and validate ``payload`` as a ``cls``; raise :class:`DecodeError` on anything wrong.

    The size is checked before unpacking, msgpack's own length limits bound every string, list and
    map inside, and a field the type does not have is an error (so is a missing one)."""
    check_size(cls, len(payload))
    try:
        body = msgpack.unpackb(payload, raw=False, strict_map_key=True, use_list=False,
                               max_str_len=MAX_STRING * 4, max_bin_len=len(payload) if _row_fields(cls) else 0,
                               max_ext_len=0, max_array_len=MAX_LIST, max_map_len=MAX_MAP_KEYS)
    except Exception as exc:  # msgpack raises several unrelated types on garbage
        raise DecodeError(f"not msgpack ({type(exc).__name__})") from None
    if not isinstance(body, dict):
        raise DecodeError(f"expected a map, got {type(body).__name__}")
    version = body.get("v")
    if version not in READABLE_VERSIONS or isinstance(version, bool):
        raise DecodeError(f"schema version {version!r}, expected {SCHEMA_VERSION} (or 1)")
    names = _field_names(cls)
    unknown = [k for k in body if k != "v" and k not in names]
    if unknown:
        raise DecodeError(f"unknown field {str(unknown[0])[:40]!r} in a {cls.TYPE}")
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name not in body:
            raise DecodeError(f"missing field {f.name!r}")
        values[f.name] = _validate(f.name, body[f.name], f.metadata, version)
    msg = cls(**values)
    check = getattr(msg, "_check", None)
    if check is not None:
        check()
    return msg


def _number(name: str, value: Any, limit: float | None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DecodeError(f"{name}: expected a number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise DecodeError(f"{name}: not finite")
    if limit is not None and abs(value) > limit:
        raise DecodeError(f"{name}: magnitude {value:g} exceeds {limit:g}")
    return value


def _vector(name: str, value: Any, size: int, limit: float | None) -> tuple[float, ...]:
    if not isinstance(value, (tuple, list)) or len(value) != size:
        raise DecodeError(f"{name}: expected {size} numbers")
    return tuple(_number(f"{name}[{i}]", x, limit) for i, x in enumerate(value))


def _string(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise DecodeError(f"{name}: expected a string, got {type(value).__name__}")
    if len(value) > MAX_STRING:
        raise DecodeError(f"{name}: longer than {MAX_STRING} characters")
    return value


def _list(name: str, value: Any) -> tuple[Any, ...]:
    if not isinstance(value, (tuple, list)):
        raise DecodeError(f"{name}: expected a list, got {type(value).__name__}")
    if len(value) > MAX_LIST:
        raise DecodeError(f"{name}: more than {MAX_LIST} items")
    return tuple(value)


_FAST_LIST_KINDS = frozenset({"str_list", "float_list", "vec3_list", "quat_list"})
_ROW_SIZES = {"vec3_list": 3, "quat_list": 4}


def _floats_fine(values: Any, limit: float | None) -> bool:
    """True if every item of ``values`` is a float (not an int, a bool or anything else), finite and within
    ``limit``; a few C-level passes instead of a Python call per number."""
    if set(map(type, values)) != {float} or not math.isfinite(sum(values)):  # a NaN or an infinity makes the
        return False  # sum one; finite values whose sum overflows go to the item-by-item check, which takes them
    return limit is None or max(map(abs, values)) <= limit


def _list_fast(kind: str, value: Any, limit: float | None) -> bool:
    """True if a list field's ``value`` is certainly valid as it stands (the common case: a well-formed
    message from our own encoder); False sends it to the item-by-item check, which names the fault or
    converts integers to floats."""
    if type(value) is not tuple or not value or len(value) > MAX_LIST:
        return False
    if kind == "str_list":
        return set(map(type, value)) == {str} and max(map(len, value)) <= MAX_STRING
    if kind == "float_list":
        return _floats_fine(value, limit)
    size = _ROW_SIZES.get(kind)
    if size is None or set(map(type, value)) != {tuple} or set(map(len, value)) != {size}:
        return False
    return _floats_fine(tuple(itertools.chain.from_iterable(value)), limit)


_V1_ROW_KINDS = {"vec3_rows": "vec3_list", "quat_rows": "quat_list", "float_rows": "float_list"}
"""How version 1 carried each row kind."""


def _rows(name: str, value: Any, width: int, limit: float | None) -> np.ndarray:
    """A float64 block: whole rows, every number finite and within ``limit``; a read-only array."""
    if type(value) is not bytes:
        raise DecodeError(f"{name}: expected a block of float64 (msgpack bin), got {type(value).__name__}")
    if len(value) % (8 * width):
        raise DecodeError(f"{name}: {len(value)} bytes are not whole rows of {width} float64")
    rows = np.frombuffer(value, dtype=_ROW_DTYPE)
    if len(rows) > MAX_LIST * width:
        raise DecodeError(f"{name}: more than {MAX_LIST} rows")
    if not np.isfinite(rows).all():
        raise DecodeError(f"{name}: not finite")
    if limit is not None and rows.size and float(np.abs(rows).max()) > limit:
        raise DecodeError(f"{name}: magnitude {float(np.abs(rows).max()):g} exceeds {limit:g}")
    rows = rows.astype(np.float64, copy=False)  # native byte order (the same array on a little-endian host)
    rows.flags.writeable = False
    return rows if width == 1 else rows.reshape(-1, width)


def _validate(name: str, value: Any, meta: Any, version: int = SCHEMA_VERSION) -> Any:
    kind, limit = meta["kind"], meta["limit"]
    if kind in ROW_WIDTHS:
        if version == 1:  # a recording made before rows were blocks: checked as the lists they were
            return as_rows(_validate(name, value, {**meta, "kind": _V1_ROW_KINDS[kind]}, version), ROW_WIDTHS[kind])
        return _rows(name, value, ROW_WIDTHS[kind], limit)
    if kind in _FAST_LIST_KINDS and _list_fast(kind, value, limit):
        return value
    if kind == "uint":
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_INT:
            raise DecodeError(f"{name}: expected an integer in [0, 2^63)")
        return value
    if kind == "float":
        return _number(name, value, limit)
    if kind == "vec3":
        return _vector(name, value, 3, limit)
    if kind == "quat":
        return _vector(name, value, 4, limit)
    if kind == "str":
        return _string(name, value)
    if kind == "enum":
        text = _string(name, value)
        if text not in meta["choices"]:
            raise DecodeError(f"{name}: {text!r} is not one of {', '.join(meta['choices'])}")
        return text
    if kind == "str_list":
        return tuple(_string(f"{name}[{i}]", x) for i, x in enumerate(_list(name, value)))
    if kind == "vec3_list":
        return tuple(_vector(f"{name}[{i}]", x, 3, limit) for i, x in enumerate(_list(name, value)))
    if kind == "quat_list":
        return tuple(_vector(f"{name}[{i}]", x, 4, limit) for i, x in enumerate(_list(name, value)))
    if kind == "float_list":
        return tuple(_number(f"{name}[{i}]", x, limit) for i, x in enumerate(_list(name, value)))
    if kind == "uint_list":
        item = {"kind": "uint", "limit": None}
        return tuple(_validate(f"{name}[{i}]", x, item) for i, x in enumerate(_list(name, value)))
    if kind == "enum_list":
        items = tuple(_string(f"{name}[{i}]", x) for i, x in enumerate(_list(name, value)))
        wrong = [x for x in items if x not in meta["choices"]]
        if wrong:
            raise DecodeError(f"{name}: {wrong[0]!r} is not one of {', '.join(meta['choices'])}")
        return items
    raise AssertionError(f"unknown field kind {kind}")


_JSON_KINDS: dict[str, dict[str, Any]] = {
    "uint": {"type": "integer", "minimum": 0},
    "float": {"type": "number"},
    "vec3": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
    "quat": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4},
    "str": {"type": "string", "maxLength": MAX_STRING},
    "enum": {"type": "string"},
    "str_list": {"type": "array", "items": {"type": "string"}},
    "vec3_list": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
    "float_list": {"type": "array", "items": {"type": "number"}},
    "quat_list": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
    "uint_list": {"type": "array", "items": {"type": "integer", "minimum": 0}},
    "vec3_rows": {"type": "string", "contentEncoding": "binary",
                  "contentMediaType": "application/x-float64-le; rows of 3, row-major"},
    "quat_rows": {"type": "string", "contentEncoding": "binary",
                  "contentMediaType": "application/x-float64-le; rows of 4, row-major"},
    "float_rows": {"type": "string", "contentEncoding": "binary",
                   "contentMediaType": "application/x-float64-le"},
    "enum_list": {"type": "array", "items": {"type": "string"}},
}


def json_schema(cls: type[Message]) -> dict[str, Any]:
    """JSON schema of ``cls``'s wire map (what the MCAP recorder registers)."""
    props: dict[str, Any] = {"v": {"const": SCHEMA_VERSION, "description": "schema version"}}
    for f in dataclasses.fields(cls):
        prop = dict(_JSON_KINDS[f.metadata["kind"]], description=f.metadata["doc"])
        if f.metadata["choices"] and f.metadata["kind"] == "enum_list":
            prop["items"] = {"type": "string", "enum": list(f.metadata["choices"])}
        elif f.metadata["choices"]:
            prop["enum"] = list(f.metadata["choices"])
        props[f.name] = prop
    return {
        "title": f"swarmpath.{cls.TYPE}",
        "description": (cls.__doc__ or "").strip(),
        "type": "object",
        "properties": props,
        "required": ["v", *[f.name for f in dataclasses.fields(cls)]],
    }


def json_schema_bytes(cls: type[Message]) -> bytes:
    """``json_schema(cls)`` serialised, for MCAP."""
    return json.dumps(json_schema(cls), sort_keys=True).encode()
