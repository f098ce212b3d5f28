"""The service runtime every SwarmPath process uses.

``run_service`` parses nothing itself: a service's ``__main__`` parses its flags with
:func:`service_parser` and hands the result here. The runtime then

1. opens the Zenoh session (``with zenoh.open(conf)``),
2. lets the node declare its subscribers and publishers,
3. serves ``{ns}/svc/{service}/{instance}/status`` with the counters,
4. declares the liveliness token ``{ns}/alive/{service}/{instance}`` *last*: it is the ready signal
   (a node that must wait for something first, the radio bridge for its drones, says so with
   ``defers_ready = True`` and calls :meth:`ServiceContext.declare_ready` itself),
5. runs the node's loop until SIGINT or SIGTERM, then undeclares, closes and returns 0; if undeclaring,
   closing and exiting take over ``SHUTDOWN_LIMIT_S``, every thread's stack goes to stderr and the process
   exits with code 1 (a service that will not stop says where it hangs, and is never left running).

Zenoh callbacks only copy the payload into a :class:`Mailbox` (keep-latest per key, or a
bounded FIFO); decoding and all work happen on the service's own thread.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import faulthandler
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

import zenoh

from shared import messages as m
from shared.argparsing import OneLineParser
from shared.clock import wall_ns
from shared.freshness import FreshnessRule, PoleReports, SenderClocks
from shared.keys import Keys, Topic
from shared.latency import InputMeter
from shared.realtime import MODES, REALTIME_ENV, SAID_ENV, raise_priority
from shared.scenario import Scenario, ScenarioError, load_scenario
from shared.zenoh_config import ZenohConfigError, add_zenoh_args, config_from_args, open_session

log = logging.getLogger("swarmpath.runtime")

M = TypeVar("M", bound=m.Message)
E = TypeVar("E")


@dataclass
class Counters:
    """What a service reports on its status queryable. Incremented from one thread each."""

    msgs_in: int = 0
    msgs_out: int = 0
    bad_inputs: int = 0
    stale_inputs: int = 0
    dropped_inputs: int = 0
    loop_overruns: int = 0
    started: float = field(default_factory=time.monotonic)

    def status(self, service: str, instance: str, seq: int) -> m.ServiceStatus:
        return m.ServiceStatus(
            stamp_ns=wall_ns(), seq=seq, service=service, instance=instance, msgs_in=self.msgs_in,
            msgs_out=self.msgs_out, bad_inputs=self.bad_inputs, stale_inputs=self.stale_inputs,
            dropped_inputs=self.dropped_inputs, loop_overruns=self.loop_overruns,
            uptime_s=time.monotonic() - self.started, waiting_for="", clock_skew_s=0.0, input_topics=(),
            latency_p50_s=(), latency_max_s=(), latency_p99_s=(), late_inputs=(), lost_inputs=(), gap_max_s=(),
        )


class RateLimitedLog:
    """Logs at most one line per ``period_s`` per reason, with a count of what it held back."""

    def __init__(self, logger: logging.Logger, period_s: float = 2.0) -> None:
        self._log, self._period = logger, period_s
        self._last: dict[str, float] = {}
        self._held: collections.Counter[str] = collections.Counter()

    def warning(self, reason: str, detail: str) -> None:
        now = time.monotonic()
        if now - self._last.get(reason, -1e9) < self._period:
            self._held[reason] += 1
            return
        held = self._held.pop(reason, 0)
        self._last[reason] = now
        self._log.warning("%s: %s%s", reason, detail, f" (+{held} more since last report)" if held else "")


MAILBOX_MAX_BYTES = 8 * 1024 * 1024
"""Most payload bytes a mailbox holds at once; past it new samples are dropped and counted."""
MAILBOX_MAX_QUEUED = 1000
"""Most samples in a mailbox's ordered queue; past it the oldest is dropped and counted."""
MAILBOX_MAX_KEYS = 4096
"""Most distinct keep-latest keys a mailbox holds (forged ids on ``drone/*/...`` cannot grow it further)."""


