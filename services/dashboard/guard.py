"""The dashboard's front door, as plain ASGI middleware in front of every route (HTTP and WebSocket):

* **Host** must be one of the allowed names (loopback names and the bound address by default, more with
  ``--allowed-host``): a DNS-rebinding page cannot reach a loopback dashboard;
* **Origin**, when a browser sends one, must name an allowed host too (a foreign page cannot drive the
  WebSocket or post commands);
* every **POST** needs the bearer token, checked *before* a byte of its body is read, and a body of at
  most ``MAX_BODY_BYTES`` (413 past it, whether announced or streamed);
* at most ``max_ws_clients`` WebSockets at once;
* every response forbids framing (``frame-ancestors 'none'``, ``X-Frame-Options: DENY``): the page that
  holds the token in localStorage cannot be clickjacked into an emergency stop.
"""

from __future__ import annotations

import json
import secrets
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

MAX_BODY_BYTES = 16 * 1024
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
SECURITY_HEADERS = [
    (b"content-security-policy", b"frame-ancestors 'none'"),
    (b"x-frame-options", b"DENY"),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
]

Scope = dict[str, Any]
Receive = Callable[[], Awaitable[dict[str, Any]]]
Send = Callable[[dict[str, Any]], Awaitable[None]]


def host_name(value: str) -> str:
    """The name in a ``Host`` header or URL netloc, without port or IPv6 brackets, lower case."""
    value = value.strip().lower()
    if value.startswith("["):
        return value[1:value.find("]")] if "]" in value else value
    return value.rsplit(":", 1)[0] if value.count(":") == 1 else value


def allowed_hosts(bound_host: str, extra: Iterable[str] = ()) -> frozenset[str]:
    """Loopback names, the address the dashboard binds (unless a wildcard) and ``extra``."""
    names = {*LOOPBACK_NAMES, *(host_name(h) for h in extra)}
    if bound_host not in ("0.0.0.0", "::", ""):
        names.add(host_name(bound_host))
    return frozenset(names)


@dataclass
class DoorCounters:
    """What the guard let in and kept out, shown in ``/api/health``."""

    ws_clients: int = 0
    refused: int = 0
    """Requests and WebSockets refused (wrong host or origin, no token, too big, too many)."""


class Guard:
    """ASGI middleware enforcing the rules in the module docstring."""

    def __init__(self, app: Callable[..., Awaitable[None]], token: str, hosts: frozenset[str],
                 counters: DoorCounters, max_ws_clients: int = 16, max_body_bytes: int = MAX_BODY_BYTES) -> None:
        self.app, self.token, self.hosts, self.counters = app, token, hosts, counters
        self.max_ws_clients, self.max_body_bytes = max_ws_clients, max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1"): v.decode("latin-1") for k, v in scope.get("headers", [])}
        problem = self._door_problem(headers)
        if scope["type"] == "websocket":
            await self._websocket(scope, receive, send, problem)
            return
        if problem is None and scope["method"] == "POST":
            problem = self._post_problem(headers)
        if problem is not None:
            self.counters.refused += 1
            await _respond(send, *problem)
            return
        if scope["method"] == "POST":
            body = await self._read_body(receive)
            if body is None:
                self.counters.refused += 1
                await _respond(send, 413, f"request body over {self.max_body_bytes} bytes")
                return
            receive = _replay(body, receive)
        await self.app(scope, receive, _with_security_headers(send))

    async def _read_body(self, receive: Receive) -> bytes | None:
        """The whole request body, or None as soon as it passes ``max_body_bytes`` (the rest is never read)."""
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                return b"".join(chunks)  # the client went away: the app sees an empty body
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_body_bytes:
                return None
            chunks.append(chunk)
            if not message.get("more_body", False):
                return b"".join(chunks)

    def _door_problem(self, headers: dict[str, str]) -> tuple[int, str] | None:
        if host_name(headers.get("host", "")) not in self.hosts:
            return 421, "this dashboard does not answer to that Host (see --allowed-host)"
        origin = headers.get("origin")
        if origin is not None and host_name(urlsplit(origin).netloc) not in self.hosts:
            return 403, "cross-origin requests are refused"
        return None

    def _post_problem(self, headers: dict[str, str]) -> tuple[int, str] | None:
        scheme, _, token = headers.get("authorization", "").partition(" ")
        if scheme.lower() != "bearer" or not secrets.compare_digest(token.encode(), self.token.encode()):
            return 401, "missing or wrong bearer token"
        length = headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_body_bytes):
            return 413, f"request body over {self.max_body_bytes} bytes"
        return None

    async def _websocket(self, scope: Scope, receive: Receive, send: Send, problem: tuple[int, str] | None) -> None:
        if problem is None and self.counters.ws_clients >= self.max_ws_clients:
            problem = 503, f"already {self.max_ws_clients} live clients"
        if problem is not None:
            self.counters.refused += 1
            await receive()  # websocket.connect
            await send({"type": "websocket.close", "code": 1008 if problem[0] != 503 else 1013})
            return
        self.counters.ws_clients += 1
        try:
            await self.app(scope, receive, send)
        finally:
            self.counters.ws_clients -= 1


def _replay(body: bytes, receive: Receive) -> Receive:
    """A ``receive`` that hands the app the body already read, then passes on what the client does next."""
    sent = False

    async def replayed() -> dict[str, Any]:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()

    return replayed


def _with_security_headers(send: Send) -> Send:
    async def wrapped(message: dict[str, Any]) -> None:
        if message["type"] == "http.response.start":
            message = {**message, "headers": [*message.get("headers", []), *SECURITY_HEADERS]}
        await send(message)

    return wrapped


async def _respond(send: Send, status: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                            *SECURITY_HEADERS]})
    await send({"type": "http.response.body", "body": body})
