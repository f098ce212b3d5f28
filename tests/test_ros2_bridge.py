"""``swarmpath run --ros2`` against a real ROS 2 (rclpy, Fast DDS) on this machine: a lab's own node, in a process of
its own and knowing nothing of SwarmPath (tests/support/ros2_listener.py), watches a gate flight and lands it.

DDS stays on loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) on a domain of the test's own. One flight
shares every check."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest

from shared import messages as m
from shared.mcap_reader import read_records
from tests.conftest import ROOT, SCENARIOS
from tests.support.campaign import Flight

pytest.importorskip("rclpy", reason="ROS 2 is an extra: make test installs it (pip install '.[ros2]')")

GATE = SCENARIOS / "gate.yaml"
LISTENER = ROOT / "tests" / "support" / "ros2_listener.py"
DRONES = ("cf1", "cf2", "cf3", "cf4")
ROS_ENV = {"ROS_DOMAIN_ID": str(40 + os.getpid() % 50), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
"""A domain of this test run's own, discovery on this machine only."""
MIN_DELIVERED = 0.95
LAND_AFTER_START_S = 8.0
"""When the lab's node lands the swarm: mid-course (the gate takes about 14 s)."""


@pytest.fixture(scope="module")
def watched_flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[Flight, dict, int, dict | None]:
    """A gate flight with ``--ros2 --ros2-commands``; the listener lands it mid-course. Its report, run's code and
    summary."""
    tmp = tmp_path_factory.mktemp("ros2")
    report_path = tmp / "listener.json"
    listener = subprocess.Popen([sys.executable, str(LISTENER), "--report", str(report_path), "--drones",
                                 ",".join(DRONES), "--late-markers-after", "3"], cwd=tmp, text=True,
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                env={**os.environ, **ROS_ENV}, start_new_session=True)
    flight = Flight(GATE, tmp / "ros2.mcap")
    flight.env = ROS_ENV
    try:
        assert listener.stdout is not None and listener.stdin is not None
        assert listener.stdout.readline().strip() == "listener ready", listener.stderr.read() if listener.stderr \
            else ""
        flight.start("--ros2", "--ros2-commands")
        flight.wait_for("sent start")
        time.sleep(LAND_AFTER_START_S)  # mid-course: the moment the lab's node lands the swarm, chosen
        listener.stdin.write("land\n")
        listener.stdin.flush()
        assert listener.stdout.readline().startswith("land called"), listener.stderr.read() if listener.stderr else ""
        code, summary = flight.finish()
        listener.stdin.write("report\n")
        listener.stdin.flush()
        listener.wait(timeout=30)
    finally:
        flight.stop()
        if listener.poll() is None:
            listener.kill()
            listener.wait()
    return flight, json.loads(report_path.read_text()), code, summary


def test_a_lab_node_sees_every_swarmpath_topic_with_its_standard_type(watched_flight) -> None:
    _, report, _, _ = watched_flight
    topics = report["topics"]
    expected = {"/swarmpath/poses": "geometry_msgs/msg/PoseArray",
                "/swarmpath/leader/pose": "geometry_msgs/msg/PoseStamped",
                "/swarmpath/leader/path": "nav_msgs/msg/Path",
                "/swarmpath/markers": "visualization_msgs/msg/MarkerArray",
                "/swarmpath/status": "diagnostic_msgs/msg/DiagnosticArray"}
    for drone in DRONES:
        expected[f"/swarmpath/{drone}/pose"] = "geometry_msgs/msg/PoseStamped"
        expected[f"/swarmpath/{drone}/setpoint"] = "geometry_msgs/msg/PoseStamped"
    for name, kind in expected.items():
        assert topics.get(name) == [kind], (name, topics.get(name))
    assert {f"/swarmpath/{c}" for c in ("takeoff", "start", "land", "estop")} <= set(report["services"])


