"""``swarmpath run SCENARIO``: fly a mission with every service as its own process.

Starts a private router (unless ``--connect``), the planner, the followers, the mocap and
radio bridges and the dashboard (which records); waits for every liveliness token; takes off,
starts, waits for the goal, lands; stops every process; prints a summary computed from the
recording. A process that dies or never becomes ready aborts the run, naming it (once airborne,
those in ``SURVIVABLE`` leave their drones to the radio bridge's safety rules instead). What the
terminal shows and the log file beside the recording: :mod:`swarmpath.live.console`.
"""

from __future__ import annotations

import argparse
import functools
import json
import logging
import os
import secrets
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import zenoh

from services.mocap_bridge.motioncapture_source import TYPES
from services.mocap_bridge.ros2_source import DEFAULT_PATTERN as ROS2_POSE_PATTERN
from services.radio_bridge.core import STOP_LANDING_TIMEOUT_S
from services.radio_bridge.crazyflies import FleetError, load_fleet
from services.radio_bridge.registry import BACKENDS
from services.radio_bridge.sim_backend import MODELS
from shared import keys as topics
from shared import messages as m
from shared.clock import wall_ns
from shared.freshness import FreshnessRule, SenderClocks
from shared.keys import Keys, group_instance
from shared.presence import Presence
from shared.realtime import SAID_ENV, realtime_problem
from shared.ros2 import COMMANDS_HELP, NETWORK_HELP, ros2_missing
from shared.runtime import Mailbox, add_realtime_arg
from shared.scenario import Scenario, load_scenario_or_report
from shared.zenoh_config import add_zenoh_args, zenoh_config
from swarmpath.analysis.summary import format_summary, summarize_recording
from swarmpath.live.commands import query_status
from swarmpath.live.console import RunConsole
from swarmpath.live.processes import ProcessGroup, free_port
from swarmpath.live.router import READY_LINE
from swarmpath.live.timing_health import TimingHealth, TimingWatch
from swarmpath.mission import PHASE_NAMES, UNKNOWN, MissionSequence, MissionTimes, MissionView
from swarmpath.secure.acl import SERVICE_ROLES
from swarmpath.secure.certificates import lab_grants_ros2_commands, role_files_problem

log = logging.getLogger("swarmpath.live.run")

EXIT_OK, EXIT_MISSION_FAILED, EXIT_USAGE, EXIT_PROCESS_FAILED, EXIT_DEGRADED = 0, 1, 2, 3, 4
INTERRUPTED = threading.Event()
"""Set by the first SIGINT or SIGTERM: the mission loop stops at its next look round (see ``watch_once``)."""
SURVIVABLE = ("follower", "mocap", "ros2")
"""Once airborne, the radio bridge's safety rules cover these (the ROS 2 bridge only watches, or relays commands
the dashboard can give too)."""
READY_TIMEOUT_S = 30.0
REASON_QUERY_TIMEOUT_S = 2.0
"""How long the run asks a service that is not ready why [s]."""
TAKEOFF_TIMEOUT_S = 30.0
LAND_TIMEOUT_S = 30.0
AUTO_GROUPING_ABOVE = 8
AUTO_GROUP_SIZE = 200
"""Above ``AUTO_GROUPING_ABOVE`` drones one follower process serves up to this many (measured, docs/speed.md:
200 drones in one process take 0.4 of a core, in four processes of 50 1.2, each keeping clear of the
others' drones from their poses)."""
FRESH = FreshnessRule()
EXTERNAL_SERVICES = ("planner", "radio", "mocap")
"""Services ``--external`` may leave to other machines (the dashboard records and followers are grouped here)."""
PRESENCE_GRACE_S = 0.5
"""How long a token may be missing before its service counts as out of reach (a process that died is
reported by its exit code first)."""


