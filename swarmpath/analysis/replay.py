"""``swarmpath replay FILE.mcap``: publish a recording back onto Zenoh.

    swarmpath replay flight.mcap [--rate R] [--loop] [--start S] [--end S] [--include-control] [--keep-stamps]
                                 [--topics GLOB ...] [--exclude GLOB ...] [--remap OLD=NEW ...] [--namespace NS]

Messages go out with their recorded spacing (log time), scaled by ``--rate`` (0: as fast as
possible). Control topics (``{ns}/cmd``, ``{ns}/drone/*/setpoint``, ``{ns}/follower/*/setpoints``) are
left out unless ``--include-control``: old take-offs and setpoints must not reach a live swarm by accident. Live
services refuse stale stamps, so each message's ``stamp_ns`` is moved onto the replay's clock
(recorded spacing kept, divided by ``--rate``); ``--keep-stamps`` sends the recorded bytes unchanged.
``--start``/``--end`` are seconds from the first message. Topic globs are shell-style over
the whole key (``swarm/drone/*/pose``; ``*`` also crosses ``/``). ``--remap`` replaces a key prefix;
``--namespace`` puts the recording's namespace (stored in it, default ``swarm``) under a new
one. Replaying only ``{ns}/leader/state`` and ``{ns}/drone/*/pose`` into live followers makes them
compute fresh setpoints from a real flight: the way to test a follower change against it.
"""

from __future__ import annotations

import argparse
import dataclasses
import fnmatch
import logging
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from shared import messages as m
from shared.clock import wall_ns
from shared.keys import TOPICS, Keys
from shared.mcap_reader import SCENARIO_METADATA, Record, RecordingError, read_metadata, read_records
from shared.runtime import setup_logging, stop_on_signals
from shared.units import NS_PER_S
from shared.zenoh_config import ZenohConfigError, add_zenoh_args, config_from_args

log = logging.getLogger("swarmpath.analysis.replay")
DISCOVERY_TIMEOUT_S = 5.0


CONTROL_TOPICS = tuple("{ns}/" + t.pattern for t in TOPICS if t.control)
"""Keys that command drones (the topic table's control topics): replayed only with ``--include-control``."""


class RecordingSource:
    """A recording's records, read afresh (streamed, bounded memory) each time it is iterated."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __iter__(self) -> Iterator[Record]:
        return read_records(self.path)


@dataclass
class ReplayPlan:
    """What to send and when: pure (no Zenoh, no clock). ``records`` may be iterated more than once."""

    records: Iterable[Record]
    topics: list[str] = field(default_factory=list)
    exclude: list[str] = field(default_factory=list)
    remap: list[tuple[str, str]] = field(default_factory=list)
    start_s: float = 0.0
    end_s: float | None = None
    include_control: bool = False
    namespace: str = "swarm"
    """The recording's namespace (where its control topics are)."""

    def key(self, topic: str) -> str:
        for old, new in self.remap:
            if topic == old or topic.startswith(old.rstrip("/") + "/"):
                return new + topic[len(old):]
        return topic

    def selected(self, topic: str) -> bool:
        if not self.include_control and any(fnmatch.fnmatchcase(topic, g.format(ns=self.namespace))
                                            for g in CONTROL_TOPICS):
            return False
        if self.topics and not any(fnmatch.fnmatchcase(topic, g) for g in self.topics):
            return False
        return not any(fnmatch.fnmatchcase(topic, g) for g in self.exclude)

    def messages(self) -> Iterator[tuple[float, str, bytes]]:
        """``(offset [s] from the replay's first message, key, bytes)`` in recorded order."""
        for offset, _log_ns, _topic, key, data in self.timed():
            yield offset, key, data

    def timed(self) -> Iterator[tuple[float, int, str, str, bytes]]:
        """``(offset [s] from the replay's first message, recorded log time [ns], recorded topic, key to
        send on, bytes)``."""
        first: int | None = None
        origin = None
        for rec in self.records:
            first = rec.log_time_ns if first is None else first
            t = (rec.log_time_ns - first) / NS_PER_S
            if t < self.start_s or (self.end_s is not None and t > self.end_s) or not self.selected(rec.topic):
                continue
            origin = t if origin is None else origin
            yield t - origin, rec.log_time_ns, rec.topic, self.key(rec.topic), rec.data


class Restamper:
    """Moves a recorded message's ``stamp_ns`` onto the replay's clock: ``origin_ns + (stamp - first log
    time) / rate``, exact integer shifts at rate 1 (so dt between stamps is unchanged to the nanosecond)."""

    def __init__(self, keys: Keys, first_log_ns: int, origin_ns: int, rate: float) -> None:
        self.keys, self.first_log_ns, self.origin_ns = keys, first_log_ns, origin_ns
        self.rate = rate if rate > 0 else 1.0

    def __call__(self, topic: str, data: bytes) -> bytes:
        cls = self.keys.message_type(topic)
        if cls is None:
            return data
        try:
            msg = m.decode(cls, data)
        except m.DecodeError:
            return data  # what was recorded, as it was: live services drop it again
        since = msg.stamp_ns - self.first_log_ns
        moved = since if self.rate == 1.0 else round(since / self.rate)
        return m.encode(dataclasses.replace(msg, stamp_ns=max(0, self.origin_ns + moved)))


