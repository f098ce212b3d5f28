"""The cflib backend through unmodified cflib, over its UDP link, to fake Crazyflies of our own
(tests/support/fake_crazyflie.py: our simulator behind a CRTP responder, publishing its truth for the sim mocap)."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from shared.scenario import load_scenario
from swarmpath.live.processes import ProcessGroup, free_port
from tests.conftest import ROOT, SCENARIOS, run_cli
from tests.support.campaign import Flight, flight_facts
from tests.support.courses import short_course
from tests.test_run import processes_mentioning

GATE = SCENARIOS / "gate.yaml"


class FakeFleet:
    """The fake Crazyflies of the gate scenario on free UDP ports, and a fleet file pointing at them."""

    def __init__(self, tmp: Path, router: str, battery: str = "", crash: str | None = None,
                 extra: tuple[str, ...] = (), fleet_file: Path = SCENARIOS / "crazyflies.yaml",
                 top_level: dict | None = None) -> None:
        self.ports = [free_port() for _ in range(4)]
        fleet = {**yaml.safe_load(fleet_file.read_text()), **(top_level or {})}
        for drone, port in zip(("cf1", "cf2", "cf3", "cf4"), self.ports, strict=True):
            fleet["robots"][drone]["uri"] = f"udp://127.0.0.1:{port}"
        self.file = tmp / "crazyflies.yaml"
        self.file.write_text(yaml.safe_dump(fleet))
        self.report_path = tmp / "fake.json"
        self.procs = ProcessGroup()
        argv = [sys.executable, "-m", "tests.support.fake_crazyflie", "--scenario", str(GATE), "--ports",
                ",".join(map(str, self.ports)), "--connect", router, "--report", str(self.report_path),
                "--battery", battery, *(["--crash", crash] if crash else []), *extra]
        self.child = self.procs.start("fake", argv, ready_prefix="fake crazyflies ready")
        self.procs.wait_ready_line(self.child, 20)

    def report(self) -> dict:
        self.procs.stop()
        return json.loads(self.report_path.read_text())


@pytest.fixture
def flight_over_cflib(tmp_path: Path):
    def start(battery: str = "", crash: str | None = None, extra: tuple[str, ...] = (),
              short: bool = False) -> tuple[Flight, FakeFleet]:
        """``short``: the gate's course stopped before the gate (a take-off test needs no more)."""
        flight = Flight(short_course(tmp_path) if short else GATE, tmp_path / "cflib.mcap")
        flight.endpoint = ""
        fleet_holder: dict = {}

        def start_fake(endpoint: str) -> None:
            fleet_holder["fleet"] = FakeFleet(tmp_path, endpoint, battery, crash, extra)

        flight.before_run = start_fake
        flight.start("--backend", "cflib", "--crazyflies", str(tmp_path / "crazyflies.yaml"), "--mocap", "sim")
        return flight, fleet_holder["fleet"]

    return start


# The whole gate mission over cflib is flown over radio:// (tests/test_radio_link.py): the same checks on the
# drones' side, through cflib's radio driver and a fake dongle. The tests here fly udp:// links.


def test_brushless_drones_are_armed_at_take_off_and_one_that_never_arms_stays_down(flight_over_cflib) -> None:
    flight, fake = flight_over_cflib(extra=("--brushless", "--refuse-arming", "cf3"), short=True)
    try:
        code, summary = flight.finish()
    finally:
        flight.stop()
    report = fake.report()
    for drone in ("cf1", "cf2", "cf4"):
        seen = report[drone]
        assert seen["arm"] == 1 and seen["armed"] and seen["takeoff"] == 1, (drone, seen)
        assert seen.get("takeoff_unarmed", 0) == 0 and seen["final_state"] == "landed", (drone, seen)
    assert report["cf3"]["arm"] == 1 and report["cf3"].get("takeoff", 0) == 0, report["cf3"]
    reasons = [e["reason"] for e in summary["safety_events"]["cf3"]]
    assert reasons == ["not armed 2 s after the arming request, take-off refused"], reasons
    assert code == 4, flight.log()[-3000:]  # degraded: a safety rule kept cf3 down; the others flew the gate