class RunError(RuntimeError):
    """The run cannot go on; ``code`` is the exit status."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


def add_run_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO.yaml")
    parser.add_argument("--record", metavar="FILE.mcap", help="recording path (default runs/<name>-<time>.mcap)")
    parser.add_argument("--json", action="store_true", help="print only the summary as JSON on stdout")
    parser.add_argument("--dashboard-port", type=int, help="dashboard HTTP port (default: a free one)")
    parser.add_argument("--timeout", type=float, default=120.0, help="mission time limit [s] (default %(default)s)")
    parser.add_argument("--ready-timeout", type=float, default=READY_TIMEOUT_S, metavar="S",
                        help="longest wait for every service to be ready [s] (default %(default)s)")
    parser.add_argument("--drones-per-follower", type=int, default=0,
                        help=f"drones per follower process (default: 1 up to {AUTO_GROUPING_ABOVE} drones, "
                             f"else {AUTO_GROUP_SIZE})")
    parser.add_argument("--model", choices=MODELS, default="point",
                        help="simulated drone model of the radio bridge (default %(default)s)")
    parser.add_argument("--backend", choices=sorted(BACKENDS), default="sim",
                        help="drones: simulated, or real Crazyflies through cflib (default %(default)s)")
    parser.add_argument("--crazyflies", metavar="FILE.yaml", help="the fleet file, with --backend cflib")
    parser.add_argument("--mocap", choices=("sim", "ros2", *TYPES),
                        help="pose source: the simulator's truth, a lab's ROS 2 motion capture (a PoseStamped topic "
                             "per body, --mocap-topic), or a motion-capture system (default: sim with --backend sim; "
                             "real drones need a system named)")
    parser.add_argument("--mocap-topic", default=ROS2_POSE_PATTERN, metavar="PATTERN",
                        help="with --mocap ros2: each body's geometry_msgs/PoseStamped topic, {id} its name "
                             "(default %(default)s, as vrpn_mocap names them)")
    parser.add_argument("--mocap-host", metavar="HOST", help="the motion-capture server, with --mocap TYPE")
    parser.add_argument("--external", metavar="SERVICE[,SERVICE]",
                        help=f"services running on other machines ({', '.join(EXTERNAL_SERVICES)}): not started, "
                             "their readiness awaited on the bus (needs --connect)")
    parser.add_argument("--secure", metavar="DIR",
                        help="fly over mutual TLS with access control: the certificates and configs of "
                             "'swarmpath secure init DIR' (each process its role's)")
    parser.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"),
                        help="the services' log level, in the log file (default %(default)s)")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="show every service's log on the terminal too (else warnings and errors only)")
    parser.add_argument("--ros2", action="store_true",
                        help="the swarm in ROS 2 too (/swarmpath/*: poses, leader, setpoints, RViz markers, "
                             "diagnostics), on this machine's DDS only unless --ros2-network; needs swarmpath[ros2]")
    parser.add_argument("--ros2-commands", action="store_true", help=f"with --ros2: {COMMANDS_HELP}")
    parser.add_argument("--ros2-network", action="store_true", help=f"with --ros2 or --mocap ros2: {NETWORK_HELP}")
    parser.add_argument("--ros2-pose-rate", type=float, default=30.0, metavar="HZ",
                        help="with --ros2: each drone's own pose topic's rate [Hz] (default %(default)s)")
    add_realtime_arg(parser)
    add_zenoh_args(parser)


def follower_groups(drone_ids: tuple[str, ...], per_process: int) -> list[list[str]]:
    """Split the drones into follower processes of ``per_process`` drones (0: automatic)."""
    if per_process <= 0:
        per_process = 1 if len(drone_ids) <= AUTO_GROUPING_ABOVE else AUTO_GROUP_SIZE
    return [list(drone_ids[i:i + per_process]) for i in range(0, len(drone_ids), per_process)]


WATCH_PERIOD_S = 0.05
"""The run looks at the bus 20 times a second (a service coming or going at once): the mission's steps need
no more, and looking at every frame and tick cost it 0.13 of a core at 50 drones."""


class MissionWatch:
    """The run's view of the bus: leader, drone status and poses (keep-latest), liveliness."""

    def __init__(self, session: zenoh.Session, keys: Keys, scenario: Scenario) -> None:
        self.keys, self.scenario = keys, scenario
        self.mailbox = Mailbox()
        self._presence_changed = threading.Event()
        self.presence = Presence(session, keys.alive_all, on_change=self._presence_changed.set)
        self._entities = [
            session.declare_subscriber(keys.leader_state, self.mailbox.put_latest),
            session.declare_subscriber(keys.every(topics.DRONE_STATUS),
                                       lambda s: self.mailbox.put_latest(s, m.DroneStatus.MAX_BYTES)),
            session.declare_subscriber(keys.mocap_frames,
                                       lambda s: self.mailbox.put_latest(s, m.MocapFrame.MAX_BYTES)),
        ]
        self.clocks = SenderClocks()
        self.leader: m.LeaderState | None = None
        self.status: dict[str, m.DroneStatus] = {}
        self.position: dict[str, np.ndarray] = {}
        """Each drone's latest position (3,) [m, world] in a mocap frame."""
        self._next_look_s = 0.0

    def refresh(self, period_s: float) -> None:
        """Look at the bus at most once per ``period_s`` [s] (sooner only for a service coming or going):
        decode what arrived since, the latest of each key."""
        wait = self._next_look_s - time.monotonic()
        if wait > 0:
            self._presence_changed.wait(wait)
        self._presence_changed.clear()
        self._next_look_s = time.monotonic() + period_s
        latest, _ = self.mailbox.take()
        now = wall_ns()
        for key, payload in latest.items():
            cls = self.keys.message_type(key)
            try:
                msg = m.decode(cls, payload) if cls else None
            except m.DecodeError:
                continue
            if msg is None:
                continue
            if FRESH.problem(msg.stamp_ns + self.clocks.skew_ns(key, msg.stamp_ns, now), now) is not None:
                continue  # a stale or future-stamped status must not make the run think drones are down
            parsed = self.keys.drone_topic(key)
            if isinstance(msg, m.LeaderState):
                self.leader = msg
            elif isinstance(msg, m.DroneStatus) and parsed:
                self.status[parsed[0]] = msg
            elif isinstance(msg, m.MocapFrame):
                self.position.update(zip(msg.ids, msg.positions, strict=True))

    def missing_tokens(self, expected: set[str]) -> set[str]:
        return self.presence.missing(expected)

    def view(self) -> MissionView:
        """What the mission sequence needs, as one run: states, reasons and poses per drone, the leader."""
        ids = self.scenario.drone_ids
        state = np.array([[m.DRONE_STATES.index(self.status[d].state) if d in self.status else UNKNOWN
                           for d in ids]])
        reasons = [self.status[d].reason if d in self.status else "" for d in ids]
        position = np.array([[self.position.get(d, (np.nan,) * 3) for d in ids]], dtype=float)
        reached = np.array([self.leader is not None and self.leader.phase == m.LeaderPhase.REACHED])
        return MissionView(state, reasons, position, reached)

    def close(self) -> None:
        for entity in reversed(self._entities):
            entity.undeclare()
        self.presence.close()


