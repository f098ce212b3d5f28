"""``--source ros2``: poses from a lab's ROS 2 motion capture (``vrpn_mocap``, ``mocap4r2``,
``motion_capture_tracking``): one ``geometry_msgs/PoseStamped`` topic per body, named by a pattern
(``/vrpn_mocap/{id}/pose`` by default), or one ``geometry_msgs/PoseArray`` of the drones in fleet order.

The poses become frames like any source's, and the mocap bridge applies the same rules to them (bounds, a body
vanished after 0.1 s unseen, never held): poses with one header stamp are one frame. A stamp is the header's (the
capture time, where the ROS node gives it) unless it is more than ``MAX_CLOCK_OFFSET_S`` from this host's clock
(another machine's clock, or none), then the arrival time, said once. rclpy's callbacks run on a thread of the
source's own and only queue what arrived. DDS discovery stays on this machine unless asked (shared/ros2.py).
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from services.mocap_bridge.source import Frame, SourceError, SourceOptions
from shared.clock import wall_ns
from shared.ros2 import discovery_range, ros2_missing
from shared.scenario import MocapParams, Scenario
from shared.units import NS_PER_S

log = logging.getLogger("swarmpath.mocap.ros2")

DEFAULT_PATTERN = "/vrpn_mocap/{id}/pose"
MAX_CLOCK_OFFSET_S = 0.5
POLL_S = 0.002
QUEUE_LIMIT = 10_000
"""Poses waiting for the bridge's loop, at most (past it the oldest are dropped: a stalled loop must not grow)."""


@dataclass(frozen=True)
class Ros2Options:
    """Where the poses are: a topic per body (``pattern`` with ``{id}``), or one PoseArray topic in fleet order."""

    pattern: str = DEFAULT_PATTERN
    array_topic: str | None = None
    network: bool = False


def _stamp(header: object) -> int:
    return header.stamp.sec * NS_PER_S + header.stamp.nanosec  # type: ignore[attr-defined]


class Ros2Source:
    """Bodies ``names`` (drones, then poles) from ROS 2."""

    name = "ros2"
    needs_truth = False

    def __init__(self, names: list[str], drone_ids: list[str], options: Ros2Options) -> None:
        import rclpy
        from geometry_msgs.msg import PoseArray, PoseStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        log.info("%s", discovery_range(options.network))
        self._rclpy = rclpy
        self._poses: deque[tuple[int, str, tuple[float, ...], tuple[float, ...]]] = deque(maxlen=QUEUE_LIMIT)
        self._offset_said = False
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node("swarmpath_mocap", context=self.context)
        # best effort takes a reliable publisher's poses too; a late pose is worth nothing
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        if options.array_topic:
            self.node.create_subscription(PoseArray, options.array_topic,
                                          lambda msg: self._on_array(drone_ids, msg), qos)
            self.topics = [options.array_topic]
        else:
            self.topics = [options.pattern.format(id=name) for name in names]
            for name, topic in zip(names, self.topics, strict=True):
                self.node.create_subscription(PoseStamped, topic, lambda msg, n=name: self._on_pose(n, msg), qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._spinner = threading.Thread(target=self.executor.spin, name="ros2-mocap", daemon=True)
        self._spinner.start()

    def _time_of(self, header: object) -> int:
        """The header's stamp, or the arrival time if that is far from this clock (said once)."""
        now = wall_ns()
        stamp = _stamp(header)
        if abs(now - stamp) <= MAX_CLOCK_OFFSET_S * NS_PER_S:
            return stamp
        if not self._offset_said:
            self._offset_said = True
            log.warning("ROS 2 pose stamps are %.1f s from this host's clock: using their arrival time instead",
                        (now - stamp) / NS_PER_S)
        return now

    def _on_pose(self, name: str, msg: object) -> None:  # rclpy's thread: queue only
        p, q = msg.pose.position, msg.pose.orientation  # type: ignore[attr-defined]
        stamp = self._time_of(msg.header)  # type: ignore[attr-defined]
        self._poses.append((stamp, name, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)))

    def _on_array(self, drone_ids: list[str], msg: object) -> None:
        stamp = self._time_of(msg.header)  # type: ignore[attr-defined]
        for name, pose in zip(drone_ids, msg.poses, strict=False):  # type: ignore[attr-defined]
            p, q = pose.position, pose.orientation
            self._poses.append((stamp, name, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)))

    def capture(self, stamp_ns: int, ids: tuple[str, ...], positions: np.ndarray) -> None:
        pass  # real poses only

    def frames(self, now_ns: int) -> list[Frame]:
        """The poses arrived since the last call, one frame per header stamp, oldest first (a body's newest pose
        in a frame wins)."""
        by_stamp: dict[int, dict[str, tuple[tuple[float, ...], tuple[float, ...]]]] = {}
        while self._poses:
            stamp, name, position, orientation = self._poses.popleft()
            by_stamp.setdefault(stamp, {})[name] = (position, orientation)
        if not self._spinner.is_alive():
            raise SourceError("ROS 2's executor stopped")
        return [Frame.of(stamp, list(bodies), [p for p, _ in bodies.values()], [q for _, q in bodies.values()])
                for stamp, bodies in sorted(by_stamp.items())]

    def wait_s(self, now_ns: int) -> float:
        return POLL_S

    def close(self) -> None:
        self.executor.shutdown()
        self._spinner.join(timeout=2.0)
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


def make_ros2_source(scenario: Scenario, drone_ids: list[str], _effects: MocapParams,
                     options: SourceOptions) -> Ros2Source:
    """``--source ros2``: the drones tracked and the scenario's poles, from the topics ``options`` names
    (``settings``: ``pattern=...``, ``array=...``, ``network=1``)."""
    if (missing := ros2_missing()) is not None:
        raise SourceError(f"--source ros2: {missing}")
    settings = dict(item.partition("=")[::2] for item in options.settings)
    unknown = set(settings) - {"pattern", "array", "network"}
    if unknown:
        raise SourceError(f"--source ros2: unknown setting {sorted(unknown)[0]!r} (pattern=, array=, network=1)")
    pattern = settings.get("pattern", DEFAULT_PATTERN)
    if "{id}" not in pattern:
        raise SourceError(f"--source ros2: pattern {pattern!r} has no {{id}} where the body's name goes")
    names = [*drone_ids, *(o.name for o in scenario.obstacles)]
    return Ros2Source(names, drone_ids, Ros2Options(pattern, settings.get("array") or None,
                                                    settings.get("network") == "1"))
