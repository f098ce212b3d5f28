"""``radio://`` for real (issue 27): unmodified cflib through its Crazyradio driver, pyusb and fake dongles
(tests/support/fake_crazyradio.py, with a real dongle's costs) to fake Crazyflies on the "air"
(tests/support/fake_crazyflie.py ``--air``). What each drone received is counted on the drones' side."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import yaml

from swarmpath.live.processes import ProcessGroup, free_port
from tests.conftest import ROOT, SCENARIOS
from tests.support.campaign import Flight
from tests.support.fake_crazyradio import ENV

GATE = SCENARIOS / "gate.yaml"
FAKE_USB = ROOT / "tests" / "support" / "fake_usb"


class RadioFleet:
    """The gate's fake Crazyflies on the air, the fleet file's ``radio://`` URIs as they are."""

    def __init__(self, tmp: Path, router: str, fleet_file: Path = SCENARIOS / "crazyflies.yaml") -> None:
        fleet = yaml.safe_load(fleet_file.read_text())
        self.uris = [fleet["robots"][d]["uri"] for d in ("cf1", "cf2", "cf3", "cf4")]
        self.file = tmp / "crazyflies.yaml"
        self.file.write_text(yaml.safe_dump(fleet))
        self.air = free_port()
        self.report_path = tmp / "fake.json"
        self.procs = ProcessGroup()
        child = self.procs.start("fake", [sys.executable, "-m", "tests.support.fake_crazyflie", "--scenario",
                                          str(GATE), "--air", str(self.air), "--uris", ",".join(self.uris),
                                          "--connect", router, "--report", str(self.report_path)],
                                 ready_prefix="fake crazyflies ready")
        self.procs.wait_ready_line(child, 20)

    @property
    def env(self) -> dict[str, str]:
        """What a process needs to find the fake dongles."""
        return {ENV: f"127.0.0.1:{self.air}", "PYTHONPATH": f"{FAKE_USB}:{ROOT}"}

    def report(self) -> dict:
        self.procs.stop()
        return json.loads(self.report_path.read_text())


@pytest.fixture
def radio_flight(tmp_path: Path):
    flight = Flight(GATE, tmp_path / "radio.mcap")
    holder: dict = {}

    def start_fake(endpoint: str) -> None:
        holder["fleet"] = RadioFleet(tmp_path, endpoint)
        flight.env = holder["fleet"].env

    flight.before_run = start_fake
    flight.start("--backend", "cflib", "--crazyflies", str(tmp_path / "crazyflies.yaml"), "--mocap", "sim")
    yield flight, holder["fleet"]
    flight.stop()
    holder["fleet"].procs.stop()


def test_the_gate_flies_over_radio_on_one_dongle(radio_flight) -> None:
    flight, fleet = radio_flight
    code, summary = flight.finish()
    report = fleet.report()
    print(json.dumps({d: {k: v for k, v in r.items() if k != "params"} for d, r in report.items()}, indent=1))
    assert code == 0, flight.log()[-3000:]
    assert summary["reached_goal"] and summary["collisions"] == 0