class Mailbox:
    """Hands Zenoh samples to the service thread. Safe to feed from Zenoh callbacks.

    ``latest`` keys keep only their newest payload (poses); ``queued`` keys keep every payload up to
    ``MAILBOX_MAX_QUEUED`` (leader ticks, commands), dropping the oldest. A payload longer than its
    subscription allows is refused before it is copied (``oversize``); the mailbox never holds more
    than ``MAILBOX_MAX_BYTES`` or ``MAILBOX_MAX_KEYS`` latest keys (``overflow`` counts what it dropped).
    """

    def __init__(self, max_bytes: int = MAILBOX_MAX_BYTES, max_queued: int = MAILBOX_MAX_QUEUED,
                 max_keys: int = MAILBOX_MAX_KEYS) -> None:
        self._lock = threading.Lock()
        self._latest: dict[str, bytes] = {}
        self._arrived: dict[str, tuple[int, int]] = {}
        """Per latest key: when its payload arrived [ns, wall clock] and how many it replaced unread."""
        self._queue: collections.deque[tuple[str, bytes]] = collections.deque()
        self._queue_arrived: collections.deque[int] = collections.deque()
        self._max_bytes, self._maxlen, self._max_keys = max_bytes, max_queued, max_keys
        self._bytes = 0
        self.overflow = 0
        self.oversize = 0
        self.arrived = threading.Event()
        """Set when anything arrives; cleared by :meth:`take`."""
        self.queued_arrived = threading.Event()
        """Set when a queued payload arrives (a node paced by its queued input waits on this one)."""

    def _fits(self, sample: zenoh.Sample, max_payload: int) -> bool:
        if len(sample.payload) > max_payload:
            self.oversize += 1  # only ever incremented here, on Zenoh's callback thread
            return False
        return True

    def put_latest(self, sample: zenoh.Sample, max_payload: int = m.DEFAULT_MAX_BYTES) -> None:
        if not self._fits(sample, max_payload):
            return
        arrival = wall_ns()
        payload = sample.payload.to_bytes()
        key = str(sample.key_expr)
        with self._lock:
            old = self._latest.get(key)
            held = self._bytes - (len(old) if old is not None else 0) + len(payload)
            if held > self._max_bytes or (old is None and len(self._latest) >= self._max_keys):
                self.overflow += 1
                return
            self._latest[key] = payload
            self._arrived[key] = (arrival, 0 if old is None else self._arrived[key][1] + 1)
            self._bytes = held
        self.arrived.set()

    def put_queued(self, sample: zenoh.Sample, max_payload: int = m.DEFAULT_MAX_BYTES) -> None:
        if not self._fits(sample, max_payload):
            return
        arrival = wall_ns()
        payload = sample.payload.to_bytes()
        with self._lock:
            while self._queue and (len(self._queue) >= self._maxlen or self._bytes + len(payload) > self._max_bytes):
                self._bytes -= len(self._queue.popleft()[1])
                self._queue_arrived.popleft()
                self.overflow += 1
            if self._bytes + len(payload) > self._max_bytes:
                self.overflow += 1
                return
            self._queue.append((str(sample.key_expr), payload))
            self._queue_arrived.append(arrival)
            self._bytes += len(payload)
        self.queued_arrived.set()
        self.arrived.set()

    def take(self) -> tuple[dict[str, bytes], list[tuple[str, bytes]]]:
        """Everything that arrived since the last call: newest payload per latest-key, and the queue."""
        latest, queued, _, _ = self.take_timed()
        return latest, queued

    def take_timed(self) -> tuple[dict[str, bytes], list[tuple[str, bytes]], dict[str, tuple[int, int]], list[int]]:
        """:meth:`take`, with per latest key (arrival [ns, wall clock], payloads it replaced unread) and each
        queued payload's arrival [ns]: what :class:`shared.latency.InputMeter` needs."""
        with self._lock:
            self.arrived.clear()
            self.queued_arrived.clear()
            latest, self._latest = self._latest, {}
            arrived, self._arrived = self._arrived, {}
            queued = list(self._queue)
            queue_arrived = list(self._queue_arrived)
            self._queue.clear()
            self._queue_arrived.clear()
            self._bytes = 0
        return latest, queued, arrived, queue_arrived


class Outlet:
    """A declared publisher that encodes messages, numbers them and counts them."""

    def __init__(self, publisher: zenoh.Publisher, counters: Counters) -> None:
        self._pub, self._counters, self._seq = publisher, counters, 0

    def publish(self, cls: type[M], stamp_ns: int, **fields: object) -> M:
        msg = cls(stamp_ns=stamp_ns, seq=self._seq, **fields)
        self._pub.put(m.encode(msg))
        self._seq += 1
        self._counters.msgs_out += 1
        return msg


