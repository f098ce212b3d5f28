"""Dashboard HTTP API with TestClient: token-guarded controls, recordings, the WebSocket, bad requests."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from services.dashboard.app import create_app
from services.dashboard.recordings import Recordings
from services.dashboard.settings import DashboardSettings
from services.dashboard.state import SwarmState, scenario_view
from shared import messages as m
from shared.keys import Keys
from tests.conftest import gate_scenario

KEYS = Keys("swarm")
TOKEN = "test-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture
def setup(tmp_path: Path):
    state = SwarmState(KEYS)
    recordings = Recordings(tmp_path, KEYS, 0.5, 10_000_000)
    sent: list[tuple[str, tuple[str, ...]]] = []
    app = create_app(state, DashboardSettings(token=TOKEN, record_dir=tmp_path), recordings,
                     lambda c, d: sent.append((c, d)), scenario_view(gate_scenario()))
    return TestClient(app, base_url="http://127.0.0.1"), state, recordings, sent


def test_commands_need_the_token(setup) -> None:
    client, _, _, sent = setup
    assert client.post("/api/cmd/land").status_code == 401
    assert client.post("/api/cmd/land", headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert client.post("/api/cmd/land", headers={"Authorization": TOKEN}).status_code == 401
    assert client.post("/api/cmd/land", headers=AUTH).json() == {"sent": "land", "drones": []}
    assert client.post("/api/cmd/estop", headers=AUTH, json={"drones": ["cf2"]}).status_code == 200
    assert sent == [("land", ()), ("estop", ("cf2",))]


@pytest.mark.parametrize(("path", "body"), [
    ("/api/cmd/selfdestruct", None),
    ("/api/cmd/land", {"drones": "cf1"}),
    ("/api/cmd/land", {"drones": ["bad id!"]}),
    ("/api/cmd/land", [1, 2, 3]),
])
def test_malformed_commands_get_a_4xx(setup, path: str, body) -> None:
    client, _, _, sent = setup
    response = client.post(path, headers=AUTH, json=body)
    assert 400 <= response.status_code < 500 and response.json()["detail"]
    assert sent == []


def test_recordings_start_list_download_stop(setup) -> None:
    client, _, recordings, _ = setup
    assert client.post("/api/recordings/start").status_code == 401
    name = client.post("/api/recordings/start", headers=AUTH).json()["recording"]
    assert client.post("/api/recordings/start", headers=AUTH).status_code == 409
    pose = m.encode(m.Pose(stamp_ns=1, seq=0, position=(0.0, 0.0, 1.0), orientation=(0.0, 0.0, 0.0, 1.0)))
    for i in range(50):
        recordings.write("swarm/drone/cf1/pose", pose, 1_000_000_000 + i * 10_000_000)
    listed = client.get("/api/recordings").json()
    assert listed[0]["name"] == name and listed[0]["active"] and listed[0]["messages"] == 50
    assert client.post("/api/recordings/stop", headers=AUTH).json() == {"stopped": name}
    done = client.get("/api/recordings").json()[0]
    assert not done["active"] and done["messages"] == 50 and done["duration_s"] == pytest.approx(0.49)
    download = client.get(f"/api/recordings/{name}")
    assert download.status_code == 200 and download.content[:8] == b"\x89MCAP0\r\n"
    assert client.get("/api/recordings/..%2F..%2Fetc%2Fpasswd").status_code in (400, 404)
    assert client.get("/api/recordings/nope.mcap").status_code == 404
    assert client.post("/api/recordings/stop", headers=AUTH).status_code == 409


def test_recordings_rotate_by_size(tmp_path: Path) -> None:
    recordings = Recordings(tmp_path, KEYS, 0.0, 20_000)
    recordings.start(tmp_path / "big.mcap")
    payload = bytes(range(256)) * 4
    for i in range(200):
        recordings.write("swarm/custom/blob", payload, i)
    recordings.stop()
    names = sorted(p.name for p in tmp_path.glob("*.mcap"))
    assert names[0] == "big-001.mcap" and "big.mcap" in names and len(names) >= 3


def test_websocket_streams_the_latest_state(setup) -> None:
    client, state, _, _ = setup
    state.ingest("swarm/drone/cf1/pose", m.encode(m.Pose(stamp_ns=1, seq=0, position=(1.0, 2.0, 1.0),
                                                         orientation=(0.0, 0.0, 0.0, 1.0))), time.time_ns())
    with client.websocket_connect("ws://127.0.0.1/ws") as ws:
        first = ws.receive_json()
        assert first["drones"]["cf1"]["pose"]["position"] == [1.0, 2.0, 1.0]
        state.ingest("swarm/drone/cf1/pose", m.encode(m.Pose(stamp_ns=2, seq=1, position=(1.5, 2.0, 1.0),
                                                             orientation=(0.0, 0.0, 0.0, 1.0))), time.time_ns())
        for _ in range(10):
            ws.send_text("next")  # the page asks for the next snapshot once it has drawn the last
            frame = ws.receive_json()
            if frame["drones"]["cf1"]["pose"]["seq"] == 1:
                break
        assert frame["drones"]["cf1"]["pose"]["position"] == [1.5, 2.0, 1.0]
        assert abs(frame["built_s"] - time.time()) < 5


def test_page_scenario_and_openapi(setup) -> None:
    client, _, _, _ = setup
    page = client.get("/")
    assert page.status_code == 200 and "<canvas id=\"top\"" in page.text
    assert client.get("/api/scenario").json()["obstacles"][0]["name"] == "gate_left"
    assert "/api/cmd/{command}" in client.get("/openapi.json").json()["paths"]


def test_a_client_that_has_not_drawn_gets_nothing_more_then_the_latest(setup) -> None:
    """The page is paced: nothing queues up for a page that is slow to draw (the backlog an operator saw
    as 6 s old poses); when it asks again it gets the state as it is now."""
    client, state, _, _ = setup
    with client.websocket_connect("ws://127.0.0.1/ws") as ws:
        ws.receive_json()
        for seq in range(1, 6):  # the swarm moves on while the page is busy
            state.ingest("swarm/drone/cf1/pose", m.encode(m.Pose(stamp_ns=seq, seq=seq, position=(float(seq), 0, 1.0),
                                                                 orientation=(0.0, 0.0, 0.0, 1.0))), time.time_ns())
            time.sleep(0.05)
        asked = time.time()
        ws.send_text("next")
        frame = ws.receive_json()
        assert frame["drones"]["cf1"]["pose"]["seq"] == 5
        assert frame["built_s"] >= asked - 0.05  # built for this request (within one snapshot period)