def test_a_crazyflie_lost_mid_flight_is_reported_and_the_others_finish(flight_over_cflib) -> None:
    flight, fake = flight_over_cflib(crash="cf2")
    try:
        flight.wait_for("sent start")
        time.sleep(3.0)  # mid-flight: the moment of the loss, chosen
        os.kill(fake.child.proc.pid, signal.SIGUSR1)
        code, summary = flight.finish()
    finally:
        flight.stop()
    report = fake.report()
    assert code == 4, flight.log()[-3000:]  # degraded: a safety rule acted
    reasons = [e["reason"] for e in summary["safety_events"]["cf2"]]
    assert "link lost" in reasons, summary["safety_events"]
    assert report["cf2"]["crashed"]
    for drone in ("cf1", "cf3", "cf4"):
        assert report[drone]["final_state"] == "landed" and report[drone]["land"] == 1, report[drone]
        assert not any("landing" in e["reason"] for e in summary["safety_events"][drone])
    facts = flight_facts(flight.record, load_scenario(GATE))
    assert facts.outside_m <= 0.1


def test_take_off_is_refused_below_the_warning_voltage(flight_over_cflib) -> None:
    flight, fake = flight_over_cflib(battery="3.6,4.1,4.1,4.1", short=True)
    try:
        code, summary = flight.finish()
    finally:
        flight.stop()
    report = fake.report()
    assert report["cf1"].get("takeoff", 0) == 0 and report["cf2"]["takeoff"] == 1
    reasons = [e["reason"] for e in summary["safety_events"]["cf1"]] if summary else []
    assert any("below 3.80 V, take-off refused" in r for r in reasons), (code, reasons, flight.log()[-2000:])


