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


def load_mission(path: str | Path, scenario: Scenario,
                 namespace: str = "swarm") -> tuple[Trajectories, int | None, SafetyEvents]:
    """Trajectories in the mission window, the start command's stamp [ns] (None if never started),
    and each drone's safety events (status reasons from the radio bridge's safety rules)."""
    keys = Keys(namespace)
    frames: dict[int, dict[str, tuple[float, ...]]] = defaultdict(dict)
    start_ns: int | None = None
    land_ns: int | None = None
    reasons: dict[str, list[tuple[int, str]]] = {d: [] for d in scenario.drone_ids}
    from shared.mcap_reader import read_records  # here: an offline experiment never reads a recording

    clocks = SenderClocks()  # judged as the receivers judged them: on the recorder's clock, per sender
    for rec in read_records(path):
        if rec.topic == keys.cmd:
            try:
                cmd = m.decode(m.Command, rec.data)
            except m.DecodeError:
                continue
            skew = clocks.skew_ns(rec.topic, cmd.stamp_ns, rec.log_time_ns)
            if not acted_on(cmd, rec.log_time_ns, COMMAND_RULE, skew):
                continue
            if cmd.command == "start" and start_ns is None:
                start_ns = cmd.stamp_ns
            elif cmd.command in ("land", "estop") and start_ns is not None and land_ns is None:
                land_ns = cmd.stamp_ns
            continue
        parsed = keys.drone_topic(rec.topic)
        if parsed is not None and parsed[1] == "status" and parsed[0] in reasons:
            try:
                status = m.decode(m.DroneStatus, rec.data)
            except m.DecodeError:
                continue
            if not acted_on(status, rec.log_time_ns, skew_ns=clocks.skew_ns(rec.topic, status.stamp_ns,
                                                                              rec.log_time_ns)):
                continue
            seen = reasons[parsed[0]]
            if status.reason.startswith(m.SAFETY_REASON_PREFIX) and (not seen or seen[-1][1] != status.reason):
                seen.append((status.stamp_ns, status.reason))
            continue
        if parsed is None and rec.topic.endswith("/frame"):
            try:
                frame = m.decode(m.MocapFrame, rec.data)
            except m.DecodeError:
                continue
            poses = frame.poses()
        elif parsed is not None and parsed[1] == "pose":  # per-drone poses (mocap --per-drone-poses)
            try:
                poses = [(parsed[0], m.decode(m.Pose, rec.data))]
            except m.DecodeError:
                continue
        else:
            continue
        for drone_id, pose in poses:
            if acted_on(pose, rec.log_time_ns, skew_ns=clocks.skew_ns(rec.topic, pose.stamp_ns, rec.log_time_ns)):
                frames[pose.stamp_ns][drone_id] = pose.position
    ids = list(scenario.drone_ids)
    stamps = sorted(s for s, frame in frames.items() if all(d in frame for d in ids))
    if start_ns is not None:
        stamps = [s for s in stamps if s >= start_ns and (land_ns is None or s <= land_ns)]
    positions = np.array([[frames[s][d] for s in stamps] for d in ids], dtype=float).reshape(len(ids), len(stamps), 3)
    origin = start_ns if start_ns is not None else (stamps[0] if stamps else 0)
    times = (np.array(stamps, dtype=np.int64) - origin) / NS_PER_S
    events = {d: [{"time_s": round((t - origin) / NS_PER_S, 3), "reason": r[len(m.SAFETY_REASON_PREFIX):]}
                  for t, r in seen] for d, seen in reasons.items()}
    return Trajectories(ids, times, positions), start_ns, events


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

