"""``swarmpath export-foxglove IN.mcap OUT.mcap``: a copy Foxglove can show as a 3D scene.

Foxglove does not decode msgpack, so the copy carries Foxglove's own schemas (from ``foxglove-sdk``):

* ``/scene`` (SceneUpdate, 10 Hz): poles as cylinders (with their ``r_imp`` ring), drones as
  spheres with a short trail, each drone's current link (to the leader, or to the pole it is
  deflecting from) as a line, the virtual leader and its planned path;
* ``/drone/{id}/pose`` (PoseInFrame): every recorded pose (from the mocap frames, or per-drone poses), in
  frame ``world``.
"""

from __future__ import annotations

import argparse
import sys
from collections import deque
from pathlib import Path

from shared import messages as m
from shared.keys import Keys
from shared.mcap_reader import RecordingError, read_records
from shared.scenario import ScenarioError
from swarmpath.analysis.report import scenario_of

SCENE_PERIOD_NS = 100_000_000
TRAIL_POINTS = 30
OBSTACLE_LINK_RGB = (0.23, 0.65, 0.34)
LEADER_LINK_RGB = (0.6, 0.6, 0.6)
COLORS = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16), (0.58, 0.4, 0.74)]


def export(src: Path, dst: Path, scenario_file: str | None = None) -> int:
    """Write the Foxglove copy of ``src`` to ``dst``; the number of scene updates written."""
    import foxglove
    from foxglove import channels as ch
    from foxglove import messages as fm

    scenario, namespace = scenario_of(src, scenario_file)
    keys = Keys(namespace)
    color = lambda rgb, a=1.0: fm.Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)  # noqa: E731
    point = lambda p: fm.Point3(x=p[0], y=p[1], z=p[2])  # noqa: E731
    at = lambda p: fm.Pose(position=fm.Vector3(x=p[0], y=p[1], z=p[2]),  # noqa: E731
                           orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
    height = scenario.arena.max[2]
    poles = [fm.CylinderPrimitive(pose=at((*o.center, height / 2)), size=fm.Vector3(x=2 * o.radius, y=2 * o.radius,
                                                                                   z=height),
                                  bottom_scale=1.0, top_scale=1.0, color=color((0.2, 0.2, 0.2)))
             for o in scenario.obstacles]
    rings = [fm.CylinderPrimitive(pose=at((*o.center, scenario.altitude)),
                                  size=fm.Vector3(x=2 * o.r_imp, y=2 * o.r_imp, z=0.01), bottom_scale=1.0,
                                  top_scale=1.0, color=color((0.23, 0.65, 0.34), 0.25)) for o in scenario.obstacles]
    centers = {o.name: o.center for o in scenario.obstacles}
    drones = list(scenario.drone_ids)
    trails = {d: deque(maxlen=TRAIL_POINTS) for d in drones}
    latest: dict[str, tuple[float, float, float]] = {}
    links: dict[str, m.Link] = {}
    leader: tuple[float, float, float] | None = None
    path: list[tuple[float, float, float]] = []
    updates, last_scene = 0, None
    with foxglove.open_mcap(str(dst), allow_overwrite=True):
        scene = ch.SceneUpdateChannel("/scene")
        pose_channels = {d: ch.PoseInFrameChannel(f"/drone/{d}/pose") for d in drones}
        for rec in read_records(src):
            cls = keys.message_type(rec.topic)
            if cls is None:
                continue
            try:
                msg = m.decode(cls, rec.data)
            except m.DecodeError:
                continue
            parsed = keys.drone_topic(rec.topic)
            poses = msg.poses() if isinstance(msg, m.MocapFrame) else \
                [(parsed[0], msg)] if isinstance(msg, m.Pose) and parsed else []
            for drone_id, pose in poses:
                if drone_id not in pose_channels:
                    continue
                latest[drone_id] = pose.position
                trails[drone_id].append(pose.position)
                ts = fm.Timestamp(sec=pose.stamp_ns // 1_000_000_000, nsec=pose.stamp_ns % 1_000_000_000)
                pose_channels[drone_id].log(fm.PoseInFrame(timestamp=ts, frame_id="world", pose=at(pose.position)),
                                            log_time=rec.log_time_ns)
            if isinstance(msg, m.Link) and parsed:
                links[parsed[0]] = msg
            elif isinstance(msg, m.LeaderState):
                leader = msg.position
            elif isinstance(msg, m.LeaderPath):
                path = list(msg.points)
            if last_scene is not None and rec.log_time_ns - last_scene < SCENE_PERIOD_NS:
                continue
            last_scene = rec.log_time_ns
            ts = fm.Timestamp(sec=rec.log_time_ns // 1_000_000_000, nsec=rec.log_time_ns % 1_000_000_000)
            entities = [fm.SceneEntity(timestamp=ts, frame_id="world", id="obstacles", cylinders=poles + rings)]
            for k, d in enumerate(drones):
                if d not in latest:
                    continue
                rgb = COLORS[k % len(COLORS)]
                lines = [fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.02,
                                          points=[point(p) for p in trails[d]], color=color(rgb))]
                link = links.get(d)
                target = None
                if link is not None and link.kind == m.LinkKind.OBSTACLE and link.target in centers:
                    target = (*centers[link.target], latest[d][2])
                elif leader is not None:
                    target = leader
                if target is not None:
                    lines.append(fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineList, thickness=0.01,
                                                  points=[point(latest[d]), point(target)],
                                                  color=color(OBSTACLE_LINK_RGB if link and link.kind
                                                              == m.LinkKind.OBSTACLE else LEADER_LINK_RGB)))
                entities.append(fm.SceneEntity(timestamp=ts, frame_id="world", id=f"drone-{d}", lines=lines,
                                               spheres=[fm.SpherePrimitive(pose=at(latest[d]),
                                                                           size=fm.Vector3(x=0.12, y=0.12, z=0.05),
                                                                           color=color(rgb))]))
            if leader is not None:
                entities.append(fm.SceneEntity(
                    timestamp=ts, frame_id="world", id="leader",
                    spheres=[fm.SpherePrimitive(pose=at(leader), size=fm.Vector3(x=0.08, y=0.08, z=0.08),
                                                color=color((0.0, 0.0, 0.0)))],
                    lines=[fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.01,
                                            points=[point(p) for p in path], color=color((0.3, 0.3, 0.3), 0.6))]
                    if len(path) > 1 else []))
            scene.log(fm.SceneUpdate(entities=entities), log_time=rec.log_time_ns)
            updates += 1
    return updates


def add_export_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", metavar="IN.mcap")
    parser.add_argument("target", metavar="OUT.mcap")
    parser.add_argument("--scenario", metavar="FILE.yaml", help="the scenario, if the recording has none stored")


def export_foxglove(args: argparse.Namespace) -> int:
    src, dst = Path(args.source), Path(args.target)
    try:
        if not src.is_file():
            raise RecordingError(f"{src}: no such file")
        if src.resolve() == dst.resolve():
            raise RecordingError("OUT.mcap must differ from IN.mcap")
        if not dst.parent.is_dir():
            raise RecordingError(f"{dst.parent}: no such directory")
        updates = export(src, dst, args.scenario)
    except (RecordingError, ScenarioError) as exc:
        print(f"swarmpath export-foxglove: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {dst} ({updates} scene updates)")
    return 0
