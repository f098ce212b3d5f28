"""Test-side Zenoh helpers: a session on the test router, waiting on liveliness, querying status."""

from __future__ import annotations

import threading
import time

import zenoh

from shared import messages as m
from shared.presence import Presence
from shared.zenoh_config import zenoh_config


def open_session(endpoint: str) -> zenoh.Session:
    return zenoh.open(zenoh_config(connect=[endpoint]))


def Liveliness(session: zenoh.Session, ns: str = "swarm") -> Presence:
    """Presence of every token under ``{ns}/alive/**``."""
    return Presence(session, f"{ns}/alive/**")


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