MissionObserver = Callable[[float, MissionSequence, MissionWatch, zenoh.Session], bool]
"""Called by :meth:`Mission.fly` each time round with (now [s, monotonic], the mission sequence, what the run
sees, its session); returning True lands the swarm now (the mission ends as if it had reached the goal)."""


class Mission:
    """One ``run``: the processes, the watch, the steps."""

    def __init__(self, args: argparse.Namespace, scenario: Scenario, console: RunConsole, record: Path) -> None:
        self.args, self.scenario, self.console = args, scenario, console
        self.keys = Keys(args.namespace)
        self.procs = ProcessGroup(on_line=console.child_line)
        self.record = record
        self.expected: dict[str, str] = {}  # liveliness key -> process name
        self.airborne = False
        self.ready = False
        self._missing_since: dict[str, float] = {}  # liveliness key -> when its token was first missing
        self.lost: list[str] = []  # processes that died (or went out of reach) mid-flight
        self.failed: set[str] = set()
        """Processes whose exit ended the run (its last line names them)."""
        self.without: set[str] = set()
        """Services neither started nor waited for (the live benchmark leaves out the dashboard)."""
        self._safety_seen: set[tuple[str, str]] = set()
        """(drone, reason) of every safety rule seen acting so far."""
        self.timing: TimingHealth | None = None
        """What the radio bridge's statuses said of its inputs' timing while the drones were up."""

    def _check_processes(self) -> None:
        for name, code in self.procs.dead():
            if name in self.lost:
                continue
            if self.airborne and name.split("/")[0] in SURVIVABLE:
                log.warning("%s exited with code %s mid-flight; its drones are left to the radio bridge's "
                            "safety rules, the others carry on", name, code)
                self.lost.append(name)
                continue
            self.failed.add(name)  # reported by the run's last line: not again as it stops
            if code == EXIT_USAGE and not self.airborne:  # a service refuses what it was given: its lines say why
                raise RunError(f"{name} refused to start (its reason above)", EXIT_USAGE)
            raise RunError(f"{name} exited unexpectedly with code {code}", EXIT_PROCESS_FAILED)

    def _check_presence(self, watch: MissionWatch) -> None:
        """Once every service was ready: a liveliness token gone means the service is gone, or out of reach
        (the router died, the network split) even if its process lives on where we cannot see it."""
        if not self.ready:
            return
        now = time.monotonic()
        missing = watch.missing_tokens(set(self.expected))
        self._missing_since = {k: self._missing_since.get(k, now) for k in missing}
        for key in sorted(missing):
            name = self.expected[key]
            if name in self.lost or now - self._missing_since[key] < PRESENCE_GRACE_S:
                continue  # a process that died is reported as such by _check_processes within the grace
            if self.airborne and name.split("/")[0] in SURVIVABLE:
                log.warning("lost sight of %s mid-flight; its drones are left to the radio bridge's safety rules",
                            name)
                self.lost.append(name)
                continue
            raise RunError(f"lost sight of {name}: its liveliness token is gone", EXIT_PROCESS_FAILED)

    def watch_once(self, watch: MissionWatch) -> None:
        """Wait briefly for news; fail the run if a process died or a service went out of reach, and stop it
        if it was interrupted (a KeyboardInterrupt raised where Python swallows it, in a finalizer, is lost:
        the flag is not)."""
        if INTERRUPTED.is_set():
            raise KeyboardInterrupt
        watch.refresh(WATCH_PERIOD_S)
        self._check_processes()
        self._check_presence(watch)

    def wait_ready(self, watch: MissionWatch, session: zenoh.Session) -> None:
        limit_s = self.args.ready_timeout
        deadline = time.monotonic() + limit_s
        while missing := watch.missing_tokens(set(self.expected)):
            self.console.progress("starting", f"{len(self.expected) - len(missing)} of {len(self.expected)} "
                                              "services ready")
            self.watch_once(watch)
            if time.monotonic() > deadline:
                missing = sorted(self.expected[k] for k in watch.missing_tokens(set(self.expected)))
                raise RunError(f"not ready after {limit_s:.0f} s: "
                               + ", ".join(self._why_not_ready(session, name) for name in missing), EXIT_PROCESS_FAILED)

    def _why_not_ready(self, session: zenoh.Session, name: str) -> str:
        """``radio (cf1, cf2: no mocap pose yet)``: the service's own reason, from its status queryable."""
        service, _, instance = name.partition("/")
        status = query_status(session, self.keys, service, instance or "main", REASON_QUERY_TIMEOUT_S)
        if status is None:
            return f"{name} (no answer)"
        return f"{name} ({status.waiting_for})" if status.waiting_for else name

    def start_processes(self) -> list[str]:
        """Start the router (unless joining one) and every service; the endpoints to connect to."""
        py = sys.executable
        connect = self.args.connect
        if not connect:
            endpoint = f"{'tls' if self.secure else 'tcp'}/127.0.0.1:{free_port()}"
            router = self.procs.start("router", [py, "-m", "swarmpath", "router", "--listen", endpoint,
                                                 "--realtime", self.args.realtime, *self._config_args("router")],
                                      ready_prefix=READY_LINE)
            self.procs.wait_ready_line(router, READY_TIMEOUT_S)
            connect = [endpoint]
        common = [*(arg for e in connect for arg in ("--connect", e)), "--namespace", self.keys.ns,
                  "--scenario", self.scenario.source, "--log-level", self.args.log_level,
                  "--realtime", self.args.realtime]
        port = self.args.dashboard_port or free_port()
        # the control token reaches the dashboard in its environment (not its argv, which anyone may read)
        token = os.environ.get("SWARMPATH_TOKEN") or secrets.token_urlsafe(16)
        services: list[tuple[str, str, str, list[str]]] = [
            ("planner", "main", "services.planner", []),
            *(("radio", instance, "services.radio_bridge", extra) for instance, extra in self.radio_bridges),
            ("mocap", "main", "services.mocap_bridge", self._mocap_args()),
            ("dashboard", "main", "services.dashboard", ["--port", str(port), "--record", str(self.record)]),
            *([("ros2", "main", "services.ros2_bridge", self._ros2_args())] if self.args.ros2 else []),
        ]
        for group in follower_groups(self.scenario.drone_ids, self.args.drones_per_follower):
            instance = group_instance(group)
            services.append(("follower", instance, "services.follower",
                             ["--drones", ",".join(group), "--instance", instance]))
        for service, instance, module, extra in services:
            name = service if instance == "main" else f"{service}/{instance}"
            if service in self.without:
                continue
            self.expected[self.keys.alive(service, instance)] = name
            if service in self.external:
                log.info("%s runs elsewhere: waiting for its liveliness token", name)
                continue
            self.procs.start(name, [py, "-m", module, *common, *self._config_args(service), *extra],
                             env={"SWARMPATH_TOKEN": token} if service == "dashboard" else None)
        if "dashboard" in self.without:
            return connect
        log.info("dashboard: http://127.0.0.1:%d (recording to %s)", port, self.record)
        shown = "from $SWARMPATH_TOKEN" if os.environ.get("SWARMPATH_TOKEN") else token
        print(f"dashboard: http://127.0.0.1:{port}  control token: {shown}", flush=True,
              file=sys.stderr if self.args.json else sys.stdout)
        return connect

    def _ros2_args(self) -> list[str]:
        return ["--pose-rate", f"{self.args.ros2_pose_rate:g}",
                *(["--ros2-commands"] if self.args.ros2_commands else []),
                *(["--ros2-network"] if self.args.ros2_network else [])]

    @property
    def external(self) -> set[str]:
        return set(self.args.external.split(",")) if self.args.external else set()

    @property
    def secure(self) -> Path | None:
        return Path(self.args.secure) if self.args.secure else None

    def config_file(self, role: str) -> str | None:
        """The Zenoh config file of ``role``: its own from ``--secure DIR``, else ``--zenoh-config`` (if any)."""
        if self.secure:
            return str(self.secure / f"{role}.json5")
        return self.args.zenoh_config

    def _config_args(self, role: str) -> list[str]:
        config = self.config_file(role)
        return ["--zenoh-config", config] if config else []

    @functools.cached_property
    def radio_bridges(self) -> list[tuple[str, list[str]]]:
        """Each radio bridge's instance and flags: one per Crazyradio of the fleet (each dongle at its own pace,
        and in a process of its own: one interpreter's threads could not keep three busy), else one."""
        if self.args.backend != "cflib":
            return [("main", ["--backend", "sim", "--model", self.args.model])]
        fleet_args = ["--backend", "cflib", "--crazyflies", self.args.crazyflies]
        try:
            dongles = load_fleet(self.args.crazyflies, self.scenario).dongles()
        except FleetError:  # the radio bridge says what is wrong with the file, in its one line
            dongles = []
        if len(dongles) < 2:
            return [("main", fleet_args)]
        return [(f"dongle{d.removeprefix('radio://')}", [*fleet_args, "--dongle", d, "--instance",
                                                         f"dongle{d.removeprefix('radio://')}"]) for d in dongles]


    def _mocap_args(self) -> list[str]:
        if self.args.mocap in (None, "sim"):
            return ["--source", "sim"]
        if self.args.mocap == "ros2":
            return ["--source", "ros2", "--mocap-option", f"pattern={self.args.mocap_topic}",
                    *(["--mocap-option", "network=1"] if self.args.ros2_network else [])]
        return ["--source", "motioncapture", "--type", self.args.mocap,
                *(["--hostname", self.args.mocap_host] if self.args.mocap_host else [])]

    def fly(self, connect: list[str], observer: MissionObserver | None = None) -> None:
        """Wait for readiness, take off, start, reach the goal, land; ``observer`` (the benchmark) is called
        each time round and may cut the mission short."""
        config = zenoh_config(connect=connect, mode="client", config_file=self.config_file("operator"))
        with zenoh.open(config) as session:
            watch = MissionWatch(session, self.keys, self.scenario)
            timing = TimingWatch(session, self.keys, tuple(instance for instance, _ in self.radio_bridges))
            cmd = session.declare_publisher(self.keys.cmd)
            seq = 0

            def send(command: str) -> None:
                nonlocal seq
                cmd.put(m.encode(m.Command(stamp_ns=wall_ns(), seq=seq, command=command, drones=())))
                seq += 1
                log.info("sent %s", command)

            sequence = MissionSequence(1, self.scenario.goal_slots()[None], MissionTimes(
                takeoff_timeout_s=TAKEOFF_TIMEOUT_S, time_limit_s=self.args.timeout, land_timeout_s=LAND_TIMEOUT_S))
            try:
                self.wait_ready(watch, session)
                log.info("all %d services ready", len(self.expected))
                self.ready = True
                while not sequence.done:  # the mission steps of swarmpath experiment, on the wall clock
                    self.watch_once(watch)
                    self._show_progress(sequence, watch)
                    now = time.monotonic()
                    commands = sequence.step(now, watch.view())
                    if observer is not None and observer(now, sequence, watch, session):
                        commands += sequence.land_now(np.array([0]), now)
                    for _, command in commands:
                        if command == "land" and sequence.failure[0] is None:
                            log.info("goal reached after %.1f s", time.monotonic() - sequence.start_s[0])
                        send(command)
                        if command == m.MissionCommand.TAKEOFF:
                            self.airborne = True
                            timing.flying.set()
                if sequence.failure[0] is not None:
                    raise RunError(sequence.failure[0], EXIT_MISSION_FAILED)
            except BaseException:
                if self.airborne:
                    try:
                        send("land")  # whatever went wrong, bring the drones down (the bus may be gone too:
                    except Exception:  # then stop() has the radio bridge land them itself)
                        log.warning("could not send land; the radio bridge lands its drones as it stops")
                raise
            finally:
                self.timing = timing.close()
                cmd.undeclare()
                watch.close()

    def _show_progress(self, sequence: MissionSequence, watch: MissionWatch) -> None:
        """The progress line: phase, mission time, drones flying and landed, safety events so far."""
        phase = int(sequence.phase[0])
        started = sequence.start_s[0]
        clock = "" if np.isnan(started) else f"t={time.monotonic() - started:5.1f} s, "
        states = [watch.status[d].state if d in watch.status else "" for d in self.scenario.drone_ids]
        n = len(states)
        for d, status in watch.status.items():
            if status.reason.startswith(m.SAFETY_REASON_PREFIX):
                self._safety_seen.add((d, status.reason))
        self.console.progress(PHASE_NAMES[phase], f"{clock}{states.count(m.DroneState.FLYING)} of {n} flying, "
                                                  f"{states.count(m.DroneState.LANDED)} landed, "
                                                  f"{len(self._safety_seen)} safety event(s)")

    def stop(self) -> None:
        """Stop the radio bridge first (told to stop, it lands any drone still up and exits once all are
        down), then the other services, then the recorder, then the router."""
        self.console.progress("stopping", "the services")
        self.console.flight_over = True
        radios = {c.name for c in self.procs.children if c.name.split("/")[0] == "radio"}
        codes = self.procs.stop(radios, timeout_s=STOP_LANDING_TIMEOUT_S + 5.0)
        for name in sorted(radios - self.failed):
            if codes.get(name, 0) not in (0, None):
                log.warning("%s exited with %s", "radio bridge" if name == "radio" else name, codes[name])
        others = {c.name for c in self.procs.children} - {"dashboard", "router"} - radios
        self.procs.stop(others)
        codes = self.procs.stop({"dashboard"})
        self.procs.stop({"router"})
        if codes.get("dashboard", 0) != 0:
            log.warning("dashboard exited with %s; the recording may be incomplete", codes["dashboard"])


