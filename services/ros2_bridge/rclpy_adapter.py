"""The ROS 2 side of the bridge through rclpy (DDS): the core's records as standard messages, each topic with the
QoS of :data:`~services.ros2_bridge.mapping.TOPICS`, and the ``std_srvs/Trigger`` command services. The only
module of the bridge that imports rclpy.

A stream (best effort, volatile) goes out only while something subscribes to it, as image_transport does: 50
drones' pose and setpoint topics cost 3000 publishes a second whether anyone reads them or not. Latched topics
(markers, path) always go out. Where DDS discovery may reach is shared/ros2.py's to say (set before this port
starts).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray as RosDiagnosticArray
from geometry_msgs.msg import PoseArray as RosPoseArray
from geometry_msgs.msg import PoseStamped as RosPoseStamped
from nav_msgs.msg import Path as RosPath
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray as RosMarkerArray

from services.ros2_bridge.cdr import SERIALISERS
from services.ros2_bridge.core import Out
from services.ros2_bridge.mapping import (
    COMMAND_SERVICES,
    NAMESPACE,
    TOPICS,
    Durability,
    Qos,
    Reliability,
    qos_of,
    topic_name,
)

LISTENERS_CHECKED_S = 0.5
"""How often each stream asks DDS whether anyone subscribes [s]: a new subscriber waits at most this long."""


class RclpyPort:
    """One rclpy node, ``swarmpath_bridge``, in a context of its own; publishers made as topics first appear.
    With ``on_command``, a Trigger service per command calls it with the command's name (on :meth:`spin`'s
    thread: the caller's loop)."""

    def __init__(self, on_command: Callable[[str], str] | None = None, node_name: str = "swarmpath_bridge") -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node(node_name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._publishers: dict[str, object] = {}
        self._listeners: dict[str, tuple[float, bool]] = {}
        self._patterns: dict[str, list[str]] = {}
        self._wanted: dict[str, tuple[float, bool]] = {}
        self._targets: dict[tuple[str, str], tuple[str, object, bool]] = {}
        """Per (topic pattern, drone): its ROS name, publisher and whether it is a stream."""
        self.serves_commands = on_command is not None
        if on_command is not None:
            for name in COMMAND_SERVICES:
                self.node.create_service(Trigger, f"{NAMESPACE}/{name}", _trigger(name, on_command))

    def declare(self, drone_ids: tuple[str, ...]) -> None:
        """Every topic of :data:`TOPICS` for these drones, at once: the graph lists them from the start, and
        :meth:`wants` can tell whether anyone subscribes before anything was sent."""
        for t in TOPICS:
            for drone in drone_ids if "{id}" in t.name else ("",):
                self._publisher(t.name, topic_name(t.name, drone))

    def _publisher(self, pattern: str, name: str) -> object:
        publisher = self._publishers.get(name)
        if publisher is None:
            msg_type = ROS_TYPES[next(t.type for t in TOPICS if t.name == pattern)]
            publisher = self.node.create_publisher(msg_type, name, self._qos(qos_of(pattern)))
            self._publishers[name] = publisher
            self._patterns.setdefault(pattern, []).append(name)
        return publisher

    def wants(self, pattern: str) -> bool:
        """Whether anything subscribes to a topic of ``pattern`` (a latched one is always wanted), as DDS matched
        them at most ``LISTENERS_CHECKED_S`` ago: asked every loop, worked out twice a second."""
        if qos_of(pattern).durability != Durability.VOLATILE:
            return True
        now = time.monotonic()
        checked = self._wanted.get(pattern)
        if checked is None or now - checked[0] > LISTENERS_CHECKED_S:
            checked = (now, any(self._listened(name, self._publishers[name])
                                for name in self._patterns.get(pattern, ())))
            self._wanted[pattern] = checked
        return checked[1]

    def publish(self, out: Out) -> bool:
        """Send ``out``; False if it was a stream nobody reads (not sent)."""
        target = self._targets.get((out.topic, out.drone_id))
        if target is None:
            name = topic_name(out.topic, out.drone_id)
            target = (name, self._publisher(out.topic, name), qos_of(out.topic).durability == Durability.VOLATILE)
            self._targets[(out.topic, out.drone_id)] = target
        name, publisher, stream = target
        if stream and not self._listened(name, publisher):
            return False  # a stream nobody reads costs nothing (a latched topic is kept for whoever joins later)
        # as CDR bytes: no Python message objects to build (services/ros2_bridge/cdr.py)
        publisher.publish(SERIALISERS[type(out.record)](out.record))  # type: ignore[attr-defined]
        return True

    def _listened(self, name: str, publisher: object) -> bool:
        """Whether ``name`` has a subscriber, as DDS matched it at most ``LISTENERS_CHECKED_S`` ago."""
        now = time.monotonic()
        checked = self._listeners.get(name)
        if checked is None or now - checked[0] > LISTENERS_CHECKED_S:
            checked = (now, publisher.get_subscription_count() > 0)  # type: ignore[attr-defined]
            self._listeners[name] = checked
        return checked[1]

    def spin(self) -> None:
        """Serve what has arrived (command calls), without waiting; nothing to serve without command services."""
        if self.serves_commands:
            self.executor.spin_once(timeout_sec=0)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)

    @staticmethod
    def _qos(qos: Qos) -> object:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=qos.depth,
                          reliability=ReliabilityPolicy.RELIABLE if qos.reliability == Reliability.RELIABLE
                          else ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if qos.durability == Durability.TRANSIENT_LOCAL
                          else DurabilityPolicy.VOLATILE)


def _trigger(name: str, on_command: Callable[[str], str]) -> Callable[[object, object], object]:
    def serve(_request: object, response: object) -> object:
        response.message = on_command(name)  # type: ignore[attr-defined]
        response.success = True  # type: ignore[attr-defined]
        return response
    return serve


ROS_TYPES: dict[str, type] = {"geometry_msgs/msg/PoseStamped": RosPoseStamped,
                              "geometry_msgs/msg/PoseArray": RosPoseArray, "nav_msgs/msg/Path": RosPath,
                              "visualization_msgs/msg/MarkerArray": RosMarkerArray,
                              "diagnostic_msgs/msg/DiagnosticArray": RosDiagnosticArray}
"""Each ROS 2 type the topic table names, as rclpy's class."""
