"""The ROS 2 bridge's core and node without ROS 2 or a bus (services/ros2_bridge/core.py, node.py): what each
SwarmPath message becomes, when per-drone streams go out, the markers and diagnostics, commands from ROS 2."""

from __future__ import annotations

import numpy as np
import pytest

from services.ros2_bridge.core import MARKER_PERIOD_S, Out, Ros2BridgeCore
from services.ros2_bridge.mapping import (
    TOPICS,
    DiagnosticLevel,
    Durability,
    MarkerType,
    PoseArray,
    Reliability,
    qos_of,
    ring,
    ros_time,
    topic_name,
)
from services.ros2_bridge.node import SPIN_EVERY, Ros2Node
from shared import messages as m
from shared.units import NS_PER_S
from tests.conftest import gate_scenario
from tests.support.fake_context import fake_context

T0 = 1_766_000_000 * NS_PER_S
"""A stamp [ns since the Unix epoch]."""


def frame(stamp_ns: int, ids: tuple[str, ...], shift: float = 0.0) -> m.MocapFrame:
    positions = np.array([[k + shift, -k, 0.5] for k in range(len(ids))], dtype=float)
    orientations = np.tile([0.0, 0.0, 0.0, 1.0], (len(ids), 1))
    return m.MocapFrame(stamp_ns=stamp_ns, seq=0, ids=ids, positions=positions, orientations=orientations)


def test_every_frame_is_one_pose_array_in_the_scenarios_order_stamped_with_the_frames_stamp() -> None:
    core = Ros2BridgeCore(gate_scenario())
    out = core.frame(frame(T0 + 123, ("cf3", "cf1", "intruder", "cf2")))
    arrays = [o for o in out if o.topic == "poses"]
    assert len(arrays) == 1
    record = arrays[0].record
    assert isinstance(record, PoseArray) and record.header.stamp_ns == T0 + 123 and record.header.frame_id == "world"
    # cf1 (row 1), cf2 (row 3), cf3 (row 0); a body not in the scenario is not a drone of it
    assert record.poses[:, :3].tolist() == [[1.0, -1.0, 0.5], [3.0, -3.0, 0.5], [0.0, 0.0, 0.5]]
    assert record.poses[:, 3:].tolist() == [[0.0, 0.0, 0.0, 1.0]] * 3
    assert ros_time(T0 + 123) == (1_766_000_000, 123)


