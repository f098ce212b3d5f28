"""Who is alive: liveliness tokens under ``{ns}/alive/**``, tracked from their Zenoh callbacks."""

from __future__ import annotations

import threading
from collections.abc import Callable

import zenoh


class Presence:
    """The set of live tokens; callers wait on changes (never sleep for readiness)."""

    def __init__(self, session: zenoh.Session, key_expr: str, on_change: Callable[[], None] | None = None) -> None:
        self._cond = threading.Condition()
        self._alive: set[str] = set()
        self._on_change = on_change
        self._sub = session.liveliness().declare_subscriber(key_expr, self._on_sample, history=True)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(str(sample.key_expr))
            else:
                self._alive.discard(str(sample.key_expr))
            self._cond.notify_all()
        if self._on_change:
            self._on_change()

    def alive(self) -> set[str]:
        with self._cond:
            return set(self._alive)

    def missing(self, expected: set[str]) -> set[str]:
        with self._cond:
            return expected - self._alive

    def wait(self, key: str, present: bool = True, timeout_s: float = 20.0) -> bool:
        """Wait until ``key`` is (or, with ``present=False``, is no longer) alive."""
        with self._cond:
            return self._cond.wait_for(lambda: (key in self._alive) == present, timeout_s)

    def close(self) -> None:
        self._sub.undeclare()
