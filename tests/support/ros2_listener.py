"""A ROS 2 node of a lab's own, knowing nothing of SwarmPath: rclpy and the standard messages only (run it as a
script, not from the project's packages). It listens to ``/swarmpath/*`` as RViz or ``ros2 topic echo`` would.

    python tests/support/ros2_listener.py --report OUT.json --drones cf1,cf2 [--late-markers-after S]

It subscribes to ``poses`` and each drone's ``<id>/pose`` and to ``status`` at once, and to ``markers`` only
``--late-markers-after`` seconds after its first pose (a late RViz). Lines on stdin: ``land`` calls the
``/swarmpath/land`` service (std_srvs/Trigger) and notes when, having looked at the graph first (the topics
and services offered then); ``report`` writes what it saw to ``--report``
(the topics and types in the graph, every PoseArray's stamp and positions, each drone's pose stamps, the
markers a late subscriber got, the last diagnostics) and exits.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp_ns(header: object) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec  # type: ignore[attr-defined]


class Listener(Node):
    def __init__(self, drones: list[str], late_markers_after_s: float) -> None:
        super().__init__("lab_listener")
        self.lock = threading.Lock()
        self.frames: list[tuple[int, str, list[list[float]]]] = []
        self.drone_stamps: dict[str, list[int]] = {d: [] for d in drones}
        self.markers: dict = {"subscribed_after_s": None, "received": 0, "namespaces": []}
        self.status: list[dict] = []
        self.first_pose_s: float | None = None
        self.late_markers_after_s = late_markers_after_s
        self.create_subscription(PoseArray, "/swarmpath/poses", self.on_poses, STREAM)
        for drone in drones:
            self.create_subscription(PoseStamped, f"/swarmpath/{drone}/pose",
                                     lambda msg, d=drone: self.on_pose(d, msg), STREAM)
        self.create_subscription(DiagnosticArray, "/swarmpath/status", self.on_status, 10)
        self.land = self.create_client(Trigger, "/swarmpath/land")
        self.offered_topics: dict[str, list[str]] = {}
        self.offered_services: list[str] = []
        self.create_timer(0.1, self.maybe_subscribe_markers)

    def on_poses(self, msg: PoseArray) -> None:
        with self.lock:
            self.first_pose_s = self.first_pose_s or time.monotonic()
            self.frames.append((stamp_ns(msg.header), msg.header.frame_id,
                                [[p.position.x, p.position.y, p.position.z] for p in msg.poses]))

    def on_pose(self, drone: str, msg: PoseStamped) -> None:
        with self.lock:
            self.drone_stamps[drone].append(stamp_ns(msg.header))

    def on_status(self, msg: DiagnosticArray) -> None:
        with self.lock:
            self.status = [{"name": s.name, "level": s.level[0] if isinstance(s.level, bytes) else int(s.level),
                            "message": s.message, "values": {kv.key: kv.value for kv in s.values}}
                           for s in msg.status]

    def maybe_subscribe_markers(self) -> None:
        if self.markers["subscribed_after_s"] is not None or self.first_pose_s is None:
            return
        if time.monotonic() - self.first_pose_s >= self.late_markers_after_s:
            self.markers["subscribed_after_s"] = time.monotonic() - self.first_pose_s
            self.create_subscription(MarkerArray, "/swarmpath/markers", self.on_markers, LATCHED)

    def on_markers(self, msg: MarkerArray) -> None:
        with self.lock:
            self.markers["received"] += 1
            self.markers["namespaces"] = sorted({mk.ns for mk in msg.markers})

    def look_at_graph(self) -> None:
        """The topics and services under /swarmpath as the graph has them now (its publishers' too: mid-flight)."""
        self.offered_topics = {name: types for name, types in self.get_topic_names_and_types()
                               if name.startswith("/swarmpath")}
        self.offered_services = sorted(name for name, _ in self.get_service_names_and_types()
                                       if name.startswith("/swarmpath"))

    def call_land(self) -> dict:
        self.look_at_graph()
        if not self.land.wait_for_service(timeout_sec=5.0):
            return {"called_ns": None, "success": False, "message": "no /swarmpath/land service"}
        called = time.time_ns()
        future = self.land.call_async(Trigger.Request())
        answered = threading.Event()
        future.add_done_callback(lambda _: answered.set())  # the executor's thread delivers the answer
        result = future.result() if answered.wait(5.0) else None
        return {"called_ns": called, "success": bool(result and result.success),
                "message": result.message if result else "no answer"}

    def report(self) -> dict:
        with self.lock:
            return {"topics": self.offered_topics, "services": self.offered_services, "frames": self.frames,
                    "drone_stamps": self.drone_stamps, "markers": self.markers, "status": self.status}


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--report", required=True)
    parser.add_argument("--drones", required=True)
    parser.add_argument("--late-markers-after", type=float, default=3.0)
    args = parser.parse_args()
    rclpy.init()
    node = Listener(args.drones.split(","), args.late_markers_after)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    print("listener ready", flush=True)
    land: dict = {}
    for line in sys.stdin:
        if line.strip() == "land":
            land = node.call_land()
            print(f"land called: {land['message']}", flush=True)
        elif line.strip() == "report":
            break
    with open(args.report, "w") as f:
        json.dump({**node.report(), "land": land}, f)
    executor.shutdown()
    spinner.join(timeout=5)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
