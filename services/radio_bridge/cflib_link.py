"""One Crazyflie's link through cflib, from connection to ready: what it says, and the steps that bring it up.

*Ready means heard.* A drone is ready once, in this order: its link is connected (cflib has its log and
parameter tables, from the cache or downloaded); every parameter the fleet file names and SwarmPath's own
were found in its firmware's table with a value its type holds (:mod:`~services.radio_bridge.firmware`),
written, and read back equal; its status log block (battery, supervisor state) is started; its estimator
was reset at its first mocap pose and the firmware confirmed it; and a status reading has arrived since. A
log block's first packet comes a period after it starts (over a shared radio, when the dongle next polls
that link), so the bridge waits for it, up to ``FIRST_READING_TIMEOUT_S`` per drone, every drone at once.
Each step's time is kept (:class:`Timeline`) and logged once the drone is ready.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from services.radio_bridge.cflib_radio import LinkWriter
from services.radio_bridge.crazyflies import Drone
from services.radio_bridge.firmware import (
    BATTERY_VARIABLE,
    STATUS_VARIABLES,
    FirmwareProblem,
    ParamEntry,
    check_log_variables,
    check_params,
    read_back_matches,
)
from services.radio_bridge.radio_plan import DonglePlan
from shared.messages import DroneState

log = logging.getLogger("swarmpath.radio.cflib")

STATUS_PERIOD_MS = 100
"""The status log block's period [ms]: battery and supervisor state at 10 Hz."""
FIRST_READING_TIMEOUT_S = 2.0
"""How long a drone's first status reading may take after its log block started [s]: 20 periods, enough for a
busy shared radio (measured: docs/hardware.md)."""
STALE_READING_S = 0.5
"""A status reading older than this (5 periods) is no reading: the battery is unknown, the link is late [s]."""
PARAMS_CONFIRM_TIMEOUT_S = 10.0
"""How long writing and reading back a drone's parameters may take [s] (each is one round trip on its link)."""
RESET_PARAM = "kalman.resetEstimation"
TRIGGER_PARAMS = frozenset({RESET_PARAM})
"""Parameters the firmware clears once it has acted on them: their read-back is not compared."""
ARMED_BIT = 1
FLYING_BIT = 4
"""``supervisor.info``'s bits: armed; flying (which stays set for 2 s after the motors stop, the firmware's
hysteresis)."""
"""``supervisor.info`` bit: the drone is armed (bit 0: can be armed; bit 3: can fly)."""
READ_BACK_SHOWN = 3
"""Parameters read back wrong that a problem names (the rest counted)."""
LANDED = DroneState.LANDED
ESTIMATE_VARIABLES = ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z")
"""The drone's own position estimate [m, world], logged in the status block when its firmware has it."""


@dataclass
class Timeline:
    """When each step of bringing a link up happened [s, monotonic] (None: not yet)."""

    opened_s: float = 0.0
    connected_s: float | None = None
    toc_from_cache: list[bool] = field(default_factory=list)
    """Per table cflib looked up (log, parameters): whether its cache had it."""
    params_written_s: float | None = None
    params_confirmed_s: float | None = None
    log_started_s: float | None = None
    first_reading_s: float | None = None
    reset_requested_s: float | None = None
    reset_confirmed_s: float | None = None
    ready_s: float | None = None

    def cache_word(self) -> str:
        if not self.toc_from_cache:
            return "TOC: unknown"
        return "TOC from cache" if all(self.toc_from_cache) else "TOC downloaded"

    def line(self, drone_id: str, params: int) -> str:
        """``cf1 ready: connected in 1.92 s (TOC downloaded), 17 parameters written and read back in 0.21 s, ...``."""
        def took(start: float | None, end: float | None) -> str:
            return f"{end - start:.2f} s" if start is not None and end is not None else "-"
        return (f"{drone_id} ready: connected in {took(self.opened_s, self.connected_s)} ({self.cache_word()}), "
                f"{params} parameters written and read back in {took(self.params_written_s, self.params_confirmed_s)}"
                f", first status reading {took(self.log_started_s, self.first_reading_s)} after its log block "
                f"started, estimator reset confirmed in {took(self.reset_requested_s, self.reset_confirmed_s)}")


