"""``swarmpath bench``: the live stack's latency, losses and CPU at 4 to 200 drones, against the bus's floor.

For each swarm size it starts the real services as ``swarmpath run`` does (router, planner, sim radio bridge,
sim mocap, follower processes, and the dashboard unless ``--no-dashboard``, with one stand-in page on its
feed: swarmpath/bench/page_client.py), takes off, starts the leader on
a long straight course past one pole, and for ``--seconds`` of flight reads, once a second, what the radio
bridge and the followers report of their own inputs (shared/latency.py: stamp to arrival, late, lost) and
what every process cost (/proc: CPU time and resident memory). The floor is a bare Zenoh ping-pong between
two processes through a router, as our services talk. Printed as a table (``--json`` for the figures).

The scenario's simulated mocap latency is 0, so "pose" is the pipeline's own latency: frame captured (the
simulator's truth at the mocap bridge) to pose at the radio bridge or a follower. "setpoint" is the leader
tick a setpoint answers to that setpoint at the radio bridge.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
import zenoh

from shared import messages as m
from shared.keys import Keys
from shared.ros2 import discovery_range
from shared.scenario import MAX_DRONES, Scenario, load_scenario
from shared.zenoh_config import zenoh_config
from swarmpath.bench.page_client import PageClient, PageFigures
from swarmpath.live.commands import query_status
from swarmpath.live.console import RunConsole
from swarmpath.live.processes import free_port
from swarmpath.live.run import Mission, MissionWatch, add_run_args
from swarmpath.mission import MISSION, MissionSequence

DEFAULT_SIZES = (4, 16, 50, 200)
WARM_UP_S = 2.0
STATUS_QUERY_S = 2.0
"""Longest a service's status may take to answer a reading [s]."""
"""Flight after the start command before measuring [s]: every follower has its first ticks by then."""
SLOT_SPACING_M = 0.28
"""Distance between neighbouring formation slots [m] (the issue's 50 drones on a 2.2 m circle)."""
CLOCK_TICK = os.sysconf("SC_CLK_TCK")


