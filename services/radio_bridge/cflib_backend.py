"""``--backend cflib --crazyflies FILE``: real Crazyflies through Bitcraze's ``cflib``.

Per drone, in parallel (services/radio_bridge/cflib_link.py): connect; look up every firmware parameter
(Kalman estimator, high-level commander on, external-pose standard deviations, then the drone's own from the
fleet file, merged over its ``all``, type and robot levels) and the status log's variables in the firmware's
own tables, and refuse the fleet for anything it cannot take before anything is written
(services/radio_bridge/firmware.py); write them and read them back; start the status log block (battery,
supervisor state). The estimator is reset once mocap is live for the drone (its first forwarded pose); a drone
is ready once heard since (a status reading), and the bridge once every drone is. Take-off and landing use the
high-level commander; in between the follower's setpoints stream as full-state setpoints (rates in rad/s), and
a held drone keeps receiving its hold point so the firmware's streaming watchdog never trips. Before any
high-level command after streaming, a notify-stop (without it the supervisor locks: crazyflie-firmware
#1297). An emergency stop goes through the supervisor, repeated. A take-off, landing or emergency stop of
every drone of a Crazyradio is broadcast too, 15 times (a landing after a notify-stop), on top of each drone's
own. Each fresh mocap pose is forwarded as the drone's external pose: on a Crazyradio, packed with its
dongle's other drones' into broadcasts (services/radio_bridge/cflib_radio.py), elsewhere (udp://) one packet
each. Every send leaves the bridge's loop at once: each link has a writer thread. Each dongle's rates come
from its plan (services/radio_bridge/radio_plan.py): setpoints at 50 Hz, positions at the mocap rate or 50 Hz,
each link's packets limited by cflib's ``rate_limit``. Take-off is refused below the fleet file's warning
voltage, and for a battery not read yet or read too long ago (unknown is not low); a drone whose fresh reading
is below its critical voltage for 2 s lands. A lost link is that drone's ``safety: link lost``; the others fly
on.

Arming: a drone whose supervisor does not say it is armed (a Brushless Crazyflie; a Crazyflie 2.1 arms
itself) gets cflib's arming request at its take-off command, and takes off once its supervisor reports
it armed; not armed within ``ARM_TIMEOUT_S``, its take-off is refused. Arming at the command rather than
at start-up keeps a Brushless drone disarmed on the floor while people set up the arena. The link's round
trip (cflib's ping, 95th percentile) is in each snapshot.
"""

from __future__ import annotations

import logging
import os
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from services.radio_bridge.backend import BackendOptions, DroneSnapshot, Preflight
from services.radio_bridge.cflib_link import (
    FIRST_READING_TIMEOUT_S,
    PARAMS_CONFIRM_TIMEOUT_S,
    Link,
    firmware_problems,
    param_table,
    read_back_problems,
    ready_summary,
    request_estimator_reset,
    start_status_log,
    waiting_for,
    watch_toc_cache,
    write_params,
)
from services.radio_bridge.cflib_radio import Broadcaster, LinkWriter, landing_packets, takeoff_packets
from services.radio_bridge.crazyflies import Fleet, FleetError, load_fleet, merge_params
from services.radio_bridge.firmware import grouped_lines, protocol_notes
from services.radio_bridge.radio_plan import DonglePlan, format_plans, plan_radios, whole_dongles
from shared.messages import IDENTITY_QUATERNION, SAFETY_REASON_PREFIX, DroneState, MissionCommand
from shared.scenario import Scenario

log = logging.getLogger("swarmpath.radio.cflib")

CONNECT_TIMEOUT_S = 15.0
TAKEOFF_SPEED_MPS = 0.5
LAND_SPEED_MPS = 0.4
CRITICAL_FOR_S = 2.0
LINK_SILENT_S = 1.0
"""A drone whose 10 Hz log block has not arrived for this long has lost its link [s] (after its first reading:
before it, ``FIRST_READING_TIMEOUT_S`` applies)."""
ESTOP_REPEATS = 3
SETPOINT_SLACK = 0.25
"""A setpoint is due a quarter period early: the bridge's loop jitters, and at the loop's own rate a step
0.1 ms early would skip a setpoint."""
ARM_TIMEOUT_S = 2.0
"""How long a take-off waits for the supervisor to report the drone armed [s]."""
SUPERVISOR_BITS = {0: "can be armed", 1: "armed", 2: "auto-arm", 3: "can fly", 4: "flying", 5: "tumbled",
                   6: "locked", 7: "crashed"}
