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
from typing import Any

from shared import messages as m
from shared.keys import Keys
from shared.mcap_reader import RecordingError, decoded_records
from shared.scenario import Scenario, ScenarioError
from shared.units import NS_PER_S
from swarmpath.analysis.report import scenario_of

SCENE_PERIOD_NS = 100_000_000
TRAIL_POINTS = 30
OBSTACLE_LINK_RGB = (0.23, 0.65, 0.34)
LEADER_LINK_RGB = (0.6, 0.6, 0.6)
COLORS = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16), (0.58, 0.4, 0.74)]


def _timestamp(fm: Any, ns: int) -> Any:
    return fm.Timestamp(sec=ns // NS_PER_S, nsec=ns % NS_PER_S)


class _Scene:
    """What the ``/scene`` channel shows at a moment: the scenario's poles and rings, each drone with its trail
    and its current link, the leader and its planned path; fed the recording's messages in order."""

    def __init__(self, fm: Any, scenario: Scenario) -> None:
        self.fm = fm
        height = scenario.arena.max[2]
        self.poles = [fm.CylinderPrimitive(pose=self.at((*o.center, height / 2)),
                                           size=fm.Vector3(x=2 * o.radius, y=2 * o.radius, z=height),
                                           bottom_scale=1.0, top_scale=1.0, color=self.color((0.2, 0.2, 0.2)))
                      for o in scenario.obstacles]
        self.rings = [fm.CylinderPrimitive(pose=self.at((*o.center, scenario.altitude)),
                                           size=fm.Vector3(x=2 * o.r_imp, y=2 * o.r_imp, z=0.01), bottom_scale=1.0,
                                           top_scale=1.0, color=self.color(OBSTACLE_LINK_RGB, 0.25))
                      for o in scenario.obstacles]
        self.centers = {o.name: o.center for o in scenario.obstacles}
        self.drones = list(scenario.drone_ids)
        self.trails: dict[str, deque] = {d: deque(maxlen=TRAIL_POINTS) for d in self.drones}
        self.latest: dict[str, tuple[float, float, float]] = {}
        self.links: dict[str, m.Link] = {}
        self.leader: tuple[float, float, float] | None = None
        self.path: list[tuple[float, float, float]] = []

    def color(self, rgb: tuple[float, float, float], alpha: float = 1.0) -> Any:
        return self.fm.Color(r=rgb[0], g=rgb[1], b=rgb[2], a=alpha)

    def point(self, p: tuple[float, ...]) -> Any:
        return self.fm.Point3(x=p[0], y=p[1], z=p[2])

    def at(self, p: tuple[float, ...]) -> Any:
        fm = self.fm
        return fm.Pose(position=fm.Vector3(x=p[0], y=p[1], z=p[2]), orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0,
                                                                                             w=1.0))

    def take(self, msg: m.Message, drone_id: str | None) -> list[tuple[str, m.Pose]]:
        """Note ``msg`` (``drone_id``: the drone of a per-drone key); the drone poses it carries."""
        poses = msg.poses() if isinstance(msg, m.MocapFrame) else \
            [(drone_id, msg)] if isinstance(msg, m.Pose) and drone_id else []
        poses = [(d, pose) for d, pose in poses if d in self.trails]
        for d, pose in poses:
            self.latest[d] = pose.position
            self.trails[d].append(pose.position)
        if isinstance(msg, m.Link) and drone_id:
            self.links[drone_id] = msg
        elif isinstance(msg, m.LeaderState):
            self.leader = msg.position
        elif isinstance(msg, m.LeaderPath):
            self.path = list(msg.points)
        return poses

    def _drone(self, ts: Any, k: int, d: str) -> Any:
        fm, rgb = self.fm, COLORS[k % len(COLORS)]
        lines = [fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.02,
                                  points=[self.point(p) for p in self.trails[d]], color=self.color(rgb))]
        link = self.links.get(d)
        to_pole = link is not None and link.kind == m.LinkKind.OBSTACLE and link.target in self.centers
        target = (*self.centers[link.target], self.latest[d][2]) if to_pole and link else self.leader
        if target is not None:
            lines.append(fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineList, thickness=0.01,
                                          points=[self.point(self.latest[d]), self.point(target)],
                                          color=self.color(OBSTACLE_LINK_RGB if link and link.kind
                                                           == m.LinkKind.OBSTACLE else LEADER_LINK_RGB)))
        return fm.SceneEntity(timestamp=ts, frame_id="world", id=f"drone-{d}", lines=lines,
                              spheres=[fm.SpherePrimitive(pose=self.at(self.latest[d]),
                                                          size=fm.Vector3(x=0.12, y=0.12, z=0.05),
                                                          color=self.color(rgb))])

    def update(self, log_time_ns: int) -> Any:
        """The scene as it stands, stamped ``log_time_ns``."""
        fm, ts = self.fm, _timestamp(self.fm, log_time_ns)
        entities = [fm.SceneEntity(timestamp=ts, frame_id="world", id="obstacles", cylinders=self.poles + self.rings)]
        entities += [self._drone(ts, k, d) for k, d in enumerate(self.drones) if d in self.latest]
        if self.leader is not None:
            entities.append(fm.SceneEntity(
                timestamp=ts, frame_id="world", id="leader",
                spheres=[fm.SpherePrimitive(pose=self.at(self.leader), size=fm.Vector3(x=0.08, y=0.08, z=0.08),
                                            color=self.color((0.0, 0.0, 0.0)))],
                lines=[fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.01,
                                        points=[self.point(p) for p in self.path],
                                        color=self.color((0.3, 0.3, 0.3), 0.6))] if len(self.path) > 1 else []))
        return fm.SceneUpdate(entities=entities)


def export(src: Path, dst: Path, scenario_file: str | None = None) -> int:
    """Write the Foxglove copy of ``src`` to ``dst``; the number of scene updates written."""
    import foxglove
    from foxglove import channels as ch
    from foxglove import messages as fm

    scenario, namespace = scenario_of(src, scenario_file)
    keys = Keys(namespace)
    view = _Scene(fm, scenario)
    updates, last_scene = 0, None
    with foxglove.open_mcap(str(dst), allow_overwrite=True):
        scene = ch.SceneUpdateChannel("/scene")
        pose_channels = {d: ch.PoseInFrameChannel(f"/drone/{d}/pose") for d in view.drones}
        for rec, msg in decoded_records(src, keys):
            parsed = keys.drone_topic(rec.topic)
            for drone_id, pose in view.take(msg, parsed[0] if parsed else None):
                pose_channels[drone_id].log(fm.PoseInFrame(timestamp=_timestamp(fm, pose.stamp_ns), frame_id="world",
                                                           pose=view.at(pose.position)), log_time=rec.log_time_ns)
            if last_scene is not None and rec.log_time_ns - last_scene < SCENE_PERIOD_NS:
                continue
            last_scene = rec.log_time_ns
            scene.log(view.update(rec.log_time_ns), log_time=rec.log_time_ns)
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
