"""Looking back on a flight (issue 26): the review API over a recording made by ``swarmpath experiment
--record``, served by the live dashboard and by ``swarmpath review``; what a bad file or question gets.
(``swarmpath run``'s recordings: tests/test_run.py; the page in a browser: tests/test_dashboard_browser.py.)"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from services.dashboard.app import create_app
from services.dashboard.recordings import Recordings
from services.dashboard.settings import DashboardSettings
from services.dashboard.state import SwarmState
from shared import messages as m
from shared.keys import Keys
from shared.mcap_writer import McapRecorder
from swarmpath.analysis.review import OneRecording
from tests.conftest import SCENARIOS, run_cli
from tests.support.recordings import last_frame_positions

NAME = "obstacles.mcap"
KEYS = Keys("swarm")


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """The obstacles scenario flown offline and recorded: the recording, the summary the experiment printed."""
    folder = tmp_path_factory.mktemp("review")
    record = folder / NAME
    result = run_cli("experiment", str(SCENARIOS / "obstacles.yaml"), "--json", "--record", str(record))
    assert result.returncode == 0, result.stderr
    return record, json.loads(result.stdout)


@pytest.fixture(scope="module")
def live(flown, tmp_path_factory: pytest.TempPathFactory) -> TestClient:
    """The live dashboard with the recording in its recordings directory (one app: each index built once)."""
    folder = tmp_path_factory.mktemp("live")
    shutil.copy(flown[0], folder / NAME)
    app = create_app(SwarmState(KEYS), DashboardSettings(record_dir=folder), Recordings(folder, KEYS, 0.5, 10_000_000))
    return TestClient(app, base_url="http://127.0.0.1")


@pytest.mark.parametrize("t", [0.0, 3.3, 7.3, 12.01])
def test_the_swarm_at_t_is_what_the_recording_held_at_t(live, flown, t: float) -> None:
    state = live.get(f"/api/recordings/{NAME}/state", params={"t": t}).json()
    expected = last_frame_positions(flown[0], t)
    assert set(state["drones"]) == set(expected) == {"cf1", "cf2", "cf3", "cf4"}
    for drone, position in expected.items():
        assert state["drones"][drone]["pose"]["position"] == pytest.approx(position, abs=1e-4), drone
    assert {"setpoint", "status", "link"} <= set(state["drones"]["cf1"]) and state["leader"]["phase"] in (
        "idle", "running", "reached") and state["t"] == t


def test_the_closest_approach_in_the_series_is_the_summary_s_decimated_or_not(live, flown) -> None:
    meta = live.get(f"/api/recordings/{NAME}/meta").json()
    start, land = meta["mission"]["start_s"], meta["mission"]["land_s"]
    assert meta["drones"] == ["cf1", "cf2", "cf3", "cf4"] and 0 < start < land < meta["duration_s"]
    closest = min(p["min_distance_m"] for p in flown[1]["pairs"].values())
    for points in (0, 40):
        series = live.get(f"/api/recordings/{NAME}/series", params={"name": "min_pair_distance_m",
                                                                      "points": points}).json()
        assert len(series["t"]) == len(series["values"]) == len(series["labels"])
        in_mission = [v for t, v in zip(series["t"], series["values"], strict=True) if start <= t <= land]
        assert round(min(in_mission), 4) == closest, points
    assert len(series["t"]) <= 40 + 2  # decimated: each bucket its minimum and its maximum
    pair = min(flown[1]["pairs"], key=lambda k: flown[1]["pairs"][k]["min_distance_m"])
    assert series["labels"][series["values"].index(min(series["values"]))] == pair


def test_each_drone_s_series_are_there_and_its_clearance_is_the_summary_s(live, flown) -> None:
    meta = live.get(f"/api/recordings/{NAME}/meta").json()
    start, land = meta["mission"]["start_s"], meta["mission"]["land_s"]
    for drone, figures in flown[1]["drones"].items():
        clearance = live.get(f"/api/recordings/{NAME}/series", params={"name": f"clearance_m:{drone}",
                                                                         "points": 0}).json()
        in_mission = [v for t, v in zip(clearance["t"], clearance["values"], strict=True) if start <= t <= land]
        assert round(min(in_mission), 4) == figures["min_obstacle_clearance_m"], drone
        speed = live.get(f"/api/recordings/{NAME}/series", params={"name": f"speed_mps:{drone}"}).json()
        assert 0.2 < max(speed["values"]) < 2.0  # the leader's 0.4 m/s and the deflections round the poles
    for name in ("setpoint_latency_s", "pose_latency_s", "tracking_error_m:cf1"):
        assert live.get(f"/api/recordings/{NAME}/series", params={"name": name}).json()["t"]


def test_the_commands_and_the_landings_are_events_at_their_times(live, flown) -> None:
    events = live.get(f"/api/recordings/{NAME}/events").json()
    meta = live.get(f"/api/recordings/{NAME}/meta").json()
    commands = [(e["t"], e["text"]) for e in events if e["kind"] == "command"]
    assert [text for _, text in commands] == ["takeoff", "start", "land"]
    assert commands[1][0] == meta["mission"]["start_s"] and commands[2][0] == meta["mission"]["land_s"]
    assert {e["drone"] for e in events if e["kind"] == "landed"} == {"cf1", "cf2", "cf3", "cf4"}
    assert [e["t"] for e in events] == sorted(e["t"] for e in events)


def test_the_page_is_served_and_the_live_page_links_every_recording_to_it(live) -> None:
    page = live.get(f"/review/{NAME}")
    assert page.status_code == 200 and 'id="timeline"' in page.text and 'id="play"' in page.text
    assert '"/review/" + encodeURIComponent(r.name)' in live.get("/").text


def test_bad_questions_get_a_4xx_naming_what_is_wrong(live) -> None:
    assert live.get("/api/recordings/none.mcap/meta").status_code == 404
    assert live.get("/api/recordings/..%2Fetc.mcap/meta").status_code in (400, 404)
    wrong_t = live.get(f"/api/recordings/{NAME}/state", params={"t": 1e6})
    assert wrong_t.status_code == 422 and "t must be within" in wrong_t.json()["detail"]
    assert live.get(f"/api/recordings/{NAME}/state", params={"t": "soon"}).status_code == 422
    unknown = live.get(f"/api/recordings/{NAME}/series", params={"name": "altitude:cf9"})
    assert unknown.status_code == 404 and "known:" in unknown.json()["detail"]
    (live.app.state.recordings.directory / "junk.mcap").write_bytes(b"not an mcap file at all")
    assert live.get("/api/recordings/junk.mcap/meta").status_code == 422


def test_review_serves_one_recording_and_nothing_else(flown) -> None:
    record = flown[0]
    app = create_app(SwarmState(Keys("swarm")), DashboardSettings(), OneRecording(record))
    client = TestClient(app, base_url="http://127.0.0.1")
    assert client.get(f"/api/recordings/{NAME}/meta").json()["scenario"] == "obstacles"
    assert [r["name"] for r in client.get("/api/recordings").json()] == [NAME]
    assert client.get("/api/recordings/other.mcap/meta").status_code == 404


def test_a_file_that_cannot_be_reviewed_is_one_line_and_exit_2(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + b"garbage" * 10)
    for path, said in ((tmp_path / "none.mcap", "none.mcap: no such recording"),
                       (junk, "junk.mcap: no scenario stored in the recording")):
        result = run_cli("review", str(path), "--port", "1")
        assert result.returncode == 2 and result.stderr == f"swarmpath review: {said}\n", result.stderr


def test_a_schema_version_1_recording_of_frames_statuses_and_a_vanishing_body_reads_the_same(tmp_path: Path) -> None:
    """Rows as nested lists (recordings made before the blocks), swarm-wide frames, a safety status, a body
    the mocap lost and found and a service gone: the index shows the recorded positions and lists those events
    at their times."""
    import msgpack

    from services.dashboard.review import FlightIndex
    from shared.mcap_reader import scenario_metadata

    record = tmp_path / "v1.mcap"
    recorder = McapRecorder(record, KEYS, metadata=scenario_metadata(str(SCENARIOS / "gate.yaml"), "swarm"))
    t0 = 1_000_000_000_000
    ids = ["cf1", "cf2", "cf3", "cf4"]
    for k in range(100):  # 1 s of frames at 100 Hz, cf1 moving along x
        stamp = t0 + k * 10_000_000
        positions = [[0.01 * k, 0.0, 1.0], [1.0, 0.0, 1.0], [2.0, 0.0, 1.0], [3.0, 0.0, 1.0]]
        recorder.write("swarm/mocap/main/frame", msgpack.packb({"v": 1, "stamp_ns": stamp, "seq": k, "ids": ids,
                       "positions": positions, "orientations": [[0.0, 0.0, 0.0, 1.0]] * 4}), stamp)
    held = m.DroneStatus(stamp_ns=t0 + 500_000_000, seq=1, state="flying", battery_v=4.0, link_quality=1.0,
                         link_latency_s=0.0, reason=f"{m.SAFETY_REASON_PREFIX}no setpoint for 0.30 s, holding position")
    recorder.write("swarm/drone/cf2/status", m.encode(held), held.stamp_ns)
    for k, state in enumerate(("tracked", "vanished", "tracked")):
        status = m.MocapStatus(stamp_ns=t0 + (2 + 3 * k) * 100_000_000, seq=k, source="vicon", bodies=("cf3",),
                               states=(state,), rates_hz=(100.0,), ages_s=(0.0,))
        recorder.write("swarm/mocap/main/status", m.encode(status), status.stamp_ns)
    gone = m.ServicePresence(stamp_ns=t0 + 900_000_000, seq=0, service="follower", instance="cf4",
                             change=m.PresenceChange.VANISHED)
    recorder.write(KEYS.presence("main"), m.encode(gone), gone.stamp_ns)
    recorder.close()
    index = FlightIndex(record)
    assert index.state(0.5)["drones"]["cf1"]["pose"]["position"] == pytest.approx([0.5, 0.0, 1.0])
    assert [(e["t"], e["drone"], e["kind"]) for e in index.event_list()] == [
        (0.5, "cf2", "safety"), (0.5, "cf3", "mocap"), (0.8, "cf3", "mocap"), (0.9, "cf4", "service")]
    assert index.event_list()[-1]["text"] == "follower/cf4 vanished"
    t, values, labels = index.series("min_pair_distance_m")
    assert len(t) == 100 and values.min() == pytest.approx(0.01) and labels[-1] == "cf1-cf2"