def test_each_drones_own_pose_goes_out_at_the_pose_rate_by_the_frames_stamps() -> None:
    core = Ros2BridgeCore(gate_scenario(), pose_rate_hz=30.0)
    ids = ("cf1", "cf2", "cf3", "cf4")
    sent = {d: 0 for d in ids}
    for k in range(100):  # one second of 100 Hz frames
        for o in core.frame(frame(T0 + k * NS_PER_S // 100, ids)):
            if o.topic == "{id}/pose":
                sent[o.drone_id] += 1
    assert all(n == 30 for n in sent.values()), sent  # every third or fourth frame: 30 a second


def test_setpoints_and_the_leader_are_thinned_too_and_the_path_goes_out_whole() -> None:
    core = Ros2BridgeCore(gate_scenario(), pose_rate_hz=10.0)
    out = []
    for k in range(50):
        stamp = T0 + k * NS_PER_S // 50
        out += core.setpoints(stamp, ("cf1", "nobody"), np.array([[1.0, 2.0, 0.5], [0.0, 0.0, 0.0]]))
        out += core.leader_state(m.LeaderState(stamp_ns=stamp, seq=k, position=(1.0, 0.0, 0.5),
                                               velocity=(0.1, 0.0, 0.0), phase="running", progress=0.1))
    # 10 Hz of 50 Hz inputs over 0.98 s: slots at 0, 0.1, ... 0.9, and 1.0 due from 0.98
    assert sum(o.topic == "{id}/setpoint" for o in out) == 11 and {o.drone_id for o in out if o.drone_id} == {"cf1"}
    assert sum(o.topic == "leader/pose" for o in out) == 11
    [path] = core.leader_path(m.LeaderPath(stamp_ns=T0, seq=0, points=((0.0, 0.0, 0.5), (1.0, 0.0, 0.5))))
    assert path.topic == "leader/path" and [p.pose[0] for p in path.record.poses] == [(0.0, 0.0, 0.5),
                                                                                         (1.0, 0.0, 0.5)]


def test_a_stream_nobody_reads_is_not_built_yet_the_markers_still_show_where_each_drone_is() -> None:
    core = Ros2BridgeCore(gate_scenario())
    core.read = frozenset()  # nobody reads any stream: the bridge builds none (the markers are latched: always)
    assert core.frame(frame(T0, ("cf1", "cf2"), shift=0.25)) == []
    assert core.setpoints(T0, ("cf1",), np.array([[1.0, 2.0, 3.0]])) == []
    [markers] = [o.record for o in core.tick(T0) if o.topic == "markers"]
    assert [mk.pose[0] for mk in markers.markers if mk.ns == "drones"] == [(0.25, 0.0, 0.5), (1.25, -1.0, 0.5)]
    core.read = frozenset({"poses"})  # an RViz on the PoseArray alone
    assert [o.topic for o in core.frame(frame(T0 + NS_PER_S, ("cf1", "cf2")))] == ["poses"]


def test_markers_show_poles_with_both_rings_the_goal_drones_and_each_drones_link() -> None:
    sc = gate_scenario()
    core = Ros2BridgeCore(sc)
    core.frame(frame(T0, ("cf1", "cf2")))
    core.leader_state(m.LeaderState(stamp_ns=T0, seq=0, position=(5.0, 0.0, 0.5), velocity=(0.0, 0.0, 0.0),
                                    phase="running", progress=0.5))
    pole = sc.obstacles[0]
    core.link("cf2", m.Link(stamp_ns=T0, seq=0, kind="obstacle", target=pole.name, offset=(0.0, 0.0, 0.0)))
    [out] = [o for o in core.tick(T0) if o.topic == "markers"]
    by_ns: dict[str, list] = {}
    for mk in out.record.markers:
        by_ns.setdefault(mk.ns, []).append(mk)
    assert len(by_ns["poles"]) == len(by_ns["r_apf"]) == len(by_ns["r_imp"]) == len(sc.obstacles)
    apf = by_ns["r_apf"][0]
    radius = np.hypot(apf.points[5][0] - pole.center[0], apf.points[5][1] - pole.center[1])
    assert apf.type == MarkerType.LINE_STRIP and radius == pytest.approx(pole.r_apf)
    assert [mk.text for mk in by_ns["drones"]] == ["cf1", "cf2"] and len(by_ns["goal"]) == len(by_ns["leader"]) == 1
    to_leader, to_pole = by_ns["links"]
    assert to_leader.points == ((0.0, 0.0, 0.5), (5.0, 0.0, 0.5))  # cf1 to the leader
    assert to_pole.points == ((1.0, -1.0, 0.5), (*pole.center, 0.5))  # cf2 to its pole
    assert [o.topic for o in core.tick(T0 + 1)] == []  # nothing changed: not before the period
    core.link("cf2", m.Link(stamp_ns=T0, seq=1, kind="leader", target="", offset=(0.0, 0.0, 0.0)))
    assert [o.topic for o in core.tick(T0 + 2)] == ["markers"]  # a link changed: at once
    assert [o.topic for o in core.tick(T0 + int(MARKER_PERIOD_S * NS_PER_S) + 2)] == ["markers"]


def test_diagnostics_tell_a_safety_reason_an_emergency_an_unknown_battery_and_a_vanished_service() -> None:
    core = Ros2BridgeCore(gate_scenario())
    status = {"cf1": ("flying", "", 3.9), "cf2": ("flying", "safety: no setpoint for 0.31 s, holding position", 3.9),
              "cf3": ("emergency", "safety: link lost", 0.0)}
    for drone, (state, reason, battery) in status.items():
        core.status(drone, m.DroneStatus(stamp_ns=T0, seq=0, state=state, battery_v=battery, link_quality=1.0,
                                         link_latency_s=0.0, reason=reason))
    core.presence({"planner/main", "radio/main"})
    core.presence({"radio/main"})
    [out] = [o for o in core.tick(T0) if o.topic == "status"]
    levels = {s.name: (s.level, dict(s.values)) for s in out.record.status}
    assert levels["swarmpath/service/planner/main"][0] == DiagnosticLevel.ERROR
    assert levels["swarmpath/service/radio/main"][0] == DiagnosticLevel.OK
    assert levels["swarmpath/drone/cf1"][0] == DiagnosticLevel.OK
    assert levels["swarmpath/drone/cf2"][0] == DiagnosticLevel.WARN
    assert levels["swarmpath/drone/cf3"][0] == DiagnosticLevel.ERROR
    assert levels["swarmpath/drone/cf3"][1]["battery_v"] == "unknown"
    assert levels["swarmpath/drone/cf4"][0] == DiagnosticLevel.STALE


def test_the_topic_table_states_each_topics_qos() -> None:
    assert qos_of("poses").reliability == Reliability.BEST_EFFORT
    assert qos_of("markers").durability == Durability.TRANSIENT_LOCAL and qos_of("leader/path").depth == 1
    assert topic_name("{id}/pose", "cf1") == "/swarmpath/cf1/pose"
    assert len({t.name for t in TOPICS}) == len(TOPICS)
    assert ring((1.0, 2.0), 0.5, 0.3)[0] == pytest.approx(ring((1.0, 2.0), 0.5, 0.3)[-1])  # closed


class ListPort:
    """Stands in for DDS: keeps what the node publishes; calls come from the test."""

    def __init__(self, on_command) -> None:
        self.on_command = on_command
        self.sent: list[Out] = []
        self.closed = False

    def publish(self, out: Out) -> bool:
        self.sent.append(out)
        return True

    def wants(self, pattern: str) -> bool:
        return True

    def spin(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True


def test_the_node_publishes_every_frame_and_relays_a_ros2_call_as_a_command_only_when_asked() -> None:
    ports: list[ListPort] = []

    def make(on_command) -> ListPort:
        ports.append(ListPort(on_command))
        return ports[-1]

    sc = gate_scenario()
    ctx, bus = fake_context("ros2", sc)
    node = Ros2Node(ctx, make, commands=True)
    ids = ("cf1", "cf2", "cf3", "cf4")
    for k in range(3):  # three frames between two ticks: each its own PoseArray
        bus.put(ctx.keys.mocap_frame("main"), m.encode(frame(T0 + k * NS_PER_S // 100, ids)))
    bus.put(ctx.keys.mocap_frame("main"), b"\x93garbage")
    node.tick(T0)
    port = ports[0]
    assert sum(o.topic == "poses" for o in port.sent) == 3 and ctx.counters.bad_inputs == 1
    assert port.on_command("land") == "land sent to every drone"
    for k in range(SPIN_EVERY):  # calls are served every SPIN_EVERY loops
        node.tick(T0 + 1 + k)
    [cmd] = bus.messages(ctx.keys.cmd, m.Command)
    assert cmd.command == "land" and cmd.drones == ()
    quiet_ctx, _ = fake_context("ros2", sc)
    Ros2Node(quiet_ctx, make, commands=False)
    assert ports[1].on_command is None  # no command services without --ros2-commands


def test_the_shipped_rviz_config_shows_our_topics_with_their_own_qos() -> None:
    import yaml

    from tests.conftest import ROOT

    config = yaml.safe_load((ROOT / "docs" / "swarmpath.rviz").read_text())
    assert config["Visualization Manager"]["Global Options"]["Fixed Frame"] == "world"
    shown = {d["Topic"]["Value"]: d["Topic"] for d in config["Visualization Manager"]["Displays"] if "Topic" in d}
    words = {Reliability.BEST_EFFORT: "Best Effort", Reliability.RELIABLE: "Reliable",
             Durability.VOLATILE: "Volatile", Durability.TRANSIENT_LOCAL: "Transient Local"}
    for pattern in ("markers", "poses", "leader/path", "leader/pose"):
        topic, qos = shown[topic_name(pattern)], qos_of(pattern)
        assert (topic["Reliability Policy"], topic["Durability Policy"], topic["Depth"]) == (
            words[qos.reliability], words[qos.durability], qos.depth), pattern


def test_every_record_written_straight_to_cdr_is_what_rclpy_reads_back() -> None:
    """Each of the core's records, in every alignment its strings can leave, against rclpy's own objects
    (tests/support/ros2_messages.py): rclpy reads our bytes as it reads its own (float32 colours included:
    both sides compared after one trip through CDR), and the lengths agree (padding bytes are not defined)."""
    pytest.importorskip("rclpy", reason="ROS 2 is an extra: make test installs it")
    from rclpy.serialization import deserialize_message, serialize_message

    from services.ros2_bridge import cdr
    from services.ros2_bridge.mapping import DiagnosticArray, DiagnosticStatus, Header, MarkerArray, Path, PoseStamped
    from tests.support.ros2_messages import message_types, to_ros_message

    types = message_types()
    records: list[object] = [MarkerArray(()), Path(Header(T0), ()), DiagnosticArray(Header(T0), ())]
    for frame_id in ("world", "", "a", "abc", "a_frame_named_at_length"):  # every alignment of what follows
        header = Header(T0 + 123_456_789, frame_id)
        one = PoseStamped(header, ((1.0, -2.5, 0.3), (0.0, 0.1, 0.2, 0.97)))
        records += [one, Path(header, (one, PoseStamped(Header(T0, frame_id * 2), one.pose)))]
        records += [PoseArray(header, np.array([[k, 2.0 * k, 0.5, 0.0, 0.0, 0.0, 1.0] for k in range(count)],
                                               dtype=float).reshape(count, 7)) for count in (0, 1, 3)]
        records.append(DiagnosticArray(header, (
            DiagnosticStatus(DiagnosticLevel.WARN, f"swarmpath/drone/{frame_id}", frame_id, "cf1",
                             (("state", frame_id), ("k" * len(frame_id), "v"))),
            DiagnosticStatus(DiagnosticLevel.OK, "x", "", ""))))
    core = Ros2BridgeCore(gate_scenario())  # the markers as the bridge builds them: poles, rings, links, text
    core.frame(frame(T0, ("cf1", "cf2", "cf3")))
    core.leader_state(m.LeaderState(stamp_ns=T0, seq=0, phase=m.LeaderPhase.RUNNING, position=(0.0, 0.0, 1.0),
                                    velocity=(0.0, 0.0, 0.0), progress=0.5))
    core.link("cf2", m.Link(stamp_ns=T0, seq=0, kind=m.LinkKind.OBSTACLE, target=core.scenario.obstacles[0].name,
                          offset=(0.0, 0.0, 0.0)))
    records += [core.markers(T0), core.diagnostics(T0)]
    for record in records:
        expected = to_ros_message(types, record)
        ours = cdr.SERIALISERS[type(record)](record)
        theirs = serialize_message(expected)
        assert len(ours) == len(theirs), record
        assert deserialize_message(ours, type(expected)) == deserialize_message(theirs, type(expected)), record