@dataclass
class Link:
    """One Crazyflie: its cflib object, its state as we command it, and what its log says."""

    drone: Drone
    cf: object
    state: str = LANDED
    reason: str = ""
    battery_v: float = float("nan")
    silent_from: tuple[DroneState, float] | None = None
    """Set when the bridge called the link lost for silence: the drone's state then, and when it was last heard
    [s, monotonic] (a link lost by cflib's own error is never back)."""
    estimate: np.ndarray | None = None
    """Its estimator's position [m, world] at the last status reading (None: its firmware does not log it)."""
    estimate_new: bool = False
    reading_s: float | None = None
    """When the last status reading arrived [s, monotonic] (None: none yet): the link's heartbeat too (UDP and
    broadcasts have no acks)."""
    connected: threading.Event = field(default_factory=threading.Event)
    failed: str | None = None
    lost: bool = False
    problems: list[str] = field(default_factory=list)
    """What its firmware cannot take (``swarmpath check`` lists these; a flight refuses the fleet)."""
    unheard: str = ""
    """Set when no status reading came in time: why (its take-off is refused with it)."""
    protocol: int | None = None
    """The CRTP protocol version its firmware speaks."""
    has_supervisor: bool = True
    """Whether its firmware logs ``supervisor.info`` (else its arming state is unknown, and not waited for)."""
    streaming: bool = False
    reference: tuple[np.ndarray, np.ndarray] | None = None
    fresh_setpoint: bool = False
    phase_ends_s: float = 0.0
    low_since_s: float | None = None
    stale_said: bool = False
    estimator_reset: bool = False
    quality: float = 1.0
    """The radio's link quality [0..1] from cflib's link statistics (stays 1 on links without acks)."""
    supervisor: int | None = None
    """The supervisor's state bits (``supervisor.info``: can be armed, is armed, ..., tumbled, locked)."""
    latency_s: float = 0.0
    """The link's round trip, 95th percentile of cflib's pings [s] (0 until the first answer)."""
    writer: LinkWriter | None = None
    """Sends this link's packets off the bridge's loop."""
    plan: DonglePlan | None = None
    """Its Crazyradio's plan (None off the radio: setpoints at every step, poses one packet each)."""
    next_setpoint_s: float = 0.0
    arm_deadline_s: float | None = None
    """Set while a take-off waits for the drone to be armed: when it gives up [s, backend clock]."""
    takeoff_reason: str = ""
    timeline: Timeline = field(default_factory=Timeline)
    written: dict[str, float] = field(default_factory=dict)
    """The parameters written at bring-up, ``group.name``: value."""
    updates: dict[str, list[str]] = field(default_factory=dict)
    """What the firmware reported of each written parameter since: the write's echo, then the read's answer."""
    confirmed: threading.Event = field(default_factory=threading.Event)
    heard: threading.Event = field(default_factory=threading.Event)

    @property
    def supervisor_flying(self) -> bool:
        """Whether its supervisor still counts it flying (None-safe: no supervisor state is not flying)."""
        return self.has_supervisor and self.supervisor is not None and bool(self.supervisor >> FLYING_BIT & 1)

    @property
    def armed(self) -> bool:
        if not self.has_supervisor:
            return True  # a firmware with no supervisor state to log has no arming either
        return self.supervisor is not None and bool(self.supervisor >> ARMED_BIT & 1)

    def reading_age_s(self, now_s: float) -> float:
        """How old its last status reading is [s, monotonic now] (inf: none yet)."""
        return float("inf") if self.reading_s is None else now_s - self.reading_s

    def status_fresh(self, now_s: float) -> bool:
        """Whether its last status reading is recent enough to count (supervisor state, and battery if any)."""
        return self.reading_age_s(now_s) <= STALE_READING_S

    def battery_fresh(self, now_s: float) -> bool:
        return self.status_fresh(now_s) and np.isfinite(self.battery_v)


def watch_toc_cache(link: Link) -> None:
    """Record whether cflib's table cache had this link's tables (its ``TocCache.fetch``: None on a miss)."""
    cache = getattr(link.cf, "_toc_cache", None)
    fetch = getattr(cache, "fetch", None)
    if fetch is None:
        return

    def recorded(crc: int) -> object:
        found = fetch(crc)
        link.timeline.toc_from_cache.append(found is not None)
        return found

    cache.fetch = recorded  # type: ignore[union-attr]


