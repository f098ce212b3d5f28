"""``swarmpath export-rosbag IN.mcap OUTDIR``: a recording as a rosbag2 bag that ``ros2 bag play``, ``ros2 bag
info`` and Foxglove read: MCAP storage in the ``ros2`` profile (CDR messages, ``ros2msg`` schemas,
``offered_qos_profiles`` in each channel's metadata) and rosbag2's ``metadata.yaml`` (version 9, as Jazzy
writes it).

The topics are the live ROS 2 bridge's (``/swarmpath/poses``, ``/swarmpath/<id>/pose``, markers, diagnostics,
...): the recording is fed, in its order, through the same core (services/ros2_bridge/core.py) and written in
the same CDR (services/ros2_bridge/cdr.py), each message logged at its record's time. Needs ROS 2's message
definitions (``swarmpath[ros2]``), which the bag carries as its schemas. An offline run's recording (a pose per
drone, not frames) gets one PoseArray for the poses of one stamp.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from services.ros2_bridge.cdr import SERIALISERS
from services.ros2_bridge.core import Ros2BridgeCore
from services.ros2_bridge.mapping import TOPICS, Qos, qos_of, topic_name
from shared import messages as m
from shared.keys import Keys
from shared.mcap_reader import RecordingError, decoded_records
from shared.ros2 import ros2_missing
from shared.scenario import ScenarioError
from swarmpath.analysis.report import scenario_of

BAG_VERSION = 9
ROS_DISTRO = "jazzy"
SEPARATOR = "=" * 80
BUILTIN_TYPES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
                 "uint32", "int64", "uint64", "string", "wstring"}
INFINITE = {"sec": 9223372036, "nsec": 854775807}
"""rmw's "no deadline / lifespan / lease" as rosbag2 writes it."""


def qos_profile(qos: Qos) -> dict[str, Any]:
    """A topic's offered QoS as rosbag2 (version 9) writes it."""
    return {"history": "keep_last", "depth": qos.depth, "reliability": str(qos.reliability),
            "durability": str(qos.durability), "deadline": dict(INFINITE), "lifespan": dict(INFINITE),
            "liveliness": "automatic", "liveliness_lease_duration": dict(INFINITE),
            "avoid_ros_namespace_conventions": False}  # copies: YAML would write one as an alias of another


def message_prefixes() -> list[str]:
    """Where ROS 2's packages are installed: a sourced ROS 2's ``AMENT_PREFIX_PATH``, then this environment (the
    wheels put their ``share/`` under it)."""
    return [*filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)), sys.prefix]


def message_definition(type_name: str) -> str:
    """``pkg/msg/Type``'s definition in rosbag2's ``ros2msg`` form: its ``.msg`` text, then each type it uses,
    depth first, once each, after a separator line and ``MSG: pkg/Type``."""
    def text_of(pkg: str, name: str) -> str:
        for prefix in message_prefixes():
            path = Path(prefix) / "share" / pkg / "msg" / f"{name}.msg"
            if path.is_file():
                return path.read_text()
        raise RecordingError(f"no definition of {pkg}/msg/{name} found (is swarmpath[ros2] installed?)")

    def uses(pkg: str, text: str) -> list[tuple[str, str]]:
        """The message types ``text``'s fields use (a constant, ``TYPE NAME=VALUE``, uses none)."""
        found = []
        for raw in text.splitlines():
            line = raw.split("#", 1)[0].strip()
            words = line.split()
            if len(words) < 2 or "=" in line:
                continue
            kind = re.sub(r"\[.*\]$", "", words[0]).split("<=")[0]
            if kind not in BUILTIN_TYPES:
                dep_pkg, _, dep = kind.rpartition("/")
                found.append((dep_pkg or pkg, dep))
        return found

    pkg, _, name = type_name.replace("/msg/", "/").partition("/")
    root = text_of(pkg, name)
    parts, seen, stack = [root.rstrip("\n")], set(), list(reversed(uses(pkg, root)))
    while stack:
        dep_pkg, dep = stack.pop()
        if (dep_pkg, dep) in seen:
            continue
        seen.add((dep_pkg, dep))
        text = text_of(dep_pkg, dep)
        parts.append(f"{SEPARATOR}\nMSG: {dep_pkg}/{dep}\n{text.rstrip(chr(10))}")
        stack.extend(reversed(uses(dep_pkg, text)))
    return "\n".join(parts) + "\n"


class _PoseGroups:
    """An offline run's per-drone poses gathered into frames: the poses of one stamp, in a row, are one frame."""

    def __init__(self) -> None:
        self.stamp: int | None = None
        self.poses: dict[str, m.Pose] = {}

    def add(self, drone_id: str, pose: m.Pose) -> m.MocapFrame | None:
        """The frame completed by a pose of a new stamp, if any."""
        done = self.flush() if self.stamp is not None and pose.stamp_ns != self.stamp else None
        self.stamp = pose.stamp_ns
        self.poses[drone_id] = pose
        return done

    def flush(self) -> m.MocapFrame | None:
        if not self.poses or self.stamp is None:
            return None
        ids = tuple(self.poses)
        frame = m.MocapFrame(stamp_ns=self.stamp, seq=0, ids=ids,
                             positions=np.array([self.poses[d].position for d in ids]),
                             orientations=np.array([self.poses[d].orientation for d in ids]))
        self.poses = {}
        return frame