BAD_SUPERVISOR_BITS = (5, 6, 7)
"""Supervisor states a drone must not take off in."""
SUPERVISOR_ADVICE = {6: " (restart the drone: its firmware locks when its link or its setpoints stop in flight)",
                     7: " (it crashed: set it upright; the firmware wants a crash recovery or a restart)"}
SUPERVISOR_SETTLE_S = 3.0
"""How long closing waits for a landed drone's supervisor to stop counting it flying [s]: its 2 s hysteresis
after the motors stop, and a status period or two."""
SUPERVISOR_POLL_S = 0.05
BASE_PARAMS = {"stabilizer": {"estimator": 2}, "commander": {"enHighLevel": 1},
               "locSrv": {"extPosStdDev": 1e-3, "extQuatStdDev": 0.05}}
TOC_CACHE = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "swarmpath" / "cflib-toc"
"""cflib's cache of log and parameter tables (a reconnect skips downloading them), keyed by each table's CRC."""
LANDED, TAKING_OFF, FLYING, LANDING, EMERGENCY = (DroneState.LANDED, DroneState.TAKING_OFF, DroneState.FLYING,
                                                  DroneState.LANDING, DroneState.EMERGENCY)


class CflibBackend:
    """The :class:`~services.radio_bridge.backend.DroneBackend` of real Crazyflies."""

    def __init__(self, fleet: Fleet, altitude: float, connect_timeout_s: float = CONNECT_TIMEOUT_S,
                 require_all: bool = True, plans: list[DonglePlan] | None = None,
                 shared_channels: frozenset[int] = frozenset()) -> None:
        """Connect to every drone of ``fleet``; with ``require_all`` (flight) one that does not answer within
        ``connect_timeout_s`` is an error naming it, else (a preflight check) it is kept as lost. ``plans``:
        each Crazyradio's rates (default: planned here). ``shared_channels``: channels other Crazyradios of
        the lab's fleet use too (a broadcast there would reach their drones: never one)."""
        import cflib.crtp
        from cflib.crazyflie import Crazyflie

        logging.getLogger("cflib").setLevel(logging.CRITICAL)  # its link errors are ours to report, in one line
        cflib.crtp.init_drivers()
        if any(d.uri.startswith("radio://") for d in fleet.drones):
            status = cflib.crtp.get_interfaces_status().get("radio", "")
            if "not found" in str(status).lower():
                raise ValueError("no Crazyradio found (cflib says: Crazyradio not found): plug one in, or check "
                                 "its USB permissions")
        TOC_CACHE.mkdir(parents=True, exist_ok=True)
        self.fleet, self.altitude = fleet, altitude
        self.ids = [d.id for d in fleet.drones]
        self.index = {d: i for i, d in enumerate(self.ids)}
        self.links = [Link(d, Crazyflie(rw_cache=str(TOC_CACHE))) for d in fleet.drones]
        self.plans = plans if plans is not None else fleet_plans(fleet)
        self.broadcasters: list[tuple[Broadcaster, DonglePlan]] = []
        self.shared_channels = shared_channels
        self.now_s = 0.0
        self._ready_said = False
        for link in self.links:
            link.plan = next((p for p in self.plans if link.drone.id in p.drones), None)
            link.writer = LinkWriter(link.drone.id)
            self._wire(link)
            watch_toc_cache(link)
            link.timeline.opened_s = time.monotonic()
            link.cf.open_link(_rate_limited(link.drone.uri, link.plan))
        deadline = time.monotonic() + connect_timeout_s
        for link in self.links:
            link.connected.wait(max(0.0, deadline - time.monotonic()))
        problems = [f"{k.drone.id} at {k.drone.uri}: {k.failed or 'no answer'}" for k in self.links
                    if not k.connected.is_set() or k.failed]
        if problems and require_all:
            self.close()
            raise ValueError("cannot connect to " + "; ".join(problems))
        up = [k for k in self.links if k.connected.is_set() and not k.failed]
        log.info("%d of %d drone(s) connected in %.2f s", len(up), len(self.links),
                 time.monotonic() - min(k.timeline.opened_s for k in self.links))
        for link in self.links:
            if link not in up:
                link.lost, link.failed = True, link.failed or "no answer"
        try:
            self._bring_up(up, require_all)
        except FleetError:
            self.close()
            raise
        self._start_broadcasts()

    def _bring_up(self, up: list[Link], require_all: bool) -> None:
        """Check every connected drone's firmware against what it will be sent, then write its parameters and read
        them back (every drone at once), then start its status log. For a flight (``require_all``) any problem
        refuses the whole fleet before anything is written, as a :class:`FleetError` of one line per problem."""
        wanted = {link.drone.id: _flat(merge_params(BASE_PARAMS, link.drone.firmware_params)) for link in up}
        found = []
        for link in up:
            link.protocol = int(link.cf.platform.get_protocol_version())
            here = firmware_problems(link, wanted[link.drone.id])
            link.problems = [p.line().partition(": ")[2] for p in here]
            found += here
        self._say_protocols(up)
        if found and require_all:
            raise FleetError("\n".join(grouped_lines(self.fleet.source or "the fleet file", found)))
        ok = [link for link in up if not link.problems]
        for link in ok:
            write_params(link, wanted[link.drone.id])
        deadline = time.monotonic() + PARAMS_CONFIRM_TIMEOUT_S
        for link in ok:
            link.confirmed.wait(max(0.0, deadline - time.monotonic()))
            link.problems = read_back_problems(link, param_table(link.cf))
        unconfirmed = [f"{k.drone.id}: {p}" for k in ok for p in k.problems]
        if unconfirmed and require_all:  # the firmware's doing, or its link's: one line per drone
            raise FleetError("\n".join(unconfirmed))
        for link in up:  # a preflight reads the battery of a drone whose parameters it could not write, too
            start_status_log(link)

    @staticmethod
    def _say_protocols(up: list[Link]) -> None:
        """What an older firmware cannot do, one line for the drones that share it."""
        by_protocol: dict[int, list[str]] = {}
        for link in up:
            by_protocol.setdefault(link.protocol or 0, []).append(link.drone.id)
        for protocol, ids in by_protocol.items():
            for note in protocol_notes(", ".join(ids), protocol):
                log.warning("%s", note)
        missing = [k.drone.id for k in up if not k.has_supervisor]
        if missing:
            log.warning("%s: the firmware has no log variable supervisor.info: arming and lock state unknown, "
                        "take-off without waiting to be armed", ", ".join(missing))
        unmonitored = [k.drone.id for k in up if not k.drone.battery_monitored]
        if unmonitored:
            log.warning("%s: no battery monitor (the fleet file's battery.monitored: false): no battery checks",
                        ", ".join(unmonitored))

    def _start_broadcasts(self) -> None:
        """A broadcaster per Crazyradio, on its links' channel and rate (cflib's instance of that dongle)."""
        from cflib.crtp.radiodriver import RadioDriver

        for plan in self.plans:
            members = [i for i, k in enumerate(self.links) if k.plan is plan]
            devid, channel, datarate, _, _ = RadioDriver.parse_uri(self.links[members[0]].drone.uri)
            ids = {i: RadioDriver.parse_uri(self.links[i].drone.uri)[3][-1] for i in members}
            posed = {i for i in members if self.links[i].drone.id in plan.posed}
            self.broadcasters.append((Broadcaster(devid, channel, datarate, ids, plan.pose_hz, posed), plan))

    def _wire(self, link: Link) -> None:
        cf = link.cf

        def connected(_uri: str) -> None:
            link.timeline.connected_s = time.monotonic()
            link.connected.set()

        def failed(_uri: str, message: str) -> None:
            link.failed = str(message).splitlines()[0][:200] if message else "connection failed"
            link.connected.set()

        def lost(_uri: str, message: str) -> None:
            link.lost = True
            log.warning("%s: link lost (%s)", link.drone.id, str(message).splitlines()[0][:200] if message else "")

        def quality(percent: float) -> None:  # radio links only: UDP has no acks to count
            link.quality = min(max(float(percent) / 100.0, 0.0), 1.0)

        def latency(milliseconds: float) -> None:
            link.latency_s = min(max(float(milliseconds) / 1000.0, 0.0), 10.0)

        cf.link_statistics.link_quality_updated.add_callback(quality)
        cf.link_statistics.latency.latency_updated.add_callback(latency)
        cf.fully_connected.add_callback(connected)
        cf.connection_failed.add_callback(failed)
        cf.connection_lost.add_callback(lost)

    # ---- DroneBackend ----


    def _usable(self, link: Link) -> bool:
        return not link.lost and link.state != EMERGENCY

    @staticmethod
    def _send(link: Link, send: Callable[[], object]) -> None:
        """A command for ``link``: queued in order on its writer, never waiting on the radio here."""
        assert link.writer is not None
        link.writer.command(send)

    def _stop_streaming(self, link: Link) -> None:
        if link.streaming:
            self._send(link, link.cf.commander.send_notify_setpoint_stop)
            link.streaming = False
        link.reference = None

    def command(self, name: str, idx: Sequence[int], reason: str = "") -> None:
        """Each drone's own command on its link; for every drone of a Crazyradio at once, broadcast too."""
        moved: set[str] = set()  # the drones this command takes off or lands now
        for link in (self.links[int(i)] for i in idx):
            if not self._usable(link):
                continue
            if name == MissionCommand.TAKEOFF and link.state == LANDED:
                refusal = self._takeoff_refusal(link)
                if refusal:
                    link.reason = f"{SAFETY_REASON_PREFIX}{refusal}, take-off refused"
                    continue
                if link.armed:
                    self._take_off(link, reason)
                    moved.add(link.drone.id)
                elif link.arm_deadline_s is None:  # a drone that must be armed first: take off once it is
                    self._send(link, lambda cf=link.cf: cf.supervisor.send_arming_request(True))
                    link.arm_deadline_s, link.takeoff_reason = self.now_s + ARM_TIMEOUT_S, reason
                    log.info("%s: arming before take-off", link.drone.id)
            elif name == MissionCommand.LAND and link.arm_deadline_s is not None:
                link.arm_deadline_s = None  # the take-off waiting for arming is called off
            elif name == MissionCommand.LAND and link.state in (TAKING_OFF, FLYING):
                self._stop_streaming(link)
                duration = self._landing_s
                self._send(link, lambda cf=link.cf, d=duration: cf.high_level_commander.land(0.0, d))
                link.state, link.reason, link.phase_ends_s = LANDING, reason, self.now_s + duration + 0.5
                moved.add(link.drone.id)
            elif name == MissionCommand.ESTOP:
                for _ in range(ESTOP_REPEATS):
                    self._send(link, link.cf.supervisor.send_emergency_stop)
                link.state, link.reason, link.streaming = EMERGENCY, reason or "emergency stop", False
                link.arm_deadline_s = None
        if name == MissionCommand.ESTOP:
            self._broadcast({self.links[int(i)].drone.id for i in idx}, Broadcaster.emergency_stop, "emergency stop")
        elif name == MissionCommand.TAKEOFF:
            packets = takeoff_packets(self.altitude, self._takeoff_s)
            self._broadcast(moved, lambda b: b.command(packets), "take-off")
        elif name == MissionCommand.LAND:
            packets = landing_packets(self._landing_s)
            self._broadcast(moved, lambda b: b.command(packets), "landing")

    def _takeoff_refusal(self, link: Link) -> str:
        """Why ``link``'s drone may not take off now (empty: it may): an unknown battery is not a low one."""
        if link.unheard:
            return link.unheard
        if not link.estimator_reset:
            return "no mocap pose yet"
        now = time.monotonic()
        reading = "battery" if link.drone.battery_monitored else "status"  # unmonitored: supervisor state only
        if link.reading_s is None:
            return f"{reading} not read yet"
        if not link.status_fresh(now):
            return f"{reading} reading {link.reading_age_s(now):.1f} s old (link late)"
        if not link.drone.battery_monitored:
            return ""
        warning = link.drone.voltage_warning
        if not link.battery_v >= warning:
            return f"battery {link.battery_v:.2f} V below {warning:.2f} V"
        return ""

    def _broadcast(self, drones: set[str], send: Callable[[Broadcaster], None], what: str) -> None:
        """``send`` on each Crazyradio all of whose drones are in ``drones``, repeated, ahead of its poses: it
        reaches them however busy their links are, and at once. Never on a channel another dongle's drones
        share (they would hear it too). Each drone's own command goes on its link all the same: a broadcast is
        never acked, and one that missed a drone must not leave it behind."""
        whole = whole_dongles([plan for _, plan in self.broadcasters], drones, self.shared_channels)
        for broadcaster, plan in self.broadcasters:
            if plan in whole:
                send(broadcaster)
                log.log(logging.WARNING if what == "emergency stop" else logging.INFO,
                        "%s: %s broadcast to its %d drones", plan.dongle, what, len(plan.drones))

    @property
    def _takeoff_s(self) -> float:
        return max(1.5 * self.altitude / TAKEOFF_SPEED_MPS, 1.0)  # as the simulator climbs

    @property
    def _landing_s(self) -> float:
        return max(1.5 * self.altitude / LAND_SPEED_MPS, 1.0)

    def _take_off(self, link: Link, reason: str) -> None:
        duration = self._takeoff_s
        self._send(link, lambda cf=link.cf, z=self.altitude, d=duration: cf.high_level_commander.takeoff(z, d))
        link.state, link.reason, link.phase_ends_s = TAKING_OFF, reason, self.now_s + duration + 0.5

    def _watch_arming(self, link: Link) -> None:
        if link.arm_deadline_s is None:
            return
        if link.armed and link.state == LANDED:
            link.arm_deadline_s = None
            self._take_off(link, link.takeoff_reason)
        elif self.now_s > link.arm_deadline_s:
            link.arm_deadline_s = None
            link.reason = (f"{SAFETY_REASON_PREFIX}not armed {ARM_TIMEOUT_S:g} s after the arming request, "
                           "take-off refused")
            log.warning("%s: %s", link.drone.id, link.reason)

    def hold(self, i: int, reason: str, at: np.ndarray | None = None) -> None:
        link = self.links[i]
        if link.state == FLYING and self._usable(link):
            here = at if at is not None else (link.reference[0] if link.reference is not None else None)
            if here is not None:
                link.reference, link.fresh_setpoint = (np.asarray(here, dtype=float), np.zeros(3)), True
            link.reason = reason

    def set_setpoints(self, idx: np.ndarray, positions: np.ndarray, velocities: np.ndarray) -> None:
        """Kept per drone and streamed by ``step`` (every tick, so a held drone keeps its hold point)."""
        for i, position, velocity in zip(idx.tolist(), positions, velocities, strict=True):
            link = self.links[i]
            if link.state == FLYING and self._usable(link):
                link.reference, link.fresh_setpoint = (np.array(position, dtype=float), np.array(velocity, float)), True

    def forward_poses(self, idx: np.ndarray, positions: np.ndarray, orientations: np.ndarray) -> None:
        """Forward fresh mocap poses (a Crazyradio's packed in its broadcasts); a drone's first one (mocap is
        live for it) resets its estimator."""
        for broadcaster, _ in self.broadcasters:
            broadcaster.offer(idx, positions, orientations)
        for i, position, orientation in zip(idx.tolist(), positions.tolist(), orientations.tolist(), strict=True):
            link = self.links[i]
            if link.lost:
                continue
            if link.plan is None:  # no broadcast off the radio: one packet each (UDP never waits)
                link.cf.extpos.send_extpose(*position, *orientation)
            if not link.estimator_reset and link.state == LANDED and link.written:
                request_estimator_reset(link)
                log.info("%s: mocap live, estimator reset", link.drone.id)

    def set_reason(self, i: int, reason: str) -> None:
        self.links[i].reason = reason

    def airborne(self) -> np.ndarray:
        return np.array([k.state in (TAKING_OFF, FLYING, LANDING) and not k.lost for k in self.links])

    def step(self, dt: float) -> None:
        self.now_s += dt
        now = time.monotonic()
        for i, link in enumerate(self.links):
            if not link.lost and link.reading_s is not None and now - link.reading_s > LINK_SILENT_S:
                link.lost, link.silent_from = True, (link.state, link.reading_s)
                log.warning("%s: link lost (no status reading for %.1f s)", link.drone.id, now - link.reading_s)
            if link.lost and link.silent_from is not None and link.status_fresh(now):
                self._link_back(i, link, now)
            if link.lost:
                if link.state != EMERGENCY:
                    link.state, link.reason = EMERGENCY, f"{SAFETY_REASON_PREFIX}link lost"
                continue
            self._watch_arming(link)
            if link.state == TAKING_OFF and self.now_s >= link.phase_ends_s:
                link.state = FLYING
            elif link.state == LANDING and self.now_s >= link.phase_ends_s:
                link.state = LANDED
            if link.state == FLYING and link.reference is not None and self._setpoint_due(link):
                position, velocity = link.reference  # streamed on: a held drone keeps its hold point
                assert link.writer is not None
                link.writer.setpoint(lambda cf=link.cf, p=tuple(position), v=tuple(velocity):
                                     cf.commander.send_full_state_setpoint(p, v, (0.0, 0.0, 0.0),
                                                                           IDENTITY_QUATERNION, 0.0, 0.0, 0.0))
                link.streaming, link.fresh_setpoint = True, False
            self._watch_battery(link, now)

    def _link_back(self, i: int, link: Link, now: float) -> None:
        """A link that fell silent is heard again (radio interference, or this process stalled): a drone that was
        up is landed at once, before the firmware's watchdog cuts its motors (2 s without setpoints); one on the
        ground stays there. Given up on instead, the drone would fall."""
        assert link.silent_from is not None
        before, last_heard_s = link.silent_from
        link.lost, link.silent_from = False, None
        gap = f"link back after {now - last_heard_s:.1f} s"
        log.warning("%s: %s", link.drone.id, gap)
        if before in (TAKING_OFF, FLYING, LANDING):
            link.state = FLYING
            self.command(MissionCommand.LAND, [i], f"{SAFETY_REASON_PREFIX}{gap}, landing")
        else:
            link.state, link.reason = before, f"{SAFETY_REASON_PREFIX}{gap}"

    def _setpoint_due(self, link: Link) -> bool:
        """At its dongle's setpoint rate (every step off the radio)."""
        if link.plan is None:
            return True
        period = 1.0 / link.plan.setpoint_hz
        if self.now_s < link.next_setpoint_s - SETPOINT_SLACK * period:  # a step a little early still sends
            return False
        link.next_setpoint_s = max(link.next_setpoint_s + period, self.now_s - period)
        return True

    def _watch_battery(self, link: Link, now: float) -> None:
        """In the air: a fresh reading below the critical voltage for ``CRITICAL_FOR_S`` lands the drone; a reading
        gone stale is a late link (said once), never counted as low or as fine."""
        if link.state not in (TAKING_OFF, FLYING):
            link.low_since_s, link.stale_said = None, False
            return
        if not (link.battery_fresh(now) if link.drone.battery_monitored else link.status_fresh(now)):
            if not link.stale_said:
                link.stale_said = True
                link.reason = (f"{SAFETY_REASON_PREFIX}no status reading for {link.reading_age_s(now):.1f} s (link "
                               "late)" + (": battery unknown" if link.drone.battery_monitored else ""))
                log.warning("%s: %s", link.drone.id, link.reason)
            return
        link.stale_said = False
        if not link.drone.battery_monitored:
            return
        if not link.battery_v < link.drone.voltage_critical:
            link.low_since_s = None
            return
        link.low_since_s = self.now_s if link.low_since_s is None else link.low_since_s
        if self.now_s - link.low_since_s >= CRITICAL_FOR_S:
            self.command(MissionCommand.LAND, [self.index[link.drone.id]],
                         f"{SAFETY_REASON_PREFIX}battery {link.battery_v:.2f} V below "
                         f"{link.drone.voltage_critical:.2f} V for 2 s, landing")

    def estimates(self) -> list[tuple[int, np.ndarray]]:
        """Each drone's position estimate [m, world] read since the last call (cflib's thread sets them)."""
        out = []
        for i, link in enumerate(self.links):
            if link.estimate_new and link.estimate is not None and not link.lost:
                link.estimate_new = False
                out.append((i, link.estimate))
        return out

    def snapshot(self, i: int) -> DroneSnapshot:
        """Its battery is 0 V while there is no fresh reading (none yet, or stale: see ``DroneStatus``)."""
        link = self.links[i]
        battery = link.battery_v if link.battery_fresh(time.monotonic()) else 0.0
        return DroneSnapshot(link.state, min(max(battery, 0.0), 20.0), 0.0 if link.lost else link.quality, link.reason,
                             link.latency_s)

    def states(self) -> list[tuple[str, str]]:
        return [(link.state, link.reason) for link in self.links]

    def not_ready(self) -> list[str]:
        """What each connected drone still waits for (:func:`~services.radio_bridge.cflib_link.waiting_for`); a
        drone whose first reading is overdue is named once, its take-off refused, and no longer waited for."""
        now = time.monotonic()
        waiting = []
        for link in self.links:
            was_unheard = link.unheard
            why = waiting_for(link, now)
            if why:
                waiting.append(f"{link.drone.id}: {why}")
            elif link.unheard and not was_unheard:
                link.reason = f"{SAFETY_REASON_PREFIX}{link.unheard}"
                log.warning("%s: %s", link.drone.id, link.unheard)
        if not waiting and not self._ready_said:
            self._ready_said = True
            log.info("%s", ready_summary(self.links))
        return waiting

    def wait_first_readings(self) -> None:
        """Wait until every drone's status log has delivered its first reading, each up to
        ``FIRST_READING_TIMEOUT_S`` after its block started, all at once (``swarmpath check``)."""
        for link in self.links:
            started = link.timeline.log_started_s
            if started is not None:
                link.heard.wait(max(0.0, started + FIRST_READING_TIMEOUT_S - time.monotonic()))
        self.not_ready()

    def preflight(self) -> list[Preflight]:
        """Per drone, what its link says before a flight (``swarmpath check``): connected, what its firmware
        cannot take, its first status reading, battery against its warning voltage, link, supervisor state."""
        self.wait_first_readings()
        self.step(0.0)  # notices links silent since they connected
        now = time.monotonic()
        report = []
        for i, link in enumerate(self.links):
            d, snap = link.drone, self.snapshot(i)
            bits = link.supervisor
            problems = [f"not connected ({link.failed or 'link silent'})"] if link.lost else []
            problems += link.problems
            if link.unheard:
                problems.append(link.unheard)
            elif not link.lost and not link.problems and link.reading_s is None:
                problems.append("status not read")
            elif not link.lost and not link.problems and link.drone.battery_monitored:
                if not link.battery_fresh(now):
                    problems.append("battery not read" if link.reading_s is None else
                                    f"battery reading {link.reading_age_s(now):.1f} s old (link late)")
                elif not link.battery_v >= d.voltage_warning:
                    problems.append(f"battery {link.battery_v:.2f} V below {d.voltage_warning:.2f} V")
            problems += [f"supervisor: {SUPERVISOR_BITS[b]}{SUPERVISOR_ADVICE.get(b, '')}" for b in BAD_SUPERVISOR_BITS
                         if bits is not None and bits >> b & 1]
            fresh = link.battery_fresh(now)
            report.append(Preflight(
                d.id, d.uri, not link.lost, round(link.battery_v, 3) if fresh else None,
                snap.link_quality, round(snap.link_latency_s, 4),
                tuple(name for bit, name in SUPERVISOR_BITS.items() if bits is not None and bits >> bit & 1),
                tuple(problems)))
        return report

    def close(self) -> None:
        """Queued commands out first (a landing, an emergency stop), then the broadcasts, then the links."""
        for link in self.links:
            if link.writer is not None:
                link.writer.close()
                if link.writer.replaced:
                    log.info("%s: %d setpoints sent, %d replaced by a newer one before the link took them",
                             link.drone.id, link.writer.sent, link.writer.replaced)
        for broadcaster, plan in self.broadcasters:
            broadcaster.close()
            log.info("%s: %d broadcast frames, %d packets%s", plan.dongle, broadcaster.frames, broadcaster.packets,
                     f"; {broadcaster.left_out} positions out of int16 mm range left out" if broadcaster.left_out
                     else "")
        self._wait_supervisors_landed()
        for link in self.links:
            try:
                link.cf.close_link()
            except Exception:  # a link already gone
                pass

    def _wait_supervisors_landed(self) -> None:
        """Before the links close: a landed drone whose supervisor still counts it flying (for 2 s after its
        motors stop) is waited for, up to ``SUPERVISOR_SETTLE_S``. cflib's close sends a last zero setpoint; its
        watchdog then fires while the supervisor says flying, and the firmware locks until it is restarted
        (measured against the real firmware: docs/hardware.md, "Against the real firmware")."""
        deadline = time.monotonic() + SUPERVISOR_SETTLE_S
        waiting = [k for k in self.links if not k.lost and k.state == LANDED and k.supervisor_flying]
        if waiting:
            log.info("%s: waiting for the supervisor to see the drone landed before closing the link",
                     ", ".join(k.drone.id for k in waiting))
        while waiting and time.monotonic() < deadline:
            time.sleep(SUPERVISOR_POLL_S)
            waiting = [k for k in waiting if not k.lost and k.supervisor_flying]
        if waiting:
            log.warning("%s: the supervisor still counts it flying; closing the link may lock it (restart it then)",
                        ", ".join(k.drone.id for k in waiting))


