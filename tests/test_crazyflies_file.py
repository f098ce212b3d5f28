"""The fleet file (Crazyswarm2's crazyflies.yaml shape), checked against a scenario, and the radio budget."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from services.radio_bridge.crazyflies import FleetError, format_budget, load_fleet, radio_budget
from shared.scenario import load_scenario
from tests.conftest import SCENARIOS

GATE = load_scenario(SCENARIOS / "gate.yaml")
SHIPPED = yaml.safe_load((SCENARIOS / "crazyflies.yaml").read_text())


def write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "crazyflies.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def robots(**changes: dict) -> dict:
    data = yaml.safe_load(yaml.safe_dump(SHIPPED))
    for drone, change in changes.items():
        if change is None:
            del data["robots"][drone]
        else:
            data["robots"][drone].update(change)
    return data


def test_the_shipped_fleet_file_flies_the_gate() -> None:
    fleet = load_fleet(SCENARIOS / "crazyflies.yaml", GATE)
    assert [d.id for d in fleet.drones] == ["cf1", "cf2", "cf3", "cf4"]
    assert {d.dongle for d in fleet.drones} == {"radio://0"}
    assert fleet.drones[0].voltage_critical == 3.7 and fleet.firmware_params["stabilizer"]["estimator"] == 2


@pytest.mark.parametrize(("data", "problem"), [
    (robots(cf3=None), "robots.cf3: missing"),
    (robots(cf2={"enabled": False}), "robots.cf2: disabled"),
    (robots(cf4={"uri": "radio://0/90/2M/E7E7E7E704"}), "Crazyradio 0 is on channel 80 at 2M"),
    (robots(cf4={"uri": "radio://0/80/1M/E7E7E7E704"}), "cannot listen on channel 80 at 1M"),
    (robots(cf4={"uri": "radio://0/80/2M/e7e7e7e701"}), "robots.cf4.uri: same link as cf1"),
    (robots(cf2={"initial_position": [-3.0, 3.0, 0.0]}), "robots.cf2.initial_position: 0.90 m from its start"),
    (robots(cf1={"uri": "bluetooth://cf1"}), "robots.cf1.uri"),
    (robots(cf1={"speed": 3}), "robots.cf1.speed"),
    (robots(cf1={"type": "cf99"}), "no robot type 'cf99'"),
    ({**SHIPPED, "fileversion": 2}, "fileversion: expected 3"),
    ({**SHIPPED, "robot_types": {"cf21": {"battery": {"voltage_warning": 3.6, "voltage_critical": 3.7}}}},
     "voltage_critical must be below"),
])
def test_a_bad_fleet_file_is_one_line_naming_the_field(tmp_path: Path, data: dict, problem: str) -> None:
    path = write(tmp_path, data)
    with pytest.raises(FleetError) as err:
        load_fleet(path, GATE)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and problem in message and "\n" not in message, message


def test_other_radios_may_use_other_channels(tmp_path: Path) -> None:
    data = robots(cf3={"uri": "radio://1/60/2M/E7E7E7E703"}, cf4={"uri": "radio://1/60/2M/E7E7E7E704"})
    fleet = load_fleet(write(tmp_path, data), GATE)
    loads = radio_budget(fleet, setpoint_hz=100, pose_hz=100)
    assert [(r.dongle, r.drones, r.packets_per_s) for r in loads] == [
        ("radio://0", ("cf1", "cf2"), 400.0), ("radio://1", ("cf3", "cf4"), 400.0)]
    assert not any(r.over for r in loads)


def test_the_budget_flags_a_radio_carrying_too_much() -> None:
    fleet = load_fleet(SCENARIOS / "crazyflies.yaml", GATE)
    loads = radio_budget(fleet, setpoint_hz=100, pose_hz=100)
    assert loads[0].packets_per_s == 800 and not loads[0].over
    loads = radio_budget(fleet, setpoint_hz=200, pose_hz=100)
    assert loads[0].over and "1200 of 1000 packets/s OVER BUDGET" in format_budget(loads)
