"""``swarmpath cmd`` and ``swarmpath status`` against real services."""

from __future__ import annotations

import json
import sys
import threading

from shared import messages as m
from swarmpath.live.processes import ProcessGroup
from tests.conftest import run_cli
from tests.support.zenoh_helpers import Liveliness, open_session, wait_until


def test_cmd_reaches_the_radio_and_status_lists_services(router: str, gate_path) -> None:
    procs = ProcessGroup()
    common = ["--connect", router, "--scenario", str(gate_path)]
    procs.start("radio", [sys.executable, "-m", "services.radio_bridge", *common])
    procs.start("planner", [sys.executable, "-m", "services.planner", *common])
    try:
        with open_session(router) as session:
            live = Liveliness(session)
            assert live.wait("swarm/alive/radio/main") and live.wait("swarm/alive/planner/main")
            states: dict[str, str] = {}
            changed = threading.Event()

            def on_status(sample) -> None:
                states[str(sample.key_expr)] = m.decode(m.DroneStatus, sample.payload.to_bytes()).state
                changed.set()

            sub = session.declare_subscriber("swarm/drone/*/status", on_status)
            result = run_cli("cmd", "takeoff", "--drones", "cf3", "--connect", router)
            assert result.returncode == 0, result.stderr
            assert wait_until(lambda: states.get("swarm/drone/cf3/status") == "taking_off", poll=changed)
            # the others' statuses come at least once a second (radio_bridge STATUS_PERIOD_S)
            assert wait_until(lambda: states.get("swarm/drone/cf1/status") == "landed", 3, poll=changed)
            sub.undeclare()

        status = run_cli("status", "--json", "--connect", router)
        assert status.returncode == 0, status.stderr
        listed = {(s["service"], s["instance"]): s for s in json.loads(status.stdout)}
        assert set(listed) == {("radio", "main"), ("planner", "main")}
        assert listed[("radio", "main")]["msgs_in"] == 1 and listed[("radio", "main")]["msgs_out"] > 0
        healthy = run_cli("status", "--require", "radio", "--require", "planner/main", "--connect", router)
        assert healthy.returncode == 0, healthy.stderr
        absent = run_cli("status", "--require", "dashboard", "--connect", router)  # a healthcheck failing
        assert absent.returncode == 1 and "no answer (or not ready) from dashboard" in absent.stderr
    finally:
        procs.stop()


def test_cmd_without_listeners_says_so(router: str) -> None:
    result = run_cli("cmd", "land", "--connect", router)
    assert result.returncode == 1
    assert "no service listens on swarm/cmd" in result.stderr


def test_run_refuses_to_overwrite_a_recording(tmp_path) -> None:
    from tests.conftest import SCENARIOS, run_cli

    existing = tmp_path / "old.mcap"
    existing.write_bytes(b"keep me")
    result = run_cli("run", str(SCENARIOS / "gate.yaml"), "--record", str(existing))
    assert result.returncode == 2 and "never overwritten" in result.stderr
    assert existing.read_bytes() == b"keep me"