def bench_scenario(drones: int, seconds: float) -> dict:
    """N drones on a ring round the leader, a course long enough for ``seconds`` of flight, one pole."""
    radius = max(0.6, drones * SLOT_SPACING_M / (2 * np.pi))
    course = 0.4 * (WARM_UP_S + seconds + 6.0)  # leader speed 0.4 m/s, with room to spare
    half = course / 2
    margin = radius + 1.5
    return {
        "name": f"bench-{drones}", "drones": drones, "altitude": 1.0,
        "start": [-half, 0.0], "goal": [half, 0.0], "formation": {"radius": round(radius, 3), "rotation_deg": 0},
        "obstacles": [{"name": "pole", "center": [0.0, round(radius, 3)], "radius": 0.05, "r_apf": 0.32,
                       "r_imp": 0.26}],
        "arena": {"min": [-half - margin, -margin, 0.0], "max": [half + margin, margin, 3.0]},
        "mocap": {"latency_s": 0.0},
        # the ring's far side is its diameter away: the spread limit must allow the formation itself
        "follower": {"max_spread": round(2 * radius + 0.5, 3)},
    }


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of ``pid`` so far [s] (0 if it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICK


def rss_mb(pid: int) -> float:
    """Resident memory of ``pid`` [MB] (0 if it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


@dataclass
class TopicResult:
    """Worst of the once-a-second readings: p50, p99, max latency [s]; late and lost at the end."""

    p50_s: float = 0.0
    p99_s: float = 0.0
    max_s: float = 0.0
    late: int = 0
    lost: int = 0


@dataclass
class SizeResult:
    drones: int
    dashboard: bool
    topics: dict[str, TopicResult] = field(default_factory=dict)
    cpu_cores: dict[str, float] = field(default_factory=dict)
    rss_mb: dict[str, float] = field(default_factory=dict)
    dropped: int = 0
    safety_events: int = 0
    problem: str = ""
    page_snapshots_per_s: float = 0.0
    """Snapshots a page (swarmpath/bench/page_client.py) received a second; 0 without the dashboard."""
    page_pose_age_p99_s: float = 0.0
    """p99 of every drone's pose age as the page received it [s]: the two parts below, added per snapshot."""
    page_built_pose_age_p99_s: float = 0.0
    """p99 of every drone's pose age when the dashboard built the snapshot [s]: how long since a pose came in."""
    page_transit_p99_s: float = 0.0
    """p99 of a snapshot's age when the page received it [s]: the dashboard's sending and the page's receiving."""
    ros2_received_per_s: dict[str, float] = field(default_factory=dict)
    """With ``--ros2-reader``: messages a second the RViz stand-in (swarmpath/bench/ros2_reader.py) received, per
    topic; empty without it."""

    @property
    def total_cores(self) -> float:
        return sum(self.cpu_cores.values())


def _statuses(session: zenoh.Session, keys: Keys, services: list[tuple[str, str]]) -> list[m.ServiceStatus]:
    """The statuses of ``services`` that answer (each asked as ``swarmpath status`` asks)."""
    return [status for service, instance in services
            if (status := query_status(session, keys, service, instance, STATUS_QUERY_S)) is not None]


def _fold(result: SizeResult, statuses: list[m.ServiceStatus]) -> None:
    """Keep the worst latency figures per topic and receiver (``radio:setpoint``, ``follower:pose``); late and
    lost are counts since each service started, summed over the services answering this reading."""
    result.dropped = sum(s.dropped_inputs for s in statuses)
    counted: set[str] = set()
    for s in statuses:
        for i, topic in enumerate(s.input_topics):
            name = f"{s.service}:{topic}"
            t = result.topics.setdefault(name, TopicResult())
            t.p50_s, t.p99_s = max(t.p50_s, s.latency_p50_s[i]), max(t.p99_s, s.latency_p99_s[i])
            t.max_s = max(t.max_s, s.latency_max_s[i])
            if name not in counted:  # the first answer of this reading replaces the last reading's counts
                t.lost, t.late = 0, 0
                counted.add(name)
            t.lost += s.lost_inputs[i]
            t.late += s.late_inputs[i]


class _Measurement:
    """Watches a mission flown by ``swarmpath run``'s own sequence: ``WARM_UP_S`` into the mission it starts
    measuring, reads the services' statuses once a second, and after ``seconds`` has the swarm land."""

    def __init__(self, result: SizeResult, mission: Mission, seconds: float, page_port: int | None) -> None:
        self.result, self.mission, self.seconds, self.page_port = result, mission, seconds, page_port
        self.page: PageClient | None = None
        self.reader: Ros2Reader | None = None
        """The RViz stand-in, with ``--ros2-reader``: started before the flight, by :func:`measure_size`."""
        self.started_s: float | None = None
        self.next_read_s = 0.0
        self.cpu0: dict[str, float] = {}
        self.pids: dict[str, int] = {}
        self.measured: list[tuple[str, str]] = []
        self.done = False

    def __call__(self, now_s: float, sequence: MissionSequence, watch: MissionWatch, session: zenoh.Session) -> bool:
        if self.page is None and self.page_port is not None:  # the page watches from take-off on
            self.page = PageClient(self.page_port)
        if self.done or sequence.phase[0] != MISSION:
            return False
        keys = self.mission.keys
        if self.started_s is None:
            if now_s - sequence.start_s[0] >= WARM_UP_S:
                self._start(now_s)
            return False
        if now_s >= self.next_read_s:
            _fold(self.result, _statuses(session, keys, self.measured))
            self.next_read_s += 1.0
        if now_s - self.started_s < self.seconds:
            return False
        self._finish(now_s, session, watch)
        return True

    def _start(self, now_s: float) -> None:
        self.pids = {c.name: c.proc.pid for c in self.mission.procs.children}
        self.cpu0, self.started_s, self.next_read_s = {n: cpu_seconds(p) for n, p in self.pids.items()}, now_s, \
            now_s + 1.0
        if self.page is not None:
            self.page.measure()
        if self.reader is not None:
            self.reader.measure()
        services = sorted({tuple(k.split("/")[-2:]) for k in self.mission.expected})  # (service, instance)
        self.measured = [(s, i) for s, i in services if s in ("radio", "follower", "dashboard", "ros2")]

    def _finish(self, now_s: float, session: zenoh.Session, watch: MissionWatch) -> None:
        assert self.started_s is not None
        result, elapsed = self.result, now_s - self.started_s
        result.cpu_cores = {n: (cpu_seconds(p) - self.cpu0[n]) / elapsed for n, p in self.pids.items()}
        result.rss_mb = {n: rss_mb(p) for n, p in self.pids.items()}
        if self.page is not None:
            _fold_page(result, self.page.close())
            self.page = None
        if self.reader is not None:
            result.ros2_received_per_s = self.reader.finish()
        _fold(result, _statuses(session, self.mission.keys, self.measured))
        result.safety_events = sum(1 for s in watch.status.values() if s.reason.startswith(m.SAFETY_REASON_PREFIX))
        self.done = True

    def close(self) -> None:
        if self.page is not None:
            self.page.close()
            self.page = None
        if self.reader is not None:
            self.reader.close()


class Ros2Reader:
    """The RViz stand-in (swarmpath/bench/ros2_reader.py), a process in a session of its own (as RViz started
    from its own terminal), subscribed before the flight; counts between :meth:`measure` and :meth:`finish`."""

    def __init__(self) -> None:
        discovery_range(network=False)  # the bridge's own DDS reach: this machine only, unless the user set it
        self.proc = subprocess.Popen([sys.executable, "-m", "swarmpath.bench.ros2_reader"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, start_new_session=True)
        assert self.proc.stdout is not None
        if self.proc.stdout.readline().strip() != "ready":
            self.close()
            raise RuntimeError("the ROS 2 reader did not start")

    def measure(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write("\n")
        self.proc.stdin.flush()

    def finish(self) -> dict[str, float]:
        """Messages a second per topic (its name under /swarmpath/)."""
        self.measure()  # the second line ends the count
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError("the ROS 2 reader ended without its figures")
        got = json.loads(line)
        return {topic.removeprefix("/swarmpath/"): n / got["seconds"] for topic, n in got["received"].items()}

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)


def measure_size(drones: int, seconds: float, dashboard: bool, workdir: Path, per_follower: int = 0,
                 ros2: bool = False, ros2_reader: bool = False) -> SizeResult:
    """Fly ``drones`` for ``seconds`` on the live stack (``swarmpath run``'s mission sequence, cut short once
    measured) and measure it; with ``ros2``, the ROS 2 bridge too (``run --ros2``), and with ``ros2_reader`` an
    RViz stand-in watching it."""
    path = workdir / f"bench-{drones}.yaml"
    path.write_text(yaml.safe_dump(bench_scenario(drones, seconds)))
    scenario: Scenario = load_scenario(path)
    parser = argparse.ArgumentParser()
    add_run_args(parser)
    port = free_port()
    record = workdir / f"bench-{drones}-{int(dashboard)}.mcap"
    args = parser.parse_args([str(path), "--log-level", "WARNING", "--json", "--drones-per-follower", str(per_follower),
                              "--record", str(record), "--dashboard-port", str(port), *(["--ros2"] if ros2 else [])])
    mission = Mission(args, scenario, RunConsole(record.with_suffix(".log")), record)
    if not dashboard:
        mission.without = {"dashboard"}
    result = SizeResult(drones, dashboard)
    measurement = _Measurement(result, mission, seconds, port if dashboard else None)
    try:
        measurement.reader = Ros2Reader() if ros2 and ros2_reader else None
        mission.fly(mission.start_processes(), observer=measurement)
        if not measurement.done:
            result.problem = "the mission ended before the measurement did"
    except Exception as exc:  # a size that fails is reported as such; the next one still runs
        result.problem = str(exc)[:200]
    finally:
        measurement.close()
        mission.stop()
        mission.console.close()
    return result


def _fold_page(result: SizeResult, figures: PageFigures) -> None:
    """A page that saw nothing is a failed size: the dashboard is part of what is measured."""
    if figures.problem or not figures.pose_ages_s:
        raise RuntimeError(figures.problem or "the page client received no pose")
    result.page_snapshots_per_s = figures.snapshots_per_s()
    result.page_pose_age_p99_s = float(np.percentile(figures.pose_ages_s, 99))
    result.page_built_pose_age_p99_s = float(np.percentile(figures.built_pose_ages_s, 99))
    result.page_transit_p99_s = float(np.percentile(figures.transits_s, 99))


PING = r"""
import sys, time, zenoh
sys.path.insert(0, {root!r})
from shared.zenoh_config import zenoh_config
with zenoh.open(zenoh_config(connect=[{endpoint!r}], mode="client")) as s:
    pub = s.declare_publisher("bench/pong")
    s.declare_subscriber("bench/ping", lambda sample: pub.put(sample.payload))
    print("ready", flush=True)
    sys.stdin.read()
"""


PYTHON_LOOP_ITERATIONS = 10_000_000


def python_loop_s(repeats: int = 3) -> float:
    """This machine's speed now, as our services see it: the best of ``repeats`` timings of a pure-Python loop of
    ``PYTHON_LOOP_ITERATIONS`` additions [s]. A shared machine's speed moves from hour to hour by more than
    some budgets' margins: tables are compared with this beside them (the CPU figures scale with it)."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        total = 0
        for i in range(PYTHON_LOOP_ITERATIONS):
            total += i
        best = min(best, time.perf_counter() - start)
    return best


WAKE_PERIOD_S = 0.005
WAKES = 100


def wake_cost_us(repeats: int = 3) -> float:
    """What one timed wait and wake-up costs this process now [us of CPU]: the best of ``repeats`` runs of
    ``WAKES`` waits of ``WAKE_PERIOD_S`` on an event nobody sets (as a service's loop sleeps to its next
    tick). Every service wakes hundreds of times a second, and on this VM a wake-up's price moves from hour to
    hour far more than a pure-Python loop's: most of the stack's CPU figures move with this one."""
    idle = threading.Event()
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        for _ in range(WAKES):
            idle.wait(WAKE_PERIOD_S)
        best = min(best, (time.process_time() - start) / WAKES * 1e6)
    return best


def floor(count: int = 2000) -> dict[str, float]:
    """A bare Zenoh round trip between two processes through a router: p50, p99, max of half of it [s]."""
    import queue

    from swarmpath.live.processes import ProcessGroup
    from swarmpath.live.router import READY_LINE

    procs = ProcessGroup()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    root = str(Path(__file__).resolve().parents[2])
    try:
        router = procs.start("router", [sys.executable, "-m", "swarmpath", "router", "--listen", endpoint],
                             ready_prefix=READY_LINE)
        procs.wait_ready_line(router, 20.0)
        echo = subprocess.Popen([sys.executable, "-c", PING.format(root=root, endpoint=endpoint)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        try:
            assert echo.stdout is not None and echo.stdout.readline().strip() == "ready"
            replies: queue.Queue[float] = queue.Queue()
            with zenoh.open(zenoh_config(connect=[endpoint], mode="client")) as s:
                s.declare_subscriber("bench/pong", lambda _sample: replies.put(time.perf_counter()))
                pub = s.declare_publisher("bench/ping")
                halves = []
                for i in range(count + 100):
                    sent = time.perf_counter()
                    pub.put(b"x" * 100)
                    try:
                        back = replies.get(timeout=1.0)
                    except queue.Empty:
                        continue  # the first pings go before the echo's subscription is known
                    if i >= 100:
                        halves.append((back - sent) / 2)
                    time.sleep(0.001)
        finally:
            echo.stdin.close() if echo.stdin else None
            echo.wait(timeout=5)
    finally:
        procs.stop()
    values = np.array(halves)
    return {"p50_s": float(np.percentile(values, 50)), "p99_s": float(np.percentile(values, 99)),
            "max_s": float(values.max()), "samples": len(values)}


def _group_cpu(result: SizeResult) -> dict[str, float]:
    groups: dict[str, float] = {}
    for name, cores in result.cpu_cores.items():
        groups[name.split("/")[0]] = groups.get(name.split("/")[0], 0.0) + cores
    return groups


def format_table(results: list[SizeResult], floor_s: dict[str, float]) -> str:
    ms = lambda s: f"{s * 1000:.1f}"  # noqa: E731
    speed = (f"; this machine now: a {PYTHON_LOOP_ITERATIONS:,}-addition Python loop in "
             f"{floor_s['python_loop_s']:.2f} s" if "python_loop_s" in floor_s else "")
    if "wake_cost_us" in floor_s:
        speed += f", a timed wait's wake-up {floor_s['wake_cost_us']:.0f} us of CPU"
    lines = [f"floor (bare Zenoh, one way through a router): p50 {ms(floor_s['p50_s'])} / p99 {ms(floor_s['p99_s'])}"
             f" / max {ms(floor_s['max_s'])} ms{speed}", "",
             "| drones | dashboard | setpoint at radio p50/p99/max [ms] | pose at radio p50/p99/max [ms] | "
             "pose at followers p99 [ms] | p99 / floor | lost | late | CPU [cores] | by process [cores] | "
             "memory [MB] | safety events | page: snapshots/s, pose age p99 (built, transit) [ms] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        if r.problem:
            lines.append(f"| {r.drones} | {'yes' if r.dashboard else 'no'} | failed: {r.problem} |")
            continue
        sp, pose = r.topics.get("radio:setpoint", TopicResult()), r.topics.get("radio:pose", TopicResult())
        fpose = r.topics.get("follower:pose")  # none when one follower process serves every drone
        lost = sum(t.lost for t in r.topics.values()) + r.dropped
        late = sum(t.late for t in r.topics.values())
        ratio = max(sp.p99_s, pose.p99_s) / max(floor_s["p99_s"], 1e-9)
        page = (f"{r.page_snapshots_per_s:.1f}, {ms(r.page_pose_age_p99_s)} ({ms(r.page_built_pose_age_p99_s)}, "
                f"{ms(r.page_transit_p99_s)})" if r.dashboard else "-")
        by = ", ".join(f"{k} {v:.2f}" for k, v in sorted(_group_cpu(r).items(), key=lambda kv: -kv[1]))
        lines.append(f"| {r.drones} | {'yes' if r.dashboard else 'no'} | {ms(sp.p50_s)} / {ms(sp.p99_s)} / "
                     f"{ms(sp.max_s)} | {ms(pose.p50_s)} / {ms(pose.p99_s)} / {ms(pose.max_s)} | "
                     f"{ms(fpose.p99_s) if fpose else '-'} | "
                     f"{ratio:.0f}x | {lost} | {late} | {r.total_cores:.2f} | {by} | {sum(r.rss_mb.values()):.0f} | "
                     f"{r.safety_events} | {page} |")
    return "\n".join(lines)


def add_bench_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--drones", default=",".join(map(str, DEFAULT_SIZES)),
                        help="swarm sizes, comma-separated (default %(default)s)")
    parser.add_argument("--seconds", type=float, default=10.0,
                        help="measured flight per size [s] (default %(default)s)")
    parser.add_argument("--no-dashboard", action="store_true", help="leave the dashboard (and recording) out")
    parser.add_argument("--both", action="store_true", help="each size without and with the dashboard")
    parser.add_argument("--drones-per-follower", type=int, default=0,
                        help="drones per follower process, as swarmpath run takes it (default: run's own choice)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--ros2", action="store_true", help="the ROS 2 bridge too (swarmpath run --ros2; needs "
                                                            "swarmpath[ros2]): its CPU in the table as ros2")
    parser.add_argument("--ros2-reader", action="store_true",
                        help="with --ros2: an RViz stand-in on docs/swarmpath.rviz's topics watches the bridge (its "
                             "messages a second in the figures; its own CPU is not counted)")


def bench(args: argparse.Namespace) -> int:
    try:
        sizes = [int(x) for x in args.drones.split(",")]
        if not sizes or min(sizes) < 1 or max(sizes) > MAX_DRONES:
            raise ValueError
    except ValueError:
        print(f"swarmpath bench: --drones {args.drones!r}: expected sizes 1-{MAX_DRONES} separated by commas",
              file=sys.stderr)
        return 2
    if not 1.0 <= args.seconds <= 600.0:
        print("swarmpath bench: --seconds must be within 1-600", file=sys.stderr)
        return 2
    import logging
    logging.basicConfig(level=logging.WARNING)
    floor_s = {**floor(), "python_loop_s": python_loop_s(), "wake_cost_us": wake_cost_us()}
    variants = (False, True) if args.both else (not args.no_dashboard,)
    results = []
    with tempfile.TemporaryDirectory(prefix="swarmpath-bench-") as tmp:
        for n in sizes:
            for dashboard in variants:
                results.append(measure_size(n, args.seconds, dashboard, Path(tmp), args.drones_per_follower,
                                            args.ros2, args.ros2_reader))
                if not args.json:
                    print(format_table(results[-1:], floor_s).splitlines()[-1], file=sys.stderr, flush=True)
    if args.json:
        print(json.dumps({"floor": floor_s, "results": [
            {"drones": r.drones, "dashboard": r.dashboard, "problem": r.problem, "cpu_cores": r.cpu_cores,
             "total_cores": r.total_cores, "rss_mb": r.rss_mb, "dropped": r.dropped, "safety_events": r.safety_events,
             "topics": {k: vars(v) for k, v in r.topics.items()},
             "page_snapshots_per_s": r.page_snapshots_per_s, "page_pose_age_p99_s": r.page_pose_age_p99_s,
             "page_built_pose_age_p99_s": r.page_built_pose_age_p99_s, "page_transit_p99_s": r.page_transit_p99_s,
             "ros2_received_per_s": r.ros2_received_per_s}
            for r in results]}))
    else:
        print(format_table(results, floor_s))
    return 1 if any(r.problem for r in results) else 0
