"""``swarmpath run`` end to end, as a user runs it: real processes, real Zenoh, a real MCAP file."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from services.dashboard.review import FlightIndex
from shared import messages as m
from shared.mcap_reader import read_records
from swarmpath.live.processes import ProcessGroup
from tests.conftest import ROOT, SCENARIOS, run_cli
from tests.support.recordings import last_frame_positions
from tests.support.zenoh_helpers import Liveliness, open_session, query_status


def processes_mentioning(text: str) -> list[int]:
    """PIDs of live processes whose command line contains ``text``."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if text in cmdline:
            found.append(int(entry))
    return found


@pytest.fixture(scope="module")
def gate_flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict, str]:
    """One ``swarmpath run scenarios/gate.yaml --json`` as a user runs it: scenario, recording, summary, log."""
    tmp = tmp_path_factory.mktemp("gate")
    scenario = tmp / "gate.yaml"
    shutil.copy(SCENARIOS / "gate.yaml", scenario)
    record = tmp / "gate.mcap"
    result = run_cli("run", str(scenario), "--json", "--record", str(record), timeout=240)
    assert result.returncode == 0, result.stderr[-3000:]
    return scenario, record, json.loads(result.stdout), result.stderr  # stdout holds the JSON and nothing else


def test_run_gate_flies_to_the_goal_and_records_everything(gate_flight, tmp_path: Path) -> None:
    scenario, record, summary, _ = gate_flight

    assert summary["scenario"] == "gate" and summary["method"] == "swarmpath"
    assert summary["reached_goal"] is True
    assert summary["collisions"] == 0
    assert set(summary["drones"]) == {"cf1", "cf2", "cf3", "cf4"}
    assert len(summary["pairs"]) == 6
    assert 5.0 < summary["completion_time_s"] < 40.0
    for drone in summary["drones"].values():
        assert 5.0 < drone["path_length_m"] < 9.0  # start-goal distance is 5.83 m
        assert drone["min_obstacle_clearance_m"] > 0.06
    for pair in summary["pairs"].values():
        assert 0.12 < pair["min_distance_m"] <= pair["max_distance_m"] < 1.5
    assert Path(summary["recording"]) == record
    timing = summary["timing"]  # what the radio bridge saw of its inputs, polled through the flight
    assert timing["statuses"] >= 10
    for topic in ("setpoint", "pose"):  # measured (not zero) and sane on an idle machine
        assert 0 < timing[f"{topic}_latency_p99_s"] < 0.5
        assert 0.009 < timing[f"{topic}_gap_max_s"] < 1.0  # both arrive at 100 Hz: no gap under 10 ms

    topics = Counter(r.topic for r in read_records(record))
    for drone_id in ("cf1", "cf2", "cf3", "cf4"):
        assert f"swarm/drone/{drone_id}/pose" not in topics   # poses travel as frames (mocap --per-drone-poses)
        assert topics[f"swarm/follower/{drone_id}/setpoints"] > 500   # one follower process per drone here
        assert topics[f"swarm/drone/{drone_id}/status"] > 10
    assert topics["swarm/mocap/main/frame"] > 500
    assert topics["swarm/leader/state"] > 500 and topics["swarm/cmd"] >= 3
    commands = [m.decode(m.Command, r.data).command for r in read_records(record) if r.topic == "swarm/cmd"]
    assert commands[:3] == ["takeoff", "start", "land"]

    assert processes_mentioning(str(scenario)) == [], "run left processes behind"

    # the distributed run flies what the offline experiment flies
    offline = tmp_path / "offline.mcap"
    assert run_cli("experiment", str(scenario), "--record", str(offline)).returncode == 0
    report = run_cli("report", str(record), "--compare", str(offline), "--json")
    assert report.returncode == 0, report.stderr
    compared = json.loads(report.stdout)
    assert compared["drones"] == summary["drones"]  # report reads the recording as run did
    assert compared["compare"]["total_ape_percent"] < 3.0
    assert all(v < 3.0 for v in compared["compare"]["ape_percent"].values())
    assert compared["compare"]["compared_seconds"] > 10

    index = FlightIndex(record)  # looking back on it (issue 26): the swarm at a moment is the recording's
    for t in (2.0, index.duration_s / 2):
        state = index.state(t)["drones"]
        for drone, position in last_frame_positions(record, t).items():
            assert state[drone]["pose"]["position"] == pytest.approx(position, abs=1e-4), (t, drone)
    came_and_went = {e["text"] for e in index.event_list() if e["kind"] == "service"}
    assert {"planner/main appeared", "radio/main appeared", "radio/main vanished",
            "follower/cf1 appeared"} <= came_and_went, came_and_went  # the recorder stops last


