"""``swarmpath export-rosbag``: a recording as a rosbag2 bag, read back by an independent reader (the ``rosbags``
package, which knows rosbag2's layout and ROS 2's CDR without ROS 2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader

from shared import messages as m
from shared.mcap_reader import read_records
from tests.conftest import SCENARIOS, run_cli

pytest.importorskip("rclpy", reason="ROS 2 is an extra: make test installs it (pip install '.[ros2]')")


def read_bag(bag: Path) -> tuple[dict[str, str], dict[str, list]]:
    """Each topic's type, and its messages as ``rosbags`` deserialises them."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    messages: dict[str, list] = {}
    with Reader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for connection, _, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(store.deserialize_cdr(raw, connection.msgtype))
    return types, messages


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """An offline run's recording of the gate, and its bag."""
    tmp = tmp_path_factory.mktemp("rosbag")
    src, bag = tmp / "flight.mcap", tmp / "bag"
    assert run_cli("experiment", str(SCENARIOS / "gate.yaml"), "--record", str(src)).returncode == 0
    result = run_cli("export-rosbag", str(src), str(bag))
    assert result.returncode == 0, result.stderr
    return src, bag


def test_an_offline_recording_becomes_a_bag_with_the_live_bridges_topics_and_the_same_poses(exported) -> None:
    src, bag = exported
    types, messages = read_bag(bag)
    assert types["/swarmpath/poses"] == "geometry_msgs/msg/PoseArray"
    assert types["/swarmpath/cf1/pose"] == "geometry_msgs/msg/PoseStamped"
    assert types["/swarmpath/markers"] == "visualization_msgs/msg/MarkerArray"
    recorded: dict[int, dict[str, tuple[float, ...]]] = {}
    for rec in read_records(src):
        if rec.topic.startswith("swarm/drone/") and rec.topic.endswith("/pose"):
            pose = m.decode(m.Pose, rec.data)
            recorded.setdefault(pose.stamp_ns, {})[rec.topic.split("/")[2]] = pose.position
    arrays = messages["/swarmpath/poses"]
    assert len(arrays) == len(recorded)  # one PoseArray a stamp
    for msg in arrays:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        expected = [recorded[stamp][d] for d in ("cf1", "cf2", "cf3", "cf4")]
        got = [(p.position.x, p.position.y, p.position.z) for p in msg.poses]
        assert np.allclose(got, expected, rtol=0, atol=1e-9) and msg.header.frame_id == "world"


def test_the_bag_is_laid_out_as_rosbag2_writes_it(exported) -> None:
    src, bag = exported
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (info["version"], info["storage_identifier"], info["ros_distro"]) == (9, "mcap", "jazzy")
    assert info["relative_file_paths"] == ["bag_0.mcap"] and info["files"][0]["path"] == "bag_0.mcap"
    counted = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert sum(counted.values()) == info["message_count"] == info["files"][0]["message_count"]
    markers = next(t["topic_metadata"] for t in info["topics_with_message_count"]
                   if t["topic_metadata"]["name"] == "/swarmpath/markers")
    assert markers["serialization_format"] == "cdr"
    assert markers["offered_qos_profiles"][0]["durability"] == "transient_local"
    with open(bag / "bag_0.mcap", "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["history"] == "keep_last"
        pose_array = next(s for s in summary.schemas.values() if s.name == "geometry_msgs/msg/PoseArray")
        assert b"MSG: geometry_msgs/Pose\n" in pose_array.data and b"MSG: builtin_interfaces/Time\n" in pose_array.data
    again = run_cli("export-rosbag", str(src), str(bag))
    assert again.returncode == 2 and again.stderr.strip().splitlines() == [
        f"swarmpath export-rosbag: {bag} exists; a bag is never written over"]