class ServiceContext:
    """What a node gets: the session, its keys, counters, a mailbox and the stop event."""

    def __init__(self, name: str, instance: str, session: zenoh.Session, keys: Keys,
                 scenario: Scenario | None, stop: StopSignal) -> None:
        self.name, self.instance, self.session, self.keys = name, instance, session, keys
        self.scenario = scenario
        self.stop = stop
        self.counters = Counters()
        self.mailbox = Mailbox()
        self.log = logging.getLogger(f"swarmpath.{name}")
        self._bad_log = RateLimitedLog(self.log)
        self._declared: list[object] = []
        self._token: object | None = None
        self.clocks = SenderClocks()
        """How far each key's sender clock is from ours: stamps are judged after that correction."""
        self.meter: InputMeter | None = None
        """Latency, late and lost of the inputs this service measures (:meth:`measure`), in its status."""
        self.waiting_for = ""
        """Why a service that defers its readiness is not ready yet (its node says), in its status."""

    def declare_ready(self) -> None:
        """Declare this service's liveliness token (once): from now on it counts as ready."""
        if self._token is None:
            self._token = self.track(self.session.liveliness().declare_token(self.keys.alive(self.name,
                                                                                             self.instance)))
            self.log.info("ready: %s/%s on namespace %s", self.name, self.instance, self.keys.ns)

    @property
    def ready(self) -> bool:
        return self._token is not None

    def track(self, entity: E) -> E:
        """Remember a declared Zenoh entity so it is undeclared at shutdown."""
        self._declared.append(entity)
        return entity

    def subscribe(self, topic: Topic, name: str | None = None, keep: str | None = None) -> None:
        """Subscribe to ``topic`` (for every name, or only ``name``), keeping the latest message per key or every
        one in order as the topic table says, or as ``keep`` (``latest``, ``every``) says for a reader that needs
        otherwise (the ROS 2 bridge passes on each mocap frame, and shows only the leader's latest state)."""
        if keep not in (None, "latest", "every"):
            raise ValueError(f"keep={keep!r}: latest or every")
        key_expr = self.keys.every(topic) if name is None else self.keys.of(topic, name)
        latest = topic.latest if keep is None else keep == "latest"
        (self.subscribe_latest if latest else self.subscribe_queued)(key_expr, topic.message)

    def subscribe_latest(self, key_expr: str, *types: type[m.Message]) -> None:
        """Keep only the newest sample per key matching ``key_expr``, which carries ``types``
        (longer payloads than the largest of them allows are refused unread)."""
        limit = max(t.MAX_BYTES for t in types)
        self.track(self.session.declare_subscriber(key_expr, lambda s: self.mailbox.put_latest(s, limit)))

    def subscribe_queued(self, key_expr: str, *types: type[m.Message]) -> None:
        """Keep every sample matching ``key_expr``, which carries ``types``, in order."""
        limit = max(t.MAX_BYTES for t in types)
        self.track(self.session.declare_subscriber(key_expr, lambda s: self.mailbox.put_queued(s, limit)))

    def outlet(self, key: str) -> Outlet:
        return Outlet(self.track(self.session.declare_publisher(key)), self.counters)

    def decode(self, cls: type[M], payload: bytes, key: str) -> M | None:
        """Decode a payload; a bad one is counted, logged (rate-limited) and dropped."""
        try:
            msg = m.decode(cls, payload)
        except m.DecodeError as exc:
            self.counters.bad_inputs += 1
            self._bad_log.warning(f"dropped bad {cls.TYPE} on {key[:120]}", str(exc))
            return None
        self.counters.msgs_in += 1
        return msg

    def decode_fresh(self, cls: type[M], payload: bytes, key: str, rule: FreshnessRule, now_ns: int) -> M | None:
        """:meth:`decode`, then drop (counted, logged) a message whose stamp ``rule`` refuses at ``now_ns``."""
        msg = self.decode(cls, payload, key)
        if msg is None:
            return None
        problem = rule.problem(msg.stamp_ns + self.skew_ns(key, msg.stamp_ns, now_ns), now_ns)
        if problem is not None:
            self.drop_stale(cls.TYPE, key, problem)
            return None
        return msg

    def measure(self, *topics: str) -> InputMeter:
        """Measure the timeliness of these input topics (:mod:`shared.latency`) and report it in the status."""
        self.meter = InputMeter(topics)
        return self.meter

    def observe(self, topic: str, key: str, msg: m.Message, arrival: tuple[int, int] | int) -> None:
        """Feed :attr:`meter` one accepted message: ``arrival`` is the inbox's (arrival [ns], replaced unread)
        for a latest key, or the arrival [ns] of a queued message."""
        if self.meter is None:
            return
        arrived, superseded = (arrival, 0) if isinstance(arrival, int) else arrival
        self.meter.observe(topic, key, msg.seq, msg.stamp_ns, arrived, superseded)

    def skew_ns(self, key: str, stamp_ns: int, now_ns: int) -> int:
        """What to add to a stamp on ``key`` to put it on this clock (:class:`~shared.freshness.SenderClocks`)."""
        return self.clocks.skew_ns(key, stamp_ns, now_ns)

    def drop_bad(self, what: str, where: str, reason: str, count: int = 1) -> None:
        """Count ``count`` bad inputs that did not come as a message (a motion-capture system's bodies, say) and
        log them (rate-limited)."""
        self.counters.bad_inputs += count
        self._bad_log.warning(f"dropped {what} from {where[:120]}", reason)

    def believed_pole(self, poles: PoleReports, key: str, payload: bytes,
                      now_ns: int) -> tuple[str, tuple[float, float]] | None:
        """A pole pose on ``key`` to move the pole by: (name, centre [m, world]) if it decodes and ``poles``
        believes it (fresh, newer, no faster than a pole moves); else None, counted and logged."""
        pose = self.decode(m.ObstaclePose, payload, key)
        if pose is None:
            return None
        name, center = self.keys.name_in(key), (pose.position[0], pose.position[1])
        problem = poles.accept(name, center, pose.stamp_ns, now_ns, self.skew_ns(key, pose.stamp_ns, now_ns))
        if problem is not None:
            self.drop_stale("obstacle pose", key, problem)
            return None
        return name, center

    def drop_stale(self, what: str, key: str, reason: str) -> None:
        """Count and log (rate-limited) a valid message not acted on for its stamp or its claim."""
        self.counters.stale_inputs += 1
        self._bad_log.warning(f"dropped {what} on {key[:120]}", reason)

    def status(self, seq: int) -> m.ServiceStatus:
        """The counters as a ``ServiceStatus``, with what the mailbox refused or dropped."""
        status = self.counters.status(self.name, self.instance, seq)
        skews = list(self.clocks.offsets_s().values())
        status = dataclasses.replace(status, waiting_for="" if self.ready else self.waiting_for[:m.MAX_STRING],
                                     bad_inputs=status.bad_inputs + self.mailbox.oversize,
                                     dropped_inputs=status.dropped_inputs + self.mailbox.overflow,
                                     clock_skew_s=max(skews, key=abs, default=0.0))
        if self.meter is None:
            return status
        figures = self.meter.figures(wall_ns())
        column = lambda name: tuple(getattr(f, name) for f in figures.values())  # noqa: E731
        return dataclasses.replace(status, input_topics=tuple(figures), latency_p50_s=column("p50_s"),
                                   latency_p99_s=column("p99_s"), latency_max_s=column("max_s"),
                                   late_inputs=column("late"), lost_inputs=column("lost"),
                                   gap_max_s=column("gap_max_s"))

    def undeclare_all(self) -> None:
        for entity in reversed(self._declared):
            try:
                entity.undeclare()  # type: ignore[attr-defined]
            except Exception:  # already gone with a closing session
                pass
        self._declared.clear()


