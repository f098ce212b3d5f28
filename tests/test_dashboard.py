"""Dashboard: HTTP API over the swarm state, MCAP recorder, and a recording that survives SIGKILL."""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from pathlib import Path

from fastapi.testclient import TestClient
from mcap.reader import make_reader

from services.dashboard.app import create_app
from services.dashboard.state import SwarmState
from shared import messages as m
from shared.keys import Keys
from shared.mcap_reader import read_records
from shared.mcap_writer import McapRecorder
from swarmpath.live.processes import ProcessGroup, free_port
from tests.support.zenoh_helpers import Liveliness, open_session

KEYS = Keys("swarm")


def pose_bytes(seq: int, x: float = 1.0) -> bytes:
    return m.encode(m.Pose(stamp_ns=time.time_ns(), seq=seq, position=(x, 2.0, 1.0), orientation=(0, 0, 0, 1.0)))


def test_api_reports_latest_drone_state_and_services() -> None:
    state = SwarmState(KEYS)
    state.ingest("swarm/drone/cf1/pose", pose_bytes(0, 1.0), time.time_ns())
    state.ingest("swarm/drone/cf1/pose", pose_bytes(1, 1.5), time.time_ns())
    state.ingest("swarm/drone/cf1/status", b"garbage", time.time_ns())
    state.set_alive("swarm/alive/planner/main", True)
    state.set_alive("swarm/alive/follower/cf1", True)
    state.set_alive("swarm/alive/follower/cf1", False)
    client = TestClient(create_app(state), base_url="http://127.0.0.1")

    health = client.get("/api/health").json()
    assert health["status"] == "ok" and health["samples"] == 2 and health["bad_inputs"] == 1

    swarm = client.get("/api/swarm").json()
    assert swarm["drones"]["cf1"]["pose"]["position"] == [1.5, 2.0, 1.0]
    assert swarm["drones"]["cf1"]["pose"]["seq"] == 1
    assert 0 <= swarm["drones"]["cf1"]["pose_age_s"] < 5
    assert "status" not in swarm["drones"]["cf1"]
    assert {(s["service"], s["instance"], s["alive"]) for s in swarm["services"]} == {
        ("planner", "main", True), ("follower", "cf1", False)}
    assert client.get("/api/nothing").status_code == 404


def test_api_shows_each_mocap_body_as_its_bridge_sees_it_and_only_the_scenario_s() -> None:
    state = SwarmState(KEYS, ["cf1", "cf2"], pole_names=["gate_left"])
    status = m.MocapStatus(stamp_ns=time.time_ns(), seq=0, source="vicon", bodies=("cf1", "cf2", "gate_left", "forged"),
                           states=("tracked", "vanished", "unseen", "tracked"), rates_hz=(100.0, 12.0, 0.0, 100.0),
                           ages_s=(0.01, 0.4, -1.0, 0.0))
    assert state.ingest("swarm/mocap/main/status", m.encode(status), time.time_ns())
    bodies = TestClient(create_app(state), base_url="http://127.0.0.1").get("/api/swarm").json()["mocap"]
    assert set(bodies) == {"cf1", "cf2", "gate_left"}  # a body no scenario names is not shown
    assert bodies["cf1"]["state"] == "tracked" and bodies["cf1"]["rate_hz"] == 100.0
    assert bodies["cf2"] == {"state": "vanished", "rate_hz": 12.0, "age_s": 0.4, "source": "vicon",
                             "status_age_s": bodies["cf2"]["status_age_s"]}
    assert bodies["gate_left"]["state"] == "unseen" and 0 <= bodies["gate_left"]["status_age_s"] < 5


def test_recorder_writes_msgpack_channels_with_json_schemas(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with McapRecorder(path, KEYS) as rec:
        for i in range(10):
            rec.write("swarm/drone/cf1/pose", pose_bytes(i), 1_000 + i)
        rec.write("swarm/custom/thing", b"\x01\x02", 2_000)
    rec.close()  # a second close is harmless
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 11
        channels = {c.topic: c for c in summary.channels.values()}
        assert channels["swarm/drone/cf1/pose"].message_encoding == "msgpack"
        schema = summary.schemas[channels["swarm/drone/cf1/pose"].schema_id]
        assert schema.name == "swarmpath.Pose" and schema.encoding == "jsonschema"
        assert "orientation" in json.loads(schema.data)["properties"]
        assert channels["swarm/custom/thing"].schema_id == 0
    records = list(read_records(path))
    assert [m.decode(m.Pose, r.data).seq for r in records[:10]] == list(range(10))


def test_recording_survives_sigkill(router: str, tmp_path: Path) -> None:
    """The dashboard is killed mid-recording; what it flushed stays readable."""
    path = tmp_path / "crash.mcap"
    procs = ProcessGroup()
    dashboard = procs.start("dashboard", [sys.executable, "-m", "services.dashboard", "--connect", router,
                                          "--port", str(free_port()), "--record", str(path)])
    try:
        with open_session(router) as session:
            assert Liveliness(session).wait("swarm/alive/dashboard/main")
            pub = session.declare_publisher("swarm/drone/cf1/pose")
            sent = 0
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline:  # 2 s of poses at ~200 Hz
                pub.put(pose_bytes(sent))
                sent += 1
                time.sleep(0.005)
            dashboard.proc.send_signal(signal.SIGKILL)
            dashboard.proc.wait(timeout=5)
            pub.undeclare()
    finally:
        procs.stop()
    records = [r for r in read_records(path) if r.topic == "swarm/drone/cf1/pose"]
    assert len(records) > 0.4 * sent, f"only {len(records)} of {sent} poses survived the crash"
    seqs = [m.decode(m.Pose, r.data).seq for r in records]
    assert seqs == list(range(len(seqs)))  # a prefix, intact and in order


def test_a_mocap_frame_and_a_setpoint_batch_show_per_drone() -> None:
    state = SwarmState(Keys(), ["cf1", "cf2"])
    frame = m.MocapFrame(stamp_ns=5, seq=3, ids=("cf1", "cf2", "cf9"), positions=((1.0, 2.0, 1.0), (0.0, 0.5, 1.0),
                                                                                  (9.0, 9.0, 9.0)),
                         orientations=(m.IDENTITY_QUATERNION,) * 3)
    batch = m.SetpointBatch(stamp_ns=6, seq=4, ids=("cf2",), positions=((0.1, 0.5, 1.0),), velocities=((0.0,) * 3,),
                            yaws=(0.0,))
    assert state.ingest("swarm/mocap/main/frame", m.encode(frame), time.time_ns())
    assert state.ingest("swarm/follower/cf2/setpoints", m.encode(batch), time.time_ns())
    drones = json.loads(state.snapshot_since(-math.inf))["drones"]
    assert set(drones) == {"cf1", "cf2"}   # a drone outside the scenario is not shown
    assert drones["cf1"]["pose"]["position"] == [1.0, 2.0, 1.0] and drones["cf2"]["pose"]["seq"] == 3
    assert drones["cf2"]["setpoint"]["position"] == [0.1, 0.5, 1.0] and "setpoint" not in drones["cf1"]