def test_no_crazyradio_is_one_line_and_a_non_zero_exit(router: str) -> None:
    result = subprocess.run([sys.executable, "-m", "services.radio_bridge", "--scenario", str(GATE), "--connect",
                             router, "--backend", "cflib", "--crazyflies",
                             str(SCENARIOS / "crazyflies.yaml")], cwd=ROOT, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode != 0
    assert "no Crazyradio found" in result.stderr and "Traceback" not in result.stderr, result.stderr[-2000:]
    missing = run_cli("run", str(GATE), "--backend", "cflib")
    assert missing.returncode == 2 and "needs --crazyflies" in missing.stderr


def test_real_drones_without_a_motion_capture_system_are_refused_at_once() -> None:
    started = time.monotonic()
    result = run_cli("run", str(GATE), "--backend", "cflib", "--crazyflies", str(SCENARIOS / "crazyflies.yaml"))
    assert result.returncode == 2 and time.monotonic() - started < 10
    assert result.stderr.strip().splitlines() == [
        "swarmpath run: real drones need a motion-capture system: --mocap TYPE --mocap-host HOST "
        "(--mocap sim feeds the simulator's truth, for fakes only)"]


def test_drones_that_never_get_a_pose_end_the_run_with_the_radio_bridges_own_reason(tmp_path: Path) -> None:
    flight = Flight(GATE, tmp_path / "no-pose.mcap")
    flight.before_run = lambda endpoint: fleet.update(fake=FakeFleet(tmp_path, endpoint))
    fleet: dict = {}
    started = time.monotonic()
    # libmotioncapture's mock system with no bodies: the mocap bridge runs, and no drone is ever seen
    flight.start("--backend", "cflib", "--crazyflies", str(tmp_path / "crazyflies.yaml"), "--mocap", "mock",
                 "--ready-timeout", "10")  # the default 30 s would prove no more, and take 20 s longer
    try:
        code, _ = flight.finish(timeout_s=60)
    finally:
        flight.stop()
        fleet["fake"].report()
    assert code == 3 and time.monotonic() - started < 20, (code, flight.log()[-2000:])
    assert flight.lines[-1].strip() == ("swarmpath run: not ready after 10 s: radio (cf1, cf2, cf3, cf4: "
                                        "no mocap pose yet)"), flight.log()[-2000:]


AT_START_SLOTS = ";".join(f"{d}({x},{y},0,1,0,0,0)" for d, (x, y) in
                          (("cf1", (-3.6, 1.5)), ("cf2", (-3.0, 2.1)), ("cf3", (-2.4, 1.5)), ("cf4", (-3.0, 0.9))))
"""libmotioncapture's mock system with each drone's body on its start slot."""


@pytest.mark.parametrize("top_level", [{}, {"fileversion": 3}], ids=["no fileversion", "fileversion 3"])
def test_a_crazyswarm2_fleet_file_with_every_key_passes_check_and_each_drone_gets_its_merged_params(
        tmp_path: Path, router: str, top_level: dict) -> None:
    fake = FakeFleet(tmp_path, router, fleet_file=ROOT / "tests" / "fleets" / "crazyswarm2_every_key.yaml",
                     top_level=top_level)
    try:
        result = run_cli("check", str(GATE), "--crazyflies", str(fake.file), "--mocap", "mock", "--mocap-option",
                         f"rigid_bodies={AT_START_SLOTS}", "--mocap-option", "frequency=100", "--json", timeout=90)
    finally:
        report = fake.report()
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert json.loads(result.stdout)["ready"] is True
    unused = [line for line in result.stderr.splitlines() if "not used by SwarmPath" in line]
    assert len(unused) == 1 and unused[0].endswith(
        "not used by SwarmPath: role, firmware_logging, reference_frame, big_quad, broadcasts, relative"), \
        result.stderr
    params = {drone: seen["params"] for drone, seen in report.items()}
    # all, then the robot's type, then the robot: parameter by parameter (values as the firmware holds them)
    for drone in ("cf1", "cf3"):
        assert params[drone]["stabilizer.controller"] == 2 and params[drone]["ring.effect"] == 16
        assert params[drone]["kalman.pNAcc_xy"] == pytest.approx(1.0)
    assert params["cf2"]["stabilizer.controller"] == 3 and params["cf2"]["ring.effect"] == 16
    assert params["cf2"]["kalman.pNAcc_xy"] == pytest.approx(0.8)
    assert params["cf4"]["stabilizer.controller"] == 1 and params["cf4"]["ring.effect"] == 7
    assert params["cf4"]["kalman.pNAcc_xy"] == 0.0  # set nowhere for its type: left as the firmware had it
    for seen in params.values():
        assert seen["stabilizer.estimator"] == 2 and seen["commander.enHighLevel"] == 1
        assert seen["locSrv.extPosStdDev"] == pytest.approx(1e-3)
        assert seen["locSrv.extQuatStdDev"] == pytest.approx(0.05)


def test_check_reports_every_drone_and_a_low_battery(tmp_path: Path, router: str) -> None:
    fake = FakeFleet(tmp_path, router, battery="4.1,3.5,4.1,4.1")
    bodies = ";".join(f"{d}({x},{y},0,1,0,0,0)" for d, (x, y) in
                      (("cf1", (-3.6, 1.5)), ("cf2", (-3.0, 2.1)), ("cf3", (-2.4, 1.5)), ("cf4", (-3.0, 1.6))))
    try:
        result = run_cli("check", str(GATE), "--crazyflies", str(fake.file), "--mocap", "mock", "--mocap-option",
                         f"rigid_bodies={bodies}", "--mocap-option", "frequency=100", "--json", timeout=90)
    finally:
        report = fake.report()
    assert result.returncode == 1, result.stderr[-2000:]
    checked = json.loads(result.stdout)
    assert checked["ready"] is False
    drones = checked["drones"]
    assert all(d["connected"] and d["link_quality"] == 1.0 for d in drones.values())
    assert all(0.0 < d["link_latency_s"] < 0.5 for d in drones.values())  # cflib pinged each fake for 2 s
    assert drones["cf1"]["problems"] == [] and drones["cf1"]["battery_v"] == pytest.approx(4.1)
    assert drones["cf2"]["problems"] == ["battery 3.50 V below 3.80 V"]
    assert any("0.70 m from its start slot" in p for p in drones["cf4"]["problems"]), drones["cf4"]
    assert drones["cf1"]["mocap_rate_hz"] > 50 and drones["cf1"]["from_start_slot_m"] < 0.01
    assert all(seen.get("takeoff", 0) == 0 and seen.get("arm", 0) == 0 for seen in report.values())


def test_swarmpath_status_shows_why_the_radio_bridge_is_not_ready(tmp_path: Path, router: str) -> None:
    fake = FakeFleet(tmp_path, router)
    procs = ProcessGroup()
    try:
        procs.start("radio", [sys.executable, "-m", "services.radio_bridge", "--scenario", str(GATE), "--connect",
                              router, "--backend", "cflib", "--crazyflies", str(fake.file)])
        deadline = time.monotonic() + 30
        while True:  # connecting to the fakes takes a few seconds; then it waits for poses that never come
            result = run_cli("status", "--connect", router, "--json")
            radio = [s for s in json.loads(result.stdout or "[]") if s["service"] == "radio"]
            if (radio and radio[0]["waiting_for"]) or time.monotonic() > deadline:
                break
        assert radio and radio[0]["ready"] is False, result.stdout
        assert radio[0]["waiting_for"] == "cf1, cf2, cf3, cf4: no mocap pose yet"
        table = run_cli("status", "--connect", router, "--require", "radio")
        assert "not ready: cf1, cf2, cf3, cf4: no mocap pose yet" in table.stdout, table.stdout
        assert table.returncode == 1 and "no answer (or not ready) from radio" in table.stderr
    finally:
        procs.stop()
        fake.report()


SHIPPED = ROOT / "tests" / "fleets" / "crazyswarm2_shipped_params.yaml"
"""Crazyswarm2's shipped ``all.firmware_params`` (15 parameters) on the gate's drones."""


def _shipped_with(tmp: Path, *replacements: tuple[str, str]) -> Path:
    text = SHIPPED.read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp / "shipped.yaml"
    path.write_text(text)
    return path


def test_a_misspelt_fleet_parameter_is_named_by_check_and_refused_by_run_before_any_take_off(
        tmp_path: Path, router: str) -> None:
    """Crazyswarm2's shipped parameters with ``pitch_kd`` misspelt: cflib's ``KeyError`` was a traceback in both."""
    misspelt = _shipped_with(tmp_path, ("      pitch_kd: 0.0", "      ptch_kd: 0.0"))
    fake = FakeFleet(tmp_path, router, fleet_file=misspelt)
    try:
        checked = run_cli("check", str(GATE), "--crazyflies", str(fake.file), "--json", timeout=90)
        scenario = tmp_path / "gate.yaml"  # its path names this run's processes alone
        shutil.copy(GATE, scenario)
        started = time.monotonic()
        flown = run_cli("run", str(scenario), "--backend", "cflib", "--crazyflies", str(fake.file), "--mocap", "sim",
                        "--connect", router, "--record", str(tmp_path / "refused.mcap"), timeout=90)
        took_s = time.monotonic() - started
    finally:
        report = fake.report()
    assert checked.returncode == 1 and "Traceback" not in checked.stderr, checked.stderr[-2000:]
    result = json.loads(checked.stdout)
    assert result["ready"] is False
    for drone in result["drones"].values():
        assert drone["problems"] == ["all.firmware_params.pid_attitude.ptch_kd: the firmware has no such parameter "
                                     "(nearest: pid_attitude.pitch_kd, pid_attitude.pitch_kp, pid_attitude.pitch_ki)"]
    assert flown.returncode == 2 and took_s < 60, (flown.returncode, took_s, flown.stderr[-2000:])
    assert "Traceback" not in flown.stderr + flown.stdout
    shown = [line for line in flown.stderr.splitlines() if line.strip() and not line.startswith(
        ("starting:", "stopping:"))  # the progress lines (one a phase when stderr is no terminal)
             and not re.search(r"\bmocap WARNING: bod(y|ies) .* vanished", line)]  # (after its time of day)
    # The fakes' truth stands in for a mocap system here; when it pauses under load, the mocap bridge says so
    # (once seen in CI), which is the mocap's own news, not part of the refusal.
    assert len(shown) <= 3, shown
    assert shown[0].endswith("/crazyflies.yaml: all.firmware_params.pid_attitude.ptch_kd: cf1, cf2, cf3, cf4: the "
                             "firmware has no such parameter (nearest: pid_attitude.pitch_kd, pid_attitude.pitch_kp, "
                             "pid_attitude.pitch_ki)"), shown
    assert shown[-1] == "swarmpath run: radio refused to start (its reason above)", shown
    assert all(seen.get("takeoff", 0) == 0 and not any(k.startswith("param ") for k in seen)
               for seen in report.values()), report  # nothing written to any drone, none took off
    assert processes_mentioning(str(scenario)) == []


def test_check_names_what_each_drones_firmware_cannot_take_and_a_drone_never_heard(tmp_path: Path,
                                                                                    router: str) -> None:
    """One preflight of four faults, one per drone, on a firmware of CRTP protocol 7: cf1 is fine; cf2's log block
    never delivers; cf3 keeps its old parameters whatever is written; cf4's own parameters are a read-only one,
    300 for a uint8 and a fraction for a uint16. Each is named within 5 s of connecting, the others unaffected."""
    mixed = _shipped_with(tmp_path, (
        "initial_position: [-3.0, 0.9, 0.0], type: cf21}",
        "initial_position: [-3.0, 0.9, 0.0], type: cf21, firmware_params: {ring: {effect: 300, fadeTime: 0.5}, "
        "firmware: {revision0: 1}}}"))
    fake = FakeFleet(tmp_path, router, fleet_file=mixed,
                     extra=("--silent-log", "cf2", "--keeps-params", "cf3", "--protocol", "7"))
    started = time.monotonic()
    try:
        checked = run_cli("check", str(GATE), "--crazyflies", str(fake.file), "--json", timeout=90)
    finally:
        report = fake.report()
    took_s = time.monotonic() - started
    assert checked.returncode == 1 and "Traceback" not in checked.stderr, checked.stderr[-2000:]
    drones = json.loads(checked.stdout)["drones"]
    assert drones["cf1"]["problems"] == [] and drones["cf1"]["battery_v"] == pytest.approx(4.1)
    assert drones["cf2"]["problems"] == ["no status reading in 2.0 s after its log block started (radio busy, or the "
                                         "firmware lacks pm.vbat?)"] and drones["cf2"]["connected"]
    assert drones["cf3"]["problems"][0].startswith("12 parameter(s) read back different from what was written: "
                                                   "stabilizer.estimator: wrote 2, reads 0;"), drones["cf3"]
    assert drones["cf4"]["problems"] == [
        "robots.cf4.firmware_params.firmware.revision0: read-only in this firmware",
        "robots.cf4.firmware_params.ring.effect: 300 is outside uint8_t's 0..255",
        "robots.cf4.firmware_params.ring.fadeTime: 0.5 is not a whole number, and the firmware's uint16_t holds "
        "only those"], drones["cf4"]
    assert report["cf4"].get("param ring.effect", 0) == 0  # refused before anything was written to it
    assert report["cf1"]["param pid_attitude.yaw_kd"] == 1 and report["cf1"]["params"]["pid_attitude.yaw_kd"] == \
        pytest.approx(0.35)
    protocol = [line for line in checked.stderr.splitlines() if "CRTP protocol 7" in line]
    assert len(protocol) == 1 and protocol[0].startswith("cf1, cf2, cf3, cf4: firmware speaks"), checked.stderr
    assert took_s < 15, took_s  # connecting over UDP takes 1-3 s; then 2 s for the silent drone


def test_a_drone_whose_log_never_delivers_is_named_within_5_s_and_stays_down_while_the_others_fly(
        flight_over_cflib) -> None:
    flight, fake = flight_over_cflib(extra=("--silent-log", "cf3"), short=True)
    try:
        code, summary = flight.finish()
    finally:
        flight.stop()
    report = fake.report()
    log = flight.log()
    connected = _clock_of(log, "4 of 4 drone(s) connected")
    named = _clock_of(log, "cf3: no status reading in 2.0 s after its log block started (radio busy, or the "
                           "firmware lacks pm.vbat?)")
    assert 0 < named - connected < 5.0, (connected, named)
    assert report["cf3"].get("takeoff", 0) == 0, report["cf3"]
    for drone in ("cf1", "cf2", "cf4"):
        assert report[drone]["takeoff"] == 1 and report[drone]["final_state"] == "landed", report[drone]
        assert not summary["safety_events"][drone], summary["safety_events"]
    reasons = [e["reason"] for e in summary["safety_events"]["cf3"]]
    assert reasons and all(r.startswith("no status reading in 2.0 s") for r in reasons), reasons
    assert code == 4, log[-3000:]  # degraded: cf3 kept down by a safety rule


def _clock_of(log: str, text: str) -> float:
    """When the first log line holding ``text`` was written [s of its day]."""
    line = next(line for line in log.splitlines() if text in line)
    clock = re.search(r"(\d\d):(\d\d):(\d\d),(\d{3})", line)
    assert clock is not None, line
    hours, minutes, seconds, millis = (int(g) for g in clock.groups())
    return hours * 3600 + minutes * 60 + seconds + millis / 1000
