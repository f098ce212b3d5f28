"""A stand-in for one browser page on the dashboard, for the live benchmark: it asks for what the page asks
for, as often (the ``/ws`` snapshot feed, acknowledging each snapshot as the page does once it has drawn it;
``/api/health`` every 2 s, ``/api/recordings`` every 5 s), and notes how old every drone's pose was when a
snapshot arrived. It draws nothing: what it measures is the dashboard's cost of serving a page, not a
browser's (a real page's own rendering is measured by tests/test_dashboard_browser.py). The polls run on a
thread of their own, as a page's fetches run beside its socket: a slow answer never holds a snapshot back."""

from __future__ import annotations

import json
import threading
import time
import urllib.request
from dataclasses import dataclass, field

from websockets.exceptions import WebSocketException
from websockets.sync.client import ClientConnection, connect

HEALTH_PERIOD_S = 2.0
RECORDINGS_PERIOD_S = 5.0
POLL_TIMEOUT_S = 5.0
"""How long a poll may take before the page calls it failed [s] (a browser waits longer; a slow answer is the
dashboard's, and shows in its figures, not here)."""
CONNECT_TIMEOUT_S = 20.0
"""How long the client keeps trying to reach a dashboard that is still starting [s]."""


@dataclass
class PageFigures:
    """What one page saw: snapshots received, and every drone's pose age on arrival [s] (the dashboard's own
    age of the pose plus the snapshot's age in transit, on one host's clock), and the two parts apart: each
    snapshot's transit [s] and every drone's pose age when the dashboard built it [s]; the first and last
    measured snapshots' build times [s, Unix] give the rate on the dashboard's own clock."""

    snapshots: int = 0
    first_built_s: float = 0.0
    last_built_s: float = 0.0
    pose_ages_s: list[float] = field(default_factory=list)
    built_pose_ages_s: list[float] = field(default_factory=list)
    transits_s: list[float] = field(default_factory=list)
    problem: str = ""

    def snapshots_per_s(self) -> float:
        """Snapshots a second between the first and the last measured build (0 with fewer than two): counting
        over the measurement's own window would count a snapshot already on its way when it opened, or one
        arriving as it closed, which in a 2 s window is 0.5 a second of error."""
        span_s = self.last_built_s - self.first_built_s
        return (self.snapshots - 1) / span_s if self.snapshots > 1 and span_s > 0 else 0.0


class PageClient:
    """One page's traffic on ``http://127.0.0.1:PORT``, on a thread of its own until :meth:`close`."""

    def __init__(self, port: int) -> None:
        self.base = f"127.0.0.1:{port}"
        self.figures = PageFigures()
        self._measuring = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="page-client", daemon=True)
        self._poller = threading.Thread(target=self._polls, name="page-polls", daemon=True)
        self._thread.start()
        self._poller.start()

    def measure(self) -> None:
        """Start keeping figures (the connection and polls run from the start; a problem is kept whenever)."""
        self._measuring.set()

    def close(self) -> PageFigures:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._poller.join(timeout=5.0)
        return self.figures

    def _polls(self) -> None:
        """``/api/health`` and ``/api/recordings`` at the page's periods; a failed poll is the page's problem
        only if the feed has none (a dashboard still starting refuses both)."""
        next_health = next_recordings = time.monotonic()
        while not self._stop.wait(max(0.0, min(next_health, next_recordings) - time.monotonic())):
            now = time.monotonic()
            try:
                if now >= next_health:
                    next_health = now + HEALTH_PERIOD_S
                    self._poll("/api/health")
                if now >= next_recordings:
                    next_recordings = now + RECORDINGS_PERIOD_S
                    self._poll("/api/recordings")
            except OSError as exc:
                if self._measuring.is_set() and not self.figures.problem:
                    self.figures.problem = f"page client's poll: {exc}"

    def _poll(self, path: str) -> None:
        with urllib.request.urlopen(f"http://{self.base}{path}", timeout=POLL_TIMEOUT_S) as response:
            response.read()

    def _run(self) -> None:
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while not self._stop.is_set():
            try:
                with connect(f"ws://{self.base}/ws", origin=f"http://{self.base}", open_timeout=2.0) as ws:
                    self._feed(ws)
                return
            except (OSError, WebSocketException) as exc:
                if time.monotonic() > deadline:
                    self.figures.problem = f"page client: {exc}"
                    return
                self._stop.wait(0.2)

    def _feed(self, ws: ClientConnection) -> None:
        while not self._stop.is_set():
            try:
                text = ws.recv(timeout=1.0)
            except TimeoutError:
                continue
            arrived_s = time.time()
            if self._measuring.is_set():
                snapshot = json.loads(text)
                transit_s = max(0.0, arrived_s - snapshot["built_s"])
                built_ages = [d["pose_age_s"] for d in snapshot["drones"].values() if "pose_age_s" in d]
                if self.figures.snapshots == 0:
                    self.figures.first_built_s = snapshot["built_s"]
                self.figures.snapshots += 1
                self.figures.last_built_s = snapshot["built_s"]
                self.figures.transits_s.append(transit_s)
                self.figures.built_pose_ages_s.extend(built_ages)
                self.figures.pose_ages_s.extend(age + transit_s for age in built_ages)
            ws.send("drawn")
