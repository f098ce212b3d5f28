"""Findings 4 and 5: the recorder cannot hurt flight, and the dashboard's front door keeps strangers out."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import msgpack
import pytest
from fastapi.testclient import TestClient

from services.dashboard.app import create_app
from services.dashboard.node import DashboardNode, SampleQueue
from services.dashboard.recordings import Recordings, StorageLimits
from services.dashboard.settings import DashboardSettings
from services.dashboard.state import SwarmState
from shared import messages as m
from shared.keys import Keys
from shared.mcap_reader import read_records
from swarmpath.live.processes import ProcessGroup, free_port
from tests.support.zenoh_helpers import Liveliness, open_session, wait_until

KEYS = Keys("swarm")
TOKEN = "hardening-test-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
LOCAL = "http://127.0.0.1"


def pose(seq: int = 0, x: float = 1.0) -> bytes:
    return m.encode(m.Pose(stamp_ns=time.time_ns(), seq=seq, position=(x, 0.0, 1.0), orientation=(0, 0, 0, 1.0)))


def client_for(tmp_path: Path, state: SwarmState | None = None, **settings) -> tuple[TestClient, list, Recordings]:
    sent: list = []
    recordings = Recordings(tmp_path, KEYS, 0.5, 10_000_000)
    app = create_app(state or SwarmState(KEYS, ["cf1", "cf2"]), DashboardSettings(token=TOKEN, **settings),
                     recordings, lambda c, d: sent.append((c, d)))
    return TestClient(app, base_url=LOCAL), sent, recordings


# ---- finding 5: the dashboard ----

def test_only_the_scenario_s_drones_are_kept() -> None:
    """3000 forged ids used to make a 440 KB snapshot each frame."""
    state = SwarmState(KEYS, ["cf1", "cf2"])
    for i in range(3000):
        assert not state.ingest(f"swarm/drone/forged{i}/pose", pose(i), time.time_ns())
    assert not state.ingest("swarm/drone/__proto__/pose", pose(), time.time_ns())
    assert state.ingest("swarm/drone/cf1/pose", pose(), time.time_ns())
    assert set(state.swarm()["drones"]) == {"cf1"} and state.ignored == 3001
    assert len(state.snapshot_since(-math.inf)) < 2_000


def test_without_a_scenario_the_number_of_drones_is_capped() -> None:
    state = SwarmState(KEYS)
    for i in range(3000):
        state.ingest(f"swarm/drone/d{i}/pose", pose(i), time.time_ns())
    assert len(state.swarm()["drones"]) == 500


def test_one_snapshot_per_period_is_shared_by_every_client() -> None:
    state = SwarmState(KEYS, ["cf1"], snapshot_period_s=0.04)
    state.ingest("swarm/drone/cf1/pose", pose(0, 1.0), time.time_ns())
    first = state.snapshot_since(-math.inf, now_s=100.0)
    state.ingest("swarm/drone/cf1/pose", pose(1, 2.0), time.time_ns())
    # every client that asked before it was built gets the same object
    assert all(state.snapshot_since(99.99 + k * 0.001, now_s=100.0 + k * 0.001) is first for k in range(10))
    assert '"seq": 1' in state.snapshot_since(100.05, now_s=100.05)


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8080", "127.0.0.1.evil.example", ""])
def test_a_foreign_host_header_is_refused(tmp_path: Path, host: str) -> None:
    """DNS rebinding: a page on evil.example resolving to 127.0.0.1 reached a loopback dashboard."""
    client, sent, _ = client_for(tmp_path)
    assert client.get("/api/swarm", headers={"host": host}).status_code == 421
    assert client.post("/api/cmd/takeoff", headers={**AUTH, "host": host}).status_code == 421
    assert sent == []


def test_loopback_bound_and_allowed_hosts_are_served(tmp_path: Path) -> None:
    client, _, _ = client_for(tmp_path, host="10.1.2.3", allowed_hosts=("dash.lab",))
    for host in ("127.0.0.1:8080", "localhost", "[::1]:8080", "10.1.2.3:8080", "DASH.lab"):
        assert client.get("/api/health", headers={"host": host}).status_code == 200, host


def test_a_foreign_origin_is_refused_for_commands_and_the_websocket(tmp_path: Path) -> None:
    client, sent, _ = client_for(tmp_path)
    assert client.post("/api/cmd/estop", headers={**AUTH, "origin": "http://evil.example"}).status_code == 403
    assert client.post("/api/cmd/estop", headers={**AUTH, "origin": "http://127.0.0.1:8080"}).status_code == 200
    from starlette.websockets import WebSocketDisconnect

    with pytest.raises(WebSocketDisconnect), client.websocket_connect(
            "ws://127.0.0.1/ws", headers={"origin": "http://evil.example"}) as ws:
        ws.receive_text()
    assert sent == [("estop", ())]


def test_the_number_of_live_clients_is_capped(tmp_path: Path) -> None:
    from starlette.websockets import WebSocketDisconnect

    client, _, _ = client_for(tmp_path, max_ws_clients=2)
    with client.websocket_connect("ws://127.0.0.1/ws") as a, client.websocket_connect("ws://127.0.0.1/ws") as b:
        a.receive_text()
        b.receive_text()
        with pytest.raises(WebSocketDisconnect) as refused, client.websocket_connect("ws://127.0.0.1/ws") as c:
            c.receive_text()
        assert refused.value.code == 1013
        assert client.get("/api/health").json()["live_clients"] == 2
    with client.websocket_connect("ws://127.0.0.1/ws") as again:  # a place freed up
        again.receive_text()


def test_the_token_is_checked_before_the_body_and_bodies_are_limited(tmp_path: Path) -> None:
    client, sent, _ = client_for(tmp_path)
    huge = b'{"drones": [' + b'"cf1",' * 200_000 + b'"cf1"]}'
    no_token = client.post("/api/cmd/land", content=huge, headers={"content-type": "application/json"})
    assert no_token.status_code == 401
    assert client.post("/api/cmd/land", content=huge, headers={**AUTH, "content-type": "application/json"}
                       ).status_code == 413

    def streamed():
        yield b'{"drones": ['
        for _ in range(200_000):
            yield b'"cf1",'
        yield b'"cf1"]}'

    assert client.post("/api/cmd/land", content=streamed(), headers={**AUTH, "content-type": "application/json"}
                       ).status_code == 413
    assert sent == []


def test_every_response_forbids_framing(tmp_path: Path) -> None:
    client, _, _ = client_for(tmp_path)
    for path in ("/", "/api/health", "/api/nothing"):
        response = client.get(path)
        assert response.headers["content-security-policy"] == "frame-ancestors 'none'", path
        assert response.headers["x-frame-options"] == "DENY", path


def test_symlinks_and_names_with_a_trailing_newline_are_refused(tmp_path: Path) -> None:
    secret = tmp_path.parent / f"{tmp_path.name}-secret.txt"
    secret.write_text("not yours")
    (tmp_path / "link.mcap").symlink_to(secret)
    client, _, _recordings = client_for(tmp_path)
    assert client.get("/api/recordings/link.mcap").status_code == 404
    assert "link.mcap" not in [r["name"] for r in client.get("/api/recordings").json()]
    (tmp_path / "real.mcap").write_bytes(b"\x89MCAP0\r\n")
    assert client.get("/api/recordings/real.mcap%0A").status_code == 400
    assert client.get("/api/recordings/real.mcap").status_code == 200


def test_two_recordings_started_in_the_same_second_get_their_own_files(tmp_path: Path) -> None:
    recordings = Recordings(tmp_path, KEYS, 0.5, 10_000_000)
    names = []
    for i in range(3):
        path = recordings.start()
        recordings.write("swarm/drone/cf1/pose", pose(i), i + 1)
        recordings.stop()
        names.append(path.name)
    assert len(set(names)) == 3
    assert [len(list(read_records(tmp_path / n))) for n in names] == [1, 1, 1]


# ---- finding 4: the recorder ----

def test_only_valid_contract_samples_are_recorded(tmp_path: Path) -> None:
    """Five 20 MB junk samples on an unknown key made a 104 MB file."""
    state = SwarmState(KEYS, ["cf1"])
    recordings = Recordings(tmp_path, KEYS, 0.0, 10_000_000)
    recordings.start(tmp_path / "r.mcap")
    node = _ingest_only(state, recordings)
    for key, payload in [("swarm/junk/key", b"\x00" * 1_000_000), ("swarm/drone/cf1/pose", b"not msgpack"),
                         ("swarm/drone/cf9/pose", pose()), ("swarm/drone/cf1/pose", pose(7))]:
        node.samples.put_local(key, payload, 1)
    node._ingest()
    node._write_recording()  # the recorder thread's step
    recordings.stop()
    recorded = list(read_records(tmp_path / "r.mcap"))
    assert [(r.topic, m.decode(m.Pose, r.data).seq) for r in recorded] == [("swarm/drone/cf1/pose", 7)]
    assert (tmp_path / "r.mcap").stat().st_size < 10_000
    assert state.bad_inputs == 1 and state.ignored == 2


def _ingest_only(state: SwarmState, recordings: Recordings) -> DashboardNode:
    """A dashboard node with only its queues, state and recordings: its ingest and recorder steps, called here."""
    node = DashboardNode.__new__(DashboardNode)
    node.state, node.recordings = state, recordings
    node.samples, node.to_record = SampleQueue(), SampleQueue()
    node.ctx = type("C", (), {"counters": type("K", (), {"msgs_in": 0, "bad_inputs": 0})()})()
    return node


def test_a_stalled_disk_holds_back_the_recording_never_what_the_page_shows(tmp_path: Path) -> None:
    """The recorder writes on a thread of its own: while a write blocks (a build's writeback beside a flight),
    the ingest step still takes every pose into the state, and the recording gets them once the disk answers."""
    state = SwarmState(KEYS, ["cf1"])
    recordings = Recordings(tmp_path, KEYS, 0.0, 10_000_000)
    recordings.start(tmp_path / "r.mcap")
    node = _ingest_only(state, recordings)
    disk = threading.Event()
    written = recordings.write

    def stalled_write(key: str, payload: bytes, log_time_ns: int) -> None:
        disk.wait(10.0)
        written(key, payload, log_time_ns)

    recordings.write = stalled_write  # type: ignore[method-assign]
    recorder = threading.Thread(target=node._write_recording)
    node.samples.put_local("swarm/drone/cf1/pose", pose(1), 1)
    node._ingest()
    recorder.start()  # blocks on the disk with pose 1
    for seq in range(2, 6):
        node.samples.put_local("swarm/drone/cf1/pose", pose(seq), seq)
        node._ingest()
        assert state.swarm()["drones"]["cf1"]["pose"]["seq"] == seq
    assert recorder.is_alive()
    disk.set()
    recorder.join(10.0)
    node._write_recording()
    recordings.stop()
    assert [m.decode(m.Pose, r.data).seq for r in read_records(tmp_path / "r.mcap")] == [1, 2, 3, 4, 5]


def test_the_total_size_cap_and_the_free_space_floor_stop_recording(tmp_path: Path) -> None:
    (tmp_path / "old.mcap").write_bytes(b"\0" * 200_000)
    capped = Recordings(tmp_path, KEYS, 0.0, 10_000_000, limits=StorageLimits(max_total_bytes=100_000))
    with pytest.raises(Exception, match="total size cap"):
        capped.start()
    floor = Recordings(tmp_path, KEYS, 0.0, 10_000_000, limits=StorageLimits(min_free_bytes=1 << 62))
    with pytest.raises(Exception, match="below the floor"):
        floor.start()
    growing = Recordings(tmp_path, KEYS, 0.0, 10_000_000, limits=StorageLimits(max_total_bytes=400_000))
    growing.start(tmp_path / "new.mcap")
    for i in range(20_000):
        growing.write("swarm/drone/cf1/pose", pose(i, x=float(i % 997)), i)
        if i % 500 == 0:
            time.sleep(0.001)
            growing._last_space_check = 0.0  # check now rather than once a second
            growing.tick()
        if growing.current is None:
            break
    assert growing.current is None and "total size cap" in growing.error
    assert len(list(read_records(tmp_path / "new.mcap"))) > 0  # what was written stays readable


def test_an_unwritable_directory_is_a_503_not_a_500(tmp_path: Path) -> None:
    blocked = tmp_path / "file-not-dir"
    blocked.write_text("")
    client, _, _ = client_for(tmp_path)
    client.app.state.recordings.directory = blocked / "runs"
    response = client.post("/api/recordings/start", headers=AUTH)
    assert response.status_code == 503 and "cannot record" in response.json()["detail"]


needs_root = pytest.mark.skipif(os.geteuid() != 0, reason="mounting a small tmpfs (a disk that fills) needs root")


@pytest.fixture
def small_disk(tmp_path: Path):
    """A 2 MB tmpfs: a real disk that fills up."""
    mount = tmp_path / "disk"
    mount.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mount)], check=True)
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=True)


@needs_root
def test_a_full_disk_stops_recording_and_the_dashboard_keeps_serving_and_commanding(router: str, small_disk: Path,
                                                                                     gate_path: Path) -> None:
    """With the disk full the first flush raised and the dashboard exited, taking its estop buttons with it."""
    port = free_port()
    procs = ProcessGroup()
    dashboard = procs.start("dashboard", [sys.executable, "-m", "services.dashboard", "--connect", router,
                                          "--scenario", str(gate_path), "--port", str(port), "--token", TOKEN,
                                          "--record-dir", str(small_disk), "--record", str(small_disk / "r.mcap"),
                                          "--min-free-mb", "0"])
    commands: list[m.Command] = []
    try:
        with open_session(router) as session:
            assert Liveliness(session).wait("swarm/alive/dashboard/main")
            sub = session.declare_subscriber("swarm/cmd", lambda s: commands.append(
                m.decode(m.Command, s.payload.to_bytes())))
            pub = session.declare_publisher("swarm/drone/cf1/pose")
            filler = os.urandom(700)  # incompressible: fills the disk quickly

            def health() -> dict:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=5) as r:
                    import json
                    return json.load(r)

            seq = 0
            deadline = time.monotonic() + 60
            while health()["recording_error"] is None and time.monotonic() < deadline:
                for _ in range(200):
                    body = msgpack.unpackb(pose(seq))
                    body["seq"] = int.from_bytes(filler[seq % 600:seq % 600 + 7], "big")  # varied, valid
                    pub.put(msgpack.packb(body))
                    seq += 1
                time.sleep(0.01)
            error = health()["recording_error"]
            assert error is not None and "No space left" in error, error
            assert dashboard.proc.poll() is None, "the dashboard must outlive a full disk"
            request = urllib.request.Request(f"http://127.0.0.1:{port}/api/cmd/estop", method="POST",
                                             headers=AUTH, data=b"")
            with urllib.request.urlopen(request, timeout=5) as r:
                assert r.status == 200
            assert wait_until(lambda: any(c.command == "estop" for c in commands), 5)
            sub.undeclare()
            pub.undeclare()
    finally:
        codes = procs.stop()
    assert codes["dashboard"] == 0
    assert len(list(read_records(small_disk / "r.mcap"))) > 100  # the part on disk stays readable


PORT_TRIES = 3
"""Dashboards started on a port ``free_port`` found free, until one is not taken meanwhile by another process."""


def test_a_token_given_is_never_logged_a_generated_one_is_printed(router: str) -> None:
    """The token was logged even when it came from $SWARMPATH_TOKEN."""
    secret = "operator-secret-token-42"
    logs = {}
    for label, env in (("given", {"SWARMPATH_TOKEN": secret}), ("generated", {})):
        child_env = {k: v for k, v in os.environ.items() if k != "SWARMPATH_TOKEN"} | env
        for _ in range(PORT_TRIES):
            proc = subprocess.Popen([sys.executable, "-m", "services.dashboard", "--connect", router, "--port",
                                     str(free_port()), "--namespace", f"tok{label}"], env=child_env,
                                    stderr=subprocess.PIPE, text=True)
            token = f"tok{label}/alive/dashboard/main"
            with open_session(router) as session:
                presence = Liveliness(session, f"tok{label}")
                wait_until(lambda: token in presence.alive() or proc.poll() is not None, 30)  # noqa: B023
                up = token in presence.alive()
                presence.close()
            proc.terminate()
            _, logs[label] = proc.communicate(timeout=10)
            if "address already in use" not in logs[label]:
                break  # (else free_port's port was taken before the dashboard bound it: another try)
        assert up, logs[label][-2000:]
    assert secret not in logs["given"] and "control token as given" in logs["given"]
    assert "control token " in logs["generated"] and "as given" not in logs["generated"]


def test_a_client_never_gets_a_snapshot_built_before_it_asked_and_one_build_serves_every_client() -> None:
    """Three pages asking at different moments of a period all wait for the next build, and get the same one:
    a page used to be handed the shared snapshot up to a period old (most of the pose age it showed)."""
    state = SwarmState(KEYS, ["cf1"], snapshot_period_s=0.1)
    state.ingest("swarm/drone/cf1/pose", pose(0, 1.0), time.time_ns())
    first = state.snapshot_since(-float("inf"), now_s=100.0)
    assert isinstance(first, str)
    assert state.snapshot_since(99.99, now_s=100.0) is first  # asked before it was built: it is new enough
    state.ingest("swarm/drone/cf1/pose", pose(1, 2.0), time.time_ns())
    waits = [state.snapshot_since(asked, now_s=asked) for asked in (100.02, 100.05, 100.09)]
    assert waits == pytest.approx([0.08, 0.05, 0.01])  # each is told to wait for the next build, none is sent
    second = state.snapshot_since(100.02, now_s=100.1001)
    assert isinstance(second, str) and '"seq": 1' in second
    assert all(state.snapshot_since(asked, now_s=100.102) is second for asked in (100.05, 100.09))  # the same text
    assert state.snapshot_since(100.5, now_s=100.5) != second  # a client asking long after gets one at once