def test_every_mocap_frame_reaches_ros2_as_one_pose_array_equal_to_the_recording(watched_flight) -> None:
    flight, report, _, _ = watched_flight
    recorded = {}
    for record in read_records(flight.record):
        if record.topic.endswith("/frame") and "/mocap/" in record.topic:
            frame = m.decode(m.MocapFrame, record.data)
            order = {d: k for k, d in enumerate(frame.ids)}
            recorded[frame.stamp_ns] = np.array([frame.positions[order[d]] for d in DRONES if d in order])
    heard = {stamp: np.array(positions) for stamp, frame_id, positions in report["frames"]}
    assert {frame_id for _, frame_id, _ in report["frames"]} == {"world"}
    first, last = min(heard), max(heard)
    during = [s for s in recorded if first <= s <= last]
    got = [s for s in during if s in heard]
    sent = re.search(r"ros2\S* INFO (\d+) mocap frames in, (\d+) sent as PoseArrays", flight.log())
    assert sent, flight.log()[-3000:]
    print(f"ROS 2 got {len(got)} of the {len(during)} mocap frames recorded while it listened; the bridge took "
          f"{sent[1]} frames and sent {sent[2]} PoseArrays")
    assert len(during) > 500 and len(got) >= MIN_DELIVERED * len(during), (len(got), len(during))
    worst = max(float(np.abs(heard[s] - recorded[s]).max()) for s in got)
    assert worst < 1e-3, worst  # the same positions at the same stamps


def test_each_drones_own_pose_topic_runs_at_30_hz(watched_flight) -> None:
    _, report, _, _ = watched_flight
    for drone, stamps in report["drone_stamps"].items():
        span_s = (max(stamps) - min(stamps)) / 1e9
        rate = (len(stamps) - 1) / span_s
        print(f"{drone}/pose: {rate:.1f} Hz over {span_s:.1f} s")
        assert rate >= MIN_DELIVERED * 30.0, (drone, rate)


def test_a_late_subscriber_gets_the_markers_and_the_diagnostics_name_every_drone(watched_flight) -> None:
    _, report, _, _ = watched_flight
    markers = report["markers"]
    assert markers["subscribed_after_s"] >= 3.0 and markers["received"] >= 1, markers
    assert set(markers["namespaces"]) >= {"poles", "r_apf", "r_imp", "goal", "leader", "drones", "links"}, markers
    names = {s["name"] for s in report["status"]}
    assert {f"swarmpath/drone/{d}" for d in DRONES} <= names and "swarmpath/service/radio/main" in names, names


def test_the_lab_node_lands_the_swarm_through_the_land_service(watched_flight) -> None:
    flight, report, code, _ = watched_flight
    land = report["land"]
    assert land["success"] and land["message"] == "land sent to every drone", land
    commands = [m.decode(m.Command, r.data) for r in read_records(flight.record) if r.topic.endswith("/cmd")]
    lands = [c for c in commands if c.command == "land" and c.stamp_ns >= land["called_ns"]]
    assert lands and lands[0].stamp_ns - land["called_ns"] < 0.5e9, [(c.command, c.stamp_ns) for c in commands]
    landing_at = {}
    for r in read_records(flight.record):
        if r.topic.endswith("/status") and "/drone/" in r.topic:
            status = m.decode(m.DroneStatus, r.data)
            drone = r.topic.split("/")[-2]
            if status.state == "landing" and drone not in landing_at:
                landing_at[drone] = status.stamp_ns
    assert set(landing_at) == set(DRONES), landing_at
    assert all(0 <= t - land["called_ns"] < 1e9 for t in landing_at.values()), landing_at  # all at that call
    assert code in (0, 1), flight.log()[-3000:]  # the mission ends: landed before the goal


