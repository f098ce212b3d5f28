"""Looking back on one recording: an index built once from the file, asked for the swarm at a moment, the
events, and time series. Pure: no Zenoh, no HTTP (``api/review.py`` serves it).

Times are seconds since the recording's first message (``t``); every record is placed at its receipt time
(the recorder's clock), so the swarm at ``t`` is what the dashboard would have shown then. Poses and setpoints
are kept as arrays per drone (``review_rows``), statuses and links (about one a second each) as messages;
reading the file once costs what ``swarmpath report`` costs, a question afterwards a binary search.

It reads per-drone keys and swarm-wide frames and batches alike, and recordings of schema version 1.
"""

from __future__ import annotations

import bisect
import dataclasses
import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from services.dashboard.review_rows import RowLog, closest_pairs
from shared import messages as m
from shared.keys import Keys
from shared.mcap_reader import RecordingError, read_records, recorded_scenario
from shared.scenario import Scenario, ScenarioError
from shared.units import NS_PER_S

DEFAULT_POINTS = 2000
"""Points a series is decimated to by default (each bucket keeps its minimum and its maximum)."""
TRAIL_S = 2.0
TRAIL_POINTS = 20
"""A drone's trail at a moment: its positions over the last ``TRAIL_S`` [s], at most this many."""
SPEED_SPAN_S = 0.05
"""Speed is measured over poses at least this far apart [s]: mocap noise over 10 ms would swamp it."""
MAX_ID_LISTS = 64
"""Distinct id lists (one per mocap bridge or follower process, as a rule) whose indices are remembered."""
EVENT_KINDS = ("safety", "command", "takeoff", "landing", "landed", "mocap", "service")


class ReviewError(ValueError):
    """A recording that cannot be reviewed (not MCAP, no scenario stored, no drone seen), or a bad question."""


@dataclass
class _Stream:
    """Samples of one quantity over time: receipt times [s] and rows (arrays) or messages (lists)."""

    t: list[float] = field(default_factory=list)
    rows: list[Any] = field(default_factory=list)

    def at(self, t: float) -> Any | None:
        """The last sample received at or before ``t``, or None."""
        i = bisect.bisect_right(self.t, t) - 1
        return self.rows[i] if i >= 0 else None


@dataclass(frozen=True)
class Event:
    t: float
    drone: str
    kind: str
    text: str


def _scenario(path: Path) -> tuple[Scenario, str]:
    if not path.is_file():
        raise ReviewError(f"{path.name}: no such recording")
    try:
        scenario, namespace = recorded_scenario(path)
    except ScenarioError as exc:
        raise ReviewError(str(exc)) from None
    if scenario is None:
        raise ReviewError(f"{path.name}: no scenario stored in the recording")
    return scenario, namespace


