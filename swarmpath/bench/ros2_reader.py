"""A stand-in for RViz on docs/swarmpath.rviz, for the live benchmark: a ROS 2 node of its own process that
subscribes to what that configuration shows, with its QoS (``markers`` and ``leader/path`` reliable and
transient-local, ``poses`` and ``leader/pose`` best effort), and counts what arrives. It draws nothing: what it
measures is the bridge's cost of being watched, which a bench with no subscriber leaves out (the bridge sends
a stream only while someone reads it).

    python -m swarmpath.bench.ros2_reader

Prints ``ready`` once subscribed; a line on stdin starts the count, the next ends it, and it prints one JSON
line: messages received per topic and seconds counted. rclpy and the standard messages only.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from collections.abc import Callable

STREAM_DEPTH = 50
LATCHED_DEPTH = 1
TOPICS = {"/swarmpath/markers": ("MarkerArray", True), "/swarmpath/poses": ("PoseArray", False),
          "/swarmpath/leader/path": ("Path", True), "/swarmpath/leader/pose": ("PoseStamped", False)}
"""RViz's displays in docs/swarmpath.rviz: topic -> (message type, latched)."""


def main() -> int:
    import rclpy
    from geometry_msgs.msg import PoseArray, PoseStamped
    from nav_msgs.msg import Path
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray

    types = {"MarkerArray": MarkerArray, "PoseArray": PoseArray, "Path": Path, "PoseStamped": PoseStamped}
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LATCHED_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    stream = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                        reliability=ReliabilityPolicy.BEST_EFFORT)
    counts = dict.fromkeys(TOPICS, 0)
    counting = threading.Event()

    def counter(topic: str) -> Callable[[object], None]:
        def count(_msg: object) -> None:
            if counting.is_set():
                counts[topic] += 1
        return count

    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node("bench_rviz", context=context)
    for topic, (type_name, is_latched) in TOPICS.items():
        node.create_subscription(types[type_name], topic, counter(topic), latched if is_latched else stream)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    print("ready", flush=True)
    if not sys.stdin.readline():
        return 0
    counting.set()
    started = time.monotonic()
    sys.stdin.readline()
    counting.clear()
    elapsed = time.monotonic() - started
    print(json.dumps({"seconds": elapsed, "received": counts}), flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
    return 0


if __name__ == "__main__":
    sys.exit(main())