def _records(src: Path, core: Ros2BridgeCore, keys: Keys):
    """(log time [ns], Out) for every message the live bridge would have published, in the recording's order."""
    groups = _PoseGroups()
    for rec, msg in decoded_records(src, keys):
        if isinstance(msg, m.Pose):  # an offline run's: one PoseArray for the poses of one stamp
            frame = groups.add(keys.name_in(rec.topic), msg)
            outs = core.frame(frame) if frame is not None else []
        else:
            outs = core.take(msg, rec.topic, keys.drone_in(rec.topic))
        for out in [*outs, *core.tick(rec.log_time_ns)]:
            yield rec.log_time_ns, out
    last = groups.flush()
    if last is not None:
        for out in core.frame(last):
            yield last.stamp_ns, out


def export(src: Path, outdir: Path, scenario_file: str | None = None) -> dict[str, int]:
    """Write the bag of ``src`` into ``outdir`` (made here); messages per topic."""
    from mcap.writer import CompressionType, Writer

    scenario, namespace = scenario_of(src, scenario_file)
    core = Ros2BridgeCore(scenario)
    type_names = {t.name: t.type for t in TOPICS}
    outdir.mkdir(parents=False)
    storage = outdir / f"{outdir.name}_0.mcap"
    counts: dict[str, int] = {}
    patterns: dict[str, str] = {}
    channels: dict[str, int] = {}
    schemas: dict[str, int] = {}
    first = last = None
    with open(storage, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="swarmpath export-rosbag")
        for log_time, out in _records(src, core, Keys(namespace)):
            name = topic_name(out.topic, out.drone_id)
            channel = channels.get(name)
            if channel is None:
                kind = type_names[out.topic]
                if kind not in schemas:
                    schemas[kind] = writer.register_schema(kind, "ros2msg", message_definition(kind).encode())
                channel = writer.register_channel(name, "cdr", schemas[kind], metadata={
                    "offered_qos_profiles": yaml.safe_dump([qos_profile(qos_of(out.topic))], sort_keys=False)})
                channels[name] = channel
            writer.add_message(channel, log_time, SERIALISERS[type(out.record)](out.record), log_time)
            counts[name] = counts.get(name, 0) + 1
            patterns[name] = out.topic
            first = log_time if first is None else first
            last = log_time
        writer.finish()
    _write_metadata(outdir, storage, counts, patterns, first or 0, last or 0, type_names)
    return counts


def _write_metadata(outdir: Path, storage: Path, counts: dict[str, int], patterns: dict[str, str], first: int,
                    last: int, type_names: dict[str, str]) -> None:
    """rosbag2's ``metadata.yaml`` for one storage file; ``patterns``: each topic's pattern in mapping.TOPICS."""
    topics = []
    for name, count in counts.items():
        pattern = patterns[name]
        topics.append({"topic_metadata": {"name": name, "type": type_names[pattern], "serialization_format": "cdr",
                                          "offered_qos_profiles": [qos_profile(qos_of(pattern))],
                                          "type_description_hash": ""},
                       "message_count": count})
    total = sum(counts.values())
    info = {"version": BAG_VERSION, "storage_identifier": "mcap", "duration": {"nanoseconds": last - first},
            "starting_time": {"nanoseconds_since_epoch": first}, "message_count": total,
            "topics_with_message_count": topics, "compression_format": "", "compression_mode": "",
            "relative_file_paths": [storage.name],
            "files": [{"path": storage.name, "starting_time": {"nanoseconds_since_epoch": first},
                       "duration": {"nanoseconds": last - first}, "message_count": total}],
            "custom_data": {}, "ros_distro": ROS_DISTRO}
    (outdir / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))


def add_export_rosbag_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", metavar="IN.mcap")
    parser.add_argument("target", metavar="OUTDIR", help="the bag's folder (must not exist)")
    parser.add_argument("--scenario", metavar="FILE.yaml", help="the scenario, if the recording has none stored")


def export_rosbag(args: argparse.Namespace) -> int:
    src, dst = Path(args.source), Path(args.target)
    try:
        if (missing := ros2_missing()) is not None:
            raise RecordingError(missing)
        if not src.is_file():
            raise RecordingError(f"{src}: no such file")
        if dst.exists():
            raise RecordingError(f"{dst} exists; a bag is never written over")
        if not dst.parent.is_dir():
            raise RecordingError(f"{dst.parent}: no such directory")
        started = time.monotonic()
        counts = export(src, dst, args.scenario)
    except (RecordingError, ScenarioError) as exc:
        print(f"swarmpath export-rosbag: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {dst} ({sum(counts.values())} messages on {len(counts)} topics in "
          f"{time.monotonic() - started:.1f} s)")
    return 0