def fleet_plans(fleet: Fleet) -> list[DonglePlan]:
    """Each Crazyradio's plan for ``fleet``'s drones."""
    return plan_radios({d.id: d.uri for d in fleet.drones}, posed=fleet.posed)


def make_cflib_backend(scenario: Scenario, options: BackendOptions) -> CflibBackend:
    """``--backend cflib --crazyflies FILE [--force]``: the fleet file checked, the radio budget printed."""
    if not options.crazyflies:
        raise ValueError("--backend cflib needs --crazyflies FILE (Crazyswarm2's crazyflies.yaml shape)")
    fleet = load_fleet(options.crazyflies, scenario)
    if fleet.unused:
        log.warning("%s: %s", options.crazyflies, fleet.unused_line())
    every_plan = fleet_plans(fleet)
    channels = Counter(p.channel for p in every_plan)
    shared = frozenset(channel for channel, dongles in channels.items() if dongles > 1)
    plans = every_plan
    if options.dongle:  # each dongle's plan is its own drones' alone
        fleet = fleet.on_dongle(options.dongle)
        plans = [p for p in every_plan if p.dongle == options.dongle]
    if plans:
        log.info("radio budget:\n%s", format_plans(plans))
    over = [p for p in plans if not p.fits]
    if over and not options.force:
        raise ValueError(f"{', '.join(p.dongle for p in over)} over its radio budget "
                         f"({format_plans(over).splitlines()[0]}); add a Crazyradio or pass --force")
    return CflibBackend(fleet, scenario.altitude, plans=plans, shared_channels=shared)


def _flat(params: dict[str, dict[str, float]]) -> dict[str, float]:
    """``{group: {name: value}}`` as ``{"group.name": value}``, as cflib names parameters."""
    return {f"{group}.{name}": value for group, values in params.items() for name, value in values.items()}


def _rate_limited(uri: str, plan: DonglePlan | None) -> str:
    """``uri`` with cflib's ``rate_limit`` at its dongle's link rate (a lab's own ``rate_limit`` is kept)."""
    if plan is None or "rate_limit=" in uri:
        return uri
    return f"{uri}{'&' if '?' in uri else '?'}rate_limit={round(plan.rate_limit_hz)}"