TERMINAL_LINES_AT_MOST = 25
SERVICES_OF_THE_GATE = ("router", "planner", "radio", "mocap", "dashboard", "follower/cf1", "follower/cf2",
                        "follower/cf3", "follower/cf4")


def test_a_clean_flight_prints_a_screenful_and_logs_every_service_to_the_file_it_names(tmp_path: Path) -> None:
    """`swarmpath run scenarios/gate.yaml` as `make demo` runs it, its output not a terminal: the address, the
    log's path, one line per phase, the summary; every service's lines in the log file beside the recording."""
    record = tmp_path / "demo.mcap"
    result = run_cli("run", str(SCENARIOS / "gate.yaml"), "--record", str(record), timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    printed = result.stdout.splitlines() + result.stderr.splitlines()
    assert len(printed) <= TERMINAL_LINES_AT_MOST, "\n".join(printed)
    assert "scenario gate: reached the goal in" in result.stdout
    assert f"recording: {record}" in result.stdout
    assert any(line.startswith("dashboard: http://127.0.0.1:") and "control token: " in line for line in printed)
    phases = [line.split(":")[0] for line in result.stderr.splitlines() if ":" in line]
    for phase in ("starting", "takeoff", "hover", "mission", "landing", "stopping"):
        assert phase in phases, result.stderr
    assert "INFO" not in result.stdout + result.stderr  # the services' INFO lines are in the file only
    assert "  timing at the radio bridge (worst 2 s): setpoint p99 " in result.stdout

    log_path = tmp_path / "demo.log"
    assert f"log: {log_path}" in printed
    logged = log_path.read_text().splitlines()
    by_service = Counter(line.split(" | ", 1)[0] for line in logged)
    for service in SERVICES_OF_THE_GATE:
        assert by_service[service] > 0, (service, by_service)
    assert any(line.startswith("radio | ") and "signal 15, stopping" in line for line in logged)
    assert any(line.startswith("run | ") and "sent takeoff" in line for line in logged)
    if os.geteuid() == 0:  # the flight path in the real-time class, the dashboard not
        assert any(line.startswith("radio | ") and "radio: real-time priority 30 (SCHED_RR), memory locked" in line
                   for line in logged)
        assert any(line.startswith("dashboard | ") and "normal priority (not flight-critical)" in line
                   for line in logged)
    token = next(line for line in printed if "control token: " in line).rsplit(" ", 1)[-1]
    assert token not in log_path.read_text()  # the operator's secret is shown, never logged


def start_run(scenario: Path, record: Path) -> subprocess.Popen[str]:
    argv = [sys.executable, "-m", "swarmpath", "run", str(scenario), "--json", "--verbose", "--record", str(record)]
    return subprocess.Popen(argv,
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_line(proc: subprocess.Popen[str], text: str) -> list[str]:
    """Read the run's log until a line containing ``text`` (its own progress lines)."""
    assert proc.stderr is not None
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"never saw {text!r}:\n{''.join(lines)[-3000:]}")


STATUS_DELIVERY_S = 0.25
"""A status's stamp to its receipt at the recorder, less the start command's own, at most (77 ms seen with
both cores busy)."""


def test_a_follower_dying_mid_flight_lands_its_drone_and_the_others_finish(tmp_path: Path) -> None:
    scenario = tmp_path / "gate.yaml"
    shutil.copy(SCENARIOS / "gate.yaml", scenario)
    record = tmp_path / "r.mcap"
    proc = start_run(scenario, record)
    try:
        wait_for_line(proc, "sent start")
        victim = [pid for pid in processes_mentioning(str(scenario)) if pid in _followers_of("cf2")]
        assert len(victim) == 1
        os.kill(victim[0], signal.SIGKILL)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 4, err[-3000:]
    assert "follower/cf2 exited with code -9 mid-flight" in err
    summary = json.loads(out)
    reasons = [e["reason"] for e in summary["safety_events"]["cf2"]]
    assert any("holding position" in r for r in reasons) and any("landing" in r for r in reasons), reasons
    # the others may see a brief hold if their follower stalls on this shared 2-core machine; none lands early
    landed_early = [d for d, events in summary["safety_events"].items()
                    if d != "cf2" and any("landing" in e["reason"] for e in events)]
    assert landed_early == [], summary["safety_events"]
    assert summary["collisions"] == 0 and summary["reached_goal"] is False  # cf2 never got there

    final = {}
    for r in read_records(record):
        if r.topic.endswith("/frame"):
            final.update((d, pose.position) for d, pose in m.decode(m.MocapFrame, r.data).poses())
    from shared.scenario import load_scenario

    slots = dict(zip(("cf1", "cf2", "cf3", "cf4"), load_scenario(scenario).goal_slots(), strict=True))
    for drone in ("cf1", "cf3", "cf4"):
        assert abs(final[drone][0] - slots[drone][0]) < 0.2 and abs(final[drone][1] - slots[drone][1]) < 0.2, \
            (drone, final[drone], slots[drone], summary["safety_events"])
        assert final[drone][2] < 0.05, (drone, final[drone])  # and landed there
    assert final["cf2"][2] < 0.05  # cf2 landed where it was left
    assert processes_mentioning(str(scenario)) == [], "run must wait for every child it stopped"

    # looking back on it (issue 26): the review lists the safety events at their times, and the swarm then
    index = FlightIndex(record)
    start_s = index.meta()["mission"]["start_s"]
    reviewed = [(e["t"] - start_s, e["text"]) for e in index.event_list() if e["kind"] == "safety" and
                e["drone"] == "cf2"]
    # the review places a record at its receipt (the recorder's clock), the summary at its stamp (the
    # sender's): each event at the receipt of the first status saying it, and near the summary's time
    statuses = [(r.log_time_ns, m.decode(m.DroneStatus, r.data).reason) for r in read_records(record)
                if r.topic == "swarm/drone/cf2/status"]
    for event in summary["safety_events"]["cf2"]:
        said = next(ns for ns, reason in statuses if reason == m.SAFETY_REASON_PREFIX + event["reason"])
        expected = (said - index.first_ns) / 1e9 - start_s
        assert any(abs(t - expected) < 1e-3 and text == event["reason"] for t, text in reviewed), \
            (event, expected, reviewed)
        assert abs(expected - event["time_s"]) < STATUS_DELIVERY_S, (event, expected)
    held = next(t for t, text in reviewed if "holding position" in text) + start_s
    assert index.state(held + 0.05)["drones"]["cf2"]["status"]["reason"].endswith("holding position")


def test_ctrl_c_at_the_terminal_reaches_run_alone_which_lands_the_swarm_before_it_stops_the_rest(
        tmp_path: Path) -> None:
    """A terminal's Ctrl-C goes to its foreground process group: ``run``'s children sit in sessions of their
    own (a scheduling group each), so only ``run`` gets it and stops them in order, the radio bridge first."""
    scenario = tmp_path / "gate.yaml"
    shutil.copy(SCENARIOS / "gate.yaml", scenario)
    record = tmp_path / "r.mcap"
    argv = [sys.executable, "-m", "swarmpath", "run", str(scenario), "--json", "--verbose", "--record", str(record)]
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # its own process group, as a shell's foreground job
    try:
        wait_for_line(proc, "sent start")
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and err.rstrip().endswith("swarmpath run: interrupted"), err[-3000:]
    logged = record.with_suffix(".log").read_text().splitlines()
    assert not [line for line in logged if "signal 2," in line], "a child got the terminal's SIGINT"
    stopped = [line.split(" | ", 1)[0] for line in logged if "signal 15, stopping" in line]
    assert stopped[0] == "radio" and set(stopped) == set(SERVICES_OF_THE_GATE), stopped
    final = {}
    for r in read_records(record):  # the recorder, stopped after the radio bridge, saw the drones down
        if r.topic.endswith("/frame"):
            final.update((d, pose.position) for d, pose in m.decode(m.MocapFrame, r.data).poses())
    assert sorted(final) == ["cf1", "cf2", "cf3", "cf4"] and all(p[2] < 0.05 for p in final.values()), final
    summary = json.loads(out)
    assert summary["collisions"] == 0, json.dumps(summary)
    assert processes_mentioning(str(scenario)) == [], "run must wait for every child it stopped"


def test_run_aborts_naming_a_process_that_dies(tmp_path: Path) -> None:
    scenario = tmp_path / "gate.yaml"
    shutil.copy(SCENARIOS / "gate.yaml", scenario)
    proc = start_run(scenario, tmp_path / "r.mcap")
    try:
        wait_for_line(proc, "all 8 services ready")
        victim = [pid for pid in processes_mentioning(str(scenario)) if pid in set(processes_mentioning(
            "services.planner"))]
        assert len(victim) == 1
        os.kill(victim[0], signal.SIGKILL)  # the planner is not survivable
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 3
    assert "planner exited unexpectedly" in err
    assert processes_mentioning(str(scenario)) == [], "run must wait for every child it stopped"


def _followers_of(drone_id: str) -> set[int]:
    return set(processes_mentioning(f"--drones {drone_id} --instance {drone_id}"))


REPLAY_TRIES = 2
"""A replay the machine stalled is run once more (see the test)."""


def _replay_into_fresh_follower(scenario: Path, record: Path, router: str) -> tuple[dict, int]:
    """Replay the recorded leader state and poses into a new follower group: its setpoints by (drone, stamp
    [ns, replay's clock]) and how many ticks it refused as stale or skipped to catch up."""
    fresh: dict[tuple[str, int], tuple[float, ...]] = {}
    procs = ProcessGroup()
    with open_session(router) as session:
        live = Liveliness(session, "replay")

        def on_setpoint(sample) -> None:
            for drone_id, sp in m.decode(m.SetpointBatch, sample.payload.to_bytes()).setpoints():
                fresh[(drone_id, sp.stamp_ns)] = sp.position

        sub = session.declare_subscriber("replay/follower/*/setpoints", on_setpoint)
        procs.start("follower", [sys.executable, "-m", "services.follower", "--connect", router, "--namespace",
                                 "replay", "--scenario", str(scenario), "--drones", "cf1,cf2,cf3,cf4"])
        try:
            assert live.wait("replay/alive/follower/cf1_to_cf4")
            result = run_cli("replay", str(record), "--topics", "swarm/leader/state", "swarm/mocap/*/frame",
                             "--namespace", "replay", "--rate", "1", "--wait-for-subscribers", "--connect", router,
                             timeout=120)
            assert result.returncode == 0, result.stderr
            status = query_status(session, "replay/svc/follower/cf1_to_cf4/status")
        finally:
            procs.stop()
        sub.undeclare()
    return fresh, status.stale_inputs + status.loop_overruns


def test_golden_replay_a_fresh_follower_recomputes_the_recorded_setpoints(gate_flight, router: str) -> None:
    """Replay only the leader state and the poses into a new follower: its setpoints are the recorded ones.

    Exactly, given the same ticks: a follower refuses a tick that arrives stale and answers only the newest of
    a backlog (both as in flight), so a replay the machine stalled past those limits (once in about ten CI
    runs a tick arrived 0.6 s late) fed it different input. The follower counts both; such a replay is run
    once more, saying so, and a difference with nothing counted fails at once."""
    scenario, record, _, _ = gate_flight
    recorded: dict[tuple[str, int], tuple[float, ...]] = {}
    for r in read_records(record):
        if r.topic.endswith("/setpoints"):
            for drone_id, sp in m.decode(m.SetpointBatch, r.data).setpoints():
                recorded[(drone_id, sp.stamp_ns)] = sp.position
    for attempt in range(1, REPLAY_TRIES + 1):
        fresh, refused = _replay_into_fresh_follower(scenario, record, router)
        if not refused:
            break
        print(f"replay {attempt}: the follower refused or skipped {refused} tick(s) (the machine stalled)",
              file=sys.stderr)
    assert not refused, f"the follower refused or skipped ticks in each of {REPLAY_TRIES} replays"
    # replay moved the stamps onto its own clock by one exact shift (followers refuse stale stamps)
    shifts = Counter(f - r for (d, f) in list(fresh)[:20] for (e, r) in recorded if d == e)
    shift = shifts.most_common(1)[0][0]
    fresh = {(d, stamp - shift): p for (d, stamp), p in fresh.items()}
    common = set(recorded) & set(fresh)
    assert len(common) >= 0.95 * len(recorded), (len(common), len(recorded))
    worst = max(max(abs(a - b) for a, b in zip(recorded[k], fresh[k], strict=True)) for k in common)
    assert worst < 1e-9, f"replayed setpoints differ from the recorded ones by up to {worst} m"


def test_a_mission_that_ends_badly_says_why_in_one_line() -> None:
    """A run that reached the goal late with two collisions exited 1 saying nothing on stderr (the summary went
    to stdout, which a script may not show): the outcome now names what failed."""
    from swarmpath.live.run import EXIT_DEGRADED, EXIT_MISSION_FAILED, EXIT_OK, mission_outcome

    clean = {"reached_goal": True, "collisions": 0, "safety_events": {"cf1": [], "cf2": []}}
    assert mission_outcome(clean, []) == (EXIT_OK, "")
    assert mission_outcome({**clean, "collisions": 2}, []) == (EXIT_MISSION_FAILED, "mission failed: 2 collision(s)")
    code, why = mission_outcome({**clean, "reached_goal": False, "collisions": 1}, [])
    assert code == EXIT_MISSION_FAILED and why == "mission failed: the goal was not reached, 1 collision(s)"
    held = {**clean, "safety_events": {"cf1": [{"time_s": 3.0, "reason": "safety: no setpoint"}], "cf2": []}}
    assert mission_outcome(held, [])[0] == EXIT_DEGRADED
    lost = mission_outcome(clean, ["follower/a"])
    assert lost == (EXIT_DEGRADED, "degraded mission: safety rules acted; lost mid-flight: follower/a")