def _summary_or_none(record: Path, scenario: Scenario, namespace: str, quiet: bool = False) -> dict | None:
    """The summary of ``record``, or None (said in one line unless ``quiet``: a run that failed before it
    flew has no recording worth a line) if there is no readable recording."""
    try:
        return summarize_recording(record, scenario, namespace)
    except Exception as exc:  # no file, or nothing readable in it
        if not quiet:
            print(f"swarmpath run: no summary: {record}: {exc}", file=sys.stderr)
        return None


def recording_path(args: argparse.Namespace, scenario: Scenario) -> Path:
    """``--record``, else ``runs/<scenario>-<time>.mcap``."""
    return Path(args.record or f"runs/{scenario.name}-{time.strftime('%Y%m%dT%H%M%S')}.mcap")


def refusal(args: argparse.Namespace) -> str | None:
    """Why ``args`` cannot fly, in one line (said before anything starts), or None."""
    if args.timeout <= 0 or args.ready_timeout <= 0:
        return f"--{'timeout' if args.timeout <= 0 else 'ready-timeout'} must be positive"
    if args.backend == "cflib" and not args.crazyflies:
        return "--backend cflib needs --crazyflies FILE.yaml"
    if args.backend == "cflib" and args.mocap is None:
        return ("real drones need a motion-capture system: --mocap TYPE --mocap-host HOST "
                "(--mocap sim feeds the simulator's truth, for fakes only)")
    if args.external:
        unknown = set(args.external.split(",")) - set(EXTERNAL_SERVICES)
        if unknown or not args.connect:
            why = f"unknown service {', '.join(sorted(unknown))}" if unknown else "needs --connect (the lab's router)"
            return f"--external {args.external}: {why} (services: {', '.join(EXTERNAL_SERVICES)})"
    if args.secure:
        if args.zenoh_config:
            return "--secure and --zenoh-config exclude each other (--secure picks each role's config)"
        roles = [r for r in SERVICE_ROLES if r != "ros2" or args.ros2]  # a lab made before the role still flies
        problem = role_files_problem(Path(args.secure), roles if args.connect else ["router", *roles])
        if problem:
            return f"--secure: {problem}"
    if args.ros2_commands and not args.ros2:
        return "--ros2-commands needs --ros2"
    if args.ros2_network and not (args.ros2 or args.mocap == "ros2"):
        return "--ros2-network needs --ros2 or --mocap ros2"
    if args.mocap == "ros2" and (missing := ros2_missing()) is not None:
        return f"--mocap ros2: {missing}"
    if args.ros2:
        if args.secure and args.ros2_commands and not lab_grants_ros2_commands(Path(args.secure)):
            return (f"--ros2-commands: the lab in {args.secure} does not let the ROS 2 bridge send commands "
                    "(swarmpath secure init --ros2-commands makes one that does)")
        if (missing := ros2_missing()) is not None:
            return f"--ros2: {missing}"
    if args.record and Path(args.record).exists():
        return f"--record {args.record} exists; recordings are never overwritten"
    return None


