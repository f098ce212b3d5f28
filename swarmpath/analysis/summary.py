"""The mission summary, computed from a recording (drone positions from the recorded mocap frames, or
per-drone poses).

Shape (read by outside checks; keep it)::

    {"scenario", "method", "reached_goal", "completion_time_s",
     "drones": {id: {"path_length_m", "min_obstacle_clearance_m"}},
     "pairs": {"cf1-cf2": {"min_distance_m", "max_distance_m"}},
     "collisions", "safety_events": {id: [{"time_s", "reason"}]}, "recording"}

Path lengths are measured on samples 0.1 s apart, so that mocap noise does not inflate them.
The mission window runs from the ``start`` command to the ``land`` command (or the end of the
recording). Completion time runs from ``start`` until every drone is within
``GOAL_TOLERANCE_M`` of its goal slot. Clearance is the least horizontal distance from a
drone's centre to an obstacle's surface; a collision is a clearance under the drone radius or two
drones closer than twice it.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from shared import messages as m
from shared.freshness import COMMAND_MAX_AGE_S, FreshnessRule, SenderClocks
from shared.keys import Keys
from shared.scenario import DRONE_RADIUS_M, Scenario
from shared.units import NS_PER_S

GOAL_TOLERANCE_M = 0.2
PATH_SAMPLE_S = 0.1


@dataclass
class Trajectories:
    """Drone positions on common time stamps: times (T,) [s since start], positions (N, T, 3) [m, world]."""

    ids: list[str]
    times: np.ndarray
    positions: np.ndarray


SafetyEvents = dict[str, list[dict[str, Any]]]


COMMAND_RULE = FreshnessRule(max_age_s=COMMAND_MAX_AGE_S)
MESSAGE_RULE = FreshnessRule()


def acted_on(msg: m.Message, log_time_ns: int, rule: FreshnessRule = MESSAGE_RULE, skew_ns: int = 0) -> bool:
    """Whether a receiver would have acted on ``msg``, recorded at ``log_time_ns`` (its sender's clock
    ``skew_ns`` from the recorder's): a recording keeps what was on the bus, stale and future-stamped
    messages too, and the summary reads only what counted."""
    return rule.problem(msg.stamp_ns + skew_ns, log_time_ns) is None


class _MissionReader:
    """Reads one recording's records in order: the mission window from the commands, the drones' safety
    reasons from their statuses, their positions from frames and per-drone poses; each message judged as
    its receivers judged it (on the recorder's clock, per sender)."""

    def __init__(self, scenario: Scenario, keys: Keys) -> None:
        self.keys = keys
        self.ids = list(scenario.drone_ids)
        self.frames: dict[int, dict[str, tuple[float, ...]]] = defaultdict(dict)
        self.start_ns: int | None = None
        self.land_ns: int | None = None
        self.reasons: dict[str, list[tuple[int, str]]] = {d: [] for d in scenario.drone_ids}
        self.clocks = SenderClocks()

    def _skew(self, topic: str, msg: m.Message, log_time_ns: int) -> int:
        return self.clocks.skew_ns(topic, msg.stamp_ns, log_time_ns)

    def read(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Take one record (a payload no message decodes from is passed over)."""
        try:
            if topic == self.keys.cmd:
                self._command(topic, m.decode(m.Command, data), log_time_ns)
                return
            parsed = self.keys.drone_topic(topic)
            if parsed is not None and parsed[1] == "status" and parsed[0] in self.reasons:
                self._status(parsed[0], topic, m.decode(m.DroneStatus, data), log_time_ns)
            elif parsed is None and topic.endswith("/frame"):
                self._poses(topic, m.decode(m.MocapFrame, data).poses(), log_time_ns)
            elif parsed is not None and parsed[1] == "pose":  # per-drone poses (mocap --per-drone-poses)
                self._poses(topic, [(parsed[0], m.decode(m.Pose, data))], log_time_ns)
        except m.DecodeError:
            return

    def _command(self, topic: str, cmd: m.Command, log_time_ns: int) -> None:
        if not acted_on(cmd, log_time_ns, COMMAND_RULE, self._skew(topic, cmd, log_time_ns)):
            return
        if cmd.command == m.MissionCommand.START and self.start_ns is None:
            self.start_ns = cmd.stamp_ns
        elif cmd.command in (m.MissionCommand.LAND, m.MissionCommand.ESTOP) and self.start_ns is not None \
                and self.land_ns is None:
            self.land_ns = cmd.stamp_ns

    def _status(self, drone_id: str, topic: str, status: m.DroneStatus, log_time_ns: int) -> None:
        if not acted_on(status, log_time_ns, skew_ns=self._skew(topic, status, log_time_ns)):
            return
        seen = self.reasons[drone_id]
        if status.reason.startswith(m.SAFETY_REASON_PREFIX) and (not seen or seen[-1][1] != status.reason):
            seen.append((status.stamp_ns, status.reason))

    def _poses(self, topic: str, poses: list[tuple[str, m.Pose]], log_time_ns: int) -> None:
        for drone_id, pose in poses:
            if acted_on(pose, log_time_ns, skew_ns=self._skew(topic, pose, log_time_ns)):
                self.frames[pose.stamp_ns][drone_id] = pose.position

    def result(self) -> tuple[Trajectories, int | None, SafetyEvents]:
        """The positions of the stamps at which every drone was seen, in the mission window; the events."""
        ids, frames, start_ns, land_ns = self.ids, self.frames, self.start_ns, self.land_ns
        stamps = sorted(s for s, frame in frames.items() if all(d in frame for d in ids))
        if start_ns is not None:
            stamps = [s for s in stamps if s >= start_ns and (land_ns is None or s <= land_ns)]
        positions = np.array([[frames[s][d] for s in stamps] for d in ids], dtype=float).reshape(
            len(ids), len(stamps), 3)
        origin = start_ns if start_ns is not None else (stamps[0] if stamps else 0)
        times = (np.array(stamps, dtype=np.int64) - origin) / NS_PER_S
        events = {d: [{"time_s": round((t - origin) / NS_PER_S, 3), "reason": r[len(m.SAFETY_REASON_PREFIX):]}
                      for t, r in seen] for d, seen in self.reasons.items()}
        return Trajectories(ids, times, positions), start_ns, events


def load_mission(path: str | Path, scenario: Scenario,
                 namespace: str = "swarm") -> tuple[Trajectories, int | None, SafetyEvents]:
    """Trajectories in the mission window, the start command's stamp [ns] (None if never started),
    and each drone's safety events (status reasons from the radio bridge's safety rules)."""
    from shared.mcap_reader import read_records  # here: an offline experiment never reads a recording

    reader = _MissionReader(scenario, Keys(namespace))
    for rec in read_records(path):
        reader.read(rec.topic, rec.data, rec.log_time_ns)
    return reader.result()


def _path_samples(times: np.ndarray) -> np.ndarray:
    """Indices of samples at least ``PATH_SAMPLE_S`` apart (and the last one): path lengths measured
    on them do not grow with mocap noise (0.5 mm per 10 ms frame would add about 5% at 0.4 m/s)."""
    if not len(times):
        return np.zeros(0, dtype=int)
    keep, last = [0], times[0]
    for k in range(1, len(times)):
        if times[k] - last >= PATH_SAMPLE_S - 1e-9:
            keep.append(k)
            last = times[k]
    if keep[-1] != len(times) - 1:
        keep.append(len(times) - 1)
    return np.array(keep)


def summarize(traj: Trajectories, scenario: Scenario, method: str = "swarmpath",
              recording: str | None = None, started: bool = True,
              safety_events: SafetyEvents | None = None) -> dict[str, Any]:
    """The summary of ``traj`` (see the module docstring)."""
    pos = traj.positions
    n, t = pos.shape[0], pos.shape[1]
    drones: dict[str, dict[str, float | None]] = {}
    centers, radii, _, _ = scenario.obstacle_array()
    collisions = 0
    sampled = _path_samples(traj.times)
    for i, drone_id in enumerate(traj.ids):
        steps = np.linalg.norm(np.diff(pos[i, sampled], axis=0), axis=1) if len(sampled) > 1 else np.zeros(0)
        clearance = None
        if len(centers) and t:
            gaps = np.linalg.norm(pos[i, :, None, :2] - centers[None], axis=2) - radii[None]
            clearance = float(gaps.min())
            collisions += int(np.any(gaps.min(axis=1) < DRONE_RADIUS_M))
        drones[drone_id] = {"path_length_m": round(float(steps.sum()), 4),
                            "min_obstacle_clearance_m": None if clearance is None else round(clearance, 4)}
    pairs: dict[str, dict[str, float]] = {}
    for i in range(n if t else 0):  # no sample (a run stopped as it started): no distance, no collision
        for j in range(i + 1, n):
            dist = np.linalg.norm(pos[i] - pos[j], axis=1)
            pairs[f"{traj.ids[i]}-{traj.ids[j]}"] = {"min_distance_m": round(float(dist.min()), 4),
                                                     "max_distance_m": round(float(dist.max()), 4)}
            collisions += int(np.any(dist < 2 * DRONE_RADIUS_M))
    completion = None
    if started and t:
        error = np.linalg.norm(pos - scenario.goal_slots()[:, None, :], axis=2).max(axis=0)
        arrived = np.flatnonzero(error <= GOAL_TOLERANCE_M)
        if len(arrived):
            completion = round(float(traj.times[arrived[0]]), 3)
    return {
        "scenario": scenario.name,
        "method": method,
        "reached_goal": completion is not None,
        "completion_time_s": completion,
        "drones": drones,
        "pairs": pairs,
        "collisions": collisions,
        "safety_events": safety_events or {d: [] for d in traj.ids},
        "recording": recording,
    }


def summarize_recording(path: str | Path, scenario: Scenario, namespace: str = "swarm",
                        method: str = "swarmpath") -> dict[str, Any]:
    """Load ``path`` and summarise it."""
    traj, start_ns, events = load_mission(path, scenario, namespace)
    return summarize(traj, scenario, method, str(path), started=start_ns is not None, safety_events=events)


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as a few human-readable lines."""
    outcome = "reached the goal" if summary["reached_goal"] else "did NOT reach the goal"
    if summary["completion_time_s"] is not None:
        outcome += f" in {summary['completion_time_s']:.1f} s"
    lines = [f"scenario {summary['scenario']}: {outcome}, {summary['collisions']} collision(s)"]
    for drone_id, d in summary["drones"].items():
        clearance = d["min_obstacle_clearance_m"]
        lines.append(f"  {drone_id}: path {d['path_length_m']:.2f} m, min clearance "
                     + ("n/a" if clearance is None else f"{clearance:.3f} m"))
    if summary["pairs"]:
        lo = min(p["min_distance_m"] for p in summary["pairs"].values())
        hi = max(p["max_distance_m"] for p in summary["pairs"].values())
        lines.append(f"  pair distances: {lo:.2f} .. {hi:.2f} m")
    for drone_id, events in summary.get("safety_events", {}).items():
        for e in events:
            lines.append(f"  {drone_id} safety at {e['time_s']:.1f} s: {e['reason']}")
    if "timing" in summary:
        lines.append(format_timing(summary["timing"]))
    lines.append(f"  recording: {summary['recording']}")
    return "\n".join(lines)


def format_timing(timing: dict[str, float | int]) -> str:
    """One summary line, in ms."""
    if not timing.get("statuses"):
        return "  timing at the radio bridge: no status answered"
    return (f"  timing at the radio bridge (worst 2 s): setpoint p99 {1e3 * timing['setpoint_latency_p99_s']:.1f} ms, "
            f"pose p99 {1e3 * timing['pose_latency_p99_s']:.1f} ms, longest gap "
            f"{1e3 * max(timing['setpoint_gap_max_s'], timing['pose_gap_max_s']):.0f} ms")

