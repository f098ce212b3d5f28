"""``radio://`` for real (issue 27): unmodified cflib through its Crazyradio driver, pyusb and fake dongles
(tests/support/fake_crazyradio.py, with a real dongle's costs) to fake Crazyflies on the "air"
(tests/support/fake_crazyflie.py ``--air``). What each drone received is counted on the drones' side.

The gate on one dongle runs in the suite; 8 drones on one dongle and 24 on three are the campaign's
(``SWARMPATH_CAMPAIGN=full``, README "Development")."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from shared import messages as m
from shared.mcap_reader import read_records
from swarmpath.bench.live import bench_scenario
from tests.conftest import ROOT, SCENARIOS, run_cli
from tests.support.campaign import FULL, Flight
from tests.support.courses import short_course
from tests.support.radio_fleet import RadioFleet

GATE = SCENARIOS / "gate.yaml"
DELIVERED = 0.95
"""What each drone must receive of its planned rates (issue 27), counted by the fake drones. Measured
(docs/speed.md, "The radio budget"): the gate 99.7-100% of 100 Hz positions and 100% of 50 Hz setpoints; 8 on
one dongle 99-100% of 50 Hz setpoints and positions."""
DELIVERED_CPU_BOUND = 0.85
"""24 drones on three dongles: this 2-core machine is saturated (no idle time: three radio bridges 0.24 cores
each, the fake drones 0.18, the follower 0.18), and the drones got 89-99% of their 50 Hz setpoints over eleven
runs (96-100% of their positions): 95% holds in some runs only. Held to this, a gross loss still fails."""


@pytest.fixture
def radio_flight(tmp_path: Path):
    started: list[tuple[Flight, dict]] = []

    def start(scenario: Path, dongles: int = 1, *extra: str, fake_args: tuple[str, ...] = ()
              ) -> tuple[Flight, RadioFleet]:
        flight = Flight(scenario, tmp_path / "radio.mcap")
        holder: dict = {}

        def start_fake(endpoint: str) -> None:
            holder["fleet"] = RadioFleet(tmp_path, endpoint, scenario, dongles, fake_args=fake_args)
            flight.env = holder["fleet"].env

        flight.before_run = start_fake
        started.append((flight, holder))
        flight.start("--backend", "cflib", "--crazyflies", str(tmp_path / "crazyflies.yaml"), "--mocap", "sim",
                     *extra)
        return flight, holder["fleet"]

    yield start
    for flight, holder in started:
        flight.stop()
        if "fleet" in holder:
            holder["fleet"].procs.stop()


def fly(radio_flight, scenario: Path, dongles: int, *extra: str,
        fake_args: tuple[str, ...] = ()) -> tuple[Flight, dict, dict, str]:
    """Fly ``scenario`` over ``dongles`` fake Crazyradios: it completes with no safety event; every drone took
    off once (a drone ready before its first status reading was refused for a battery nobody had read)."""
    flight, fleet = radio_flight(scenario, dongles, *extra, fake_args=fake_args)
    code, summary = flight.finish()
    report = fleet.report()
    log = flight.log()
    assert code == 0, log[-3000:]
    assert summary["reached_goal"] and summary["collisions"] == 0 and not any(summary["safety_events"].values()), \
        summary["safety_events"]
    assert all(r.get("takeoff", 0) == 1 for d, r in report.items() if not d.startswith("_")), report
    rates = {d: r["rates_hz"] for d, r in report.items() if not d.startswith("_")}
    print(json.dumps({"rates_hz": rates, "dongles": report.get("_dongles")}, indent=1))
    return flight, report, rates, log


def test_the_gate_flies_over_radio_on_one_dongle_every_drone_getting_its_poses_and_setpoints(radio_flight) -> None:
    """The fleet file as a lab has it (scenarios/crazyflies.yaml's addresses, one Crazyradio); checked on the
    drones' side: what they were sent, at what rates, and how they were configured."""
    flight, report, rates, log = fly(radio_flight, GATE, 1)
    assert "radio://0 (channel 80, 2M): 4 drone(s)" in log and "setpoints 50 Hz, positions 100 Hz" in log
    for drone, r in rates.items():
        assert r["extpose"] >= DELIVERED * 100 and r["full_state"] >= DELIVERED * 50, (drone, r)
        seen = report[drone]
        assert seen["packed_position"] > 1000 and seen.get("extpose", 0) == 0, "poses come packed, not one by one"
        # one packet carries all four (a frame missing a drone's fresh pose would carry fewer)
        assert seen["packed_items_for_others"] >= 2.9 * seen["broadcast_packets"], seen
        assert seen.get("packed_malformed", 0) == 0 and seen["takeoff"] == 1 and seen["land"] == 1, seen
        assert seen["notify_setpoint_stop"] >= 1 and seen["hl_while_streaming"] == 0, (drone, seen)
        # the whole dongle takes off and lands: broadcast 15 times too, a landing after a notify-stop
        assert (seen["takeoff_broadcast"], seen["notify_setpoint_stop_broadcast"], seen["land_broadcast"]) == (
            15, 15, 15), seen
        assert seen["param stabilizer.estimator"] >= 1 and seen["param kalman.resetEstimation"] == 2
        assert seen["final_state"] == "landed" and seen["final_z"] < 0.02, (drone, seen)
        assert seen.get("arm", 0) == 0, "a drone that arms itself is not sent an arming request"
    dongle = report["_dongles"]["0"]
    assert dongle["broadcasts"] > 1000 and dongle.get("unheard", 0) == 0, dongle
    # a broadcast goes with the dongle's retries off (a PA would retry each 3 times, ~2 ms), and its links' packets
    # with them on: the retries' requests and a frame's packets go into cflib's queue together (one by one,
    # 16% of the links' packets went without them)
    unicast = dongle["packets"] - dongle["broadcasts"]
    assert dongle.get("broadcasts_retried", 0) == 0 and dongle.get("unicast_without_retries", 0) < 0.02 * unicast, \
        dongle
    latencies = [m.decode(m.DroneStatus, r.data).link_latency_s for r in read_records(flight.record)
                 if r.topic == "swarm/drone/cf1/status"]
    assert 0.0 < max(latencies) < 0.5, "cflib's pings, answered in acks, give the link's round trip"


def test_first_readings_a_second_late_hold_ready_back_and_every_drone_takes_off(radio_flight,
                                                                                  tmp_path: Path) -> None:
    """Each drone's status log delivers its first reading 1.1 s after its block started (a period, then a second
    more): the bridge waits for them, within its 2 s, and no take-off is refused for a battery not yet read."""
    delays = ",".join(f"{d}=1.0" for d in ("cf1", "cf2", "cf3", "cf4"))
    _, _, _, log = fly(radio_flight, short_course(tmp_path), 1, fake_args=("--first-reading-delay", delays))
    ready = next(line for line in log.splitlines() if "4 drone(s) ready:" in line)
    first = re.search(r"first reading (\d+\.\d+)-(\d+\.\d+) s", ready)
    assert first is not None and 1.05 <= float(first.group(1)) <= float(first.group(2)) < 2.0, ready


def test_check_connects_over_radio_and_prints_each_dongle_s_budget(tmp_path: Path, router: str) -> None:
    fleet = RadioFleet(tmp_path, router, GATE, 1)
    try:
        result = run_cli("check", str(GATE), "--crazyflies", str(fleet.file), "--json", timeout=90, env=fleet.env)
    finally:
        report = fleet.report()
    checked = json.loads(result.stdout)
    assert result.returncode == 0 and checked["ready"], result.stderr[-2000:]
    assert all(d["connected"] and d["link_quality"] > 0.9 and d["link_latency_s"] > 0
               for d in checked["drones"].values()), checked["drones"]  # acks counted, pings answered in them
    (radio,) = checked["radios"]
    assert (radio["dongle"], radio["drones"], radio["setpoint_hz"], radio["pose_hz"], radio["fits"]) == (
        "radio://0", ["cf1", "cf2", "cf3", "cf4"], 50, 100, True) and "% of the dongle" in radio["line"]
    assert report["_dongles"]["0"]["transfers"] > 100 and all(
        seen["radio_packets"] > 50 and seen.get("takeoff", 0) == 0 for d, seen in report.items() if d != "_dongles")


ESTOP_ALL = """
import sys
from services.radio_bridge.backend import BackendOptions
from services.radio_bridge.cflib_backend import make_cflib_backend
from shared.scenario import load_scenario
backend = make_cflib_backend(load_scenario(sys.argv[1]), BackendOptions(crazyflies=sys.argv[2]))
backend.command("estop", range(len(backend.ids)), "test")
backend.close()
print("stopped", [str(state) for state, _ in backend.states()])
"""


def test_an_emergency_stop_of_every_drone_on_a_dongle_is_broadcast_too(tmp_path: Path, router: str) -> None:
    """The backend over cflib and a fake dongle, in a process of its own: each drone gets the broadcast stop
    (Crazyswarm's, on the localization channel) 15 times and its own supervisor's stop 3 times."""
    result, report = RadioFleet(tmp_path, router, GATE, 1).run_backend(ESTOP_ALL)
    assert result.returncode == 0 and "stopped ['emergency', 'emergency'" in result.stdout, result.stderr[-2000:]
    for drone in ("cf1", "cf2", "cf3", "cf4"):
        seen = report[drone]
        assert seen["estop_localization"] == 15 and seen["estop"] == 3, (drone, seen)
        assert seen["final_state"] == "emergency", seen
    assert report["_dongles"]["0"].get("broadcasts_retried", 0) == 0, "no retries for an unacked broadcast"


POSES = """
import math, sys, time
import numpy as np
from services.radio_bridge.backend import BackendOptions
from services.radio_bridge.cflib_backend import make_cflib_backend
from shared.scenario import load_scenario
from services.radio_bridge.radio_plan import format_plans
backend = make_cflib_backend(load_scenario(sys.argv[1]), BackendOptions(crazyflies=sys.argv[2]))
print(format_plans(backend.plans))
yaw = 0.6  # [rad]: a quaternion (x, y, z, w) about z
q = np.array([[0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]] * 4)
p = np.array([[0.5, -1.25, 0.75], [1.0, -1.0, 0.5], [1.5, -0.5, 0.25], [2.0, 0.0, 1.0]])
for _ in range(50):
    backend.forward_poses(np.arange(4), p, q)
    time.sleep(0.01)
backend.close()
print("sent")
"""


def test_a_drone_whose_mocap_gives_its_orientation_gets_packed_poses_the_others_positions(
        tmp_path: Path, router: str) -> None:
    """cf1 and cf2 on a mocap deck (fleet file), cf3 and cf4 with a single marker: one dongle broadcasts the
    first two's poses with their orientation and the others' positions, each as the firmware decodes it."""
    result, report = RadioFleet(tmp_path, router, GATE, 1, posed=frozenset({"cf1", "cf2"})).run_backend(POSES)
    assert result.returncode == 0 and "sent" in result.stdout, result.stderr[-2000:]
    assert "poses (cf1, cf2) and positions 100 Hz broadcast (200 packets/s)" in result.stdout, result.stdout
    expected = {"cf1": [0.5, -1.25, 0.75], "cf2": [1.0, -1.0, 0.5], "cf3": [1.5, -0.5, 0.25], "cf4": [2.0, 0.0, 1.0]}
    for drone, position in expected.items():
        seen = report[drone]
        got_position, got_q = seen["last_packed"]
        assert got_position == pytest.approx(position, abs=1e-3), (drone, seen["last_packed"])
        if drone in ("cf1", "cf2"):
            assert seen["packed_pose"] > 10 and seen.get("packed_position", 0) == 0, (drone, seen)
            assert got_q == pytest.approx([0.0, 0.0, math.sin(0.3), math.cos(0.3)], abs=2e-3), got_q
        else:
            assert seen["packed_position"] > 10 and seen.get("packed_pose", 0) == 0 and got_q is None, (drone, seen)


LOSE_ONE = """
import json, sys, time
from services.radio_bridge.backend import BackendOptions
from services.radio_bridge.cflib_backend import make_cflib_backend
from shared.scenario import load_scenario
backend = make_cflib_backend(load_scenario(sys.argv[1]), BackendOptions(crazyflies=sys.argv[2]))
print("connected", flush=True)
sys.stdin.readline()  # the test has silenced a drone's radio
lost_at = time.monotonic()
while time.monotonic() - lost_at < 10 and backend.states()[1][0] != "emergency":
    backend.step(0.02)
    time.sleep(0.02)
print(json.dumps({"after_s": time.monotonic() - lost_at, "states": backend.states()}), flush=True)
backend.close()
"""


def test_a_drone_whose_radio_goes_silent_is_lost_and_its_dongle_s_others_are_not(tmp_path: Path,
                                                                                   router: str) -> None:
    """The backend over cflib and a fake dongle, in a process of its own: cf2 stops answering (no acks, no
    log blocks); it is reported lost within about ``LINK_SILENT_S``, its three dongle-mates stay connected."""
    fleet = RadioFleet(tmp_path, router, GATE, 1, crash="cf2")
    backend = subprocess.Popen([sys.executable, "-c", LOSE_ONE, str(GATE), str(fleet.file)], cwd=ROOT, text=True,
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               env={**os.environ, **fleet.env})
    try:
        assert backend.stdout is not None and backend.stdin is not None
        assert backend.stdout.readline().strip() == "connected", backend.stderr.read()[-2000:] if backend.stderr \
            else ""
        os.kill(fleet.child.proc.pid, signal.SIGUSR1)
        backend.stdin.write("\n")
        backend.stdin.flush()
        result = json.loads(backend.stdout.readline())
        assert backend.wait(timeout=30) == 0
    finally:
        if backend.poll() is None:
            backend.kill()
        report = fleet.report()
    states = result["states"]
    print(f"cf2 lost {result['after_s']:.2f} s after its radio went silent")
    assert states[1] == ["emergency", "safety: link lost"] and result["after_s"] < 3.0, result
    assert all(state == "landed" for state, _ in states[:1] + states[2:]), states
    assert report["cf2"]["crashed"] and not report["cf1"]["crashed"], "only cf2's radio went silent"


def _many(radio_flight, tmp_path: Path, drones: int, dongles: int, delivered: float) -> str:
    """``drones`` dealt over ``dongles``: each dongle planned at 50 Hz setpoints and positions; the mission
    completes with no safety event (``fly``) and every drone receives ``delivered`` of both rates."""
    scenario = tmp_path / f"radio-{drones}.yaml"
    scenario.write_text(yaml.safe_dump(bench_scenario(drones, 6.0)))
    # one follower process for them all: on this 2-core machine eight took a core, and starved the radio bridge
    _, _, rates, log = fly(radio_flight, scenario, dongles, "--drones-per-follower", str(drones))
    assert log.count("setpoints 50 Hz, positions 50 Hz") == dongles, log[-3000:]
    for drone, r in rates.items():
        assert r["extpose"] >= delivered * 50 and r["full_state"] >= delivered * 50, (drone, r)
    return log


@pytest.mark.skipif(not FULL, reason="the campaign's (SWARMPATH_CAMPAIGN=full): 8 fake Crazyflies, ~40 s")
def test_eight_drones_on_one_dongle_get_50_hz_poses_and_setpoints(radio_flight, tmp_path: Path) -> None:
    _many(radio_flight, tmp_path, 8, 1, DELIVERED)


@pytest.mark.skipif(not FULL, reason="the campaign's (SWARMPATH_CAMPAIGN=full): 24 fake Crazyflies, ~1 min")
def test_twenty_four_drones_on_three_dongles_get_50_hz_poses_and_setpoints(radio_flight, tmp_path: Path) -> None:
    """A radio bridge per dongle (run starts one each), each dongle at its own pace."""
    log = _many(radio_flight, tmp_path, 24, 3, DELIVERED_CPU_BOUND)
    assert all(f"radio/dongle{k}" in log for k in range(3)), "a bridge per dongle"
