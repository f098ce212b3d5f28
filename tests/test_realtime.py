"""Issue 24: the flight-critical services run in a real-time class with their memory locked when permitted;
without the privilege they fly as before and say so once."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from shared import messages as m
from shared import realtime
from shared.realtime import PRIORITY, Realtime, raise_priority
from swarmpath.live.processes import ProcessGroup, free_port
from swarmpath.live.router import READY_LINE
from swarmpath.live.timing_health import TimingHealth
from tests.conftest import ROOT, SCENARIOS

WITHOUT_PRIVILEGE = ["setpriv", "--bounding-set", "-sys_nice,-ipc_lock", "--inh-caps", "-sys_nice,-ipc_lock"]
"""Root without CAP_SYS_NICE and CAP_IPC_LOCK, and with the default rtprio limit of 0: a lab's plain user."""
privileged = pytest.mark.skipif(os.geteuid() != 0 or shutil.which("setpriv") is None,
                                reason="needs root and setpriv to grant and to drop the privilege")


def threads_of(pid: int) -> list[int]:
    return [int(t) for t in os.listdir(f"/proc/{pid}/task")]


def locked_kb(pid: int) -> int:
    line = next(x for x in Path(f"/proc/{pid}/status").read_text().splitlines() if x.startswith("VmLck:"))
    return int(line.split()[1])


def start_router(prefix: list[str]) -> tuple[ProcessGroup, list[str]]:
    lines: list[str] = []
    procs = ProcessGroup(on_line=lambda _name, line: lines.append(line))
    child = procs.start("router", [*prefix, sys.executable, "-m", "swarmpath", "router", "--listen",
                                   f"tcp/127.0.0.1:{free_port()}"], ready_prefix=READY_LINE)
    procs.wait_ready_line(child, 20)
    return procs, lines


@privileged
def test_the_router_runs_every_thread_round_robin_at_its_priority_with_its_memory_locked() -> None:
    procs, lines = start_router([])
    try:
        pid = procs.children[0].proc.pid
        policies = {(os.sched_getscheduler(t), os.sched_getparam(t).sched_priority) for t in threads_of(pid)}
        # Zenoh's own shared-memory watchdogs set themselves to SCHED_FIFO 1; every other thread inherits ours
        assert (os.SCHED_RR, PRIORITY["router"]) in policies
        assert policies <= {(os.SCHED_RR, PRIORITY["router"]), (os.SCHED_FIFO, 1)}, policies
        assert len([t for t in threads_of(pid) if os.sched_getscheduler(t) == os.SCHED_RR]) >= 3  # Zenoh's too
        assert locked_kb(pid) > 10_000
    finally:
        assert procs.stop() == {"router": 0}
    assert any("real-time priority 28 (SCHED_RR), memory locked" in line for line in lines), lines


@privileged
def test_without_the_privilege_the_router_runs_as_before_and_says_why_in_one_warning() -> None:
    procs, lines = start_router(WITHOUT_PRIVILEGE)
    try:
        pid = procs.children[0].proc.pid
        assert {os.sched_getscheduler(t) for t in threads_of(pid)} <= {os.SCHED_OTHER}
        assert locked_kb(pid) < 1000  # a few pages Zenoh locks itself, not the process (over 10 MB)
    finally:
        assert procs.stop() == {"router": 0}
    said = [line for line in lines if "normal priority" in line]
    assert len(said) == 1 and "WARNING" in said[0] and "CAP_SYS_NICE" in said[0], lines


def test_with_the_capability_but_a_control_group_without_real_time_budget_the_line_says_which(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A container given CAP_SYS_NICE on a kernel that budgets real-time time per control group (cgroup v1) was
    told it needed CAP_SYS_NICE."""
    monkeypatch.setattr(realtime, "_has_capability", lambda bit: bit == realtime.CAP_SYS_NICE)
    monkeypatch.setattr(realtime, "_cgroup_rt_budget_us", lambda: 0)
    line = realtime._not_permitted(30, "not permitted")
    assert "CAP_SYS_NICE is held" in line and "cpu.rt_runtime_us" in line and "--cpu-rt-runtime" in line, line
    monkeypatch.setattr(realtime, "_has_capability", lambda bit: False)
    assert "needs CAP_SYS_NICE or an rtprio limit" in realtime._not_permitted(30, "not permitted")


def test_a_service_that_is_not_flight_critical_or_told_off_is_left_alone() -> None:
    assert raise_priority("replay") == Realtime(0, False, "not flight-critical")
    assert raise_priority("radio", "off") == Realtime(0, False, "--realtime off")
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


@privileged
def test_without_the_privilege_a_run_flies_as_before_and_says_so_once(tmp_path: Path) -> None:
    short = yaml.safe_load((SCENARIOS / "gate.yaml").read_text())
    short["goal"] = [-2.0, 1.5]  # a metre from the start: a whole mission, take-off to landing, in a few seconds
    scenario = tmp_path / "short.yaml"
    scenario.write_text(yaml.safe_dump(short))
    record = tmp_path / "short.mcap"
    result = subprocess.run([*WITHOUT_PRIVILEGE, sys.executable, "-m", "swarmpath", "run", str(scenario), "--json",
                             "--record", str(record)], cwd=ROOT,
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stderr[-3000:]
    said = [line for line in result.stderr.splitlines() if "normal priority" in line]
    assert len(said) == 1 and said[0].startswith("swarmpath run: the flight services run at normal priority"), \
        result.stderr
    summary = json.loads(result.stdout)
    assert summary["reached_goal"] and not any(summary["safety_events"].values())
    logged = Path(summary["log"]).read_text().splitlines()
    for service in ("router", "radio", "mocap", "planner", "follower/cf1"):
        mine = [line for line in logged if line.startswith(f"{service} | ") and "normal priority" in line]
        assert len(mine) == 1 and " INFO " in mine[0], (service, mine)


def status_with(p99: tuple[float, float], gaps: tuple[float, float], overruns: int = 0) -> m.ServiceStatus:
    return m.ServiceStatus(stamp_ns=1, seq=0, service="radio", instance="main", msgs_in=0, msgs_out=0, bad_inputs=0,
                           stale_inputs=0, dropped_inputs=0, loop_overruns=overruns, uptime_s=1.0, waiting_for="",
                           clock_skew_s=0.0, input_topics=("setpoint", "pose"), latency_p50_s=(0.0, 0.0),
                           latency_p99_s=p99, latency_max_s=p99, late_inputs=(0, 0), lost_inputs=(0, 0),
                           gap_max_s=gaps)


def test_the_timing_health_keeps_the_worst_window_of_the_flight() -> None:
    health = TimingHealth()
    health.add(status_with((0.004, 0.003), (0.011, 0.010)))
    health.add(status_with((0.019, 0.002), (0.010, 0.260), overruns=3))
    health.add(status_with((0.005, 0.003), (0.012, 0.011), overruns=3))
    assert health.as_dict() == {"setpoint_latency_p99_s": 0.019, "setpoint_gap_max_s": 0.012,
                                "pose_latency_p99_s": 0.003, "pose_gap_max_s": 0.26, "radio_loop_overruns": 3,
                                "statuses": 3}
