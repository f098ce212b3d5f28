"""The fleet file (Crazyswarm2's crazyflies.yaml shape), checked against a scenario, and the radio budget."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from services.radio_bridge.crazyflies import FleetError, load_fleet
from services.radio_bridge.radio_plan import (
    ADDRESS_SWITCH_S,
    BUSY_LIMIT,
    TRANSFER_S,
    format_plans,
    plan_dongle,
    plan_radios,
    whole_dongles,
)
from tests.conftest import SCENARIOS, gate_scenario, run_cli

GATE = gate_scenario()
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
    assert fleet.drones[0].voltage_critical == 3.7 and fleet.drones[0].firmware_params["stabilizer"]["estimator"] == 2
    assert fleet.unused == () and fleet.posed == frozenset(), "a single marker: positions alone"


@pytest.mark.parametrize(("data", "problem"), [
    (robots(cf3=None), "robots.cf3: missing"),
    (robots(cf2={"enabled": False}), "robots.cf2: disabled"),
    (robots(cf4={"uri": "radio://0/90/2M/E7E7E7E704"}), "Crazyradio 0 is on channel 80 at 2M"),
    (robots(cf4={"uri": "radio://0/80/1M/E7E7E7E704"}), "cannot listen on channel 80 at 1M"),
    (robots(cf4={"uri": "radio://0/80/2M/e7e7e7e701"}), "robots.cf4.uri: same link as cf1"),
    (robots(cf4={"uri": "radio://1/80/2M/A7E7E7E701"}), "robots.cf4.uri: its address ends in 01 as cf1's does"),
    (robots(cf2={"initial_position": [-3.0, 3.0, 0.0]}), "robots.cf2.initial_position: 0.90 m from its start"),
    (robots(cf1={"uri": "bluetooth://cf1"}), "robots.cf1.uri"),
    (robots(cf1={"speed": 3}), "robots.cf1.speed"),
    (robots(cf1={"type": "cf99"}), "no robot type 'cf99'"),
    ({**SHIPPED, "fileversion": 2}, "fileversion: expected 3 (or none), got 2"),
    ({**SHIPPED, "robot_types": {"cf21": {"battery": {"voltage_warning": 3.6, "voltage_critical": 3.7}}}},
     "voltage_critical must be below"),
])
def test_a_bad_fleet_file_is_one_line_naming_the_field(tmp_path: Path, data: dict, problem: str) -> None:
    path = write(tmp_path, data)
    with pytest.raises(FleetError) as err:
        load_fleet(path, GATE)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and problem in message and "\n" not in message, message


def test_other_radios_may_use_other_channels_and_each_is_planned_on_its_own(tmp_path: Path) -> None:
    data = robots(cf3={"uri": "radio://1/60/2M/E7E7E7E703"}, cf4={"uri": "radio://1/60/2M/E7E7E7E704"})
    fleet = load_fleet(write(tmp_path, data), GATE)
    plans = plan_radios({d.id: d.uri for d in fleet.drones})
    assert [(p.dongle, p.channel, p.drones, p.setpoint_hz, p.pose_hz) for p in plans] == [
        ("radio://0", 80, ("cf1", "cf2"), 50, 100), ("radio://1", 60, ("cf3", "cf4"), 50, 100)]
    assert all(p.fits for p in plans)


def test_the_plan_slows_a_full_dongle_s_poses_to_50_hz_and_refuses_only_what_does_not_fit_at_50() -> None:
    def plan(n: int):
        return plan_dongle("radio://0", 80, "2M", tuple(f"cf{i}" for i in range(n)))

    four, eight, ten = plan(4), plan(8), plan(10)
    assert (four.setpoint_hz, four.pose_hz, four.fits) == (50, 100, True)
    assert four.packets_per_s == 4 * four.link_hz + 100  # four links, one packed broadcast a frame
    assert (eight.setpoint_hz, eight.pose_hz, eight.fits) == (50, 50, True)
    assert eight.broadcasts_per_s == 2 * 50 and eight.busy <= BUSY_LIMIT
    # an address switch before each packet, and each frame's retries turned off and on again
    assert eight.requests_per_s == eight.packets_per_s + 2 * 50
    assert eight.busy == pytest.approx(eight.packets_per_s * TRANSFER_S + eight.requests_per_s * ADDRESS_SWITCH_S)
    assert (ten.setpoint_hz, ten.pose_hz, ten.fits) == (50, 50, False)
    assert "OVER BUDGET" in format_plans([ten]) and "OVER BUDGET" not in format_plans([four, eight])
    alone = plan_dongle("radio://0", 80, "2M", ("cf1",), mocap_hz=30)
    assert alone.pose_hz == 30, "never faster than mocap"


@pytest.mark.parametrize(("motion_capture", "orientation"), [
    ({"marker": "default_single_marker"}, False), ({}, False), ({"marker": "mocap_deck"}, True),
    ({"tracking": "vendor"}, True), ({"enabled": False, "marker": "mocap_deck"}, False)])
def test_a_drone_s_poses_carry_its_orientation_when_its_mocap_tracks_one(tmp_path: Path, motion_capture: dict,
                                                                        orientation: bool) -> None:
    data = robots()
    data["robot_types"]["cf21"]["motion_capture"] = motion_capture
    fleet = load_fleet(write(tmp_path, data), GATE)
    ids = tuple(d.id for d in fleet.drones)
    assert fleet.posed == (frozenset(ids) if orientation else frozenset())
    plan = plan_dongle("radio://0", 80, "2M", ids, posed=fleet.posed)
    assert plan.broadcasts_per_s == (2 if orientation else 1) * 100  # poses two a packet, positions four


def test_a_dongle_with_both_kinds_broadcasts_poses_and_positions() -> None:
    plan = plan_dongle("radio://0", 80, "2M", ("cf1", "cf2", "cf3", "cf4", "cf5"), posed=frozenset({"cf2", "cf9"}))
    assert plan.posed == ("cf2",) and plan.broadcasts_per_s == (1 + 1) * plan.pose_hz
    assert "poses (cf2) and positions" in format_plans([plan])


def test_a_command_is_broadcast_only_on_a_dongle_all_of_whose_drones_it_is_for_on_a_channel_of_its_own() -> None:
    plans = plan_radios({"cf1": "radio://0/80/2M/E7E7E7E701", "cf2": "radio://0/80/2M/E7E7E7E702",
                         "cf3": "radio://1/60/2M/E7E7E7E703", "cf4": "radio://2/60/2M/E7E7E7E704"})
    assert [p.dongle for p in whole_dongles(plans, {"cf1", "cf2", "cf3", "cf4"}, frozenset())] == [
        "radio://0", "radio://1", "radio://2"]
    assert whole_dongles(plans, {"cf1", "cf3"}, frozenset()) == [plans[1]], "cf2 refused: not on radio://0"
    assert [p.dongle for p in whole_dongles(plans, {"cf1", "cf2", "cf3", "cf4"}, frozenset({60}))] == [
        "radio://0"], "channel 60's drones would hear another dongle's broadcast"


EVERY_KEY = Path(__file__).parent / "fleets" / "crazyswarm2_every_key.yaml"


@pytest.mark.parametrize("top_level", [{}, {"fileversion": 3}], ids=["no fileversion", "fileversion 3"])
def test_crazyswarm2s_file_with_every_key_loads_and_names_what_swarmpath_does_not_use(
        tmp_path: Path, top_level: dict) -> None:
    fleet = load_fleet(write(tmp_path, {**yaml.safe_load(EVERY_KEY.read_text()), **top_level}), GATE)
    assert [d.id for d in fleet.drones] == ["cf1", "cf2", "cf3", "cf4"]
    assert fleet.unused_line() == ("not used by SwarmPath: role, firmware_logging, reference_frame, "
                                   "big_quad, broadcasts, relative")
    by_id = {d.id: d for d in fleet.drones}
    assert by_id["cf4"].voltage_warning == 3.6 and by_id["cf1"].voltage_critical == 3.7  # each its type's
    assert by_id["cf2"].firmware_params["stabilizer"] == {"estimator": 2, "controller": 3}
    assert by_id["cf1"].firmware_params["stabilizer"] == {"estimator": 2, "controller": 2}
    assert by_id["cf4"].firmware_params["stabilizer"] == {"estimator": 2, "controller": 1}
    assert by_id["cf1"].firmware_params["locSrv"]["extPosStdDev"] == 1e-3  # YAML's string "1e-3", a number


def test_the_readme_shape_with_crazyswarm2s_extra_keys_loads(tmp_path: Path) -> None:
    data = robots()
    data["robot_types"]["cf21"]["big_quad"] = False
    data["all"]["firmware_logging"] = {"enabled": True, "default_topics": {"pose": {"frequency": 10}}}
    fleet = load_fleet(write(tmp_path, data), GATE)
    assert fleet.unused == ("big_quad", "firmware_logging")


@pytest.mark.parametrize(("change", "problem"), [
    (lambda d: d["robot_types"]["C10X"]["battery"].update(voltage_critcal=3.2),
     "robot_types.C10X.battery.voltage_critcal: unknown key (did you mean voltage_critical?)"),
    (lambda d: d["robots"]["cf2"].update(firmware_param={}),
     "robots.cf2.firmware_param: unknown key (did you mean firmware_params?)"),
    (lambda d: d["all"]["firmware_logging"]["default_topics"].update(poze={"frequency": 1}),
     "all.firmware_logging.default_topics.poze: unknown key (did you mean pose?)"),
    (lambda d: d.update(relativ=True), "relativ: unknown key (did you mean relative?)"),
    (lambda d: d["all"].update(zzz=1), "all.zzz: unknown key (known here: firmware_params, firmware_logging, "
                                       "broadcasts, reference_frame)"),
    (lambda d: d["all"]["firmware_params"]["locSrv"].update(extPosStdDev="tiny"), "'tiny' is not a number"),
    (lambda d: d["robot_types"]["C10X"].update(connection="none"),
     "robot_types.C10X.connection: 'none' is not a Crazyflie"),
])
def test_a_key_neither_defines_is_refused_by_name_with_the_nearest_known_one(
        tmp_path: Path, change, problem: str) -> None:
    data = yaml.safe_load(EVERY_KEY.read_text())
    change(data)
    path = write(tmp_path, data)
    with pytest.raises(FleetError) as err:
        load_fleet(path, GATE)
    assert problem in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_swarmpath_check_refuses_a_misspelt_threshold_in_one_line(tmp_path: Path) -> None:
    data = yaml.safe_load(EVERY_KEY.read_text())
    data["robot_types"]["C10X"]["battery"]["voltage_critcal"] = data["robot_types"]["C10X"]["battery"].pop(
        "voltage_critical")
    result = run_cli("check", str(SCENARIOS / "gate.yaml"), "--crazyflies", str(write(tmp_path, data)))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines() == [
        f"swarmpath check: {tmp_path / 'crazyflies.yaml'}: robot_types.C10X.battery.voltage_critcal: unknown key "
        "(did you mean voltage_critical?)"]


def test_the_bridge_refuses_a_dongle_over_its_budget_before_it_opens_a_link(tmp_path: Path) -> None:
    from services.radio_bridge.backend import BackendOptions
    from services.radio_bridge.cflib_backend import make_cflib_backend
    from shared.scenario import load_scenario
    from swarmpath.bench.live import bench_scenario

    path = tmp_path / "ten.yaml"
    path.write_text(yaml.safe_dump(bench_scenario(10, 5.0)))
    scenario = load_scenario(path)
    robots = {d: {"enabled": True, "uri": f"radio://0/80/2M/E7E7E7E7{k + 1:02X}", "type": "cf21",
                  "initial_position": [float(x), float(y), 0.0]}
              for k, (d, (x, y, _)) in enumerate(zip(scenario.drone_ids, scenario.start_slots(), strict=True))}
    fleet = tmp_path / "crazyflies.yaml"
    fleet.write_text(yaml.safe_dump({"robots": robots, "robot_types": {"cf21": {}}}))
    with pytest.raises(ValueError) as err:
        make_cflib_backend(scenario, BackendOptions(crazyflies=str(fleet)))
    message = str(err.value)
    assert message.startswith("radio://0 over its radio budget") and "10 drone(s)" in message, message
    assert "add a Crazyradio or pass --force" in message and "\n" not in message
