"""Hosts whose clocks differ: one service runs with its clock shifted by half a second
(``SWARMPATH_CLOCK_OFFSET_S``), the mission still flies with no safety rule tripping, and ``swarmpath status``
measures the offset and warns."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from shared.zenoh_config import zenoh_config
from swarmpath.live.processes import ProcessGroup
from tests.conftest import ROOT, SCENARIOS, run_cli
from tests.support.courses import short_course
from tests.support.zenoh_helpers import Liveliness

GATE = SCENARIOS / "gate.yaml"
MODULES = {"mocap": ("services.mocap_bridge", ["--source", "sim"]), "planner": ("services.planner", [])}


def _start_offset(procs: ProcessGroup, service: str, router: str, offset_s: float, scenario: Path = GATE) -> None:
    module, extra = MODULES[service]
    procs.start(service, [sys.executable, "-m", module, "--connect", router, "--scenario", str(scenario), *extra],
                env={"SWARMPATH_CLOCK_OFFSET_S": str(offset_s)})


@pytest.mark.parametrize(("service", "offset_s"), [("mocap", -0.5), ("planner", +0.5)])
def test_a_service_half_a_second_off_does_not_trip_the_safety_rules(router: str, tmp_path: Path, service: str,
                                                                   offset_s: float) -> None:
    """A whole mission (take-off, the course before the gate, landing) with one service's clock off."""
    procs = ProcessGroup()
    course = short_course(tmp_path)
    try:
        _start_offset(procs, service, router, offset_s, course)
        result = subprocess.run([sys.executable, "-m", "swarmpath", "run", str(course), "--connect", router,
                                 "--external", service, "--json", "--record", str(tmp_path / "offset.mcap")],
                                cwd=ROOT, capture_output=True, text=True, timeout=120)
    finally:
        procs.stop()
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    assert summary["reached_goal"] and summary["collisions"] == 0
    assert not any(summary["safety_events"].values()), summary["safety_events"]


def test_status_measures_each_service_s_clock_and_warns(router: str) -> None:
    procs = ProcessGroup()
    try:
        _start_offset(procs, "planner", router, 0.5)
        procs.start("mocap", [sys.executable, "-m", "services.mocap_bridge", "--connect", router, "--scenario",
                              str(GATE), "--source", "sim"])
        with zenoh.open(zenoh_config(connect=[router])) as session:
            presence = Liveliness(session)
            assert presence.wait("swarm/alive/planner/main", timeout_s=20)
            assert presence.wait("swarm/alive/mocap/main", timeout_s=20)
            presence.close()
        status = run_cli("status", "--json", "--connect", router, "--require", "planner", "--require", "mocap")
        assert status.returncode == 0, status.stderr
    finally:
        procs.stop()
    offsets = {s["service"]: s["clock_offset_s"] for s in json.loads(status.stdout)}
    assert abs(offsets["planner"] - 0.5) < 0.05 and abs(offsets["mocap"]) < 0.05, offsets
    assert "planner/main's clock is 0.50 s ahead of this one" in status.stderr
    assert "mocap/main's clock" not in status.stderr
