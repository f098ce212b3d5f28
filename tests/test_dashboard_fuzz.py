"""The dashboard's API fuzzed from its own OpenAPI schema (schemathesis): nothing it is sent gives a 500."""

from __future__ import annotations

import atexit
import shutil
import tempfile
import time
from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, settings

from services.dashboard.app import create_app
from services.dashboard.recordings import Recordings
from services.dashboard.settings import DashboardSettings
from services.dashboard.state import SwarmState, scenario_view
from shared import messages as m
from shared.keys import Keys
from tests.conftest import gate_scenario

TOKEN = "fuzzing-token-0123456789"
RECORD_DIR = Path(tempfile.mkdtemp(prefix="swarmpath-fuzz-"))
atexit.register(shutil.rmtree, RECORD_DIR, ignore_errors=True)
SENT: list[tuple[str, tuple[str, ...]]] = []


def _app():
    keys = Keys("swarm")
    state = SwarmState(keys, ["cf1", "cf2", "cf3", "cf4"])
    state.ingest("swarm/drone/cf1/pose", m.encode(m.Pose(stamp_ns=time.time_ns(), seq=0, position=(0.0, 0.0, 1.0),
                                                         orientation=(0.0, 0.0, 0.0, 1.0))), time.time_ns())
    recordings = Recordings(RECORD_DIR, keys, 0.5, 10_000_000)
    (RECORD_DIR / "flight.mcap").write_bytes(b"\x89MCAP0\r\n")
    return create_app(state, DashboardSettings(token=TOKEN, record_dir=RECORD_DIR,
                                                        allowed_hosts=("testserver",)), recordings,
                      lambda c, d: SENT.append((c, d)), scenario_view(gate_scenario()))


schema = schemathesis.openapi.from_asgi("/openapi.json", _app())


@schema.parametrize()
@settings(max_examples=60, deadline=None, database=None, suppress_health_check=list(HealthCheck))
def test_no_request_makes_a_server_error(case) -> None:
    for headers in ({"authorization": f"Bearer {TOKEN}"}, {}):  # testserver: the ASGI client's host name
        response = case.call(headers=headers)
        assert response.status_code < 500, (case.method, case.formatted_path, response.status_code, response.text)
    if case.formatted_path == "/api/recordings/stop" or case.formatted_path == "/api/recordings/start":
        case.operation.schema.app.state.recordings.stop()  # leave no recording open between examples
