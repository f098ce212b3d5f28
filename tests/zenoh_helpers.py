"""Test-side Zenoh helpers: a session on the test router, waiting on liveliness, querying status."""

from __future__ import annotations

import threading
import time

import zenoh

from shared import messages as m
from shared.zenoh_config import zenoh_config


def open_session(endpoint: str) -> zenoh.Session:
    return zenoh.open(zenoh_config(connect=[endpoint]))


class Liveliness:
    """Tracks liveliness tokens under ``{ns}/alive/**``; waits on them without sleeping."""

    def __init__(self, session: zenoh.Session, ns: str = "swarm") -> None:
        self._cond = threading.Condition()
        self.alive: set[str] = set()
        self._sub = session.liveliness().declare_subscriber(f"{ns}/alive/**", self._on, history=True)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(str(sample.key_expr))
            else:
                self.alive.discard(str(sample.key_expr))
            self._cond.notify_all()

    def wait(self, key: str, present: bool = True, timeout: float = 20.0) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: (key in self.alive) == present, timeout)


def query_status(session: zenoh.Session, key: str, timeout: float = 5.0) -> m.ServiceStatus:
    for reply in session.get(key, timeout=timeout, consolidation=zenoh.ConsolidationMode.NONE):
        if reply.ok is not None:
            return m.decode(m.ServiceStatus, reply.ok.payload.to_bytes())
    raise AssertionError(f"no status reply on {key}")


def wait_until(predicate, timeout: float = 10.0, poll: threading.Event | None = None) -> bool:
    """Wait for ``predicate()``, re-checking whenever ``poll`` is set (or every 20 ms)."""
    deadline = time.monotonic() + timeout
    event = poll or threading.Event()
    while not predicate():
        if time.monotonic() > deadline:
            return False
        event.wait(0.02)
        event.clear()
    return True
