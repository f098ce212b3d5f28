"""The real Crazyflie firmware in the loop: ``swarmpath sitl`` runs CrazySim's Linux build of it (``cf2``, built by
swarmpath/sitl/build.py from ``$SWARMPATH_FIRMWARE_SRC``) behind our physics bridge, and the stack flies it
through unmodified cflib over UDP: its Kalman filter fusing our mocap poses, its high-level commander's take-off
and landing, its controller following our streamed setpoints, its supervisor, its own parameter and log tables.

One flight of scenarios/line.yaml is shared by the checks: preflight, flight, the firmware's estimate against the
bridge's truth, the supervisor after landing, and nothing left running.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from shared.keys import Keys
from swarmpath.analysis.estimate import estimate_errors
from swarmpath.live.processes import ProcessGroup, free_port
from swarmpath.live.router import READY_LINE as ROUTER_READY
from swarmpath.sitl.build import SOURCE_ENV
from swarmpath.sitl.cli import READY_LINE as SITL_READY
from tests.conftest import ROOT, SCENARIOS, run_cli
from tests.support.sitl_stack import SITL_READY_S, built_firmware
from tests.test_run import processes_mentioning

LINE = SCENARIOS / "line.yaml"
HOVER_BOUND_M = 0.05
COURSE_BOUND_M = 0.15
"""The issue's bounds on the firmware's estimate against the truth: 5 cm in hover, 15 cm on the course."""


@pytest.fixture(scope="module")
def firmware() -> Path:
    return built_firmware()


def firmware_processes(binary: Path) -> list[int]:
    """Pids of every running firmware of this session's build (its path is the session's own)."""
    return processes_mentioning(str(binary))


@dataclass
class SitlFlight:
    binary: Path
    fleet: Path
    sitl_lines: list[str]
    check_before: dict
    run: subprocess.CompletedProcess[str]
    recording: Path
    check_after: dict
    running_while_up: list[int]
    sitl_exit: int
    left_after: list[int]


@pytest.fixture(scope="module")
def line_flight(firmware: Path, tmp_path_factory: pytest.TempPathFactory) -> SitlFlight:
    tmp = tmp_path_factory.mktemp("sitl")
    lines: list[str] = []
    procs = ProcessGroup(on_line=lambda _name, line: lines.append(line))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = procs.start("router", [sys.executable, "-m", "swarmpath", "router", "--listen", endpoint],
                         ready_prefix=ROUTER_READY)
    try:
        procs.wait_ready_line(router, 20)
        fleet = tmp / "crazyflies.yaml"
        argv = [sys.executable, "-m", "swarmpath", "sitl", str(LINE), "--crazyflies-out", str(fleet), "--connect",
                endpoint, "--log-dir", str(tmp / "firmware")]
        sitl = procs.start("sitl", argv, ready_prefix=SITL_READY)
        procs.wait_ready_line(sitl, SITL_READY_S)
        before = run_cli("check", str(LINE), "--crazyflies", str(fleet), "--json", timeout=60)
        recording = tmp / "line.mcap"
        run = run_cli("run", str(LINE), "--backend", "cflib", "--crazyflies", str(fleet), "--mocap", "sim",
                      "--connect", endpoint, "--record", str(recording), "--json", "--timeout", "90", timeout=180)
        after = run_cli("check", str(LINE), "--crazyflies", str(fleet), "--json", timeout=60)
        running = firmware_processes(firmware)
        sitl.proc.send_signal(signal.SIGTERM)
        sitl_exit = sitl.proc.wait(timeout=15)
    finally:
        procs.stop()
    return SitlFlight(firmware, fleet, lines, json.loads(before.stdout or "{}"), run, recording,
                      json.loads(after.stdout or "{}"), running, sitl_exit, firmware_processes(firmware))


def test_the_firmware_is_checked_ready_and_says_what_it_lacks(line_flight: SitlFlight) -> None:
    """Protocol 7 and no battery monitor are said, not failed: check finds the drone ready to fly."""
    drone = line_flight.check_before["drones"]["cf1"]
    assert line_flight.check_before["ready"] is True, line_flight.check_before
    assert drone["connected"] and drone["battery_v"] is None and "can fly" in drone["supervisor"]
    assert line_flight.fleet.read_text().count("udp://127.0.0.1:") == 1


def test_one_drone_takes_off_flies_the_course_and_lands_with_no_safety_event(line_flight: SitlFlight) -> None:
    run = line_flight.run
    assert run.returncode == 0, run.stderr[-3000:]
    summary = json.loads(run.stdout)
    assert summary["reached_goal"] is True and summary["collisions"] == 0, summary
    assert summary["safety_events"] == {"cf1": []}, summary
    assert summary["drones"]["cf1"]["path_length_m"] > 1.5  # the course is 2 m: it flew it, not hovered
    assert "CRTP protocol 7" in run.stderr and "no battery monitor" in run.stderr


def test_the_firmware_estimate_stays_within_5_cm_in_hover_and_15_cm_on_the_course(line_flight: SitlFlight) -> None:
    errors = estimate_errors(line_flight.recording, Keys("swarm"))["cf1"]
    assert len(errors.hover_m) >= 5 and len(errors.course_m) >= 20, errors  # 1 s of hover, 5 s of course at 10 Hz
    assert errors.worst(errors.hover_m) < HOVER_BOUND_M, errors.hover_m
    assert errors.worst(errors.course_m) < COURSE_BOUND_M, errors.course_m


def test_the_supervisor_ends_landed_and_not_locked(line_flight: SitlFlight) -> None:
    """The radio bridge keeps the link until the supervisor stops counting the drone flying: closed at once,
    cflib's last zero setpoint fires the watchdog inside the supervisor's 2 s hysteresis and locks it."""
    drone = line_flight.check_after["drones"]["cf1"]
    assert line_flight.check_after["ready"] is True, line_flight.check_after
    assert "locked" not in drone["supervisor"] and "flying" not in drone["supervisor"], drone


def test_sigterm_stops_every_firmware_and_leaves_nothing(line_flight: SitlFlight) -> None:
    assert len(line_flight.running_while_up) == 1
    assert line_flight.sitl_exit == 0, line_flight.sitl_lines[-5:]
    assert line_flight.left_after == []


def test_a_missing_firmware_source_is_one_line_saying_where_to_get_it(tmp_path: Path) -> None:
    out = run_cli("sitl", str(LINE), "--crazyflies-out", str(tmp_path / "f.yaml"), "--connect",
                  f"tcp/127.0.0.1:{free_port()}", env={SOURCE_ENV: str(tmp_path / "nowhere")})
    assert out.returncode == 1 and out.stderr.count("\n") == 1, out.stderr
    assert SOURCE_ENV in out.stderr and "git clone" in out.stderr and not (tmp_path / "f.yaml").exists()


def test_make_firmware_names_the_built_binary(firmware: Path) -> None:
    out = subprocess.run(["make", "-s", "firmware"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == str(firmware)