def run(args: argparse.Namespace) -> int:
    """Entry point of ``swarmpath run``; returns the exit code."""
    scenario = load_scenario_or_report(args.scenario, "swarmpath run")
    if scenario is None:
        return EXIT_USAGE
    if (why := refusal(args)) is not None:
        print(f"swarmpath run: {why}", file=sys.stderr)
        return EXIT_USAGE

    def interrupted(signum: int, _frame: object) -> None:
        INTERRUPTED.set()
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupted)
    signal.signal(signal.SIGINT, interrupted)
    record = recording_path(args, scenario)
    console = RunConsole(record.with_suffix(".log"), verbose=args.verbose)
    logging.basicConfig(level=args.log_level, handlers=console.log_handler(args.log_level), force=True)
    print(f"log: {console.log_path}", flush=True, file=sys.stderr if args.json else sys.stdout)
    if args.realtime == "auto" and (problem := realtime_problem()):
        console.say(f"swarmpath run: the flight services run at normal priority ({problem}); a busy machine "
                    "can delay them: see docs/timing.md")
        os.environ[SAID_ENV] = "1"  # the services' own line about it goes to the log file only
    try:
        return _fly_and_report(args, Mission(args, scenario, console, record))
    finally:
        logging.getLogger().handlers.clear()
        console.close()


