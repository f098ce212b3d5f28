"""A stand-in for a Zenoh session, so a node runs with its real ``ServiceContext`` and no bus (the way
dora's ``MockNode`` stands in for its daemon): ``put`` delivers to the node's subscribers as Zenoh would,
and everything the node publishes is kept, decoded, per key."""

from __future__ import annotations

import threading
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh

from shared import messages as m
from shared.keys import Keys
from shared.runtime import ServiceContext, StopSignal
from shared.scenario import Scenario


@dataclass
class FakeSample:
    key_expr: str
    payload: zenoh.ZBytes


class _Entity:
    def __init__(self, on_put: Callable[[bytes], None] | None = None) -> None:
        self._on_put = on_put

    def put(self, payload: bytes) -> None:
        if self._on_put is not None:
            self._on_put(payload)

    def undeclare(self) -> None:
        pass


class FakeSession:
    """Subscribers and publishers on one process, matched with Zenoh's own key-expression rules."""

    def __init__(self) -> None:
        self.subscribers: list[tuple[zenoh.KeyExpr, Callable[[Any], None]]] = []
        self.published: dict[str, list[bytes]] = defaultdict(list)
        self.tokens: list[str] = []
        """Liveliness tokens declared (a service's ready signal)."""
        self._lock = threading.Lock()

    def liveliness(self) -> FakeSession:
        return self

    def declare_token(self, key_expr: str) -> _Entity:
        self.tokens.append(key_expr)
        return _Entity()

    def declare_subscriber(self, key_expr: str, handler: Callable[[Any], None], **_: Any) -> _Entity:
        self.subscribers.append((zenoh.KeyExpr(key_expr), handler))
        return _Entity()

    def declare_publisher(self, key_expr: str, **_: Any) -> _Entity:
        def record(payload: bytes) -> None:
            with self._lock:
                self.published[key_expr].append(bytes(payload))
        return _Entity(record)

    def put(self, key: str, payload: bytes) -> None:
        """Deliver ``payload`` on ``key`` to every matching subscriber, as a Zenoh sample."""
        for expr, handler in self.subscribers:
            if expr.intersects(zenoh.KeyExpr(key)):
                handler(FakeSample(key, zenoh.ZBytes(payload)))

    def messages(self, key: str, cls: type[m.Message]) -> list[Any]:
        with self._lock:
            return [m.decode(cls, p) for p in self.published.get(key, [])]


def fake_context(name: str, scenario: Scenario, ns: str = "swarm") -> tuple[ServiceContext, FakeSession]:
    """A real ``ServiceContext`` over a :class:`FakeSession`."""
    session = FakeSession()
    ctx = ServiceContext(name, "main", session, Keys(ns), scenario, StopSignal())  # type: ignore[arg-type]
    return ctx, session
