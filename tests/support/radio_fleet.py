"""Fake Crazyflies on the "air" and fake Crazyradio dongles for unmodified cflib (tests/support/fake_crazyflie.py
``--air``, tests/support/fake_crazyradio.py): a fleet file dealing a scenario's drones over dongles, and the
fakes' process. Used by the radio tests and ``benchmarks/bench_ready.py``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import yaml

from shared.scenario import load_scenario
from swarmpath.live.processes import ProcessGroup, free_port
from tests.support.fake_crazyradio import ENV

ROOT = Path(__file__).resolve().parents[2]
GATE = ROOT / "scenarios" / "gate.yaml"
FAKE_USB = ROOT / "tests" / "support" / "fake_usb"
CHANNELS = (80, 60, 40)
"""Each dongle's channel (dongle k on CHANNELS[k])."""


def fleet_file(scenario: Path, dongles: int, out: Path, posed: frozenset[str] = frozenset()) -> list[str]:
    """A Crazyswarm2 fleet file for ``scenario``'s drones dealt over ``dongles`` Crazyradios in turn, those
    ``posed`` on a mocap deck (mocap gives their orientation), the others with a single marker; the URIs."""
    sc = load_scenario(scenario)
    robots, uris = {}, []
    for k, (drone, slot) in enumerate(zip(sc.drone_ids, sc.start_slots(), strict=True)):
        dongle = k % dongles
        uri = f"radio://{dongle}/{CHANNELS[dongle]}/2M/E7E7E7E7{k + 1:02X}"
        robots[drone] = {"enabled": True, "uri": uri, "initial_position": [float(slot[0]), float(slot[1]), 0.0],
                         "type": "deck" if drone in posed else "cf21"}
        uris.append(uri)
    battery = {"voltage_warning": 3.8, "voltage_critical": 3.7}
    out.write_text(yaml.safe_dump({"fileversion": 3, "robots": robots, "robot_types": {
        "cf21": {"motion_capture": {"marker": "default_single_marker", "dynamics": "default"}, "battery": battery},
        "deck": {"motion_capture": {"marker": "mocap_deck", "dynamics": "default"}, "battery": battery}}}))
    return uris


class RadioFleet:
    """``scenario``'s fake Crazyflies on the air, ``dongles`` fake Crazyradios for the radio bridge."""

    def __init__(self, tmp: Path, router: str, scenario: Path, dongles: int, crash: str | None = None,
                 posed: frozenset[str] = frozenset(), fake_args: tuple[str, ...] = ()) -> None:
        self.file = tmp / "crazyflies.yaml"
        self.uris = fleet_file(scenario, dongles, self.file, posed)
        self.air, self.dongles = free_port(), dongles
        self.report_path = tmp / "fake.json"
        self.procs = ProcessGroup()
        self.child = self.procs.start("fake", [
            sys.executable, "-m", "tests.support.fake_crazyflie", "--scenario", str(scenario), "--air",
            str(self.air), "--uris", ",".join(self.uris), "--connect", router, "--report", str(self.report_path),
            *(["--crash", crash] if crash else []), *fake_args], ready_prefix="fake crazyflies ready")
        self.procs.wait_ready_line(self.child, 20)

    @property
    def env(self) -> dict[str, str]:
        """What a process needs to find the fake dongles."""
        return {ENV: f"127.0.0.1:{self.air},{self.dongles}", "PYTHONPATH": f"{FAKE_USB}:{ROOT}"}

    def report(self) -> dict:
        self.procs.stop()
        return json.loads(self.report_path.read_text())

    def run_backend(self, script: str, scenario: Path = GATE) -> tuple[subprocess.CompletedProcess[str], dict]:
        """``script`` (given the scenario and the fleet file) in a process of its own, with these fake dongles;
        its result, then what the drones received."""
        try:
            result = subprocess.run([sys.executable, "-c", script, str(scenario), str(self.file)], cwd=ROOT,
                                    capture_output=True, text=True, timeout=60, env={**os.environ, **self.env})
        finally:
            report = self.report()
        return result, report