def _fly_and_report(args: argparse.Namespace, mission: Mission) -> int:
    """Fly ``mission``, stop every process, print the summary; the exit code."""
    scenario, console = mission.scenario, mission.console
    failure: RunError | None = None
    try:
        connect = mission.start_processes()
        mission.fly(connect)
    except RunError as exc:
        failure = exc
    except RuntimeError as exc:
        failure = RunError(str(exc), EXIT_PROCESS_FAILED)
    except KeyboardInterrupt:
        failure = RunError("interrupted", 130)
    finally:
        mission.stop()
        console.end_progress()
    summary = _summary_or_none(mission.record, scenario, args.namespace,
                               quiet=failure is not None and not mission.airborne)
    if summary is None:
        if failure is not None:
            console.say(f"swarmpath run: {failure}")  # the last line: why the run ended
            return failure.code
        return EXIT_PROCESS_FAILED
    summary["log"] = str(console.log_path)
    if mission.timing is not None:
        summary["timing"] = mission.timing.as_dict()
    if args.json:
        print(json.dumps(summary), flush=True)
    else:
        print(format_summary(summary), flush=True)
    if failure is not None:
        console.say(f"swarmpath run: {failure}")
        return failure.code
    code, why = mission_outcome(summary, mission.lost)
    if why:
        console.say(f"swarmpath run: {why}")
    return code


def mission_outcome(summary: dict, lost: list[str]) -> tuple[int, str]:
    """The exit code of a mission flown to its end, and the line saying why it is not ``EXIT_OK`` (else "")."""
    if lost or any(summary["safety_events"].values()):
        lost_text = f"; lost mid-flight: {', '.join(lost)}" if lost else ""
        return EXIT_DEGRADED, f"degraded mission: safety rules acted{lost_text}"
    why = [*([] if summary["reached_goal"] else ["the goal was not reached"]),
           *([f"{summary['collisions']} collision(s)"] if summary["collisions"] else [])]
    return (EXIT_MISSION_FAILED, f"mission failed: {', '.join(why)}") if why else (EXIT_OK, "")
