"""Shared by the safety campaigns: a mission flown by ``swarmpath run`` on a router of the test's own, what
the recording says happened, and the results table that ``docs/make_safety.py`` turns into docs/safety.md.

``SWARMPATH_CAMPAIGN=full`` runs the full campaigns (every fault, many more hostile inputs); the default is
the short version ``make test`` runs. ``SWARMPATH_SAFETY_RESULTS=FILE`` appends one JSON line per case.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from shared import messages as m
from shared.mcap_reader import read_records
from shared.scenario import DRONE_RADIUS_M, Scenario
from swarmpath.analysis.summary import acted_on
from swarmpath.live.processes import ProcessGroup, free_port
from swarmpath.live.router import READY_LINE
from tests.conftest import ROOT

FULL = os.environ.get("SWARMPATH_CAMPAIGN") == "full"
ARENA_MARGIN_M = 0.1
"""How far outside the arena a measured pose may be before it counts as leaving it (the bridge's rule)."""


def record_result(case: dict[str, Any]) -> None:
    """Append ``case`` to the results file, if one was asked for."""
    target = os.environ.get("SWARMPATH_SAFETY_RESULTS")
    if target:
        with open(target, "a") as f:
            f.write(json.dumps(case) + "\n")


@dataclass
class Flight:
    """``swarmpath run`` on a private router, its log lines as they come, and its processes."""

    scenario: Path
    record: Path
    router: ProcessGroup = field(default_factory=ProcessGroup)
    endpoint: str = ""
    proc: subprocess.Popen[str] | None = None
    lines: list[str] = field(default_factory=list)
    seen: threading.Condition = field(default_factory=threading.Condition)
    stdout: str = ""
    before_run: Any = None
    """Called with the router's endpoint before run starts (to start what run's services will need)."""
    own_router: bool = False
    """Let run start its own router (as a user's ``swarmpath run`` does) instead of joining the test's."""
    env: dict[str, str] | None = None
    """More environment for run and its services (a fake Crazyradio's, say)."""
    _reader: threading.Thread | None = None

    def start(self, *extra: str) -> Flight:
        join: list[str] = []
        if not self.own_router:
            self.endpoint = f"tcp/127.0.0.1:{free_port()}"
            child = self.router.start("router", [sys.executable, "-m", "swarmpath", "router", "--listen",
                                                 self.endpoint], ready_prefix=READY_LINE)
            self.router.wait_ready_line(child, 20)
            join = ["--connect", self.endpoint]
            if self.before_run is not None:
                self.before_run(self.endpoint)
        self.proc = subprocess.Popen([sys.executable, "-m", "swarmpath", "run", str(self.scenario), "--json",
                                      "--verbose", "--record", str(self.record), *join, *extra],
                                     cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env={**os.environ, **self.env} if self.env else None)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        return self

    def _read(self) -> None:
        assert self.proc is not None and self.proc.stderr is not None
        for line in self.proc.stderr:
            with self.seen:
                self.lines.append(line)
                self.seen.notify_all()

    def wait_for(self, text: str, timeout_s: float = 90.0) -> None:
        deadline = time.monotonic() + timeout_s
        with self.seen:
            while not any(text in line for line in self.lines):
                if self.proc is not None and self.proc.poll() is not None and not self.seen.wait(0.2):
                    raise AssertionError(f"run ended before {text!r}:\n{self.log()[-3000:]}")
                if time.monotonic() > deadline:
                    raise AssertionError(f"never saw {text!r}:\n{self.log()[-3000:]}")
                self.seen.wait(0.2)

    def finish(self, timeout_s: float = 180.0) -> tuple[int, dict[str, Any] | None]:
        """Wait for ``run`` to end; its exit code and summary (None if it printed none)."""
        assert self.proc is not None and self.proc.stdout is not None
        self.proc.wait(timeout=timeout_s)  # stderr is the reader thread's: communicate() would steal lines
        self.stdout = self.proc.stdout.read()
        self._reader.join(timeout=5)
        summary = json.loads(self.stdout) if self.stdout.strip() else None
        return self.proc.returncode, summary

    def own_router_pid(self) -> int:
        """The router ``run`` started (its child running ``swarmpath router``)."""
        assert self.proc is not None
        for pid in Path(f"/proc/{self.proc.pid}/task/{self.proc.pid}/children").read_text().split():
            if b"router" in Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0"):
                return int(pid)
        raise AssertionError("run has no router child")

    def log(self) -> str:
        with self.seen:
            return "".join(self.lines)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.router.stop()


def service_pid(scenario: Path, module: str, argv_has: tuple[str, ...] = ()) -> int:
    """The PID of the ``python -m MODULE ... --scenario SCENARIO`` process (one of run's children) whose
    arguments also hold ``argv_has`` in that order."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        text = [c.decode(errors="replace") for c in cmd]
        joined = "\0".join(text)
        if module in text and str(scenario) in text and "\0".join(argv_has) in joined:
            found.append(int(entry))
    assert len(found) == 1, (module, found)
    return found[0]


@dataclass
class FlightFacts:
    """What the recording says: worst excursion outside the arena [m], closest drone-drone distance [m],
    smallest clearance from a pole's surface [m], safety events per drone with their log time [ns], the last
    log time [ns], and the final state per drone."""

    outside_m: float
    min_pair_m: float
    min_clearance_m: float
    events: dict[str, list[tuple[int, str]]]
    last_log_ns: int
    final_state: dict[str, str]


def flight_facts(record: Path, scenario: Scenario, ns: str = "swarm") -> FlightFacts:
    lo, hi = np.array(scenario.arena.min), np.array(scenario.arena.max)
    ids = list(scenario.drone_ids)
    latest: dict[str, np.ndarray] = {}
    outside, min_pair, last = 0.0, np.inf, 0
    centers, radii, _, _ = scenario.obstacle_array()
    min_clear = np.inf
    events: dict[str, list[tuple[int, str]]] = {d: [] for d in ids}
    final: dict[str, str] = {}
    reasons: dict[str, str] = {}
    for r in read_records(record):
        last = max(last, r.log_time_ns)
        parts = r.topic.split("/")
        if len(parts) == 4 and parts[:2] == [ns, "mocap"] and parts[3] == "frame":  # the poses services act on
            frame = m.decode(m.MocapFrame, r.data)
            if not acted_on(frame, r.log_time_ns):
                continue  # a hostile stale or future frame: recorded, but no receiver acted on it
            for drone, pose in frame.poses():
                if drone not in events:
                    continue
                p = np.array(pose.position)
                latest[drone] = p
                outside = max(outside, float(np.max(np.maximum(lo - p, 0) + np.maximum(p - hi, 0))))
                if len(centers) and p[2] > 0.05:
                    min_clear = min(min_clear, float(np.min(np.hypot(*(p[:2] - centers).T) - radii)))
                flying = [latest[d] for d in ids if d != drone and d in latest and latest[d][2] > 0.05]
                if p[2] > 0.05 and flying:
                    min_pair = min(min_pair, min(float(np.linalg.norm(p - q)) for q in flying))
            continue
        if len(parts) != 4 or parts[0] != ns or parts[1] != "drone" or parts[2] not in events:
            continue
        drone, topic = parts[2], parts[3]
        if topic == "status":
            status = m.decode(m.DroneStatus, r.data)
            if not acted_on(status, r.log_time_ns):
                continue
            final[drone] = status.state
            if status.reason.startswith(m.SAFETY_REASON_PREFIX) and reasons.get(drone) != status.reason:
                events[drone].append((r.log_time_ns, status.reason))
            reasons[drone] = status.reason
    return FlightFacts(outside, float(min_pair), float(min_clear), events, last, final)


def collided(facts: FlightFacts) -> bool:
    return facts.min_pair_m < 2 * DRONE_RADIUS_M or facts.min_clearance_m < DRONE_RADIUS_M