class Node(Protocol):
    """A service's Zenoh wiring: built from a context (declares), then ``run()`` until stop. Ready once built,
    unless it has ``defers_ready = True`` (then it calls ``ctx.declare_ready()`` when it is)."""

    def run(self) -> None: ...


def service_parser(description: str, scenario_required: bool = True,
                   prog: str | None = None) -> argparse.ArgumentParser:
    """An argument parser with the flags every service shares; ``prog``: its command (``swarmpath-radio``)."""
    parser = OneLineParser(prog=prog, description=description)
    parser.add_argument("--scenario", required=scenario_required, metavar="FILE.yaml",
                        help="scenario file (arena, obstacles, drones, parameters)")
    parser.add_argument("--instance", default="main", help="instance name for liveliness and status")
    parser.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    add_realtime_arg(parser)
    add_zenoh_args(parser)
    return parser


def add_realtime_arg(parser: argparse.ArgumentParser) -> None:
    default = os.environ.get(REALTIME_ENV, "auto")
    parser.add_argument("--realtime", default=default if default in MODES else "auto", choices=MODES,
                        help="auto: a flight-critical service runs SCHED_RR with its memory locked when permitted, "
                             f"else at normal priority, saying so; off: normal priority (default: ${REALTIME_ENV}, "
                             "else auto)")


def enter_realtime(name: str, mode: str) -> None:
    """:func:`shared.realtime.raise_priority`, logged: a WARNING when a flight-critical service cannot (an INFO
    only if ``swarmpath run`` has already said so on the terminal)."""
    result = raise_priority(name, mode)
    quiet = result.priority or result.by_choice or os.environ.get(SAID_ENV)
    (log.info if quiet else log.warning)("%s", result.describe(name))