class FlightIndex:
    """One recording, read once."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.scenario, namespace = _scenario(self.path)
        self.keys = Keys(namespace)
        self.drones = list(self.scenario.drone_ids)
        self._index = {d: i for i, d in enumerate(self.drones)}
        self.first_ns: int | None = None
        self.last_ns = 0
        self._poses = RowLog(len(self.drones), 3)  # position [m, world]
        self._setpoints = RowLog(len(self.drones), 6, np.float32, frames=False)  # position [m], velocity [m/s], world
        self._who: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}
        self.status = {d: _Stream() for d in self.drones}
        self.link = {d: _Stream() for d in self.drones}
        self.leader, self.path_ = _Stream(), _Stream()
        self.events: list[Event] = []
        self.latency: dict[str, _Stream] = {"setpoint": _Stream(), "pose": _Stream()}
        self._body_state: dict[str, str] = {}
        self.mission: dict[str, float | None] = {"start_s": None, "land_s": None}
        self._pairs: tuple[np.ndarray, np.ndarray, list[str]] | None = None
        try:
            for rec in read_records(self.path):
                self._take(rec.topic, rec.data, rec.log_time_ns)
        except RecordingError as exc:
            raise ReviewError(str(exc)) from None
        if self.first_ns is None:
            raise ReviewError(f"{self.path.name}: no message in the recording")
        self.events.sort(key=lambda e: e.t)
        self._poses.finish()
        self._setpoints.finish()

    @property
    def duration_s(self) -> float:
        return (self.last_ns - (self.first_ns or 0)) / NS_PER_S

    def _t(self, log_time_ns: int) -> float:
        if self.first_ns is None:
            self.first_ns = log_time_ns
        self.last_ns = max(self.last_ns, log_time_ns)
        return (log_time_ns - self.first_ns) / NS_PER_S

    def _take(self, topic: str, data: bytes, log_time_ns: int) -> None:
        cls = self.keys.message_type(topic)
        if cls is None:
            return
        try:
            msg = m.decode(cls, data)
        except m.DecodeError:
            return
        t = self._t(log_time_ns)
        parsed = self.keys.drone_topic(topic)
        drone = parsed[0] if parsed is not None and parsed[0] in self._index else None
        if isinstance(msg, m.MocapFrame):
            who, shown = self._indices(msg.ids)
            self._poses.add(t, msg.stamp_ns, who, msg.positions[shown])
            self._latency("pose", t, log_time_ns, msg.stamp_ns)
        elif isinstance(msg, m.Pose) and drone:
            self._poses.add(t, msg.stamp_ns, np.array([self._index[drone]]), np.array([msg.position]))
            self._latency("pose", t, log_time_ns, msg.stamp_ns)
        elif isinstance(msg, m.SetpointBatch):
            who, shown = self._indices(msg.ids)
            self._setpoints.add(t, msg.stamp_ns, who, np.hstack([msg.positions[shown], msg.velocities[shown]]))
            self._latency("setpoint", t, log_time_ns, msg.stamp_ns)
        elif isinstance(msg, m.Setpoint) and drone:
            self._setpoints.add(t, msg.stamp_ns, np.array([self._index[drone]]),
                                np.array([[*msg.position, *msg.velocity]]))
            self._latency("setpoint", t, log_time_ns, msg.stamp_ns)
        elif isinstance(msg, m.DroneStatus) and drone:
            self._status(t, drone, msg)
        elif isinstance(msg, m.Link) and drone:
            self.link[drone].t.append(t)
            self.link[drone].rows.append(msg)
        elif isinstance(msg, m.LeaderState):
            self.leader.t.append(t)
            self.leader.rows.append(msg)
        elif isinstance(msg, m.LeaderPath):
            self.path_.t.append(t)
            self.path_.rows.append(msg)
        elif isinstance(msg, m.Command):
            self._command(t, msg)
        elif isinstance(msg, m.MocapStatus):
            self._mocap(t, msg)
        elif isinstance(msg, m.ServicePresence):
            self.events.append(Event(t, msg.instance if msg.instance in self._index else "", "service",
                                     f"{msg.service}/{msg.instance} {msg.change}"))

    def _latency(self, kind: str, t: float, log_time_ns: int, stamp_ns: int) -> None:
        """Receipt at the recorder minus the message's stamp [s]: what the dashboard saw of the bus."""
        self.latency[kind].t.append(t)
        self.latency[kind].rows.append((log_time_ns - stamp_ns) / NS_PER_S)

    def _indices(self, ids: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """For a frame's or a batch's ids: the reviewed drones' indices, and which rows are theirs (a lab's
        frames carry the same ids every time: worked out once)."""
        found = self._who.get(ids)
        if found is None:
            shown = np.array([d in self._index for d in ids], dtype=bool)
            found = (np.array([self._index[d] for d in ids if d in self._index], dtype=np.int32), shown)
            if len(self._who) < MAX_ID_LISTS:
                self._who[ids] = found
        return found

    def _status(self, t: float, drone: str, status: m.DroneStatus) -> None:
        before = self.status[drone].rows[-1] if self.status[drone].rows else None
        self.status[drone].t.append(t)
        self.status[drone].rows.append(status)
        if status.reason.startswith(m.SAFETY_REASON_PREFIX) and (before is None or before.reason != status.reason):
            self.events.append(Event(t, drone, "safety", status.reason[len(m.SAFETY_REASON_PREFIX):]))
        if before is None or before.state == status.state:
            return
        kind = {m.DroneState.TAKING_OFF: "takeoff", m.DroneState.LANDING: "landing",
                m.DroneState.LANDED: "landed"}.get(m.DroneState(status.state))
        if kind is not None:
            self.events.append(Event(t, drone, kind, f"{drone}: {before.state} -> {status.state}"))

    def _command(self, t: float, cmd: m.Command) -> None:
        self.events.append(Event(t, "", "command", cmd.command + (f" {', '.join(cmd.drones)}" if cmd.drones else "")))
        if cmd.command == m.MissionCommand.START and self.mission["start_s"] is None:
            self.mission["start_s"] = t
        elif cmd.command in (m.MissionCommand.LAND, m.MissionCommand.ESTOP) and self.mission["start_s"] is not None \
                and self.mission["land_s"] is None:
            self.mission["land_s"] = t

    def _mocap(self, t: float, status: m.MocapStatus) -> None:
        for body, state in zip(status.bodies, status.states, strict=True):
            before = self._body_state.get(body)
            self._body_state[body] = state
            if before is not None and before != state and "vanished" in (before, state):
                text = f"body {body} vanished" if state == "vanished" else f"body {body} is back"
                self.events.append(Event(t, body if body in self._index else "", "mocap", text))

    # what the page asks

    def meta(self) -> dict[str, Any]:
        return {"name": self.path.name, "duration_s": round(self.duration_s, 3), "drones": self.drones,
                "scenario": self.scenario.name, "mission": self.mission,
                "series": sorted(self.series_names())}

    def state(self, t: float) -> dict[str, Any]:
        """The swarm at ``t`` [s], in the shape of ``/api/swarm``: per drone its latest pose, setpoint, status
        and link (each with its age [s]), the leader and its path."""
        if not 0 <= t <= self.duration_s + 1e-9:
            raise ReviewError(f"t must be within 0..{self.duration_s:.3f} s")
        drones: dict[str, dict[str, Any]] = {}
        for number, d in enumerate(self.drones):
            view: dict[str, Any] = {}
            poses = self._poses.per_drone[number]
            i = poses.last_at(t)
            if i >= 0:
                view["pose"] = {"position": poses.rows[i].tolist()}
                view["pose_age_s"] = round(t - float(poses.t[i]), 4)
                first = int(np.searchsorted(poses.t, t - TRAIL_S, side="left"))
                step = max(1, (i + 1 - first) // TRAIL_POINTS)
                view["trail"] = np.round(poses.rows[first:i + 1][::-1][::step][::-1], 3).tolist()
            setpoints = self._setpoints.per_drone[number]
            k = setpoints.last_at(t)
            if k >= 0:
                row = setpoints.rows[k].astype(float).round(5).tolist()
                view["setpoint"] = {"position": row[:3], "velocity": row[3:]}
                view["setpoint_age_s"] = round(t - float(setpoints.t[k]), 4)
            for name, stream in (("status", self.status[d]), ("link", self.link[d])):
                k = bisect.bisect_right(stream.t, t) - 1
                if k >= 0:
                    view[name] = _jsonable(m.to_dict(stream.rows[k]))
                    view[f"{name}_age_s"] = round(t - stream.t[k], 4)
            drones[d] = view
        leader = self.leader.at(t)
        path = self.path_.at(t)
        return {"t": t, "drones": drones, "leader": _jsonable(m.to_dict(leader)) if leader else None,
                "path": [list(p) for p in path.points] if path else []}

    def event_list(self) -> list[dict[str, Any]]:
        return [{"t": round(e.t, 3), **{k: v for k, v in dataclasses.asdict(e).items() if k != "t"}}
                for e in self.events]

    def series_names(self) -> list[str]:
        per_drone = [f"{kind}:{d}" for kind in ("clearance_m", "speed_mps", "tracking_error_m") for d in self.drones]
        return ["min_pair_distance_m", "setpoint_latency_s", "pose_latency_s", *per_drone]

    def series(self, name: str) -> tuple[np.ndarray, np.ndarray, list[str] | None]:
        """Series ``name``: times [s], values, and per point a label (the pair, for the pair distance)."""
        if name == "min_pair_distance_m":
            return self._pair_series()
        if name in ("setpoint_latency_s", "pose_latency_s"):
            stream = self.latency[name.split("_")[0]]
            return np.array(stream.t), np.array(stream.rows, dtype=float), None
        kind, _, drone = name.partition(":")
        if drone not in self._index or kind not in ("clearance_m", "speed_mps", "tracking_error_m"):
            raise ReviewError(f"no series {name[:80]!r} (known: min_pair_distance_m, setpoint_latency_s, "
                              "pose_latency_s, clearance_m:<drone>, speed_mps:<drone>, tracking_error_m:<drone>)")
        poses = self._poses.per_drone[self._index[drone]]
        t, pos = poses.t, poses.rows
        if kind == "clearance_m":
            centers, radii, _, _ = self.scenario.obstacle_array()
            if not len(centers) or not len(t):
                return t, np.full(len(t), np.nan), None
            gaps = np.linalg.norm(pos[:, None, :2] - centers[None], axis=2) - radii[None]
            return t, gaps.min(axis=1), None
        if kind == "speed_mps":
            return _speeds(t, pos)
        return self._tracking(drone, t, pos)

    def _pair_series(self) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """At each pose stamp every drone was seen at (as the summary measures them): the smallest distance
        between two drones [m] and which two, vectorised over frames a block at a time."""
        if self._pairs is not None:
            return self._pairs
        n = len(self.drones)
        first, second = np.triu_indices(n, k=1)
        times, frames = self._poses.complete_frames()
        if not len(first) or not len(times):
            self._pairs = (np.zeros(0), np.zeros(0), [])
            return self._pairs
        values, which = closest_pairs(frames)
        order = np.argsort(times, kind="stable")
        names = [f"{self.drones[a]}-{self.drones[b]}" for a, b in zip(first.tolist(), second.tolist(), strict=True)]
        self._pairs = (times[order], values[order], [names[k] for k in which[order].tolist()])
        return self._pairs

    def _tracking(self, drone: str, t: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, None]:
        """Distance from each setpoint to the pose received at or before it [m]."""
        setpoints = self._setpoints.per_drone[self._index[drone]]
        st, wanted = setpoints.t, setpoints.rows[:, :3].astype(np.float64)
        if not len(st) or not len(t):
            return np.zeros(0), np.zeros(0), None
        k = np.searchsorted(t, st, side="right") - 1
        seen = k >= 0
        return st[seen], np.linalg.norm(wanted[seen] - pos[k[seen]], axis=1), None


def _speeds(t: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, None]:
    """Speed [m/s] at each pose, over the span back to the first pose at least ``SPEED_SPAN_S`` earlier."""
    if len(t) < 2:
        return np.zeros(0), np.zeros(0), None
    back = np.searchsorted(t, t - SPEED_SPAN_S, side="right") - 1
    ok = (back >= 0) & (t - t[np.maximum(back, 0)] > 0)
    speed = np.linalg.norm(pos[ok] - pos[back[ok]], axis=1) / (t[ok] - t[back[ok]])
    return t[ok], speed, None


def decimate(t: np.ndarray, values: np.ndarray, labels: list[str] | None, points: int
             ) -> tuple[np.ndarray, np.ndarray, list[str] | None]:
    """At most about ``points`` points (0: all): each bucket keeps its minimum and its maximum, in time order,
    so a plot shows the true extremes (the closest approach in the plot is the recording's)."""
    if points <= 0 or len(t) <= points:
        return t, values, labels
    buckets = max(1, points // 2)
    edges = np.linspace(0, len(t), buckets + 1).astype(int)
    keep: list[int] = []
    for lo, hi in itertools.pairwise(edges.tolist()):
        if hi <= lo:
            continue
        chunk = values[lo:hi]
        finite = np.isfinite(chunk)
        if not finite.any():
            keep.append(lo)
            continue
        low = lo + int(np.nanargmin(chunk))
        high = lo + int(np.nanargmax(chunk))
        keep.extend(sorted({low, high}))
    index = np.array(keep, dtype=int)
    return t[index], values[index], [labels[k] for k in index] if labels is not None else None


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v.tolist() if isinstance(v, np.ndarray) else list(v) if isinstance(v, tuple) else v
            for k, v in d.items()}