def param_table(cf: object) -> dict[str, ParamEntry]:
    """The firmware's parameter table as cflib fetched it: ``group.name``: type and access."""
    toc = cf.param.toc.toc  # type: ignore[attr-defined]
    return {f"{group}.{name}": ParamEntry(element.ctype, element.access == 1)
            for group, elements in toc.items() for name, element in elements.items()}


def log_table(cf: object) -> list[str]:
    """The firmware's log variables, ``group.name``."""
    toc = cf.log.toc.toc  # type: ignore[attr-defined]
    return [f"{group}.{name}" for group, elements in toc.items() for name in elements]


def firmware_problems(link: Link, wanted: dict[str, float]) -> list[FirmwareProblem]:
    """Everything ``link``'s firmware cannot take of ``wanted`` (and of the estimator reset, and the status
    block's variables), looked up in its own tables; nothing is written."""
    params = param_table(link.cf)
    checked = {**wanted, RESET_PARAM: 1}
    problems = check_params(link.drone.id, checked, link.drone.param_origins, params)
    logged = log_table(link.cf)
    missing_log = check_log_variables(link.drone.id, logged, link.drone.battery_monitored)
    link.has_supervisor = "supervisor.info" in logged
    # a firmware with no supervisor state has no arming either: said at connect, not a problem to fly
    return problems + [p for p in missing_log if p.subject != "supervisor.info"]


def write_params(link: Link, wanted: dict[str, float]) -> None:
    """Queue every parameter's write and then its read on the link's own parameter thread (cflib sends them one
    at a time and waits for each answer); :meth:`Link.confirmed` is set once every answer is in."""
    cf = link.cf
    link.written = dict(wanted)
    link.updates = {name: [] for name in wanted}

    def updated(name: str, value: str) -> None:  # cflib's thread: record only
        seen = link.updates.get(name)
        if seen is None:
            return
        seen.append(value)
        if not link.confirmed.is_set() and all(len(v) >= 2 for v in link.updates.values()):
            link.timeline.params_confirmed_s = time.monotonic()
            link.confirmed.set()
        t = link.timeline
        if name == RESET_PARAM and t.reset_requested_s is not None and t.reset_confirmed_s is None and len(seen) >= 2:
            t.reset_confirmed_s = time.monotonic()  # both writes of the reset echoed

    cf.param.all_update_callback.add_callback(updated)  # type: ignore[attr-defined]
    link.timeline.params_written_s = time.monotonic()
    for name, value in wanted.items():
        cf.param.set_value(name, value)  # type: ignore[attr-defined]
    for name in wanted:
        cf.param.request_param_update(name)  # type: ignore[attr-defined]
    if not wanted:
        link.timeline.params_confirmed_s = link.timeline.params_written_s
        link.confirmed.set()


def read_back_problems(link: Link, entries: dict[str, ParamEntry]) -> list[str]:
    """What the firmware read back differently from what was written (or did not answer for)."""
    if not link.confirmed.is_set():
        missing = [n for n, v in link.updates.items() if len(v) < 2]
        return [f"parameters not confirmed in {PARAMS_CONFIRM_TIMEOUT_S:g} s (no answer for {', '.join(missing[:3])}"
                + (f" and {len(missing) - 3} more" if len(missing) > 3 else "") + ")"]
    differ = [f"{name}: wrote {value:g}, reads {link.updates[name][-1]}" for name, value in link.written.items()
              if name not in TRIGGER_PARAMS and not read_back_matches(value, link.updates[name][-1], entries[name])]
    if not differ:
        return []
    shown = "; ".join(differ[:READ_BACK_SHOWN]) + (f" and {len(differ) - READ_BACK_SHOWN} more"
                                                    if len(differ) > READ_BACK_SHOWN else "")
    return [f"{len(differ)} parameter(s) read back different from what was written: {shown}"]


