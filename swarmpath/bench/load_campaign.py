"""The load campaign: the gate flown by ``swarmpath run`` beside what a lab's workstation does
(swarmpath/bench/load.py), each flight's exit code, safety events and timing at the radio bridge
(swarmpath/live/timing_health.py).

    .venv/bin/python benchmarks/bench_load.py [--flights 10] [--loads none,pages,busy,sweep,disk] [--markdown]

``make load`` runs it in full and writes its table into docs/speed.md. The load starts as the drones are told
to take off, so its own start (a browser loading its pages, a sweep forking its workers) falls in the flight.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

from swarmpath.bench.load import KINDS, start_load, stop_load
from swarmpath.live.processes import free_port

ROOT = Path(__file__).resolve().parents[2]
GATE = ROOT / "scenarios" / "gate.yaml"
LOADS = ("none", *KINDS)
FLIGHT_TIMEOUT_S = 180.0
SETPOINT_P99_LIMIT_S = 0.020
"""What a flight beside a load must hold: setpoint latency p99 at the radio bridge (issue 24)."""


@dataclass
class Flight:
    """One flight's outcome: exit code, safety events, the summary's ``timing`` (empty if it has none)."""

    load: str
    code: int
    safety_events: int
    timing: dict[str, float] = field(default_factory=dict)
    last_line: str = ""
    steal: float = float("nan")
    """The share of this machine's CPU time its hypervisor took for others during the flight (/proc/stat)."""

    @property
    def held(self) -> bool:
        """Completed, no safety rule acted, setpoint p99 within the limit."""
        return (self.code == 0 and self.safety_events == 0 and bool(self.timing)
                and self.timing["setpoint_latency_p99_s"] <= SETPOINT_P99_LIMIT_S)


def cpu_times() -> list[int]:
    """The machine's CPU time so far per kind, as /proc/stat's first line counts it (user, nice, system, idle,
    iowait, irq, softirq, steal, ...) [clock ticks]."""
    with open("/proc/stat") as f:
        return [int(x) for x in f.readline().split()[1:]]


STEAL = 7
"""/proc/stat's column of the time a virtual machine's CPUs wanted to run and its hypervisor ran others."""


def steal_share(before: list[int], after: list[int]) -> float:
    """The share of all CPU time between two :func:`cpu_times` that was stolen by the hypervisor."""
    spent = [b - a for a, b in zip(before, after, strict=True)]
    total = sum(spent[:8])  # guest time is already in user and nice
    return spent[STEAL] / total if total else 0.0


def fly_beside(load: str, realtime: str = "auto", scenario: Path = GATE, extra: tuple[str, ...] = ()) -> Flight:
    """Fly ``scenario`` once with ``load`` (``none``: nothing) started at take-off and stopped after landing."""
    port = free_port()
    before = cpu_times()
    with tempfile.TemporaryDirectory(prefix="swarmpath-load-") as tmp:
        run = subprocess.Popen([sys.executable, "-m", "swarmpath", "run", str(scenario), "--json",
                                "--dashboard-port", str(port), "--record", str(Path(tmp) / "flight.mcap"),
                                "--realtime", realtime, *extra], cwd=ROOT, text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        took_off = threading.Event()
        stderr: list[str] = []

        def read_stderr() -> None:
            assert run.stderr is not None
            for line in run.stderr:
                stderr.append(line)
                if line.startswith("takeoff:"):
                    took_off.set()

        reader = threading.Thread(target=read_stderr, daemon=True)
        reader.start()
        beside = None
        try:
            while run.poll() is None and not took_off.wait(0.1):
                pass
            if load != "none" and run.poll() is None:
                beside = start_load(load, f"http://127.0.0.1:{port}/")
            out, _ = run.communicate(timeout=FLIGHT_TIMEOUT_S)
        finally:
            if run.poll() is None:
                run.terminate()
                run.wait(timeout=60)
            if beside is not None:
                stop_load(beside)
            reader.join(timeout=5)
    summary = _last_json(out)
    events = sum(len(e) for e in summary.get("safety_events", {}).values())
    return Flight(load, run.returncode, events, summary.get("timing", {}), stderr[-1].strip() if stderr else "",
                  steal_share(before, cpu_times()))


def _last_json(out: str) -> dict:
    for line in reversed(out.splitlines()):
        try:
            return json.loads(line)
        except json.JSONDecodeError:
            continue
    return {}


def table(flights: list[Flight]) -> list[str]:
    """A markdown table, one row per load: flights held, worst setpoint and pose p99, longest gap, overruns."""
    rows = ["| load | flights held | exit codes | safety events | setpoint p99, worst [ms] | pose p99, worst [ms] "
            "| longest gap [ms] | CPU stolen by the hypervisor |", "|---|---|---|---|---|---|---|---|"]
    for load in dict.fromkeys(f.load for f in flights):
        mine = [f for f in flights if f.load == load]
        timed = [f.timing for f in mine if f.timing]
        worst = lambda key, timed=timed: max((t[key] for t in timed), default=float("nan")) * 1e3  # noqa: E731
        gap = max((max(t["setpoint_gap_max_s"], t["pose_gap_max_s"]) for t in timed), default=float("nan")) * 1e3
        codes = ", ".join(str(c) for c in sorted({f.code for f in mine}))
        rows.append(f"| {load} | {sum(f.held for f in mine)} of {len(mine)} | {codes} | "
                    f"{sum(f.safety_events for f in mine)} | {worst('setpoint_latency_p99_s'):.1f} | "
                    f"{worst('pose_latency_p99_s'):.1f} | {gap:.0f} | "
                    f"{min(f.steal for f in mine):.0%} - {max(f.steal for f in mine):.0%} |")
    return rows
