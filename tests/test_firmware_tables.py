"""A fleet's parameters and the status log's variables against a firmware's own tables
(services/radio_bridge/firmware.py), and where in the fleet file each parameter was set."""

from __future__ import annotations

import math

import pytest

from services.radio_bridge.crazyflies import load_fleet, param_origins
from services.radio_bridge.firmware import (
    ParamEntry,
    check_log_variables,
    check_params,
    grouped_lines,
    nearest,
    protocol_notes,
    read_back_matches,
    value_problem,
)
from tests.conftest import ROOT, gate_scenario

TOC = {"pid_attitude.pitch_kd": ParamEntry("float"), "pid_attitude.pitch_kp": ParamEntry("float"),
       "pid_attitude.roll_kd": ParamEntry("float"), "stabilizer.controller": ParamEntry("uint8_t"),
       "ring.fadeTime": ParamEntry("uint16_t"), "ctrlMel.mass": ParamEntry("FP16"),
       "firmware.revision0": ParamEntry("uint32_t", read_only=True), "imu.offset": ParamEntry("int8_t")}


def test_a_misspelt_name_gets_its_groups_nearest_names_first() -> None:
    assert nearest("pid_attitude.ptch_kd", TOC)[0] == "pid_attitude.pitch_kd"
    assert nearest("pid_atitude.pitch_kd", TOC)[0] == "pid_attitude.pitch_kd"  # a misspelt group: anywhere
    assert nearest("lighthouse.method", TOC) == []


@pytest.mark.parametrize(("value", "entry", "why"), [
    (300, ParamEntry("uint8_t"), "300 is outside uint8_t's 0..255"),
    (-1, ParamEntry("uint16_t"), "-1 is outside uint16_t's 0..65535"),
    (-129, ParamEntry("int8_t"), "-129 is outside int8_t's -128..127"),
    (0.5, ParamEntry("uint8_t"), "0.5 is not a whole number, and the firmware's uint8_t holds only those"),
    (1, ParamEntry("uint32_t", read_only=True), "read-only in this firmware"),
    (70000.0, ParamEntry("FP16"), "70000 is outside FP16's range (+-65504)"),
    (math.nan, ParamEntry("float"), "nan is not a finite number"),
    (True, ParamEntry("uint8_t"), "True is not a finite number"),
])
def test_a_value_its_type_cannot_hold_is_named(value: float, entry: ParamEntry, why: str) -> None:
    assert value_problem(value, entry) == why


@pytest.mark.parametrize(("value", "entry"), [(255, ParamEntry("uint8_t")), (2.0, ParamEntry("uint8_t")),
                                              (-128, ParamEntry("int8_t")), (1e-3, ParamEntry("float")),
                                              (3, ParamEntry("float")), (65504.0, ParamEntry("FP16"))])
def test_a_value_its_type_holds_passes(value: float, entry: ParamEntry) -> None:
    assert value_problem(value, entry) is None


def test_every_problem_names_where_it_was_set_and_swarmpaths_own_are_said_to_be_ours() -> None:
    wanted = {"pid_attitude.ptch_kd": 0.0, "stabilizer.controller": 300, "locSrv.extPosStdDev": 1e-3,
              "pid_attitude.roll_kd": 0.0}
    origins = {"pid_attitude.ptch_kd": "all.firmware_params.pid_attitude.ptch_kd",
               "stabilizer.controller": "robots.cf2.firmware_params.stabilizer.controller"}
    lines = [p.line() for p in check_params("cf2", wanted, origins, TOC)]
    assert lines == [
        "cf2: all.firmware_params.pid_attitude.ptch_kd: the firmware has no such parameter (nearest: "
        "pid_attitude.pitch_kd, pid_attitude.pitch_kp, pid_attitude.roll_kd)",
        "cf2: robots.cf2.firmware_params.stabilizer.controller: 300 is outside uint8_t's 0..255",
        "cf2: locSrv.extPosStdDev (SwarmPath's own): the firmware has no such parameter"]


def test_a_problem_shared_by_the_fleet_is_one_line_naming_every_drone() -> None:
    origins = {"pid_attitude.ptch_kd": "all.firmware_params.pid_attitude.ptch_kd"}
    problems = [p for d in ("cf1", "cf2", "cf3") for p in check_params(d, {"pid_attitude.ptch_kd": 0.0}, origins, TOC)]
    problems += check_params("cf3", {"stabilizer.controller": 0.5}, {}, TOC)
    lines = grouped_lines("lab.yaml", problems)
    assert len(lines) == 2
    assert lines[0].startswith("lab.yaml: all.firmware_params.pid_attitude.ptch_kd: cf1, cf2, cf3: the firmware has no "
                               "such parameter (nearest: pid_attitude.pitch_kd")
    assert lines[1].startswith("lab.yaml: stabilizer.controller (SwarmPath's own): cf3: 0.5 is not a whole number")


def test_a_firmware_without_the_status_variables_is_told_what_they_are_for() -> None:
    problems = check_log_variables("cf1", ["supervisor.info", "stateEstimate.x", "pm.vbatMV"])
    assert [p.line() for p in problems] == [
        "cf1: pm.vbat (the status log block): the firmware has no such log variable: battery checks need it "
        "(nearest: pm.vbatMV)"]
    assert check_log_variables("cf1", ["pm.vbat", "supervisor.info"]) == []


def test_a_read_back_is_compared_as_the_type_holds_the_value() -> None:
    assert read_back_matches(0.35, "0.3499999940395355", ParamEntry("float"))  # float32's 0.35
    assert not read_back_matches(0.35, "0.0", ParamEntry("float"))
    assert read_back_matches(2, "2", ParamEntry("uint8_t")) and not read_back_matches(2, "0", ParamEntry("uint8_t"))
    assert not read_back_matches(1, "garbage", ParamEntry("uint8_t"))


def test_an_older_protocol_is_said_once_for_the_drones_that_speak_it() -> None:
    assert protocol_notes("cf1, cf2", 12) == []
    [note] = protocol_notes("cf1, cf2", 7)
    assert note.startswith("cf1, cf2: firmware speaks CRTP protocol 7 (the supervisor's commands want 12)")


def test_each_parameter_remembers_the_level_that_won_the_merge() -> None:
    origins = param_origins(("all.firmware_params", {"kalman": {"pNAcc_xy": 0.5}, "ring": {"effect": 16}}),
                            ("robot_types.C10X.firmware_params", {"kalman": {"pNAcc_xy": 1.0}}),
                            ("robots.cf2.firmware_params", {"ring": {"effect": 7}}))
    assert origins == {"kalman.pNAcc_xy": "robot_types.C10X.firmware_params.kalman.pNAcc_xy",
                       "ring.effect": "robots.cf2.firmware_params.ring.effect"}
    fleet = load_fleet(ROOT / "tests" / "fleets" / "crazyswarm2_every_key.yaml", gate_scenario())
    cf2 = next(d for d in fleet.drones if d.id == "cf2")
    assert cf2.param_origins["stabilizer.controller"] == "robots.cf2.firmware_params.stabilizer.controller"
    assert cf2.param_origins["ring.effect"] == "all.firmware_params.ring.effect"
    assert fleet.source.endswith("crazyswarm2_every_key.yaml")


def test_a_drone_without_a_battery_monitor_is_not_asked_for_pm_vbat() -> None:
    """The firmware in simulation has no ``pm`` group: with ``battery.monitored: false`` that is no problem."""
    assert check_log_variables("cf1", ["supervisor.info"], battery_monitored=False) == []
    assert [p.subject for p in check_log_variables("cf1", ["supervisor.info"])] == ["pm.vbat"]