def start_status_log(link: Link) -> None:
    """The status log block (battery, supervisor state, whichever the firmware has), at ``STATUS_PERIOD_MS``."""
    from cflib.crazyflie.log import LogConfig

    logged = set(log_table(link.cf))
    conf = LogConfig(name="status", period_in_ms=STATUS_PERIOD_MS)
    names = [n for n in STATUS_VARIABLES if n in logged and (link.drone.battery_monitored or n != BATTERY_VARIABLE)]
    for name in names:
        conf.add_variable(name, "float" if name == "pm.vbat" else "uint16_t")
    estimating = all(n in logged for n in ESTIMATE_VARIABLES)  # 12 bytes more: the block still fits one packet
    if estimating:
        for name in ESTIMATE_VARIABLES:
            conf.add_variable(name, "float")

    def on_log(_timestamp: int, data: dict, _conf: object) -> None:  # cflib's thread: record only
        now = time.monotonic()
        if "pm.vbat" in data:
            link.battery_v = float(data["pm.vbat"])
        if "supervisor.info" in data:
            link.supervisor = int(data["supervisor.info"])
        if estimating:
            link.estimate = np.array([float(data[n]) for n in ESTIMATE_VARIABLES])
            link.estimate_new = True
        link.reading_s = now
        if link.timeline.first_reading_s is None:
            link.timeline.first_reading_s = now
            link.heard.set()

    if not names:
        return
    conf.data_received_cb.add_callback(on_log)
    link.cf.log.add_config(conf)  # type: ignore[attr-defined]
    link.timeline.log_started_s = time.monotonic()
    conf.start()


def request_estimator_reset(link: Link) -> None:
    """Reset the estimator (at the drone's first mocap pose); confirmed once the firmware echoes both writes
    (:func:`write_params`'s callback sees them)."""
    link.updates[RESET_PARAM] = []
    link.timeline.reset_requested_s = time.monotonic()
    link.cf.param.set_value(RESET_PARAM, 1)  # type: ignore[attr-defined]
    link.cf.param.set_value(RESET_PARAM, 0)  # type: ignore[attr-defined]
    link.estimator_reset = True


def waiting_for(link: Link, now_s: float) -> str | None:
    """What ``link`` still waits for before it is ready (None: ready, or given up on with a reason); marks a
    drone whose first reading is overdue as unheard, with the reason."""
    t = link.timeline
    if link.lost or link.unheard or link.problems:
        return None
    if t.first_reading_s is None:
        if t.log_started_s is not None and now_s - t.log_started_s > FIRST_READING_TIMEOUT_S:
            link.unheard = (f"no status reading in {FIRST_READING_TIMEOUT_S:.1f} s after its log block started "
                            "(radio busy, or the firmware lacks pm.vbat?)")
            return None
        return "no status reading yet"
    if not link.estimator_reset:
        return "no mocap pose yet"
    if t.reset_confirmed_s is None:
        return "estimator reset not confirmed yet"
    if link.reading_s is None or link.reading_s < t.reset_confirmed_s:
        return "no status reading since its estimator reset"
    if t.ready_s is None:
        t.ready_s = now_s
        log.info("%s", t.line(link.drone.id, len(link.written)))
    return None


def ready_summary(links: list[Link]) -> str:
    """Each step's time over the drones now ready, min-max [s]: ``4 drone(s) ready: connect 1.21-1.38 s (TOC
    from cache), parameters 0.08-0.12 s, first reading 0.10-0.11 s, estimator reset 0.01-0.02 s``."""
    ready = [k.timeline for k in links if k.timeline.ready_s is not None]
    if not ready:
        return "no drone ready"

    def span(pairs: list[tuple[float | None, float | None]]) -> str:
        took = [end - start for start, end in pairs if start is not None and end is not None]
        return f"{min(took):.2f}-{max(took):.2f} s" if took else "-"

    caches = sorted({t.cache_word() for t in ready})
    return (f"{len(ready)} drone(s) ready: connect {span([(t.opened_s, t.connected_s) for t in ready])} "
            f"({', '.join(caches)}), parameters {span([(t.params_written_s, t.params_confirmed_s) for t in ready])}"
            f", first reading {span([(t.log_started_s, t.first_reading_s) for t in ready])}, estimator reset "
            f"{span([(t.reset_requested_s, t.reset_confirmed_s) for t in ready])}, all ready "
            f"{max(t.ready_s for t in ready) - min(t.opened_s for t in ready):.2f} s after the links were opened")
