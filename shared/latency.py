"""What a service sees of its inputs' timeliness: latency from stamp to arrival, messages late and lost.

Latency is the arrival time (read in the Zenoh callback, before any queueing in the service) minus the
message's ``stamp_ns``, both as their clocks read them: exact between processes of one host; across hosts it
also holds the clocks' offset, which the same status gives as ``clock_skew_s`` (no correction here: the
freshness rules' correction, shared/freshness.py, takes the smallest delay for the offset, which would hide
the very latency measured). For a setpoint, whose stamp is the leader tick it answers, that is leader tick
to setpoint; for a pose, whose stamp is its mocap frame's, frame to pose.

Loss comes from each key's ``seq``: a gap in the numbers seen is messages lost on the way, less those the
service's own keep-latest inbox replaced unread (superseded, not lost). Percentiles are over a sliding
window of the last ``WINDOW_S``; counts are since the start.
"""

from __future__ import annotations

import collections
import threading
from dataclasses import dataclass, field

import numpy as np

from shared.units import NS_PER_S

WINDOW_S = 2.0
"""Latency percentiles are over the arrivals of the last this many seconds."""
LATE_AFTER_S = 0.02
"""An input arriving later than this after its stamp counts as late [s]."""
WINDOW_MAX_SAMPLES = 100_000
"""At most this many latencies per topic in the window (200 drones at 100 Hz for 2 s is 40,000)."""


@dataclass
class TopicMeter:
    """One topic's (for example every drone's setpoint) window of latencies and its counts."""

    arrivals_ns: collections.deque[int] = field(default_factory=lambda: collections.deque(maxlen=WINDOW_MAX_SAMPLES))
    latencies_s: collections.deque[float] = field(default_factory=lambda: collections.deque(maxlen=WINDOW_MAX_SAMPLES))
    gaps_s: collections.deque[float] = field(default_factory=lambda: collections.deque(maxlen=WINDOW_MAX_SAMPLES))
    """Per arrival: the time since the last arrival on its key [s] (0 for a key's first)."""
    late: int = 0
    lost: int = 0
    last_seq: dict[str, int] = field(default_factory=dict)
    last_arrival_ns: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class TopicFigures:
    """latency p50, p99, max [s] and the longest gap between two arrivals on one key [s] over the window (0
    with no arrivals), late and lost since the start."""

    p50_s: float
    p99_s: float
    max_s: float
    late: int
    lost: int
    gap_max_s: float = 0.0


class InputMeter:
    """Latency, late and lost per topic of a service's inputs: fed by the service thread, read by its status
    thread."""

    def __init__(self, topics: tuple[str, ...]) -> None:
        self.topics = topics
        self._meters = {t: TopicMeter() for t in topics}
        self._lock = threading.Lock()

    def observe(self, topic: str, key: str, seq: int, stamp_ns: int, arrival_ns: int, superseded: int = 0) -> None:
        """One message of ``topic`` on ``key``: its ``seq``, its stamp on this clock [ns], when it arrived [ns],
        and how many earlier messages on that key the inbox replaced unread since the last one observed."""
        with self._lock:
            self._observe(self._meters[topic], key, seq, (arrival_ns - stamp_ns) / 1e9, arrival_ns, superseded)

    @staticmethod
    def _observe(meter: TopicMeter, key: str, seq: int, latency: float, arrival_ns: int, superseded: int) -> None:
        before = meter.last_arrival_ns.get(key)
        meter.last_arrival_ns[key] = arrival_ns
        meter.arrivals_ns.append(arrival_ns)
        meter.latencies_s.append(latency)
        meter.gaps_s.append(0.0 if before is None else (arrival_ns - before) / NS_PER_S)
        meter.late += latency > LATE_AFTER_S
        last = meter.last_seq.get(key)
        if last is not None and seq > last + 1:
            meter.lost += max(seq - last - 1 - superseded, 0)
        if last is None or seq > last:
            meter.last_seq[key] = seq

    def figures(self, now_ns: int) -> dict[str, TopicFigures]:
        """Per topic, over the window ending at ``now_ns`` [ns, this clock]."""
        with self._lock:
            return self._figures(now_ns)

    def _figures(self, now_ns: int) -> dict[str, TopicFigures]:
        out = {}
        horizon = now_ns - int(WINDOW_S * 1e9)
        for topic, meter in self._meters.items():
            while meter.arrivals_ns and meter.arrivals_ns[0] < horizon:
                meter.arrivals_ns.popleft()
                meter.latencies_s.popleft()
                meter.gaps_s.popleft()
            if meter.latencies_s:
                values = np.fromiter(meter.latencies_s, float, len(meter.latencies_s))
                p50, p99 = np.percentile(values, [50, 99])
                out[topic] = TopicFigures(float(p50), float(p99), float(values.max()), meter.late, meter.lost,
                                          max(meter.gaps_s))
            else:
                out[topic] = TopicFigures(0.0, 0.0, 0.0, meter.late, meter.lost)
        return out