class Ros2Mocap:
    """tests/support/ros2_mocap_publisher.py on the flight's router: the simulator's truth as vrpn_mocap topics."""

    def __init__(self, endpoint: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "tests.support.ros2_mocap_publisher", "--connect",
                                      endpoint], cwd=ROOT, text=True, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, env={**os.environ, **ROS_ENV})
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline().strip()
        assert line == "mocap publisher ready", self.proc.stderr.read() if self.proc.stderr else line

    def silence(self, body: str) -> None:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(f"silence {body}\n")
        self.proc.stdin.flush()
        assert self.proc.stdout.readline().strip() == f"silenced {body}"

    def stop(self) -> None:
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def fly_on_ros2_poses(tmp_path, scenario, silence: str | None = None) -> tuple[Flight, int, dict | None]:
    flight = Flight(scenario, tmp_path / "ros2-mocap.mcap")
    flight.env = ROS_ENV
    held: dict[str, Ros2Mocap] = {}
    flight.before_run = lambda endpoint: held.update(mocap=Ros2Mocap(endpoint))
    try:
        flight.start("--mocap", "ros2")
        if silence:
            flight.wait_for("sent start")
            time.sleep(2.0)  # mid-course: the moment the body's topic goes silent, chosen
            held["mocap"].silence(silence)
        code, summary = flight.finish()
    finally:
        flight.stop()
        if "mocap" in held:
            held["mocap"].stop()
    return flight, code, summary


def test_the_gate_flies_to_its_goal_on_poses_from_a_labs_ros2_motion_capture_alone(tmp_path) -> None:
    flight, code, summary = fly_on_ros2_poses(tmp_path, GATE)
    log = flight.log()
    assert code == 0 and summary is not None and summary["reached_goal"], log[-3000:]
    assert not any(summary["safety_events"].values()), summary["safety_events"]
    sources = {m.decode(m.MocapStatus, r.data).source for r in read_records(flight.record)
               if r.topic.endswith("/status") and "/mocap/" in r.topic}
    assert sources == {"ros2"}, sources  # no other pose source ran


def test_a_body_whose_ros2_topic_goes_silent_vanishes_and_its_drone_lands(tmp_path) -> None:
    from tests.support.courses import short_course

    flight, code, summary = fly_on_ros2_poses(tmp_path, short_course(tmp_path), silence="cf4")
    assert code == 4 and summary is not None, flight.log()[-3000:]  # degraded: the mocap watchdog landed cf4
    reasons = [e["reason"] for e in summary["safety_events"]["cf4"]]
    assert any(r.startswith("mocap lost for") and r.endswith("landing") for r in reasons), reasons
    assert not any(summary["safety_events"][d] for d in ("cf1", "cf2", "cf3")), summary["safety_events"]
    states = [dict(zip(s.bodies, s.states, strict=True)).get("cf4") for s in
              (m.decode(m.MocapStatus, r.data) for r in read_records(flight.record)
               if r.topic.endswith("/status") and "/mocap/" in r.topic)]
    assert "tracked" in states and states[-1] == "vanished", states[-5:]


def test_the_flights_recording_exports_to_a_bag_with_what_ros2_saw_live(watched_flight, tmp_path) -> None:
    """``export-rosbag`` of the live recording: its ``/swarmpath/poses`` are the frames the lab's node received."""
    from tests.conftest import run_cli
    from tests.test_rosbag_export import read_bag

    flight, report, _, _ = watched_flight
    result = run_cli("export-rosbag", str(flight.record), str(tmp_path / "bag"))
    assert result.returncode == 0, result.stderr
    _, messages = read_bag(tmp_path / "bag")
    bagged = {msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec:
              [(p.position.x, p.position.y, p.position.z) for p in msg.poses] for msg in messages["/swarmpath/poses"]}
    # the bridge may publish before the dashboard records: the frames the node got while the recording ran
    live = {stamp: positions for stamp, _, positions in report["frames"] if min(bagged) <= stamp <= max(bagged)}
    shared = set(bagged) & set(live)
    assert len(shared) >= MIN_DELIVERED * len(live) and len(live) > 500, (len(shared), len(live))
    assert max(float(np.abs(np.array(bagged[s]) - np.array(live[s])).max()) for s in shared) < 1e-9