def setup_logging(level: str) -> None:
    logging.basicConfig(level=level, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")


SHUTDOWN_LIMIT_S = 3.0
"""Time [s] from the node's loop returning to the process's exit (undeclare, close the session, exit);
past it the runtime dumps every thread's stack to stderr and exits with code 1. A node's own stopping work
(the radio bridge landing its drones) is inside its loop, before this starts."""


SIGNAL_CHECK_S = 0.1
"""The longest a wait on the stop signal sleeps at a stretch [s]: a signal that lands on a Zenoh thread runs
its Python handler only once the main thread wakes, so a wait without a time-out would never see it."""


class StopSignal(threading.Event):
    """Set by the first SIGINT or SIGTERM; ``forced`` is set by a second one (stop now, whatever is left).
    ``wait`` wakes every ``SIGNAL_CHECK_S`` on its own, so even a node that waits with no time-out stops."""

    def __init__(self) -> None:
        super().__init__()
        self.forced = threading.Event()

    def wait(self, timeout: float | None = None) -> bool:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = SIGNAL_CHECK_S if deadline is None else min(SIGNAL_CHECK_S, deadline - time.monotonic())
            if left <= 0:
                return self.is_set()
            if super().wait(left):
                return True


def stop_on_signals(name: str) -> StopSignal:
    """A :class:`StopSignal` set by SIGINT or SIGTERM."""
    stop = StopSignal()

    def on_signal(signum: int, _frame: object) -> None:
        if stop.is_set():
            log.warning("%s: signal %d again, stopping now", name, signum)
            stop.forced.set()
        else:
            log.info("%s: signal %d, stopping", name, signum)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    return stop


def run_service(name: str, args: argparse.Namespace, make_node: Callable[[ServiceContext], Node]) -> int:
    """Run a service to completion; returns the process exit code."""
    setup_logging(args.log_level)
    try:
        scenario = load_scenario(args.scenario) if getattr(args, "scenario", None) else None
        keys = Keys(args.namespace)
        conf = config_from_args(args)
    except (ScenarioError, ZenohConfigError, ValueError) as exc:
        print(f"swarmpath-{name}: {exc}", file=sys.stderr)
        return 2

    stop = stop_on_signals(name)
    enter_realtime(name, getattr(args, "realtime", "auto"))  # before the session: its threads inherit the class
    session = open_session(conf, f"swarmpath-{name}")
    if session is None:
        return 1
    with session:
        ctx = ServiceContext(name, args.instance, session, keys, scenario, stop)
        try:
            node = make_node(ctx)
        except ValueError as exc:  # what it was given cannot be run: one line per problem
            for line in str(exc).splitlines() or [type(exc).__name__]:
                print(f"swarmpath-{name}: {line}", file=sys.stderr)
            return 2
        status_thread = _serve_status(ctx)
        if not getattr(node, "defers_ready", False):
            ctx.declare_ready()
        try:
            node.run()
        finally:
            stop.set()
            faulthandler.dump_traceback_later(SHUTDOWN_LIMIT_S, exit=True)
            ctx.undeclare_all()  # the liveliness token first: it was declared last
            status_thread.join(timeout=0.5)
    ctx.log.info("stopped")
    return 0


def _serve_status(ctx: ServiceContext) -> threading.Thread:
    """Answer status queries on a thread of our own (never inside a Zenoh callback)."""
    key = ctx.keys.svc_status(ctx.name, ctx.instance)
    queryable = ctx.track(ctx.session.declare_queryable(key))

    def serve() -> None:
        seq = 0
        for query in queryable:  # ends when the queryable is undeclared
            status = ctx.status(seq)
            query.reply(key, m.encode(status))
            seq += 1

    thread = threading.Thread(target=serve, name=f"{ctx.name}-status", daemon=True)
    thread.start()
    return thread


class RateLoop:
    """A fixed-rate loop on the monotonic clock that counts overruns and wakes on stop."""

    def __init__(self, rate_hz: float, ctx: ServiceContext) -> None:
        self.period = 1.0 / rate_hz
        self._ctx = ctx
        self._next = time.monotonic()

    def sleep(self, until: threading.Event | None = None) -> bool:
        """Wait for the next tick; False once ``until`` (default: the service's stop event) is set."""
        until = until if until is not None else self._ctx.stop
        self._next += self.period
        delay = self._next - time.monotonic()
        if delay < 0:
            self._ctx.counters.loop_overruns += 1
            if delay < -5 * self.period:  # far behind: resynchronise instead of bursting
                self._next = time.monotonic()
            return not until.is_set()
        return not until.wait(delay)
