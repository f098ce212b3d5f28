"""Timing health of a flight, as the radio bridge saw its inputs: the run's summary reports it.

While the drones are up, a thread of the run's own asks the radio bridge for its status every
``POLL_PERIOD_S``: each answer gives, per input topic (setpoint, pose), the latency p99 and the longest gap
between two arrivals on one key over the bridge's last 2 s (shared/latency.py). The summary keeps the worst of
each over the flight: the p99 of the worst 2 s window, and the longest gap anywhere, since windows overlap.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import zenoh

from shared import messages as m
from shared.keys import Keys
from swarmpath.live.commands import query_status

POLL_PERIOD_S = 1.0
"""Shorter than the bridge's 2 s window, so that every moment of the flight is in some answer."""
QUERY_TIMEOUT_S = 0.5
TOPICS = ("setpoint", "pose")


@dataclass
class TimingHealth:
    """The worst figures seen so far [s] per topic, and how many statuses they came from."""

    latency_p99_s: dict[str, float] = field(default_factory=lambda: dict.fromkeys(TOPICS, 0.0))
    gap_max_s: dict[str, float] = field(default_factory=lambda: dict.fromkeys(TOPICS, 0.0))
    loop_overruns: int = 0
    statuses: int = 0

    def add(self, status: m.ServiceStatus) -> None:
        """Take in one status of the radio bridge."""
        for i, topic in enumerate(status.input_topics):
            if topic in self.latency_p99_s:
                self.latency_p99_s[topic] = max(self.latency_p99_s[topic], status.latency_p99_s[i])
                self.gap_max_s[topic] = max(self.gap_max_s[topic], status.gap_max_s[i])
        self.loop_overruns = max(self.loop_overruns, status.loop_overruns)
        self.statuses += 1

    def as_dict(self) -> dict[str, float | int]:
        """The summary's ``timing``: latencies and gaps [s], the bridge's loop overruns since its start."""
        out: dict[str, float | int] = {}
        for topic in TOPICS:
            out[f"{topic}_latency_p99_s"] = round(self.latency_p99_s[topic], 4)
            out[f"{topic}_gap_max_s"] = round(self.gap_max_s[topic], 4)
        out["radio_loop_overruns"] = self.loop_overruns
        out["statuses"] = self.statuses
        return out


class TimingWatch:
    """Polls the radio bridge's status on a thread of its own while :attr:`flying` is set."""

    def __init__(self, session: zenoh.Session, keys: Keys, instances: tuple[str, ...] = ("main",)) -> None:
        """``instances``: the radio bridges' (one per Crazyradio, or ``main``)."""
        self.health = TimingHealth()
        self.flying = threading.Event()
        self._session, self._keys, self._instances = session, keys, instances
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, name="timing-watch", daemon=True)
        self._thread.start()

    def _poll(self) -> None:
        while not self._stop.wait(POLL_PERIOD_S):
            if not self.flying.is_set():
                continue
            for instance in self._instances:
                status = query_status(self._session, self._keys, "radio", instance, QUERY_TIMEOUT_S)
                if status is not None:
                    self.health.add(status)

    def close(self) -> TimingHealth:
        """Stop polling (before the session closes); the figures."""
        self._stop.set()
        self._thread.join(timeout=QUERY_TIMEOUT_S + POLL_PERIOD_S)
        return self.health