def parse_remap(items: list[str]) -> list[tuple[str, str]]:
    pairs = []
    for item in items:
        old, sep, new = item.partition("=")
        if not sep or not old or not new:
            raise ValueError(f"--remap {item!r}: expected OLD=NEW")
        pairs.append((old.rstrip("/"), new.rstrip("/")))
    return pairs


def add_replay_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", metavar="FILE.mcap")
    parser.add_argument("--rate", type=float, default=1.0, help="speed factor, 0 = as fast as possible (default 1)")
    parser.add_argument("--loop", action="store_true", help="start over at the end, until interrupted")
    parser.add_argument("--start", type=float, default=0.0, metavar="S", help="skip the first S seconds")
    parser.add_argument("--end", type=float, metavar="S", help="stop S seconds after the first message")
    parser.add_argument("--topics", nargs="+", default=[], metavar="GLOB", help="replay only matching keys")
    parser.add_argument("--exclude", nargs="+", default=[], metavar="GLOB", help="skip matching keys")
    parser.add_argument("--remap", nargs="+", default=[], metavar="OLD=NEW", help="replace key prefixes")
    parser.add_argument("--include-control", action="store_true",
                        help="also replay {ns}/cmd and setpoints (left out by default: they command drones)")
    parser.add_argument("--keep-stamps", action="store_true",
                        help="send the recorded bytes unchanged (default: stamps moved onto the replay's clock)")
    parser.add_argument("--wait-for-subscribers", action="store_true",
                        help="before sending, wait until some subscriber matches the first key")
    parser.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    add_zenoh_args(parser)
    parser.set_defaults(namespace=None)


def replay(args: argparse.Namespace) -> int:
    setup_logging(args.log_level)
    try:
        if args.rate < 0:
            raise ValueError("--rate must not be negative")
        if args.start < 0 or (args.end is not None and args.end < args.start):
            raise ValueError("--start must be >= 0 and --end after it")
        remap = parse_remap(args.remap)
        path = Path(args.recording)
        recorded_ns = read_metadata(path).get(SCENARIO_METADATA, {}).get("namespace", "swarm") \
            if path.is_file() else "swarm"
        if args.namespace and args.namespace != recorded_ns:
            remap.append((recorded_ns, args.namespace))
        next(iter(read_records(path)), None)  # readable at all: say so now, in one line
        conf = config_from_args(args)
    except (ValueError, RecordingError, ZenohConfigError) as exc:
        print(f"swarmpath replay: {exc}", file=sys.stderr)
        return 2
    plan = ReplayPlan(RecordingSource(path), args.topics, args.exclude, remap, args.start, args.end,
                      args.include_control, recorded_ns)
    keys = Keys(recorded_ns)
    stop = stop_on_signals("replay")
    with zenoh.open(conf) as session:
        publishers: dict[str, zenoh.Publisher] = {}
        sent = 0
        while not stop.is_set():
            sent += _play_once(session, plan, args.rate, publishers, stop, args.wait_for_subscribers and sent == 0,
                               None if args.keep_stamps else keys)
            if not args.loop:
                break
        for pub in publishers.values():
            pub.undeclare()
    log.info("replayed %d messages", sent)
    return 0


def _wait_matching(publisher: zenoh.Publisher) -> None:
    matched = threading.Event()
    listener = publisher.declare_matching_listener(lambda s: matched.set() if s.matching else None)
    if not publisher.matching_status.matching and not matched.wait(DISCOVERY_TIMEOUT_S):
        log.warning("no subscriber for %s after %.0f s; replaying anyway", publisher.key_expr, DISCOVERY_TIMEOUT_S)
    listener.undeclare()


def _play_once(session: zenoh.Session, plan: ReplayPlan, rate: float, publishers: dict[str, zenoh.Publisher],
               stop: threading.Event, wait_first: bool, restamp_keys: Keys | None) -> int:
    started = time.monotonic()
    restamp: Restamper | None = None
    count = 0
    for offset, log_ns, topic, key, data in plan.timed():
        pub = publishers.get(key)
        if pub is None:
            pub = publishers[key] = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
            if wait_first and count == 0:
                _wait_matching(pub)
                started = time.monotonic()
        if rate > 0:
            delay = started + offset / rate - time.monotonic()
            if delay > 0 and stop.wait(delay):
                break
        elif stop.is_set():
            break
        if restamp_keys is not None:
            if restamp is None:  # the replay's clock starts with its first message
                restamp = Restamper(restamp_keys, log_ns, wall_ns(), rate)
            data = restamp(topic, data)
        pub.put(data)
        count += 1
    return count
