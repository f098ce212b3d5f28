"""Reading a recording the plain way, to check what the tools make of it."""

from __future__ import annotations

from pathlib import Path

from shared import messages as m
from shared.keys import Keys
from shared.mcap_reader import read_records

KEYS = Keys("swarm")


def last_frame_positions(record: Path, t: float) -> dict[str, tuple[float, ...]]:
    """Each drone's position in the last frame received at or before ``t`` [s since the first message]."""
    first, found = None, {}
    for rec in read_records(record):
        first = rec.log_time_ns if first is None else first
        if (rec.log_time_ns - first) / 1e9 > t:
            break
        if rec.topic.endswith("/frame"):  # a live run's frames, or an offline run's per-drone poses
            found.update((d, pose.position) for d, pose in m.decode(m.MocapFrame, rec.data).poses())
        elif (parsed := KEYS.drone_topic(rec.topic)) is not None and parsed[1] == "pose":
            found[parsed[0]] = m.decode(m.Pose, rec.data).position
    return found
