"""A lab's ROS 2 motion capture, as ``vrpn_mocap`` publishes it: one ``geometry_msgs/PoseStamped`` per rigid body
on ``/vrpn_mocap/<name>/pose``, frame ``world``, each message stamped with its capture time. Its "capture" is the
simulator's truth (``{ns}/sim/truth`` on the bus, as the simulated mocap source reads it), one frame per truth
message.

    python -m tests.support.ros2_mocap_publisher --connect ROUTER [--namespace swarm]

It runs above the services (SCHED_FIFO, as the fake Crazyflies do): it stands for a mocap system on a machine
of its own. At normal priority beside a flight in the real-time class, its poses came in bursts and the bridge
saw every body vanish and come back.

Lines on stdin: ``silence ID`` stops that body's topic (a marker knocked off, a body out of view). Prints
``mocap publisher ready`` once its publishers exist.
"""

from __future__ import annotations

import argparse
import sys
import threading

import rclpy
import zenoh
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from shared import messages as m
from shared.keys import Keys
from shared.zenoh_config import zenoh_config
from tests.support.fake_crazyflie import above_the_services


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--connect", required=True)
    parser.add_argument("--namespace", default="swarm")
    args = parser.parse_args()
    above_the_services("ros2 mocap publisher")  # before rclpy's and Zenoh's threads exist: they inherit it
    rclpy.init()
    node = Node("vrpn_mocap_stand_in")
    publishers: dict[str, object] = {}
    silenced: set[str] = set()
    lock = threading.Lock()

    def on_truth(sample: zenoh.Sample) -> None:
        truth = m.decode(m.SimTruth, sample.payload.to_bytes())
        sec, nanosec = divmod(truth.stamp_ns, 1_000_000_000)
        with lock:
            for name, position in zip(truth.ids, truth.positions.tolist(), strict=True):
                if name in silenced:
                    continue
                if name not in publishers:
                    publishers[name] = node.create_publisher(PoseStamped, f"/vrpn_mocap/{name}/pose", 10)
                msg = PoseStamped()
                msg.header.frame_id = "world"
                msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
                msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = position
                msg.pose.orientation.w = 1.0
                publishers[name].publish(msg)  # type: ignore[attr-defined]

    with zenoh.open(zenoh_config(connect=[args.connect], mode="client")) as session:
        session.declare_subscriber(Keys(args.namespace).sim_truth, on_truth)
        print("mocap publisher ready", flush=True)
        for line in sys.stdin:
            words = line.split()
            if len(words) == 2 and words[0] == "silence":
                with lock:
                    silenced.add(words[1])
                print(f"silenced {words[1]}", flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
